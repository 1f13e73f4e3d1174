"""``bayesaero calibrate`` on a tiny campaign: Dask, interruption and resume, serial equality,
a deliberately wrong model flagged, bad input refused.

The campaign is the Basic Finner's case1 and case5 cut to 0.1 s (magnetometer 2 kHz), six
constant weights free, Laplace with 50 draws: one replicate takes some 25 s here (the
least-squares start and the Laplace optimization; the first in a process also compiles the
engine's likelihood kernel). The replicates keep the plan's truth (``noise_only``): the
fits then converge from their automatic first guesses, which on truths drawn from the
initial-state prior they often do not (docs/BAYES.md, "Simulation-based calibration").
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from bayesaero.calibrate import run_calibration
from bayesaero.calibrate.replicate import equal_results
from bayesaero.cli import main
from bayesaero.errors import InputError
from bayesaero.simulate import builtin_plan_path, load_plan

#: Minutes of replicates: `make test` runs them, `make test-fast` does not.
pytestmark = pytest.mark.slow

FREE = ["CD0", "CLa0", "Clp0", "Cld0", "Cma0", "Cmq0"]
OPTIONS = dict(method="laplace", draws=50, free=FREE, noise_only=True, seed=3)


@pytest.fixture(scope="module")
def tiny_plan():
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = tuple(dataclasses.replace(t, duration_s=0.1, magnetometer_rate_hz=2000.0)
                   for t in plan.trials if t.id in ("case1", "case5"))
    return dataclasses.replace(plan, trials=trials)


def _values(out):
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "replicates").glob("rep-*.json"))}


@pytest.mark.long
def test_dask_run_interrupted_after_two_resumes_the_other_two_and_equals_a_serial_run(tiny_plan, tmp_path):
    dask_out, serial_out = tmp_path / "dask", tmp_path / "serial"

    def stop_after_two(line):
        if "2/4 finished" in line or "3/4 finished" in line:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_calibration(tiny_plan, dask_out, replicates=4, scheduler="local", workers=2, progress=stop_after_two,
                        **OPTIONS)
    first = _values(dask_out)
    assert 2 <= len(first) <= 3 and all(r["status"] == "done" for r in first.values())
    lines = []
    doc = run_calibration(tiny_plan, dask_out, replicates=4, scheduler="local", workers=2, progress=lines.append,
                          **OPTIONS)
    assert doc["run"]["n_reused"] == len(first) and doc["run"]["n_done"] == 4
    assert doc["n_done"] == 4 and doc["n_failed"] == 0
    assert lines[0].endswith(f"{len(first)} reused")
    again = _values(dask_out)
    for key, r in first.items():  # the finished replicates were not done again
        assert again[key] == r
    assert any(r["worker"] != "serial" for r in again.values())

    serial = run_calibration(tiny_plan, serial_out, replicates=4, scheduler="none", progress=False, **OPTIONS)
    assert serial["n_done"] == 4
    s_values = _values(serial_out)
    for key in s_values:
        assert equal_results(s_values[key]["value"], again[key]["value"]), key
    q = serial["quantities"]
    assert set(FREE) <= set(q) and "loglik" in q and any(n.startswith("CNa@M") for n in q)
    assert all(len(q[n]["ranks"]) == 4 for n in q)
    assert (serial_out / "calibration.json").is_file()


@pytest.mark.long
def test_noise_understated_twice_is_flagged_as_miscalibrated(tiny_plan, tmp_path):
    doc = run_calibration(tiny_plan, tmp_path / "wrong", replicates=5, scheduler="none", progress=False,
                          noise_scale=0.5, **OPTIONS)
    assert doc["n_done"] == 5
    c = doc["pooled"]["shared_weights"]
    # Intervals half as wide as the data allow hold the truth about 59 % of the time, not 90 %.
    assert c["inside_band"] is False and c["rate"] < c["band"][0], c
    assert doc["verdict"] == "miscalibrated" and doc["reasons"]


def test_calibrate_command_writes_results_and_refuses_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(tmp_path / "missing.toml"), "--replicates", "4", "--out", str(tmp_path / "a")])
    assert exc.value.code == 2 and "file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--builtin", "basic-finner", "--replicates", "0", "--out", str(tmp_path / "b")])
    assert exc.value.code == 2 and "--replicates" in capsys.readouterr().err
    assert main(["calibrate", "--replicates", "3", "--out", str(tmp_path / "c")]) == 2
    assert "give either a PLAN.toml or --builtin NAME" in capsys.readouterr().err
    assert main(["calibrate", "--builtin", "basic-finner", "--replicates", "3", "--scheduler", "bogus",
                 "--out", str(tmp_path / "d")]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
    with pytest.raises(InputError, match="--replicates"):
        run_calibration(load_plan(builtin_plan_path("basic-finner")), tmp_path / "e", replicates=0)
    with pytest.raises(InputError, match="--method"):
        run_calibration(load_plan(builtin_plan_path("basic-finner")), tmp_path / "e", replicates=2, method="mcmc")


def test_truths_follow_the_prior_and_the_launch_direction(tiny_plan):
    """Draws of the truth: free weights with the prior's mean and sd (the Cmq envelope hardly cuts
    this prior), the initial states within the line of fire's 0.5 deg."""
    from bayesaero.calibrate.run import prepare
    from bayesaero.problem.launch import launch_deviation

    _, prior, _, _ = prepare(tiny_plan, free=FREE)
    rng = np.random.default_rng(0)
    truths = [prior.draw(rng) for _ in range(400)]
    W = np.array([t.values[prior.free_index] for t in truths])
    z = (W.mean(0) - prior.prior_mean) / (np.sqrt(np.diag(prior.prior_cov)) / np.sqrt(len(W)))
    assert np.all(np.abs(z) < 4.5), z
    ratio = W.std(0) / np.sqrt(np.diag(prior.prior_cov))
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
    X = np.array([t.x0[0] for t in truths])
    de, da = launch_deviation([X[:, j] for j in range(9)], prior.gun[0, 0], prior.gun[0, 1])
    assert np.degrees(np.std(de)) < 0.55 and np.degrees(np.std(da)) < 0.55
    # Held weights stay at their nominal values.
    held = [j for j, n in enumerate(prior.parameter_names) if n not in FREE]
    assert np.all(np.array([t.values[held] for t in truths]) == prior.fixed_values[held])


def test_a_wrong_prior_moves_the_models_prior_not_the_truths(tiny_plan):
    """``prior_shift_sd``: the model's prior means move down by that many sds in the free weights
    only (held ones and the covariance unchanged, the move named in its sources); the truths
    keep the unmoved prior (moved truths tumble: all 20 redraws failed, 2026-12-22)."""
    from bayesaero.calibrate.replicate import _told_prior
    from bayesaero.calibrate.run import prepare

    _, prior, _, _ = prepare(tiny_plan, free=FREE)
    full = prior.full_aero_prior
    assert _told_prior(full, prior.free, 0.0) is full
    told = _told_prior(full, prior.free, 2.0)
    free = [full.names.index(n) for n in FREE]
    held = [j for j in range(len(full.names)) if j not in free]
    np.testing.assert_allclose(told.mean[free], full.mean[free] - 2.0 * full.sd[free], rtol=0, atol=1e-15)
    assert np.array_equal(told.mean[held], full.mean[held]) and np.array_equal(told.cov, full.cov)
    assert all("-2 sd" in told.sources[n] for n in FREE)
    with pytest.raises(ValueError, match="full aerodynamic prior"):
        _told_prior(None, prior.free, 2.0)


@pytest.mark.long
def test_calibrate_command_on_a_plan_file_writes_the_page_and_resumes(tmp_path, capsys):
    """The command from a plan file: the files, the summary lines, a re-run that has nothing to do,
    a larger --replicates that reuses the finished replicates, and --retry-failed."""
    text = (builtin_plan_path("basic-finner")).read_text()
    head, *trials = text.split("[[trials]]")
    keep = [t for t in trials if 'id = "case1"' in t or 'id = "case5"' in t]
    keep = [t.replace("duration_s = 0.3", "duration_s = 0.1").replace("magnetometer_rate_hz = 10000.0",
                                                                      "magnetometer_rate_hz = 2000.0") for t in keep]
    plan = tmp_path / "tiny.toml"
    plan.write_text(head + "".join("[[trials]]" + t for t in keep))
    out = tmp_path / "sbc"
    argv = ["calibrate", str(plan), "--replicates", "2", "--noise-only", "--parameters", ",".join(FREE),
            "--draws", "50", "--scheduler", "none", "--out", str(out)]
    assert main(argv) in (0, 3)
    text_out = capsys.readouterr().out
    assert "2 of 2 replicates finished" in text_out and "pooled 90 % coverage of the shared weights" in text_out
    for f in ("calibration.json", "report.html", "ecdf_weights.png", "ranks_derived.png", "run.json"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["provenance"]["command"].startswith("bayesaero calibrate") and doc["n_done"] == 2
    main(argv)
    assert "complete (nothing to do" in capsys.readouterr().out
    assert main(argv[:3] + ["3"] + argv[4:]) in (0, 3)
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["n_done"] == 3 and doc["run"]["n_reused"] == 2
    # A failure is final; --retry-failed runs it again (and only it).
    rep = out / "replicates" / "rep-00001.json"
    stored = json.loads(rep.read_text())
    rep.write_text(json.dumps(stored | {"status": "failed", "value": None, "reason": "RuntimeError: made to fail",
                                        "kind": "task"}))
    capsys.readouterr()
    main(argv[:3] + ["3"] + argv[4:])
    assert "complete (nothing to do" in capsys.readouterr().out
    assert main(argv[:3] + ["3"] + argv[4:] + ["--retry-failed"]) in (0, 3)
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["n_done"] == 3 and doc["n_failed"] == 0 and doc["run"]["n_reused"] == 2


def test_a_replicate_whose_fit_did_not_converge_fails_with_the_fits_note(tiny_plan, monkeypatch):
    """A replicate whose multiple fit did not converge is counted as failed with the fit's
    reason, and no posterior is started: over 400 replicates of the built-in Basic Finner
    at prior scale 0.25, every posterior started from such a fit's last iterate or the
    nominal weights either found no mode (8) or a wrong one (4, 22-24 of 24 quantities
    outside their 90 % intervals), ranks that would bias the check unseen."""
    import bayesaero.calibrate.replicate as replicate
    import bayesaero.fit.results as results
    from bayesaero.calibrate.run import prepare

    _, prior, quantities, truth0 = prepare(tiny_plan, free=FREE)
    spec = replicate.ReplicateSpec(tiny_plan, prior, quantities, 0, 3, "laplace", 50, noise_only=True,
                                   reference_truth=truth0)
    real_start = results.posterior_start

    def not_converged(fit):
        start = real_start(fit)
        doc = dict(start.fit) | {"converged": False, "notes": ["not converged: made to stop"]}
        return start._replace(reason="the least-squares fit did not converge", fit=doc)

    monkeypatch.setattr(results, "posterior_start", not_converged)
    monkeypatch.setattr(replicate, "_posterior", lambda *a, **k: pytest.fail("no posterior may start"))
    with pytest.raises(replicate.FitNotConverged, match="did not converge: not converged: made to stop"):
        replicate.run_replicate(spec)
    monkeypatch.undo()
    doc = replicate.run_replicate(spec)
    assert doc["fit"]["converged"] and doc["start"] == "least-squares fit" and isinstance(doc["fit"]["notes"], list)


def test_importance_and_move_diagnostics_are_recorded_per_replicate(tiny_plan, tmp_path):
    """``importance="diagnose"`` with ``moves=1``: each Laplace replicate records the PSIS
    k-hat of its Gaussian draws against the model's density and the acceptance and mean log
    ratios of the moves after them, and calibration.json summarizes both; with NUTS either
    option is refused before anything runs."""
    for option in ({"importance": "diagnose"}, {"moves": 1}):
        with pytest.raises(InputError, match=next(iter(option))):
            run_calibration(tiny_plan, tmp_path / "nuts", replicates=1, scheduler="none", progress=False,
                            **option, **(OPTIONS | {"method": "nuts"}))
    assert not (tmp_path / "nuts" / "replicates").exists()
    doc = run_calibration(tiny_plan, tmp_path / "is", replicates=1, scheduler="none", progress=False,
                          importance="diagnose", moves=1, **OPTIONS)
    rep = _values(tmp_path / "is")["rep-00000"]["value"]
    k = rep["sampler"]["pareto_k"]
    assert rep["sampler"]["importance"] == "diagnose" and np.isfinite(k) and rep["sampler"]["importance_ess"] > 1
    assert doc["importance"]["n"] == 1 and doc["importance"]["pareto_k_max"] == k
    moved = rep["sampler"]
    assert moved["moves"] == 1 and 0.0 < moved["move_acceptance"] <= 1.0
    assert moved["mean_log_ratio_before"] == pytest.approx(rep["sampler"]["mean_log_ratio"])
    assert doc["moves"]["n"] == 1 and doc["moves"]["move_acceptance_median"] == moved["move_acceptance"]
    assert doc["settings"]["moves"] == 1
