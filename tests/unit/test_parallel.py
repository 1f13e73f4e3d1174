"""bayesaero.parallel: Dask LocalCluster and serial runs, resume, failures, worker setup."""

from __future__ import annotations

import json
import os
import sys

import cloudpickle
import pytest

from bayesaero.errors import InputError
from bayesaero.parallel import DONE, FAILED, Task, check_scheduler, fingerprint, result_path, run_many

# The workers unpickle the task function: send this module's functions by value (the
# tests folder is not an importable package in the worker processes).
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def square_task(args):
    """A tiny task: a deterministic number, where it ran, the worker's PyTensor flags."""
    if args["x"] < 0:
        exc = ValueError(f"negative input {args['x']}")
        exc.add_note("started from the nominal weights")  # context a task attaches (PEP 678)
        raise exc
    return {"y": args["x"] ** 2 + 0.5, "pid": os.getpid(), "flags": os.environ.get("PYTENSOR_FLAGS", ""),
            "profiler": _running_profiler(), "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_")}


def _running_profiler():
    """The worker's running statistical-profiler callbacks (None outside a worker)."""
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:
        return None
    return sorted(k for k, pc in worker.periodic_callbacks.items() if k.startswith("profile") and pc.is_running())


def interrupting_task(args):
    if args["x"] == 2:
        raise KeyboardInterrupt
    return {"y": args["x"] ** 2 + 0.5}


def tasks(xs, salt=""):
    return [Task(f"t{x}", {"x": x}, fingerprint=fingerprint(x, salt)) for x in xs]


def numbers(run):
    return {k: v["y"] for k, v in run.values().items()}


@pytest.fixture(scope="module")
def resumed_cluster_run(tmp_path_factory):
    """Two of four tasks finished (serially) before; the 2-worker cluster run does the rest."""
    out = tmp_path_factory.mktemp("tasks")
    first = run_many(tasks([0, 1]), square_task, scheduler="none", out_dir=out, progress=False, warm=False)
    lines = []
    run = run_many(tasks([0, 1, 2, 3]), square_task, scheduler="local", workers=2, out_dir=out,
                   progress=lines.append, label="unit")
    return first, run, out, lines


def test_cluster_resumes_only_the_missing_tasks(resumed_cluster_run):
    first, run, out, lines = resumed_cluster_run
    assert run.scheduler == "local" and run.n_workers == 2
    assert [k for k, r in run.results.items() if r.reused] == ["t0", "t1"]
    fresh = {k: r for k, r in run.results.items() if not r.reused}
    assert sorted(fresh) == ["t2", "t3"]
    # The reused results are those of the serial run, the new ones ran on cluster workers.
    assert all(r.worker == "serial" for k, r in run.results.items() if r.reused)
    assert all(r.worker != "serial" and r.value["pid"] != os.getpid() for r in fresh.values())
    assert lines[0].startswith("unit: 2/4 finished") and lines[-1].startswith("unit: 4/4 finished (4 done")
    assert sorted(p.name for p in out.glob("*.json")) == ["t0.json", "t1.json", "t2.json", "t3.json"]


def test_cluster_results_equal_a_serial_run(resumed_cluster_run, tmp_path):
    _, run, _, _ = resumed_cluster_run
    serial = run_many(tasks([0, 1, 2, 3]), square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    assert numbers(serial) == numbers(run) == {"t0": 0.5, "t1": 1.5, "t2": 4.5, "t3": 9.5}


def test_each_worker_gets_its_own_pytensor_compile_folder(resumed_cluster_run):
    _, run, _, _ = resumed_cluster_run
    fresh = [r.value for r in run.results.values() if not r.reused]
    by_pid = {v["pid"]: v["flags"] for v in fresh}
    assert all("base_compiledir=" in f for f in by_pid.values())
    if len(by_pid) == 2:  # both workers ran a task: their folders differ
        assert len(set(by_pid.values())) == 2


def test_the_workers_statistical_profiler_is_stopped(resumed_cluster_run):
    """Dask profiles every worker by default (a stack walk under the GIL every 10 ms): ours run without it."""
    _, run, _, _ = resumed_cluster_run
    fresh = [r.value for r in run.results.values() if not r.reused]
    assert fresh and all(v["profiler"] == [] for v in fresh)


@pytest.mark.skipif("MALLOC_TRIM_THRESHOLD_" in os.environ, reason="a value set by the user is passed on")
def test_local_workers_keep_glibcs_default_trim_threshold(resumed_cluster_run):
    """Dask's nannies would spawn them with MALLOC_TRIM_THRESHOLD_=65536 (fixed mmap threshold)."""
    _, run, _, _ = resumed_cluster_run
    fresh = [r.value for r in run.results.values() if not r.reused]
    assert fresh and all(v["malloc_trim"] is None for v in fresh)


def test_a_failed_task_is_recorded_with_its_reason_and_is_final(tmp_path):
    ts = tasks([1, -1])
    run = run_many(ts, square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    bad = run.failed()["t-1"]
    assert bad.status == FAILED and bad.kind == "task" and bad.reason == "ValueError: negative input -1"
    assert "square_task" in bad.traceback
    assert bad.notes == ["started from the nominal weights"]
    doc = json.loads(result_path(tmp_path, "t-1").read_text())
    assert doc["status"] == FAILED and doc["reason"] == bad.reason and doc["notes"] == bad.notes
    assert run.summary()["failures"] == {"t-1": {"reason": bad.reason, "kind": "task"}}
    again = run_many(ts, square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    assert again.n_reused == 2
    retried = run_many(ts, square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False, retry_failed=True)
    assert [k for k, r in retried.results.items() if not r.reused] == ["t-1"]


def test_a_changed_task_is_done_again(tmp_path):
    run_many(tasks([1, 2]), square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    run = run_many(tasks([1, 2], salt="other settings"), square_task, scheduler="none", out_dir=tmp_path,
                   progress=False, warm=False)
    assert run.n_reused == 0 and run.results["t1"].status == DONE


def test_ctrl_c_keeps_the_finished_tasks(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        run_many(tasks([0, 1, 2, 3]), interrupting_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    assert sorted(p.name for p in tmp_path.glob("*.json")) == ["t0.json", "t1.json"]
    run = run_many(tasks([0, 1, 2, 3]), square_task, scheduler="none", out_dir=tmp_path, progress=False, warm=False)
    assert [k for k, r in run.results.items() if not r.reused] == ["t2", "t3"]
    assert numbers(run) == {"t0": 0.5, "t1": 1.5, "t2": 4.5, "t3": 9.5}


def test_keys_and_schedulers_are_checked():
    with pytest.raises(InputError, match="given twice"):
        run_many([Task("a"), Task("a")], square_task, scheduler="none", progress=False)
    assert check_scheduler("tcp://10.0.0.2:8786") == "tcp://10.0.0.2:8786"
    with pytest.raises(InputError, match="scheduler address"):
        check_scheduler("my laptop")
    # Keys with unsafe characters get distinct safe file names.
    assert result_path("d", "a/b").name != result_path("d", "a_b").name


def blas_threads_task(args):
    """The BLAS thread counts where the task runs (threadpoolctl)."""
    from threadpoolctl import threadpool_info

    return {"y": 0.0, "threads": [p["num_threads"] for p in threadpool_info() if p.get("user_api") == "blas"]}


def test_a_serial_run_uses_one_blas_thread_as_the_workers_do(tmp_path):
    """Serial tasks run with BLAS on one thread, as in every worker process, so a serial
    run's wall time is one core's (the measure of the workers' speed-up)."""
    run = run_many(tasks([1]), blas_threads_task, scheduler="none", out_dir=tmp_path)
    got = run.values()["t1"]["threads"]
    assert got and set(got) == {1}


def test_running_counts_only_the_tasks_a_worker_has_threads_for():
    """The scheduler queues a little more on each worker than it has threads: on 2
    single-threaded workers with 2 tasks each, 2 run (the progress line said 4)."""
    from bayesaero.parallel import _executing

    processing = {"tcp://a": ["t1", "t2"], "tcp://b": ["t3", "t4"], "tcp://c": []}
    assert _executing(processing, {"tcp://a": 1, "tcp://b": 1, "tcp://c": 1}) == 2
    assert _executing(processing, {"tcp://a": 4, "tcp://b": 1}) == 3  # a worker of 4 threads runs both
