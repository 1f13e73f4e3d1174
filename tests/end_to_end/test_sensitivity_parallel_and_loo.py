"""``bayesaero sensitivity`` on the Dask path (issue 13, item 3): the same numbers serially
and on a two-worker LocalCluster, resume, and leave-one-trial-out naming a trial flown with
another Cma.

Sweep: one short Basic Finner trial (0.08 s, 2 kHz), three free weights, Laplace variants.
Leave-one-out: four 0.1 s trials of model C2 at Mach 2.6 that differ in their yaw start
(alpha0, beta0, q0, r0), six free weights; in the shifted campaign trial t3 is simulated
with Cma0 1.0 per rad (1.2 %) above the others' (-81.07).
"""

import dataclasses
import json
import time

import numpy as np
import pytest

from bayesaero.campaign import Campaign, write_campaign
from bayesaero.cli import main

from tests.campaign_factory import one_trial_sweep_folder, sweep_text
from bayesaero.simulate import builtin_plan_path, load_plan, simulate

#: Statistical checks on long posteriors or studies: `make test-long` (and `make bench`) runs them, `make test` does not.
pytestmark = [pytest.mark.slow, pytest.mark.long]

SWEEP = sweep_text(300, 4, '[[variant]]\nname = "no-cd0"\nparameters = ["Cma0", "Cmq0"]')

#: (trial, alpha0 deg, beta0 deg, q0 rad/s, r0 rad/s) of the leave-one-out campaigns.
YAW_STARTS = (("t1", 4.0, 2.0, -2.0, 3.0), ("t2", 1.0, -3.0, 2.0, 1.0), ("t3", 3.0, 3.0, 1.0, -2.0),
              ("t4", -2.0, 2.5, -1.0, -1.5))
LOO_FREE = "CD0,CLa0,Cma0,Cmq0,Clp0,Cld0"
SHIFTED, CMA0_SHIFT = "t3", 1.0


@pytest.fixture(scope="module")
def sweep_campaign(tmp_path_factory):
    return one_trial_sweep_folder(tmp_path_factory, "sens-dask", {"sweep.toml": SWEEP})


def _numbers(out):
    doc = json.loads((out / "sensitivity.json").read_text())
    return {k: doc[k] for k in ("parameters", "variants", "shift_sd", "sd_ratio", "prior_sensitive")}, doc


#: Agreement of two shifts of a posterior mean, in its sd. A shift is a difference of two
#: nearly equal Laplace modes, and the optimizer's stopping rule turns last-bit differences
#: of the logp (a worker runs BLAS on one thread and this process on several; a logp graph
#: loaded from PyTensor's numba cache against one compiled afresh) into shifts of that
#: size: measured 2e-9 between serial and cluster runs, 1.7e-7 for a variant re-run from
#: the cache. A millionth of an sd is still far below any shift the study reports.
SHIFT_SD_TOL = 1e-6


def _close(a, b, rel=1e-6, key=""):
    """Equal JSON trees, floats to ``rel`` (means agreed to 1e-14 where measured); ``shift_sd``
    entries to :data:`SHIFT_SD_TOL` (absolute, in sd)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rel, key if key == "shift_sd" else k) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_close(x, y, rel, key) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=rel, abs=SHIFT_SD_TOL if key == "shift_sd" else 1e-9)
    return a == b


def test_serial_and_local_cluster_give_the_same_numbers_and_resume(sweep_campaign, capsys):
    """The same sweep with --scheduler none and on a 2-worker LocalCluster: the same
    sensitivity.json numbers; the start fits run once per free set (two sets: two fit
    folders); a re-run after losing one variant reuses the others and gives the same numbers."""
    camp, sweep = str(sweep_campaign / "campaign"), str(sweep_campaign / "sweep.toml")
    serial, local = sweep_campaign / "serial", sweep_campaign / "local"
    t = time.perf_counter()
    assert main(["sensitivity", camp, "--sweep", sweep, "--out", str(serial), "--scheduler", "none"]) == 0
    t_serial = time.perf_counter() - t
    t = time.perf_counter()
    assert main(["sensitivity", camp, "--sweep", sweep, "--out", str(local), "--scheduler", "local",
                 "--workers", "2"]) == 0
    t_local = time.perf_counter() - t
    with capsys.disabled():
        print(f"sweep of 3 Laplace variants: serial {t_serial:.1f} s, 2 workers {t_local:.1f} s")
    a, doc_a = _numbers(serial)
    b, doc_b = _numbers(local)
    assert _close(a, b), (a, b)
    assert doc_a["run"]["scheduler"] == "none" and doc_b["run"]["scheduler"] == "local"
    assert doc_b["run"]["n_workers"] == 2 and doc_a["failed"] == doc_b["failed"] == {}
    for out in (serial, local):
        assert len(list(out.glob("fit-*"))) == 2
        for v in a["variants"]:
            assert json.loads((out / "variants" / v / "variant.json").read_text())["status"] == "complete"
            assert json.loads((out / "variants" / v / "estimates.json").read_text())["method"] == "laplace"
    workers = {json.loads((local / "variants" / f"{v}.json").read_text())["worker"] for v in a["variants"]}
    assert "serial" not in workers
    assert (local / "prior_sensitivity.png").stat().st_size > 1000

    # Resume: one variant lost (its result file and folder), run.json marked running again.
    import shutil

    mtime = (local / "variants" / "baseline" / "estimates.json").stat().st_mtime_ns
    (local / "variants" / "wide.json").unlink()
    shutil.rmtree(local / "variants" / "wide")
    manifest = json.loads((local / "run.json").read_text())
    manifest["status"] = "running"
    (local / "run.json").write_text(json.dumps(manifest))
    capsys.readouterr()
    assert main(["sensitivity", camp, "--sweep", sweep, "--out", str(local), "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "resuming" in err and "baseline: finished before (kept)" in err and "no-cd0: finished before (kept)" in err
    assert "wide: finished before" not in err
    c, doc_c = _numbers(local)
    assert _close(b, c)
    assert doc_c["run"]["reused"] == 2
    assert (local / "variants" / "baseline" / "estimates.json").stat().st_mtime_ns == mtime


def _yaw_trials(plan):
    base = plan.trials[2]  # case3: model C2, Mach 2.6, spinning
    out = []
    for tid, a, b, q, r in YAW_STARTS:
        x0 = base.x0.copy()
        x0[1], x0[2], x0[4], x0[5] = np.radians(a), np.radians(b), q, r
        out.append(dataclasses.replace(base, id=tid, x0=x0, duration_s=0.1, magnetometer_rate_hz=2000.0))
    return tuple(out)


@pytest.fixture(scope="module")
def loo_campaigns(tmp_path_factory):
    """A consistent four-trial campaign, and the same with t3 flown at Cma0 + 1.0."""
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = _yaw_trials(plan)
    good = simulate(dataclasses.replace(plan, trials=trials), seed=3)
    names = plan.truth.parameter_names
    values = plan.truth.vector.copy()
    values[names.index("Cma0")] += CMA0_SHIFT
    other = simulate(dataclasses.replace(plan, truth=plan.truth.with_values(dict(zip(names, values))), trials=trials),
                     seed=3)
    mixed = dict(good.trials)
    mixed[SHIFTED] = other.trials[SHIFTED]
    shifted = Campaign(good.name, good.vehicle, mixed, good.atmosphere, good.earth_field, truth=good.truth)
    root = tmp_path_factory.mktemp("loo")
    write_campaign(good, root / "consistent")
    write_campaign(shifted, root / "shifted")
    return root


def _loo(root, name, capsys):
    out = root / f"loo-{name}"
    t = time.perf_counter()
    code = main(["sensitivity", str(root / name), "--leave-one-out", "--out", str(out), "--parameters", LOO_FREE,
                 "--draws", "300", "--predictive", "100", "--workers", "2"])
    wall = time.perf_counter() - t
    stdout = capsys.readouterr().out
    assert code == 0, stdout
    doc = json.loads((out / "loo.json").read_text())
    print(f"{name}: {wall:.1f} s; " + "; ".join(
        f"{t}: gap {v['gap']:+.3f}, coverage {v['coverage_90']:.3f}" for t, v in doc["per_trial"].items()))
    return doc, stdout, out


def test_leave_one_out_names_the_trial_flown_with_another_cma(loo_campaigns, capsys):
    """t3 (Cma0 + 1.0 per rad, 8 posterior sds of the four trials) is named, and it is the
    worst; its coverage falls below 0.9; the printed verdict names it; loo.json and loo.png
    are written and the report shows the section."""
    doc, stdout, out = _loo(loo_campaigns, "shifted", capsys)
    assert doc["failed"] == {}
    assert SHIFTED in doc["disagreeing"] and doc["worst"] == SHIFTED
    v = doc["per_trial"][SHIFTED]
    assert v["gap"] < -doc["limits"]["lpd_gap"] and v["coverage_90"] < 0.85
    # t3's fold (the others only) puts Cma0 near the truth; the all-trial posterior is pulled towards t3.
    fold = doc["fold_estimates"][f"without-{SHIFTED}"]["parameters"]["Cma0"]
    assert abs(fold["mean"] - (-81.07)) < 3 * fold["sd"]
    assert doc["influence"][SHIFTED]["Cma0"] < -1.0
    assert "<- disagrees" in stdout and f"({doc['rule']}): " in stdout and SHIFTED in stdout.splitlines()[-2]
    assert (out / "loo.png").stat().st_size > 1000
    from bayesaero.report.document import write_report

    html = write_report([out], out.parent / "loo-report.html")["html"].read_text()
    assert "Leave-one-trial-out" in html and f"Disagreeing: {', '.join(doc['disagreeing'])}" in html


def test_leave_one_out_names_no_trial_of_a_consistent_campaign(loo_campaigns, capsys):
    """Same trials, one Cma: no trial is named; every pooled coverage within 0.85-0.97."""
    doc, stdout, _ = _loo(loo_campaigns, "consistent", capsys)
    assert doc["disagreeing"] == [] and doc["worst"] is None
    for t, v in doc["per_trial"].items():
        assert abs(v["gap"]) < doc["limits"]["lpd_gap"] / 2, (t, v)
        assert 0.85 < v["coverage_90"] < 0.97, (t, v)
    assert "(none)" in stdout
