"""The single fit (thesis 3.5, step 1) on the built-in campaigns, and its refusals.

For CI speed the campaigns are the built-in plans cut to 0.15 s of flight with a 2 kHz
magnetometer (radar 500 Hz, noise 0.3 m/s and 1e-7 as in the plans). Two truths:

* the vehicle's nominal tables (the plans' own truth): the single fit's shape (the
  nominal Mach and incidence terms) is then exact, so every tabular value must lie
  within 4 sd of the truth at the trial's mean Mach number (30 comparisons);
* "off nominal": the Mach terms of every coefficient scaled by 0.80-1.12, so that the
  automatic first guess and the shape are both wrong; the tabular values must then be
  close (model error of the shape, see the tolerances).
"""

from __future__ import annotations

import dataclasses

import pytest

from bayesaero.aero import split_parameter_name
from bayesaero.errors import InputError
from bayesaero.fit import SingleFit
from bayesaero.simulate import simulate
from bayesaero.stability import cma_at_cg

#: Truth = nominal Mach terms times these factors ("off nominal").
OFF_NOMINAL = {"CD": 1.06, "CLa": 0.85, "Clp": 1.10, "Cld": 0.92, "Cma": 1.12, "Cmq": 0.80}
#: Off nominal, |estimate - truth| <= max(3 sd, tolerance * |truth|).
TOLERANCE = {"CD": 0.01, "Clp": 0.04, "Cld": 0.05, "Cma": 0.1, "Cmq": 0.3, "Cma_cg": 0.03}


def short_campaign(plan, seed=0, off_nominal=False):
    if off_nominal:
        nominal = plan.vehicle.aero.values
        plan = dataclasses.replace(plan, truth=plan.vehicle.aero.with_values(
            {n: v * OFF_NOMINAL[split_parameter_name(n)[0]] for n, v in nominal.items()
             if split_parameter_name(n)[1] in ("0", "1", "2")}))
    trials = tuple(dataclasses.replace(t, duration_s=0.15, magnetometer_rate_hz=2000.0) for t in plan.trials)
    return simulate(dataclasses.replace(plan, trials=trials), seed=seed)


def truth_at_mean(campaign, result):
    tr = campaign.truth
    out = {c: float(tr.evaluate(c, result.mach_mean, 0.0)) for c in tr.tables}
    m = campaign.trials[result.trial_id].model
    dx = (m.xcg_from_nose_m - campaign.vehicle.xcg_ref_from_nose_m) / m.diameter_m
    out["Cma_cg"] = float(cma_at_cg(out["Cma"], out["CD"], out.get("CLa", 0.0), dx))
    return out


@pytest.fixture(scope="module")
def fits(basic_finner_plan, space_probe_plan):
    out = {}
    for name, plan in (("bf", basic_finner_plan), ("sp", space_probe_plan)):
        for off in (False, True):
            c = short_campaign(plan, seed=2, off_nominal=off)
            out[name, off] = (c, SingleFit().fit(c))
    return out


@pytest.mark.parametrize("name", ["bf", "sp"])
def test_single_fit_recovers_the_per_trial_constants_within_the_bounds(fits, name):
    c, fit = fits[name, False]
    assert fit.converged_
    z = []
    for tid, r in fit.results_.items():
        assert r.uncertainty.reduced_chi2 == pytest.approx(1.0, abs=0.15), tid
        truth = truth_at_mean(c, r)
        for coef, e in r.coefficients.items():
            if e.get("sd"):
                z.append((abs(e["estimate"] - truth[coef]) / e["sd"], tid, coef))
        x = c.trials[tid].truth_x0
        for i, n in enumerate(("V0", "alpha0", "beta0", "p0", "q0", "r0", "phi0", "theta0", "psi0")):
            e = r.uncertainty.entry(f"{tid}.{n}")
            if e["sd"]:
                z.append((abs(e["estimate"] - x[i]) / e["sd"], tid, n))
    worst = max(z)
    assert worst[0] < 4.0, worst


@pytest.mark.parametrize("name", ["bf", "sp"])
def test_single_fit_from_an_off_nominal_start(fits, name):
    c, fit = fits[name, True]
    assert fit.converged_
    for tid, r in fit.results_.items():
        assert r.uncertainty.reduced_chi2 < 1.5, (tid, r.notes)
        truth = truth_at_mean(c, r)
        for coef, tol in TOLERANCE.items():
            e = r.coefficients.get(coef)
            if not e or not e.get("sd"):
                continue
            assert abs(e["estimate"] - truth[coef]) <= max(3 * e["sd"], tol * abs(truth[coef])), (tid, coef, e, truth[coef])


def test_what_a_trial_cannot_determine_is_flagged(fits):
    _, fit = fits["bf", False]
    case1 = fit.results_["case1"]                                    # no fin cant: no Cld
    assert case1.coefficients["Cld"]["status"] == "not determined"
    assert case1.coefficients["Cld"]["sd"] is None
    assert "no sensitivity" in case1.coefficients["Cld"]["reason"]
    assert fit.results_["case3"].coefficients["Cld"]["status"] == "determined"


def test_single_fit_attributes(fits):
    c, fit = fits["sp", False]
    assert set(fit.results_) == set(c.trials) == set(fit.x0_) == set(fit.cost_)
    for tid, cost in fit.cost_.items():
        assert cost["radar_per_sample"] == pytest.approx(0.09, rel=0.4)    # (0.3 m/s)^2
        assert cost["magnetometer_chi2_per_sample"] == pytest.approx(1.0, abs=0.15)
        assert fit.noise_[tid] == (0.3, 1e-7)
        assert fit.covariance_[tid].shape == fit.correlation_[tid].shape
    assert fit.results_["case1"].coefficients["Cmq"]["mach_slope"]["status"] in ("determined", "not determined")


def test_constant_shape_is_the_strict_tabular_form(space_probe_plan):
    c = short_campaign(space_probe_plan, seed=5)
    one = dataclasses.replace(c, trials={"case4": c.trials["case4"]})
    fit = SingleFit(shape="constant", slopes=False).fit(one)
    r = fit.results_["case4"]
    assert set(r.aero.tables["CD"].weights) == {"0"}
    assert r.coefficients["CD"]["estimate"] == pytest.approx(truth_at_mean(c, r)["CD"], rel=0.01)


@pytest.mark.parametrize("kwargs, match", [
    ({"coefficients": ["Cxx"]}, "not in the vehicle description"),
    ({"bounds": {"Cnope": (0, 1)}}, "unknown parameter"),
    ({"bounds": {"Cma": (0.0, 1.0)}}, "exclude the start value"),
    ({"x0": {"nope": {"V0": 1.0}}}, "no trial"),
    ({"shape": "cubic"}, "must be 'nominal' or 'constant'"),
])
def test_bad_inputs_give_clear_errors(fits, kwargs, match):
    c, _ = fits["sp", False]
    one = dataclasses.replace(c, trials={"case1": c.trials["case1"]})
    with pytest.raises(InputError, match=match) as err:
        SingleFit(**kwargs).fit(one)
    assert all(p.rule for p in err.value.problems)
