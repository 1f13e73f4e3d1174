"""Progress of a running posterior (bayesaero.bayes.progress) and the direct nutpie call behind it.

Issue 12: "Nothing showed progress while it ran." The chains run in forked processes, so
their rows live in shared memory; the job's reporter thread reads them.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp

import numpy as np
import pymc as pm
import pytest

from bayesaero.bayes.progress import ProgressReporter, SamplingProgress
from bayesaero.bayes.sample import _run_chain, sample
from bayesaero.simulate import builtin_plan_path, load_plan, simulate


def _child(progress: SamplingProgress) -> None:
    progress.update(1, finished=150, divergences=2, tuning=True)


def test_a_forked_chain_writes_its_row_and_the_parent_reads_it():
    bar = SamplingProgress(2, 400)
    p = mp.get_context("fork").Process(target=_child, args=(bar,))
    p.start()
    p.join(30)
    assert p.exitcode == 0
    row = bar.row(1)
    assert (row["finished"], row["divergences"], row["tuning"]) == (150, 2, 1.0)
    assert bar.row(0)["finished"] == 0


def test_line_names_phase_draws_divergences_and_time_left():
    bar = SamplingProgress(2, 400)
    bar.update(0, 100, 1, True)
    bar.update(1, 300, 0, False)
    t0 = bar.row(0)["started_at"]
    bar._set(0, started_at=t0 - 100.0)  # chain 0: 100 draws in 100 s -> 300 s left
    bar._set(1, started_at=t0 - 100.0)  # chain 1: 300 draws in 100 s -> 33 s left
    line = bar.line(now=t0)
    assert "chain 0 tuning 100/400, 1 div" in line
    assert "chain 1 sampling 300/400, 0 div" in line
    assert line.endswith("~5m00s left")  # the slowest chain sets it


def test_line_before_a_chain_started_and_after_all_finished():
    bar = SamplingProgress(2, 50)
    assert "chain 1 waiting 0/50" in bar.line()
    assert bar.line().endswith("time left unknown")
    bar.mark_finished(0)
    bar.mark_finished(1)
    assert bar.line().endswith("finished")
    assert "chain 0 done 50/50" in bar.line()


def test_reporter_sends_lines_while_running_and_a_last_one():
    lines = []
    bar = SamplingProgress(1, 10)
    with ProgressReporter(bar, lines.append, every_s=0.05):
        bar.update(0, 5, 0, True)
        import time

        time.sleep(0.3)
        bar.mark_finished(0)
    assert len(lines) >= 3
    assert lines[-1].endswith("finished")
    assert any("chain 0 tuning 5/10" in s for s in lines[:-1])


def test_reporter_without_a_receiver_does_nothing():
    with ProgressReporter(SamplingProgress(1, 10), None, every_s=0.01) as r:
        pass
    assert r._thread is None


def test_direct_nutpie_call_gives_the_draws_pm_sample_gave():
    """The chains call nutpie themselves (pm.sample takes nutpie's progress callback for its
    own bar); with the derived seed the draws are bit-identical to pm.sample's."""
    with pm.Model() as model:
        pm.Normal("x", 1.0, 2.0, shape=3)
    with model:
        ref = pm.sample(draws=30, tune=30, chains=1, random_seed=11 + 7919, nuts_sampler="nutpie",
                        progressbar=False, compute_convergence_checks=False)
    bar = SamplingProgress(2, 60)
    kwargs = dict(draws=30, tune=30, nuts_sampler="nutpie", progressbar=False, compute_convergence_checks=False)
    got = _run_chain(model, kwargs, 11, 1, None, {}, bar)
    np.testing.assert_array_equal(got["posterior"]["x"].values, ref["posterior"]["x"].values)
    assert bar.row(1)["finished"] == 60 and bar.row(0)["finished"] == 0


@pytest.fixture(scope="module")
def tiny_campaign():
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = (dataclasses.replace(plan.trials[0], duration_s=0.05, magnetometer_rate_hz=2000.0),)
    return simulate(dataclasses.replace(plan, trials=trials), seed=0)


#: PyMC's own sampler compiles the model with PyTensor's C backend (about 40 s on a loaded
#: 2-core machine): the long tier (`make test-long`) checks its progress path.
@pytest.mark.parametrize("sampler", ["nutpie", pytest.param("pymc", marks=pytest.mark.long)])
def test_sample_reports_progress_of_forked_chains(tiny_campaign, sampler):
    lines = []
    sample(tiny_campaign, draws=20, tune=20, chains=2, cores=2, seed=3, sampler=sampler, free=["CD0", "Cma0"],
           prior_draws=10, progress=lines.append, progress_every_s=0.2)
    assert lines, "no progress line"
    last = lines[-1]
    assert "chain 0 done 40/40" in last and "chain 1 done 40/40" in last and last.endswith("finished")
