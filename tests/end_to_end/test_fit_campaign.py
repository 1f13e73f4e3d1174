"""The multiple fit from the raw files: built-in campaigns -> run_fit -> estimates.json and files.

Campaigns: the built-in Basic Finner and space-probe plans, cut to 0.15 s of flight with
a 2 kHz magnetometer for CI speed (radar 500 Hz, noise 0.3 m/s and 1e-7), simulated
with fixed seeds. Their truth is "off nominal": every Mach term of the vehicle's tables
scaled by 0.80-1.12, so that neither the automatic first guess nor the single fits' shape
start at the truth. Claims: the multiple fit converges from the automatic first guess,
every determined weight lies within 3 sd of the truth (and every determined initial
state within 3.5 sd: 45 of them), and wrong inputs give clear errors.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from bayesaero.aero import split_parameter_name
from bayesaero.campaign import Noise, load_campaign, write_campaign
from bayesaero.dynamics import INITIAL_STATE_NAMES
from bayesaero.errors import InputError
from bayesaero.fit import MultipleFit
from bayesaero.problem import read_estimates
from bayesaero.pipeline import run_fit
from bayesaero.simulate import simulate

OFF_NOMINAL = {"CD": 1.06, "CLa": 0.85, "Clp": 1.10, "Cld": 0.92, "Cma": 1.12, "Cmq": 0.80}


def off_nominal_campaign(plan, seed):
    nominal = plan.vehicle.aero.values
    truth = plan.vehicle.aero.with_values({n: v * OFF_NOMINAL[split_parameter_name(n)[0]] for n, v in nominal.items()
                                           if split_parameter_name(n)[1] in ("0", "1", "2")})
    trials = tuple(dataclasses.replace(t, duration_s=0.15, magnetometer_rate_hz=2000.0) for t in plan.trials)
    return simulate(dataclasses.replace(plan, truth=truth, trials=trials), seed=seed)


def errors_in_sd(doc, campaign):
    truth = campaign.truth.values
    aero = {n: (e["estimate"] - truth[n]) / e["sd"] for n, e in doc["parameters"].items() if e["sd"]}
    x0 = {}
    for tid, t in doc["trials"].items():
        for i, n in enumerate(INITIAL_STATE_NAMES):
            if t[n]["sd"]:
                x0[f"{tid}.{n}"] = (t[n]["estimate"] - campaign.trials[tid].truth_x0[i]) / t[n]["sd"]
    return aero, x0


@pytest.fixture(scope="module")
def runs(tmp_path_factory, basic_finner_plan, space_probe_plan):
    out = {}
    for name, plan, seed in (("basic_finner", basic_finner_plan, 11), ("space_probe", space_probe_plan, 12)):
        c = off_nominal_campaign(plan, seed)
        folder = tmp_path_factory.mktemp(name)
        write_campaign(c, folder / "campaign")
        doc = run_fit(folder / "campaign", "multiple", folder / "fit", command="test")
        out[name] = (c, folder, doc)
    return out


@pytest.mark.parametrize("name", ["basic_finner", "space_probe"])
def test_multiple_fit_converges_and_covers_the_truth(runs, name):
    c, _, doc = runs[name]
    assert doc["converged"] and doc["strategy"] == "multiple"
    aero, x0 = errors_in_sd(doc, c)
    assert len(aero) == len(doc["parameters"]) >= 9          # every default weight determined here
    worst = max(aero, key=lambda n: abs(aero[n]))
    assert abs(aero[worst]) < 3.0, (worst, aero[worst])
    worst = max(x0, key=lambda n: abs(x0[n]))
    assert abs(x0[worst]) < 3.5, (worst, x0[worst])
    assert doc["reduced_chi2"] == pytest.approx(1.0, abs=0.05)
    for tid, cost in doc["cost"].items():
        assert cost["radar_per_sample"] == pytest.approx(0.09, rel=0.4)           # thesis J_i/N_i, (0.3 m/s)^2
        assert cost["magnetometer_chi2_per_sample"] == pytest.approx(1.0, abs=0.2)     # 4 sd of 900 samples


def test_estimates_file_layout(runs):
    c, folder, doc = runs["basic_finner"]
    on_disk = read_estimates(folder / "fit" / "estimates.json")
    assert on_disk["parameters"] == json.loads(json.dumps(doc["parameters"]))
    assert set(on_disk) >= {"strategy", "parameters", "trials", "correlation", "noise", "cost", "converged"}
    corr = np.array(on_disk["correlation"]["matrix"], dtype=float)
    assert corr.shape == (len(on_disk["correlation"]["names"]),) * 2
    assert np.allclose(np.diag(corr), 1.0)
    t = on_disk["trials"]["case1"]
    assert set(t["V0"]) >= {"estimate", "sd"} and 1.5 < t["mach_mean"] < 3.0
    assert on_disk["noise"]["case1"] == {"radar_m_s": 0.3, "magnetometer": 1e-7, "radar_estimated": False,
                                         "magnetometer_estimated": False}
    held = on_disk["held"]                       # the default: the weights the data determine (issue 12)
    assert held and set(held) == set(on_disk["fixed"]) == set(on_disk["determined"]["held"])
    for n, h in held.items():                    # held at nominal, saying so, with the prior sd considered
        assert on_disk["fixed"][n] == h["value"] == c.vehicle.aero.values[n]
        assert h["source"].startswith("nominal value") and h["prior_sd"] > 0
    assert on_disk["trials"]["case5"]["stability"]["statically_stable"]
    pairs = on_disk["derived"]["CNa"]["pairs"]
    assert {tuple(p["trials"]) for p in pairs} >= {("case4", "case5")}
    cna_truth = {p["mach"]: sum(float(c.truth.evaluate(k, p["mach"], 0.0)) for k in ("CD", "CLa")) for p in pairs}
    for p in pairs:                                                   # eq. 4.3, moved to a common Mach number
        assert p["estimate"] == pytest.approx(cna_truth[p["mach"]], rel=0.08)
    assert on_disk["provenance"]["command"] == "test"


def test_predictions_and_figures_beside_the_estimates(runs):
    c, folder, _ = runs["basic_finner"]
    pred = load_campaign(folder / "fit" / "predictions")
    assert set(pred.trials) == set(c.trials)
    for name in ("coefficients.png", "correlation.png", "residuals/summary.json", "residuals/case1_flight.png"):
        assert (folder / "fit" / name).stat().st_size > 0
    summary = json.loads((folder / "fit" / "residuals" / "summary.json").read_text())
    assert summary["trials"]["case2"]["rms_radar_m_s"] == pytest.approx(0.3, rel=0.3)


def test_space_probe_envelope_is_reported(runs):
    _, _, doc = runs["space_probe"]
    (env,) = doc["envelope"]
    assert env["coefficient"] == "Cmq" and (env["lower"], env["upper"]) == (-2.0, 2.0)
    assert env["active"] is False and env["max_violation"] == 0.0
    # Dynamically unstable near Mach 1-2 (thesis fig. 4.12): reported along each trial.
    assert not doc["trials"]["case1"]["stability"]["dynamically_stable"]


def test_single_strategy_file(runs, tmp_path):
    _, folder, _ = runs["space_probe"]
    doc = run_fit(folder / "campaign", "single", tmp_path / "single", plots=False)
    assert doc["strategy"] == "single" and doc["parameters"] == {} and doc["converged"]
    cma = doc["trials"]["case3"]["coefficients"]["Cma"]
    assert set(cma) >= {"estimate", "sd", "status"}
    assert (tmp_path / "single" / "estimates.json").exists()


def test_unknown_noise_is_estimated_and_the_fit_still_covers_the_truth(runs, basic_finner_plan):
    c, _, _ = runs["basic_finner"]
    c = dataclasses.replace(c, trials={t: dataclasses.replace(tr, noise=Noise(None, None)) if t in ("case2", "case4") else tr
                                       for t, tr in c.trials.items()})
    fit = MultipleFit().fit(c)
    assert fit.converged_
    for tid in ("case2", "case4"):
        sr, sm = fit.noise_[tid]
        assert sr == pytest.approx(0.3, rel=0.25) and sm == pytest.approx(1e-7, rel=0.1)
    truth = c.truth.values
    z = [abs(fit.estimates_[n] - truth[n]) / fit.sd_[n] for n in fit.parameters_ if fit.sd_[n]]
    assert max(z) < 3.0


@pytest.mark.parametrize("parameters, match", [
    ("CD0,Cxy9", "not in the vehicle description"),
    ("CD0,CD0", "given twice"),
])
def test_bad_parameters_are_refused(runs, tmp_path, parameters, match):
    _, folder, _ = runs["basic_finner"]
    with pytest.raises(InputError, match=match):
        run_fit(folder / "campaign", "multiple", tmp_path / "x", parameters=parameters)


def test_bounds_that_exclude_the_start_are_refused(runs):
    c, _, _ = runs["basic_finner"]
    with pytest.raises(InputError, match="exclude the start") as err:
        MultipleFit(bounds={"Cmq0": (0.0, 10.0)}).fit(c)
    assert err.value.problems[0].key == "Cmq0"


def test_unknown_strategy(tmp_path):
    with pytest.raises(InputError, match="--strategy"):
        run_fit("nowhere", "bayesian", tmp_path)
