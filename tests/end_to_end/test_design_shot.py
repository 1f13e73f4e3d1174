"""bayesaero design end to end on a reduced Basic Finner campaign: the new-Mach shot ranks
first for the Mach terms, and adding it and refitting shrinks their fitted sd as predicted."""

from __future__ import annotations

import dataclasses
import json

import pytest

from bayesaero.cli import main
from bayesaero.design import load_candidates
from bayesaero.fit import fit_campaign
from bayesaero.simulate import simulate, simulate_to

TARGETS = ["CD1", "CD2", "Cma1", "Cma2", "Cmq1"]
#: The fit's weights: the Basic Finner's Mach terms.
MACH_TERMS = ["CD0", "CD1", "CD2", "CLa0", "CLa1", "Clp0", "Clp1", "Cld0", "Cld1", "Cma0", "Cma1", "Cma2", "Cmq0", "Cmq1"]

CANDIDATES = """
name = "reduced-next-shots"
[defaults]
model = "C2"
sabot_alpha_deg = 4.0
alpha0_deg = 4.0
beta0_deg = -3.0
spin_fraction = 0.7
q0_rad_s = 3.0
r0_rad_s = -2.0
elevation_deg = 0.5
azimuth_deg = 12.0
free_flight_from_s = 0.03
duration_s = 0.15
radar_rate_hz = 500.0
magnetometer_rate_hz = 2000.0
noise_radar_m_s = 0.3
noise_magnetometer = 1.0e-7

[[candidates]]
id = "mach"
mach0 = [1.3]

[[candidates]]
id = "repeat-case4"
mach0 = 1.8

[[candidates]]
id = "repeat-case3"
mach0 = 2.6
beta0_deg = 2.0
q0_rad_s = -2.0
r0_rad_s = 3.0
"""


@pytest.fixture(scope="module")
def reduced(basic_finner_plan, tmp_path_factory):
    """Three trials (B2 and C2 at Mach 2.6, C2 at 1.8), 0.15 s, magnetometer 2 kHz, and its multiple fit."""
    root = tmp_path_factory.mktemp("design")
    trials = tuple(dataclasses.replace(t, duration_s=0.15, magnetometer_rate_hz=2000.0)
                   for t in basic_finner_plan.trials if t.id in ("case1", "case3", "case4"))
    plan = dataclasses.replace(basic_finner_plan, trials=trials, path=None)
    simulate_to(plan, root / "campaign", seed=3)
    # A fixed free set before and after the new shot (the default follows the data, which
    # the shot changes): the predicted shrinkage is of the same weights' sds.
    assert main(["fit", str(root / "campaign"), "--strategy", "multiple", "--out", str(root / "fit"),
                 "--parameters", ",".join(MACH_TERMS)]) in (0, 3)
    (root / "candidates.toml").write_text(CANDIDATES)
    return plan, root


def test_new_mach_shot_ranks_first_and_its_predicted_shrinkage_comes_true(reduced, capsys):
    plan, root = reduced
    before = json.loads((root / "fit" / "estimates.json").read_text())
    assert before["converged"]
    args = ["design", str(root / "campaign"), "--candidates", str(root / "candidates.toml"), "--fit", str(root / "fit"),
            "--targets", ",".join(TARGETS), "--n", "2", "--out", str(root / "design"), "--scheduler", "none"]
    assert main(args) == 0
    doc = json.loads((root / "design" / "design.json").read_text())
    assert [r["id"] for r in doc["ranking"]][0] == "mach[mach0=1.3]"
    assert doc["selection"][0]["id"] == "mach[mach0=1.3]" and len(doc["selection"]) == 2
    assert (root / "design" / "report.html").read_text().count("mach[mach0=1.3]") >= 2
    assert (root / "design" / "coverage.png").stat().st_size > 10_000
    # The design's sd of the campaign as it is equals the fit's Cramer-Rao bound (same sensitivities).
    for n in TARGETS:
        assert doc["existing"]["weight_sd"][n] == pytest.approx(before["parameters"][n]["sd"], rel=0.05)
    assert set(doc["existing"]["contributions"]) == {"case1", "case3", "case4"}
    assert doc["existing"]["least_cost_drop"] in ("case1", "case3", "case4")
    # The same command again: the run is complete and nothing is recomputed.
    capsys.readouterr()
    assert main(args) == 0
    assert "complete" in capsys.readouterr().out

    campaign = simulate(plan, seed=3)
    cand = next(c for c in load_candidates(root / "candidates.toml", campaign, campaign.truth).candidates
                if c.id == "mach[mach0=1.3]")
    model = plan.vehicle.models[cand.plan.model]
    new = dataclasses.replace(cand.plan, id="new", x0=cand.x0_for(plan.truth, model, plan.atmosphere.speed_of_sound_m_s))
    extended = simulate(dataclasses.replace(plan, trials=plan.trials + (new,)), seed=3)
    _, after, _ = fit_campaign(extended, "multiple", root / "fit-after", MACH_TERMS)
    assert after["converged"]
    top = doc["ranking"][0]
    for n in TARGETS:
        fitted = after["parameters"][n]["sd"] / before["parameters"][n]["sd"]
        predicted = top["targets"][n]["ratio"]
        assert fitted == pytest.approx(predicted, rel=0.15), n
    # The shot matters: the quadratic Mach terms are determined several times better.
    assert top["targets"]["CD2"]["ratio"] < 0.5 and top["targets"]["Cma2"]["ratio"] < 0.7


def test_bad_input_is_refused_with_file_line_and_key(reduced, capsys):
    _, root = reduced
    bad = root / "bad.toml"
    bad.write_text(CANDIDATES.replace('mach0 = [1.3]', 'mach0 = [1.3]\nspin = 2.0'))
    out = root / "never"
    assert main(["design", str(root / "campaign"), "--candidates", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:23: candidates.0.spin: unknown key" in err and not out.exists()
    assert main(["design", str(root / "campaign"), "--candidates", str(root / "candidates.toml"), "--targets", "Cxx@2",
                 "--out", str(out), "--scheduler", "none"]) == 2
    assert "--targets" in capsys.readouterr().err
    assert main(["design", str(root / "campaign"), "--candidates", str(root / "candidates.toml"), "--out", str(out),
                 "--scheduler", "my laptop"]) == 2
    assert "--scheduler: must be 'local', 'none' or a scheduler address" in capsys.readouterr().err
