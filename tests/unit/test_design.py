"""bayesaero.design: candidate files, information (Schur complement), criteria, greedy picks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bayesaero.design import load_candidates, parse_targets
from bayesaero.dynamics import INITIAL_STATE_NAMES
from bayesaero.design.criteria import contributions, greedy, score
from bayesaero.design.information import schur_information, trial_information, weight_scales
from bayesaero.errors import InputError
from bayesaero.simulate import simulate


@pytest.fixture(scope="module")
def short_campaign(basic_finner_plan):
    """Two Basic Finner trials, 0.1 s of flight, magnetometer at 2 kHz (cheap to simulate)."""
    trials = tuple(dataclasses.replace(t, duration_s=0.1, magnetometer_rate_hz=2000.0)
                   for t in basic_finner_plan.trials if t.id in ("case2", "case4"))
    return simulate(dataclasses.replace(basic_finner_plan, trials=trials), seed=1)


DEFAULTS = """
[defaults]
model = "C2"
alpha0_deg = 4.0
spin_fraction = 0.7
duration_s = 0.1
radar_rate_hz = 500.0
magnetometer_rate_hz = 2000.0
noise_radar_m_s = 0.3
noise_magnetometer = 1.0e-7
"""


def write(tmp_path, text, name="cand.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_grids_expand_as_products_or_zipped(tmp_path, short_campaign):
    path = write(tmp_path, DEFAULTS + """
[[candidates]]
id = "grid"
mach0 = [1.3, 2.2]
model = ["C2", "D2"]
[[candidates]]
id = "sabot"
combine = "zip"
mach0 = 2.0
sabot_alpha_deg = [3.0, 6.0]
alpha0_deg = [2.5, 5.0]
[[candidates]]
id = "one"
mach0 = 1.8
p0_rad_s = 10.0
""")
    cs = load_candidates(path, short_campaign)
    ids = [c.id for c in cs.candidates]
    assert ids == ["grid[mach0=1.3,model=C2]", "grid[mach0=1.3,model=D2]", "grid[mach0=2.2,model=C2]",
                   "grid[mach0=2.2,model=D2]", "sabot[sabot_alpha_deg=3,alpha0_deg=2.5]",
                   "sabot[sabot_alpha_deg=6,alpha0_deg=5]", "one"]
    by_id = {c.id: c for c in cs.candidates}
    sabot6 = by_id["sabot[sabot_alpha_deg=6,alpha0_deg=5]"]
    assert sabot6.plan.launch.alpha0_deg == 6.0 and sabot6.plan.x0[1] == pytest.approx(math.radians(5.0))
    assert by_id["grid[mach0=2.2,model=D2]"].plan.model == "D2"
    assert by_id["grid[mach0=2.2,model=D2]"].plan.x0[0] == pytest.approx(2.2 * 340.3)
    # A fin-cant spin follows the estimate; an explicit p0 does not.
    assert by_id["grid[mach0=1.3,model=C2]"].spin_fraction == 0.7 and by_id["one"].spin_fraction is None
    aero = short_campaign.vehicle.aero
    faster = aero.with_values({"Cld0": 2 * aero.values["Cld0"]})
    c = by_id["grid[mach0=1.3,model=C2]"]
    model = short_campaign.vehicle.models["C2"]
    assert c.x0_for(faster, model, 340.3)[3] > 1.5 * c.x0_for(aero, model, 340.3)[3]


@pytest.mark.parametrize("body, line, key, rule", [
    ('[[candidates]]\nid = "a"\nmach0 = 1.5\nmachh = 2.0\n', 14, "candidates.0.machh", "unknown key"),
    ('[[candidates]]\nid = "a"\ncombine = "zip"\nmach0 = [1.5, 2.0]\nalpha0_deg = [1.0]\n', 14, "candidates.0.mach0",
     "one length"),
    ('[[candidates]]\nid = "case2"\nmach0 = 1.5\n', 12, "candidates.0.id", "already a trial of the campaign"),
    ('[[candidates]]\nid = "a"\nmach0 = [1.5, 20.0]\n', 13, "candidates.0.mach0", "implausible"),
    ('[[candidates]]\nid = "a"\nmach0 = 1.5\nmodel = "Z9"\n', 14, "candidates.0.model", "unknown model"),
    ('[[candidates]]\nid = "a"\nmach0 = []\n', 13, "candidates.0.mach0", "at least one value"),
])
def test_bad_candidate_files_name_file_line_and_key(tmp_path, short_campaign, body, line, key, rule):
    path = write(tmp_path, DEFAULTS + body)
    with pytest.raises(InputError) as err:
        load_candidates(path, short_campaign)
    hit = [p for p in err.value.problems if p.key == key]
    assert hit, err.value
    assert hit[0].file == str(path) and hit[0].line == line and rule in hit[0].rule


def test_defaults_hold_single_values_and_files_are_never_evaluated(tmp_path, short_campaign):
    path = write(tmp_path, DEFAULTS.replace('model = "C2"', 'model = ["C2", "D2"]')
                 + '[[candidates]]\nid = "a"\nmach0 = "__import__(\'os\')"\n')
    with pytest.raises(InputError) as err:
        load_candidates(path, short_campaign)
    keys = {p.key: p.rule for p in err.value.problems}
    assert "defaults are single values" in keys["defaults.model"]
    assert "must be a number" in keys["candidates.0.mach0"]


def test_schur_complement_is_the_marginal_information_of_the_weights():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(40, 7))
    F = A.T @ A
    S = schur_information(F, 3)
    np.testing.assert_allclose(np.linalg.inv(S), np.linalg.inv(F)[:3, :3], rtol=1e-9)


def _spd(rng, p, rank=None):
    A = rng.normal(size=(rank or p, p))
    return A.T @ A


def test_criteria_prefer_the_direction_the_campaign_lacks_and_condition_on_picks():
    p = 3
    prior = np.eye(p)[None] * 1e-2
    existing = {"t1": np.diag([100.0, 100.0, 0.0])[None], "t2": np.diag([100.0, 100.0, 0.0])[None]}
    F0 = prior + sum(existing.values())
    cands = {"new": np.diag([0.0, 0.0, 50.0])[None], "new-twin": np.diag([0.0, 0.0, 50.0])[None],
             "repeat": np.diag([100.0, 100.0, 0.0])[None]}
    weights = ["a", "b", "c"]
    scales = np.array([1.0, 2.0, 0.5])
    targets = parse_targets(["c"], _aero_stub(), weights)
    alone = {c: score(F0, F, targets, scales, weights, "D") for c, F in cands.items()}
    assert alone["new"].gain_nats > alone["repeat"].gain_nats > 0
    # The sd of c: prior only (10 in scaled units) -> with 50 of information.
    assert alone["new"].targets["c"]["sd_before"] == pytest.approx(10.0 * 0.5)
    assert alone["new"].targets["c"]["sd_after"] == pytest.approx(0.5 / math.sqrt(50.01))
    assert alone["repeat"].targets["c"]["ratio"] == pytest.approx(1.0)
    picks = greedy(F0, cands, 2, targets, scales, weights, "D")
    assert picks[0][0] == "new"
    # The twin of the first pick adds less once the first is in: the gain is conditioned.
    assert picks[1][1].gain_nats < alone["new-twin"].gain_nats
    # Dropping one of two identical trials costs the same; D gain does not depend on the scales.
    cost = contributions(prior, existing, targets, scales, weights, "D")
    assert cost["t1"].gain_nats == pytest.approx(cost["t2"].gain_nats)
    rescaled = score(F0 * 4, cands["new"] * 4, targets, scales / 2, weights, "D")
    assert rescaled.gain_nats == pytest.approx(alone["new"].gain_nats)


def _aero_stub():
    from bayesaero.aero import AeroDescription

    return AeroDescription({})


def test_targets_are_weights_points_or_mach_ranges(short_campaign):
    aero = short_campaign.vehicle.aero
    weights = ["Cma0", "Cma1", "Cma2", "Cmq0", "Cmq1"]
    point, band, w = parse_targets(["Cma@1.3/5, Cmq@1.2-2.6", "Cmq1"], aero, weights)
    s = math.sin(math.radians(5.0)) ** 2
    np.testing.assert_allclose(point.rows, [[1.0, 1.3, 1.69, 0.0, 0.0]])
    assert point.rows.shape == (1, 5) and band.rows.shape == (11, 5) and s > 0
    np.testing.assert_allclose(band.rows[:, 4], np.linspace(1.2, 2.6, 11))
    np.testing.assert_allclose(w.rows, [[0, 0, 0, 0, 1.0]])
    with pytest.raises(InputError, match="neither an estimated weight"):
        parse_targets(["CD9"], aero, weights)
    with pytest.raises(InputError, match="none of the estimated weights"):
        parse_targets(["CD@2.0"], aero, weights)
    with pytest.raises(InputError, match="M1 < M2"):
        parse_targets(["Cma@2.0-1.5"], aero, weights)


def test_trial_information_matches_the_noise_weighted_sensitivities(short_campaign):
    """More samples of the same flight (a finer magnetometer) add information in proportion."""
    weights = ["CD0", "Cma0", "Cmq0"]
    aero = short_campaign.vehicle.aero
    values = np.array([short_campaign.truth.values[n] for n in aero.parameter_names])
    scales = weight_scales(short_campaign, weights, values)
    np.testing.assert_allclose(scales, [abs(short_campaign.truth.values[n]) for n in weights])
    tid = "case4"
    x0 = np.asarray(short_campaign.trials[tid].truth_x0)
    info = trial_information(short_campaign, tid, weights, values, x0, scales)
    S = info["information"]
    assert S.shape == (3, 3) and np.all(np.linalg.eigvalsh(S) > 0)
    assert 1.5 < info["mach_min"] < info["mach_max"] <= 1.8 + 1e-9
    radar_only = trial_information(short_campaign, tid, weights, values, x0, scales, outputs=("radar",))
    # The radar sees the drag far better than the pitch damping; the magnetometer adds to both.
    assert radar_only["information"][0, 0] > 1e3 * radar_only["information"][2, 2]
    assert S[2, 2] > radar_only["information"][2, 2]


def _fake_posterior(folder, campaign, free, n_chains=2, n_draws=4, seed=0):
    """A posterior.nc with the layout of `bayesaero sample` (groups posterior: aero, x0) and its estimates.json."""
    import json

    import xarray as xr

    rng = np.random.default_rng(seed)
    aero = campaign.vehicle.aero
    names = list(aero.parameter_names)
    truth = np.array([campaign.truth.values[n] for n in names])
    jitter = np.array([0.002 if n in free else 0.0 for n in names])
    A = truth * (1 + jitter * rng.standard_normal((n_chains, n_draws, len(names))))
    trials = list(campaign.trials)
    X0 = np.array([campaign.trials[t].truth_x0 for t in trials])
    X = np.broadcast_to(X0, (n_chains, n_draws) + X0.shape).copy()
    post = xr.Dataset({"aero": (("chain", "draw", "parameter"), A), "x0": (("chain", "draw", "trial", "state"), X)},
                      coords={"chain": np.arange(n_chains), "draw": np.arange(n_draws), "parameter": names,
                              "trial": trials, "state": list(INITIAL_STATE_NAMES)})
    folder.mkdir(parents=True, exist_ok=True)
    xr.DataTree.from_dict({"posterior": post}).to_netcdf(folder / "posterior.nc", engine="h5netcdf")
    params = {n: {"mean": float(truth[i]), "sd": 1.0, "fixed": n not in free} for i, n in enumerate(names)}
    (folder / "estimates.json").write_text(json.dumps({"strategy": "bayes", "parameters": params}))
    return A


def test_posterior_draws_are_read_and_scores_averaged_over_them(tmp_path, short_campaign):
    from bayesaero.design import estimate_from_posterior, run_design

    free = ["CD0", "CD1", "Cma0", "Cma1", "Cmq0"]
    A = _fake_posterior(tmp_path / "post", short_campaign, free)
    est = estimate_from_posterior(short_campaign, tmp_path / "post", draws=3)
    assert est.free == tuple(free) and est.n_draws == 3
    flat = A.reshape(-1, A.shape[-1])
    np.testing.assert_allclose(est.values, flat[[0, 4, 7]])  # evenly spread over both chains
    cand = write(tmp_path, DEFAULTS + '[[candidates]]\nid = "m"\nmach0 = [1.3, 2.6]\n')
    doc = run_design(short_campaign, cand, tmp_path / "out", posterior=tmp_path / "post", draws=3, targets=["Cma1"],
                     scheduler="none", progress=False)
    assert doc["n_draws"] == 3 and doc["weights"] == free and doc["estimate"].startswith("posterior")
    assert [r["tumble_fraction"] for r in doc["ranking"]] == [0.0, 0.0]
    assert doc["ranking"][0]["targets"]["Cma1"]["ratio"] < doc["ranking"][1]["targets"]["Cma1"]["ratio"] < 1.0

    # The design folder has its section in `bayesaero report`: the same tables and the coverage plot.
    from bayesaero.report.document import build_report

    report = build_report([tmp_path / "out"])
    tables = {k.rsplit("-", 1)[-1]: t for k, t in report.tables.items() if k.rsplit("-", 1)[-1] in
              ("selection", "ranking", "existing")}
    assert [r[1] for r in tables["ranking"].rows] == [r["id"] for r in doc["ranking"]]
    assert [r[1] for r in tables["selection"].rows] == [s["id"] for s in doc["selection"]]
    assert [r[0] for r in tables["existing"].rows] == list(doc["existing"]["contributions"])
    coverage = next(f for k, f in report.figures.items() if k.endswith("-coverage"))
    assert coverage.error is None and coverage.data is not None
    with pytest.raises(InputError, match="posterior.nc: file is missing"):
        estimate_from_posterior(short_campaign, tmp_path, draws=3)


def test_space_probe_larger_sabot_angle_ranks_first_for_the_incidence_terms_of_cmq(space_probe_plan, tmp_path):
    from bayesaero.design import run_design

    trials = tuple(dataclasses.replace(t, duration_s=0.3, magnetometer_rate_hz=2000.0)
                   for t in space_probe_plan.trials if t.id in ("case1", "case3"))
    campaign = simulate(dataclasses.replace(space_probe_plan, trials=trials, path=None), seed=0)
    cand = write(tmp_path, """
[defaults]
model = "B1"
mach0 = 2.0
p0_rad_s = 20.0
duration_s = 0.3
radar_rate_hz = 500.0
magnetometer_rate_hz = 2000.0
noise_radar_m_s = 0.3
noise_magnetometer = 1.0e-7
[[candidates]]
id = "sabot"
combine = "zip"
sabot_alpha_deg = [3.0, 6.0]
alpha0_deg = [2.5, 5.0]
beta0_deg = [2.0, 4.0]
[[candidates]]
id = "mach"
mach0 = 2.5
alpha0_deg = 2.5
beta0_deg = 2.0
""")
    weights = ["CD0", "CD1", "CD2", "Cma0", "Cma1", "Cma2", "Cmq0", "Cmq1", "Cmq2", "Cmq3", "Cmq4", "Da"]
    doc = run_design(campaign, cand, tmp_path / "out", parameters=weights, targets=["Cmq3,Cmq4,Da"],
                     scheduler="none", progress=False)
    big = "sabot[sabot_alpha_deg=6,alpha0_deg=5,beta0_deg=4]"
    assert doc["ranking"][0]["id"] == big
    rows = {r["id"]: r for r in doc["ranking"]}
    for t in ("Cmq3", "Cmq4", "Da"):
        assert rows[big]["targets"][t]["ratio"] == min(r["targets"][t]["ratio"] for r in rows.values()), t
    # Da acts above alpha_t = 10 deg: only the larger sabot angle reaches it, the others add nothing.
    assert rows[big]["alpha_t_max_deg"] > 10.0 > max(doc["paths"][t]["alpha_t_max_deg"] for t in ("case1", "case3"))
    assert rows[big]["targets"]["Da"]["ratio"] < 0.9
    assert rows["mach"]["targets"]["Da"]["ratio"] == pytest.approx(1.0)
