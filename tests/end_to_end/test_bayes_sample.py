"""Reduced Basic Finner posterior in CI time: 2 trials x 0.08 s (models B2 and C2, two
c.g. positions), magnetometer 1 kHz, CD0, Cma0, Cmq0 free (others at the truth), the
hierarchy on (one zero-sum Cmq0 contrast; Cma0's only contrast is the c.g. transfer),
2 chains x 200 draws with nutpie, 100 posterior predictive draws."""

import dataclasses
import json

import numpy as np
import pytest
import xarray as xr

from bayesaero.bayes.sample import TARGET_ACCEPT, sample
from bayesaero.simulate import builtin_plan_path, load_plan, simulate

#: Long end-to-end runs (posteriors, the demo): `make test` runs them, `make test-fast` does not.
pytestmark = pytest.mark.slow

FREE = ["CD0", "Cma0", "Cmq0"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = tuple(dataclasses.replace(tp, duration_s=0.08, magnetometer_rate_hz=1000.0) for tp in plan.trials[:2])
    camp = simulate(dataclasses.replace(plan, trials=trials), seed=0)
    out = tmp_path_factory.mktemp("bayes")
    tree = sample(camp, out, draws=200, tune=200, chains=2, seed=1, sampler="nutpie", free=FREE, hierarchical=True,
                  predictive=100)
    return camp, out, tree


def test_files_written_and_groups_present(run):
    _, out, tree = run
    for name in ("posterior.nc", "estimates.json", "diagnostics.json"):
        assert (out / name).is_file()
    assert not list(out.glob(".*.tmp"))
    back = xr.open_datatree(out / "posterior.nc", engine="h5netcdf")
    for g in ("posterior", "sample_stats", "log_likelihood", "log_prior", "observed_data", "prior"):
        assert g in back.children, g
    assert back["log_likelihood"]["loglik"].dims == ("chain", "draw", "trial")


def test_posterior_recovers_truth_and_chains_mix(run):
    """The posterior finds the truth (within 3 sd) and its chains mix. Whether its 90 %
    intervals hold the truth 90 % of the time is not a question one noise draw can answer:
    simulation-based calibration does (tests/end_to_end/test_calibrate.py, docs/BAYES.md)."""
    camp, out, _ = run
    est = json.loads((out / "estimates.json").read_text())
    diag = json.loads((out / "diagnostics.json").read_text())
    truth = camp.truth.values
    for n in FREE:
        e = est["parameters"][n]
        assert abs(e["mean"] - truth[n]) <= 3.0 * e["sd"], (n, e["mean"], e["sd"], truth[n])
    assert diag["max_rhat"] < 1.05
    assert diag["divergence_fraction"] < 0.02


def test_posterior_identifiability(run):
    from bayesaero.bayes.posterior import identifiability

    _, _, tree = run
    ident = identifiability(tree, FREE)
    # Three weights the data constrain far beyond the weakly informative priors.
    assert all(c > 0.9 for c in ident["contraction"].values())
    # Power-scaling: raising the prior to a power moves CD0 and Cma0 (weakly informative
    # priors) by nothing. Cmq0 has the CFD prior, which on 0.08 s flights still narrows
    # the posterior (prior and likelihood sensitive alike, ArviZ's "potential conflict"),
    # but the prior mean sits where the data put Cmq0: it narrows, it does not pull.
    ps = ident["power_scaling"]
    assert ps["diagnosis"] == {"CD0": "likelihood-dominated", "Cma0": "likelihood-dominated",
                               "Cmq0": "potential prior-data conflict"}
    assert all(abs(v) < 0.5 for v in ps["prior_offset_sd"].values())
    assert ident["prior_dominated"] == []
    assert ident["condition_numbers"][2]["worst"][0] >= ident["condition_numbers"][2]["best"][0] >= 1.0


def test_hierarchy_deviations_reported(run):
    _, out, tree = run
    est = json.loads((out / "estimates.json").read_text())
    diag = json.loads((out / "diagnostics.json").read_text())
    assert set(est["hierarchy"]) == {"Cmq0"}  # Cma0's contrast between two c.g. positions is CNa's
    h = est["hierarchy"]["Cmq0"]
    assert set(h["deviation"]) == {"B2", "C2"} and h["trials_per_model"] == {"B2": 1, "C2": 1}
    # Zero-sum deviations; per-model value = shared + deviation.
    assert abs(h["deviation"]["B2"]["mean"] + h["deviation"]["C2"]["mean"]) < 1e-9 * abs(est["parameters"]["Cmq0"]["mean"])
    for m in ("B2", "C2"):
        assert h["per_model"][m]["mean"] == pytest.approx(est["parameters"]["Cmq0"]["mean"] + h["deviation"][m]["mean"])
    assert h["tau"]["mean"] > 0
    assert "tau_Cmq0" in diag["rhat"] and "dev_Cmq0[B2]" in diag["ess_bulk"]
    assert diag["envelope_pressure"] == {}  # the Basic Finner description has no envelope
    # Short flights, one trial per model: the contrast is weakly informed; the shared
    # weights mix well, the pooling scale (drawn from its conditional) follows the contrast.
    assert diag["max_rhat"] < 1.05
    assert min(diag["ess_bulk"][f"aero[{n}]"] for n in FREE) > 100 and diag["ess_bulk"]["tau_Cmq0"] > 20


def test_log_prior_matches_the_model_density(run):
    from bayesaero.bayes.sample import start_model

    camp, _, tree = run
    lp = tree["log_prior"].to_dataset()
    # The pooling scale is integrated out of the density (hierarchy_Cmq0 is its marginal).
    assert {"aero", "x0", "launch_direction", "hierarchy_Cmq0"} <= set(lp.data_vars) and "tau_Cmq0" not in lp
    assert "tau_Cmq0" in tree["prior"] and float(tree["prior"]["tau_Cmq0"].min()) > 0
    assert lp["x0"].dims == ("chain", "draw", "trial")
    total = sum(lp[v].sum([d for d in lp[v].dims if d not in ("chain", "draw")]) for v in lp.data_vars)
    total = total + tree["log_likelihood"]["loglik"].sum("trial")
    # Up to constants, log prior + log likelihood is the model's log density (without Jacobians).
    # The model the chains sampled (whitened at the posterior mode): ``z`` is in its coordinates.
    pymc_model = start_model(camp, None, "mode", dict(free=FREE, hierarchical=True))[0].pymc_model
    f = pymc_model.compile_logp(jacobian=False)
    post = tree["posterior"]
    vals = []
    for c, d in ((0, 0), (0, 50), (1, 120)):
        pt = {}
        for v in pymc_model.value_vars:
            n = v.name
            pt[n] = np.log(post[n[:-6]].values[c, d]) if n.endswith("_log__") else post[n].values[c, d]
        vals.append((float(f(pt)), float(total.values[c, d])))
    diffs = [m - t for m, t in vals]
    assert np.ptp(diffs) < 1e-6 * max(1.0, abs(vals[0][0]))


def test_posterior_predictive_covers_the_measurements(run):
    """The predictive group has observed_data's variables and dims; the central 90 %
    predictive band holds about 90 % of the measured samples (model and noise right): over
    all channels 0.84-0.95, each channel (41 radar, 81 magnetometer samples: binomial sd
    0.05 and 0.03) at least 0.7. A band without the measurement noise (parameter
    uncertainty only) would be far narrower than the noise and fail."""
    _, out, tree = run
    pp, obs = tree["posterior_predictive"], tree["observed_data"]
    assert set(pp.data_vars) == set(obs.data_vars)
    for v in obs.data_vars:
        assert pp[v].dims[2:] == obs[v].dims
    diag = json.loads((out / "diagnostics.json").read_text())
    values = [c for cov in diag["predictive_coverage_90"].values() for c in cov.values()]
    assert len(values) == 8 and min(values) >= 0.7, diag["predictive_coverage_90"]
    assert 0.84 <= np.mean(values) <= 0.95, diag["predictive_coverage_90"]


def test_convergence_verdict_and_provenance_are_written(run):
    """diagnostics.json and estimates.json say whether the posterior converged and why not;
    posterior_identifiability.json holds the correlation of the sampled weights."""
    _, out, tree = run
    diag = json.loads((out / "diagnostics.json").read_text())
    est = json.loads((out / "estimates.json").read_text())
    assert isinstance(diag["converged"], bool) and est["converged"] == diag["converged"]
    assert diag["converged"] == (not diag["problems"])
    assert diag["settings"]["draws"] == 200 and diag["settings"]["chains"] == 2
    assert diag["settings"]["target_accept"] == TARGET_ACCEPT == 0.9  # the default the sampler was given
    ident = json.loads((out / "posterior_identifiability.json").read_text())
    assert ident["names"] == FREE and np.allclose(np.diag(ident["correlation"]), 1.0)
    # The geometry of the sampled z: 3 weights, 1 contrast, 9 initial states per trial.
    geometry = diag["sampler_geometry"]
    assert len(geometry["directions"]) == 3 and isinstance(geometry["curved"], bool)
    lo, hi = geometry["variance_range"]
    assert 0.0 < lo <= hi
    named = {n for d in geometry["directions"] for n in d["correlation"]}
    states = {f"x0[{t},{s}]" for t in tree["posterior"]["trial"].values
              for s in ("V0", "alpha0", "beta0", "p0", "q0", "r0", "phi0", "theta0", "psi0")}
    assert named and named <= set(FREE) | {"Cmq0 contrast 0"} | states, named


def test_convergence_rules():
    """R-hat, ESS per chain and the divergence fraction each make a posterior unusable."""
    from bayesaero.bayes.summary import convergence

    good = {"rhat": {"a": 1.002}, "ess_bulk": {"a": 900.0}, "ess_tail": {"a": 800.0}, "divergences": 0,
            "divergence_fraction": 0.0, "tree_depth": {"max": 5}}
    assert convergence(good, 2) == (True, [], [])
    for change, word in (({"rhat": {"a": 1.03}}, "R-hat"), ({"ess_bulk": {"a": 150.0}}, "ESS bulk"),
                         ({"divergences": 20, "divergence_fraction": 0.01}, "divergent")):
        ok, problems, _ = convergence(good | change, 2)
        assert not ok and word in problems[0]
    ok, problems, warnings = convergence(good | {"divergences": 2, "divergence_fraction": 0.001}, 2)
    assert ok and "divergent" in warnings[0]
    assert not convergence(good, 1)[0]
