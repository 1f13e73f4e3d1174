"""A posteriori identifiability of the simulated space-probe campaign against thesis 3.4.3.

Campaign: the built-in plan of table 1.4 as it is (``simulate(load_plan(builtin_plan_path(
"space-probe")), seed=0)``: five trials, 0.5 s at Mach 2 and 0.4 s at Mach 3, radar
500 Hz, magnetometer 10 kHz), analysed at the truth (coefficients and initial states)
with the defaults: ``"mean_abs"`` normalization, gamma of eq. 3.16 (``"condition"``),
C1 threshold 1e-4. The noise does not enter (sensitivities are noise-free model outputs).

Numbers, bayesaero vs the thesis (measured with this campaign):

========================================  ==============  ============================
quantity                                  thesis          bayesaero
========================================  ==============  ============================
drag, radar, 5 trials: best K = 3         [CD0,CD1,CD2]   [CD0, CD1, CD2]
  its gamma_K                             158             194.5 (+23 %)
  next size, K = 4                        (not given)     1726 ([CD0..CD3])
drag, radar, one trial, all of pD         1.29e4-7.53e4   5.4e5-3.2e8 (9.2e4-2.6e5
                                                          without CD4)
Cmq, magnetometer, 5 trials, pa,2 set     185             1.22e4 ([Cmq0..Cmq3, Da])
  ([Cmq0, Cmq1, Cmq2, Cmq3, Da])                          best K = 3: 141.7, K = 4: 538
Cmq, magnetometer, one trial (pmq)        1.70e3-4.83e3   1.3e4-4.3e4 (no Cmq4; cases
                                                          1-3), inf (cases 4-5: Da)
insensitive (C1)                          CD4, Cmq4       CD4, Cmq4, and Da
x0, case 5, prior [V0, p0, phi0]          50              16.2 (outputs V, hy, hz)
x0, case 5, remaining six                 18              32.8, the same six
                                                          [alpha0, beta0, q0, r0,
                                                          theta0, psi0]
========================================  ==============  ============================

Why they differ. (1) The flights are not the thesis's: the plan's trials follow table 1.4
(Mach, sabot angle, spin), but its initial yaw and the true coefficients are bayesaero's
(``models/space_probe/vehicle.toml``), so the Mach and alpha_t envelopes differ; the thesis's case
4 reached alpha_t = 14.6 deg, the plan's case 4 stays below 4 deg. The drag subset,
dominated by the Mach polynomial 1, M, M^2 over Mach 0.9-3, is the least affected (+23 %);
the Cmq set with the spline weight Da, which acts only above alpha_t = 10 deg (late in
cases 1-3 here), the most. In this campaign Da changes Cmq by at most 0.05 and fails C1
even on the five trials together, while the thesis found it identifiable; with a larger
initial yaw it passes (:func:`test_da_blind_below_10_deg_and_seen_above`). (2) The
normalization: the thesis divides by ``|y(t_k)|`` (eq. 3.6), bayesaero by the mean
``|y|`` of the channel (safe at the zero crossings of hy, hz); on the radar the literal
normalization gives 227 instead of 194.5. (3) The thesis does not state its nominal values
for parameters that are zero (``Cmq4 = 0`` here, scaled by the largest Cmq weight).

On the thresholds of eq. 3.17: 158 and 185 are "strong" collinearity (>= 100), yet the
thesis accepts them. bayesaero's default ``gamma_max = 100`` follows eq. 3.17 literally;
with it the largest drag subset is a pair, and the smallest-gamma pair is the two weakest
terms [CD3, CD5] (gamma 4.9: eq. 3.16 rewards columns of similar, small length).
``THESIS_GAMMA_MAX = 10^2.5`` reproduces the thesis's practice and gives [CD0, CD1, CD2].
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from bayesaero.errors import InputError
from bayesaero.identifiability.analysis import THESIS_GAMMA_MAX, analyse, analyse_two_stage
from bayesaero.pipeline import write_identifiability
from bayesaero.simulate import simulate

PD = ("CD0", "CD1", "CD2", "CD3", "CD4", "CD5")
PMQ = ("Cmq0", "Cmq1", "Cmq2", "Cmq3", "Cmq4", "Da")
THESIS_DRAG_GAMMA = 158.0
THESIS_CMQ_GAMMA = 185.0


@pytest.fixture(scope="module")
def campaign(space_probe_campaign):
    return space_probe_campaign


@pytest.fixture(scope="module")
def drag(campaign):
    """Radar sensitivity to pD, all trials together and each alone (stage 2: x0 fixed)."""
    runs = {None: analyse(campaign, parameters=PD, outputs="radar", stage="aero", gamma_max=THESIS_GAMMA_MAX)}
    for tid in campaign.trials:
        runs[tid] = analyse(campaign, parameters=PD, outputs="radar", trials=tid, stage="aero")
    return runs


@pytest.fixture(scope="module")
def damping(campaign):
    """Magnetometer sensitivity to pmq, all trials together and each alone."""
    runs = {None: analyse(campaign, parameters=PMQ, outputs="magnetometer", stage="aero",
                          gamma_max=THESIS_GAMMA_MAX)}
    for tid in campaign.trials:
        runs[tid] = analyse(campaign, parameters=PMQ, outputs="magnetometer", trials=tid, stage="aero")
    return runs


def test_drag_subset_from_radar_over_five_trials(drag):
    r = drag[None]
    assert r.insensitive == ("CD4",)
    assert r.best_subset(3) == ("CD0", "CD1", "CD2")
    gamma3 = r.by_size[2].gamma
    assert THESIS_DRAG_GAMMA / 1.5 < gamma3 < THESIS_DRAG_GAMMA * 1.5
    # Adding a fourth drag term costs an order of magnitude: [CD0, CD1, CD2] is the largest.
    assert r.by_size[3].gamma > 5.0 * gamma3
    assert r.identifiable_subset == ("CD0", "CD1", "CD2")
    assert r.to_dict()["identifiable_class"] == "strong"  # as the thesis's 158 (eq. 3.17)


def test_literal_eq_3_17_bound_accepts_no_drag_triple(campaign):
    r = analyse(campaign, parameters=PD, outputs="radar", stage="aero")
    assert r.gamma_max == 100.0
    assert len(r.identifiable_subset) == 2
    assert r.gamma(("CD0", "CD1", "CD2")) > 100.0


def test_pitch_damping_from_magnetometer(damping):
    r = damping[None]
    assert "Cmq4" in r.insensitive
    assert {"Cmq0", "Cmq1", "Cmq2", "Cmq3"}.isdisjoint(r.insensitive)
    assert set(r.identifiable_subset) <= {"Cmq0", "Cmq1", "Cmq2", "Cmq3", "Da"}  # thesis eq. 3.24
    assert len(r.identifiable_subset) >= 3
    for tid, single in damping.items():
        assert "Cmq4" in single.insensitive, tid


def test_cd4_insensitive_on_every_trial_and_output(campaign, drag):
    for tid, r in drag.items():
        assert "CD4" in r.insensitive, tid
    r = analyse(campaign, parameters=PD, stage="aero")  # radar and magnetometer
    assert "CD4" in r.insensitive


@pytest.mark.parametrize("which", ["drag", "damping"])
def test_several_trials_lower_gamma_than_one(which, drag, damping):
    runs = {"drag": drag, "damping": damping}[which]
    every = [b.gamma for b in runs[None].by_size]
    # The thesis's figures 3.4b/3.5b show case 3 alone; for the drag every trial alone.
    singles = [t for t in runs if t is not None] if which == "drag" else ["case3"]
    for tid in singles:
        one = [b.gamma for b in runs[tid].by_size]
        for k in range(2, len(PD) + 1):
            assert every[k - 1] < one[k - 1], (tid, k)


def test_da_blind_below_10_deg_and_seen_above(campaign, damping, space_probe_plan):
    # Picked: cases 4 and 5 of the plan stay below alpha_t = 10 deg.
    for tid in ("case4", "case5"):
        r = damping[tid]
        assert r.envelope[tid]["alpha_t_max_deg"] < 10.0
        assert r.c1_values["Da"] == 0.0 and "Da" in r.insensitive
        assert r.gamma(("Cmq0", "Da")) == math.inf
        assert any(n.startswith("Da has no effect") and "10 deg" in n for n in r.notes)
    # Constructed: case 3 shortened to its first 0.3 s (alpha_t passes 10 deg after ~0.36 s).
    plan3 = space_probe_plan.trials[2]
    short = simulate(dataclasses.replace(space_probe_plan, trials=(dataclasses.replace(plan3, duration_s=0.3),)))
    r = analyse(short, parameters=PMQ, outputs="magnetometer", stage="aero")
    assert r.envelope["case3"]["alpha_t_max_deg"] < 10.0
    assert r.c1_values["Da"] == 0.0 and "Da" in r.insensitive
    # Control: case 3 launched at alpha0 = 5 deg instead of 2.5 reaches ~35 deg; Da passes C1.
    x0 = plan3.x0.copy()
    x0[1] = math.radians(5.0)
    wide = simulate(dataclasses.replace(space_probe_plan, trials=(dataclasses.replace(plan3, x0=x0),)))
    r = analyse(wide, parameters=PMQ, outputs="magnetometer", stage="aero")
    assert r.envelope["case3"]["alpha_t_max_deg"] > 20.0
    assert "Da" not in r.insensitive and r.c1_values["Da"] > 10 * r.c1_threshold


def test_initial_conditions_with_prior_knowledge_case5(campaign):
    # Thesis 3.4.3: [V0, p0, phi0] from V, Hy, Hz (gamma 50), then the remaining six
    # [alpha0, beta0, q0, r0, theta0, psi0] from the four outputs (gamma 18).
    r = analyse(campaign, trials="case5", stage="initial", prior_known=("V0", "p0", "phi0"),
                prior_outputs=("radar", "hy", "hz"))
    prior = r.prior_knowledge
    assert prior["parameters"] == ["case5.V0", "case5.p0", "case5.phi0"] and not prior["insensitive"]
    assert prior["gamma"] < 100.0
    assert r.identifiable_subset == tuple(f"case5.{s}" for s in ("alpha0", "beta0", "q0", "r0", "theta0", "psi0"))
    assert r.identifiable.gamma < 100.0
    # C1 remarks of the thesis: radar most sensitive to V0, radial channels to p0 and phi0.
    full = analyse(campaign, trials="case5", stage="initial")
    radar = full.measures["radar"]
    assert max(radar, key=lambda p: radar[p]["msqr"]) == "case5.V0"
    for ch in ("hy", "hz"):
        top2 = sorted(full.measures[ch], key=lambda p: -full.measures[ch][p]["msqr"])[:2]
        assert set(top2) == {"case5.p0", "case5.phi0"}


def test_combined_analysis_is_rank_deficient_and_two_stage_splits(campaign):
    # Thesis: the combined (x0 + pa) Fisher matrix of case 5 is rank deficient.
    r = analyse(campaign, trials="case5")
    assert r.collinearity.method == "beam" and len(r.parameters) == 9 + 17
    assert not r.fim.full_rank
    stages = analyse_two_stage(campaign, trials="case5", parameters=("V0", "alpha0", "p0", "CD0", "Cmq0"))
    assert stages["initial"].parameters == ("case5.V0", "case5.alpha0", "case5.p0")
    assert stages["aero"].parameters == ("CD0", "Cmq0")


def test_global_matrix_columns_per_trial(campaign):
    r = analyse(campaign, parameters=("V0", "CD0"), outputs="radar", trials="case1,case4")
    assert r.parameters == ("case1.V0", "case4.V0", "CD0")
    # Each trial's V0 is measured on its own rows only, not diluted by the other trial.
    alone = analyse(campaign, parameters=("V0",), outputs="radar", trials="case1")
    assert r.measures["radar"]["case1.V0"]["msqr"] == pytest.approx(alone.measures["radar"]["case1.V0"]["msqr"])


def test_bad_requests_say_what_is_wrong(campaign):
    with pytest.raises(InputError, match="unknown parameter 'CX9'"):
        analyse(campaign, parameters="CD0,CX9")
    with pytest.raises(InputError, match="stage 'aero' analyses aerodynamic weights only"):
        analyse(campaign, parameters="V0", stage="aero")
    with pytest.raises(InputError, match="no trial 'case9'"):
        analyse(campaign, trials="case9")
    with pytest.raises(InputError, match="unknown output"):
        analyse(campaign, outputs="lidar")


def test_identifiability_json_and_figures(drag, tmp_path):
    paths = write_identifiability(drag[None], tmp_path)
    assert [p.name for p in paths] == ["identifiability.json", "collinearity.png", "sensitivity_measures.png"]
    data = json.loads((tmp_path / "identifiability.json").read_text())
    assert data["parameters"] == list(PD)
    assert set(data["measures"]["radar"]["CD0"]) == {"msqr", "mabs", "mean", "max", "min"}
    assert set(data["fim"]) >= {"rank", "condition_number"}
    assert [b["k"] for b in data["collinearity"]["by_size"]] == list(range(1, 7))
    assert data["collinearity"]["by_size"][2]["best_subset"] == ["CD0", "CD1", "CD2"]
    assert data["identifiable_subset"] == ["CD0", "CD1", "CD2"] and data["insensitive"] == ["CD4"]
    for p in paths[1:]:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*tmp*"))
    assert np.isfinite(data["collinearity"]["by_size"][-1]["gamma"])


def test_collinearity_figure_draws_the_thresholds_and_the_minima(drag):
    from bayesaero.report.identifiability import plot_collinearity

    data = drag[None].to_dict()
    fig = plot_collinearity(data["collinearity"]["by_size"], gammas=drag[None].collinearity.gammas,
                            thresholds=data["collinearity"]["thresholds"],
                            identifiable_subset=data["identifiable_subset"])
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    for name, gamma in (("low", 10.0), ("moderate", 30.0), ("strong", 100.0)):
        assert lines[f"threshold-{name}"].get_ydata()[0] == pytest.approx(math.log10(gamma))
    np.testing.assert_allclose(lines["best"].get_ydata(), [math.log10(b["gamma"]) for b in data["collinearity"]["by_size"]])
    assert lines["subsets"].get_xdata().size == 2 ** len(PD) - 1
    assert lines["identifiable"].get_xdata()[0] == 3


def test_command_line_back_end_on_a_campaign_folder(space_probe_plan, tmp_path):
    from bayesaero.pipeline import run_identifiability
    from bayesaero.simulate import simulate_to

    folder = tmp_path / "campaign"
    plan = dataclasses.replace(space_probe_plan, trials=space_probe_plan.trials[3:])  # cases 4 and 5: quick
    simulate_to(plan, folder)
    r = run_identifiability(folder, tmp_path / "out", parameters="CD0,CD1,CD2,CD4", outputs="radar", stage="aero")
    data = json.loads((tmp_path / "out" / "identifiability.json").read_text())
    assert data["trials"] == ["case4", "case5"] and data["parameters"] == ["CD0", "CD1", "CD2", "CD4"]
    assert data["insensitive"] == ["CD4"] == list(r.insensitive)
