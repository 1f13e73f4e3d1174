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


def test_a_start_that_tumbles_is_refitted_from_the_nominal_moments(basic_finner_plan, monkeypatch):
    """Calibration replicates 24 and 25 (prior scale 0.4): the automatic first guess's start
    of a trial could not be integrated (the model tumbles), and the whole fit raised. The
    trial is now fitted again from the vehicle's nominal moments, with a note; when that
    fails too, the first error stands."""
    from bayesaero.errors import IntegrationError

    c = short_campaign(dataclasses.replace(basic_finner_plan, trials=basic_finner_plan.trials[:1]), seed=2)
    original = SingleFit._fit_trial
    calls = []

    def tumbles_unless_nominal(self, trial, vehicle, coefs, envelope, nominal_moments=False):
        calls.append(nominal_moments)
        if not nominal_moments:
            raise IntegrationError(trial.id, 0.0375, "total angle of attack exceeded 90 deg (the model tumbles)")
        return original(self, trial, vehicle, coefs, envelope, nominal_moments=True)

    monkeypatch.setattr(SingleFit, "_fit_trial", tumbles_unless_nominal)
    fit = SingleFit().fit(c)
    (result,) = fit.results_.values()
    assert calls == [False, True] and result.converged
    assert any("could not be integrated" in n and "nominal moments" in n for n in result.notes)

    def always_tumbles(self, trial, vehicle, coefs, envelope, nominal_moments=False):
        raise IntegrationError(trial.id, 0.03 if nominal_moments else 0.0375, "the model tumbles")

    monkeypatch.setattr(SingleFit, "_fit_trial", always_tumbles)
    with pytest.raises(IntegrationError, match="0.0375"):
        SingleFit().fit(c)


@pytest.mark.parametrize("alpha, beta", [(0.05, 0.0), (0.0, -0.1), (0.06, 0.06), (-0.2, 0.15)])
def test_attitude_along_keeps_the_flight_path(alpha, beta):
    """The transverse start turns the body, not the flight path: the velocity direction of
    (alpha, beta) at the new attitude is the body axis of the old one, to second order in
    the incidence (the roll is kept; tolerance 0.5 alpha_t^2)."""
    import math

    import numpy as np

    from bayesaero.dynamics import body_velocity, euler_to_dcm_EB
    from bayesaero.fit.single import attitude_along

    phi, theta, psi = -0.26, 0.01, 0.21
    theta2, psi2 = attitude_along(alpha, beta, phi, theta, psi)
    v = np.asarray(euler_to_dcm_EB(phi, theta2, psi2), float) @ np.asarray(body_velocity(1.0, alpha, beta), float)
    axis = np.asarray(euler_to_dcm_EB(phi, theta, psi), float)[:, 0]
    alpha_t = math.acos(math.cos(alpha) * math.cos(beta))
    assert np.linalg.norm(v - axis) <= 0.5 * alpha_t ** 2
    assert attitude_along(0.0, 0.0, phi, theta, psi) == (theta, psi)


def test_transverse_start_finds_the_launch_pitch_rate(replicate_15_case2):
    """Calibration replicate 15 (prior scale 0.4, seed 0), trial case2: q0 = -23.9 rad/s.
    From the first guess's zero rates stage 1 ended at reduced chi-square 3.4e4; the grid
    start (TRANSVERSE_LEVELS of the yaw seen by the axial magnetometer) has the pitch rate's
    sign and a lower cost than the zero start. (From there the single fit converges at
    reduced chi-square 1.05, measured 2026-12-20, docs/BAYES.md; not re-run here: 40 s.)"""
    import numpy as np

    from bayesaero.fit.first_guess import first_guess
    from bayesaero.fit.residuals import OutputError
    from bayesaero.fit.single import transverse_start
    from bayesaero.problem import trial_data

    c, trial = replicate_15_case2
    sf = SingleFit()
    fg = first_guess(trial, c.vehicle, trial.noise.magnetometer)
    aero, _ = sf._start_aero(c.vehicle, fg, "case2")
    stage1 = OutputError([trial_data(trial, c.vehicle)], aero, [], {"case2": fg.x0}, solver=sf.solver)
    th = transverse_start(stage1, "case2", fg, trial)
    q0 = th[stage1.parameter_names.index("case2.q0")]
    cost = lambda t: float(np.sum(stage1.evaluate(t, sensitivities=False).residual ** 2))  # noqa: E731
    assert q0 < 0 and cost(th) < cost(stage1.pack())
