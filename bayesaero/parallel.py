"""Many independent runs on Dask distributed: the one parallel path of bayesaero.

Design candidates (``bayesaero design``), calibration replicates (``bayesaero
calibrate``) and sensitivity variants are all lists of independent tasks, each a call
``fn(args)`` that returns a JSON-ready document. :func:`run_many` runs them::

    from bayesaero.parallel import Task, run_many
    tasks = [Task(f"cand-{i}", spec, fingerprint=hash_of(spec)) for i, spec in enumerate(specs)]
    run = run_many(tasks, score_candidate, scheduler="local", workers=2, out_dir="out/tasks")
    run.values()          # {key: fn's document} of the finished tasks, in task order
    run.failed()          # {key: TaskResult} with the reason of each failure

Schedulers
----------
``"local"`` (default)
    A :class:`distributed.LocalCluster` with one single-threaded worker *process* per
    core (``processes=True, threads_per_worker=1``; ``workers`` overrides the count): the
    engine's numba kernels hold the GIL, so threads would not run in parallel.
``"none"``
    Serial, in this process (debugging, one-core machines, tests).
an address (``"tcp://host:8786"``)
    A running scheduler (``dask scheduler`` + ``dask worker --nthreads 1`` on each
    machine); the same code runs on a laptop and on a cluster. Workers must have
    bayesaero installed; result files are written by this (the client) process, so the
    workers need no shared file system.

Known pitfalls of this stack, handled here
------------------------------------------
* **PyTensor compile directory per worker.** Several processes compiling into one
  ``~/.pytensor`` race on its lock and can corrupt it. :class:`WorkerSetup`, a worker
  plugin, sets ``PYTENSOR_FLAGS=base_compiledir=<tmp>/bayesaero-pytensor/<host>-<worker>``
  in each worker process before any task runs, i.e. before pytensor is imported there
  (this module never imports pytensor; worker processes are *spawned*, not forked, so
  they do not inherit an imported pytensor). A worker where pytensor was nevertheless
  imported earlier reports it in :attr:`TaskResult.notes` of its tasks.
* **The numba kernel cache is built once, before the workers start.** Concurrent first
  compilations write the same cache files (``~/.cache/bayesaero``, or
  ``$BAYESAERO_CACHE``) and can crash a worker. :func:`warm_engine_cache` integrates a
  short flight with sensitivities and the fused log-likelihood in the parent, which
  generates the kernel module and numba's machine code; local workers then only load
  it (they get the parent's ``BAYESAERO_CACHE``). On a remote cluster each worker warms
  its own cache in :meth:`WorkerSetup.setup` under a file lock, so workers sharing a
  home directory never compile concurrently.
* **Dask's statistical profiler is stopped on every worker.** Every 10 ms it walks the
  running task's stack while holding the GIL; measured on a NUTS replicate of the
  reduced Basic Finner (docs/BAYES.md), it made nutpie's compilation of the model, pure
  Python, take 34-47 s instead of 21 s. Nothing here reads its profiles (there is no
  dashboard). :meth:`WorkerSetup.setup` stops it, so remote workers lose it too.
* **Local workers keep glibc's default allocator settings.** Dask's nannies spawn their
  workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to give freed memory back to the system),
  which also fixes glibc's mmap threshold at 128 kB: the engine's arrays are then mapped
  and unmapped at every call. :func:`run_many`'s LocalCluster leaves it unset (8 NUTS
  replicates: 802 s with it, 724 s and 691 s without); for the workers of a running scheduler it is
  the cluster's own configuration.
* **No forked chains inside daemonic workers.** Dask worker processes are daemonic and
  a daemonic process may not start child processes: a task that samples a posterior
  must use one chain, or sample its chains sequentially (``cores=1``), never a
  multiprocessing pool. :func:`in_worker` tells the task where it runs.

Resuming, interruptions and failures
------------------------------------
With ``out_dir``, every finished task is written at once (atomically,
:func:`bayesaero.tomlfile.write_text_atomic`) to ``out_dir/<key>.json`` by this process.
Running the same tasks again reuses every stored result whose ``fingerprint`` matches
(a changed task is done again), so an interrupted run resumes and Ctrl-C keeps what is
finished (the running tasks are cancelled, the cluster shut down, and
:class:`KeyboardInterrupt` re-raised). A task whose ``fn`` raises is recorded as
``"failed"`` with the exception as its reason, never dropped; it is final (a re-run does
not repeat a deterministic failure) unless ``retry_failed=True``. A task lost to the
infrastructure (a killed worker, a closed connection) is recorded as failed with
``kind="infrastructure"`` and is retried by the next run.

A progress line (``label: 3/8 done, 2 running, 1 failed``) goes to stderr after every
finished task (``progress=False`` silences it, a callable receives the lines).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import socket
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from distributed.diagnostics.plugin import WorkerPlugin

from .errors import InputError, Problem
from .tomlfile import write_text_atomic

SCHEMA = "bayesaero-task/1"
SCHEDULERS = ("local", "none")
#: Plugin name: registering it again on the same cluster replaces it.
PLUGIN_NAME = "bayesaero-worker-setup"
DONE, FAILED = "done", "failed"


@dataclass(frozen=True)
class Task:
    """One independent run.

    Attributes
    ----------
    key : str
        Unique among the tasks of one run; names the result file.
    args : Any
        Passed to ``fn(args)``; must be picklable (it travels to a worker process).
    fingerprint : str
        What the result depends on (a hash of the settings); a stored result with another
        fingerprint is done again.
    """

    key: str
    args: Any = None
    fingerprint: str = ""


@dataclass
class TaskResult:
    """The outcome of one task (the content of its result file).

    Attributes
    ----------
    key, fingerprint : str
    status : {"done", "failed"}
    value : Any
        ``fn``'s document, as read back from JSON (tuples become lists, non-finite floats
        None), so that a fresh and a reused result compare equal.
    reason : str or None
        ``"ExceptionType: message"`` of a failure.
    kind : {"task", "infrastructure"} or None
        Whether ``fn`` raised (final) or the cluster lost the task (retried).
    wall_s : float
        Time spent in ``fn``, s.
    worker : str
        ``"<host>/<worker name>"``, or ``"serial"``.
    reused : bool
        Read from ``out_dir`` rather than computed by this run.
    notes : list of str
    """

    key: str
    status: str
    value: Any = None
    reason: str | None = None
    kind: str | None = None
    wall_s: float = 0.0
    worker: str = ""
    fingerprint: str = ""
    reused: bool = False
    traceback: str | None = None
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "key": self.key, "fingerprint": self.fingerprint, "status": self.status,
                "value": self.value, "reason": self.reason, "kind": self.kind, "wall_s": self.wall_s,
                "worker": self.worker, "traceback": self.traceback, "notes": list(self.notes)}


@dataclass
class RunSummary:
    """All task outcomes of one :func:`run_many` call, in task order.

    Attributes
    ----------
    results : dict key -> TaskResult
    scheduler : str
        ``"local"``, ``"none"`` or the address.
    n_workers : int
    wall_s : float
        Wall time of the call, s (cluster start included).
    """

    results: dict[str, TaskResult]
    scheduler: str
    n_workers: int
    wall_s: float

    def values(self) -> dict[str, Any]:
        """``{key: value}`` of the finished tasks."""
        return {k: r.value for k, r in self.results.items() if r.status == DONE}

    def failed(self) -> dict[str, TaskResult]:
        return {k: r for k, r in self.results.items() if r.status == FAILED}

    @property
    def n_reused(self) -> int:
        return sum(r.reused for r in self.results.values())

    def summary(self) -> dict:
        """JSON-ready counts and the failures with their reasons."""
        return {"scheduler": self.scheduler, "n_workers": self.n_workers, "wall_s": self.wall_s,
                "n_tasks": len(self.results), "n_done": len(self.values()), "n_failed": len(self.failed()),
                "n_reused": self.n_reused,
                "failures": {k: {"reason": r.reason, "kind": r.kind} for k, r in self.failed().items()}}


# --------------------------------------------------------------------------- JSON documents


def jsonable(value: Any) -> Any:
    """JSON-ready copy: numpy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return jsonable(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise TypeError(f"a task result must be JSON data (dict, list, str, number, bool, None), got {type(value).__name__}")


def _roundtrip(value: Any) -> Any:
    return json.loads(json.dumps(jsonable(value), allow_nan=False))


_SAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def result_path(out_dir: str | os.PathLike, key: str) -> Path:
    """File of a task's result: the key with unsafe characters replaced (plus a short
    hash of the key when anything was replaced, so that different keys never collide)."""
    safe = _SAFE.sub("_", key).strip("._") or "task"
    if safe != key or len(safe) > 120:
        safe = f"{safe[:100]}-{hashlib.sha1(key.encode()).hexdigest()[:10]}"
    return Path(out_dir) / f"{safe}.json"


def _read_result(path: Path, task: Task) -> TaskResult | None:
    """A stored result of this task, or None (missing, unreadable, another key or fingerprint)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA or doc.get("key") != task.key \
            or doc.get("fingerprint") != task.fingerprint or doc.get("status") not in (DONE, FAILED):
        return None
    return TaskResult(doc["key"], doc["status"], doc.get("value"), doc.get("reason"), doc.get("kind"),
                      float(doc.get("wall_s") or 0.0), str(doc.get("worker") or ""), doc["fingerprint"], True,
                      doc.get("traceback"), list(doc.get("notes") or []))


def stored_results(out_dir: str | os.PathLike, tasks: Sequence[Task]) -> dict[str, TaskResult]:
    """``{key: TaskResult}`` of the tasks whose result an earlier (or interrupted) :func:`run_many`
    stored in ``out_dir`` with the same fingerprint, in task order (done and failed)."""
    got = {}
    for t in tasks:
        r = _read_result(result_path(out_dir, t.key), t)
        if r is not None:
            got[t.key] = r
    return got


def _write_result(out_dir: Path | None, result: TaskResult) -> None:
    if out_dir is not None:
        write_text_atomic(result_path(out_dir, result.key),
                          json.dumps(result.to_dict(), indent=1, allow_nan=False) + "\n")


# --------------------------------------------------------------------------- worker side


def in_worker() -> bool:
    """True inside a Dask worker (a daemonic process: no multiprocessing pools, no forked chains)."""
    try:
        from distributed import get_worker

        get_worker()
        return True
    except (ImportError, ValueError):
        return False


def _worker_label() -> str:
    try:
        from distributed import get_worker

        return f"{socket.gethostname()}/{get_worker().name}"
    except (ImportError, ValueError):
        return "serial"


def _call(fn: Callable[[Any], Any], key: str, args: Any) -> dict:
    """Run one task where it is scheduled; an exception becomes a failed result (never raised)."""
    t = time.perf_counter()
    notes = []
    if os.environ.get("BAYESAERO_PYTENSOR_LATE") == "1":
        notes.append("pytensor was imported before the worker set its compile directory")
    try:
        value = _roundtrip(fn(args))
        status, reason, tb = DONE, None, None
    except Exception as exc:  # noqa: BLE001 - any failure of a task is a result with its reason
        value, status = None, FAILED
        reason = f"{type(exc).__name__}: {exc}"
        tb = traceback.format_exc(limit=20)
        # Context the task attached on its way out (PEP 678 notes: where it started from, ...).
        notes += [str(n) for n in getattr(exc, "__notes__", ())]
    return {"key": key, "status": status, "value": value, "reason": reason, "kind": None if status == DONE else "task",
            "wall_s": time.perf_counter() - t, "worker": _worker_label(), "traceback": tb, "notes": notes}


def _set_pytensor_compiledir(directory: Path) -> None:
    """``base_compiledir`` in PYTENSOR_FLAGS (other flags kept), before pytensor is imported."""
    flags = [f for f in os.environ.get("PYTENSOR_FLAGS", "").split(",") if f.strip()
             and not f.strip().startswith("base_compiledir=")]
    os.environ["PYTENSOR_FLAGS"] = ",".join(flags + [f"base_compiledir={directory}"])


def warm_engine_cache() -> float:
    """Generate and compile the engine kernels once (the numba cache), s spent.

    Integrates a short flight of the built-in Basic Finner plan with sensitivities and
    states, and its fused log-likelihood with gradient: every kernel signature the
    engine uses is then in the cache, so that workers only load it.
    """
    import numpy as np

    from .engine import loglik, solve
    from .simulate import builtin_plan_path, load_plan

    t = time.perf_counter()
    plan = load_plan(builtin_plan_path("basic-finner"))
    tp = plan.trials[0]
    t0 = tp.launch.free_flight_from_s
    rt = t0 + np.arange(3) * 2e-3
    mt = t0 + np.arange(5) * 1e-3
    case = plan.flight_case(tp, rt, mt)
    sol = solve(case, plan.truth, sensitivities=True, state_time={tp.id: rt})[tp.id]
    loglik(case, plan.truth, plan.truth.vector, tp.x0, sol.velocity, sol.magnetometer, 0.3, 1e-7)
    return time.perf_counter() - t


def locked_warm_engine_cache(cache: Path | None = None) -> None:
    """:func:`warm_engine_cache` under an exclusive lock on the cache folder.

    Processes that call it at the same time compile one after the other: the first builds
    the cache, the others wait for it and then only load it.
    """
    import fcntl

    if cache is None:
        from .engine.codegen import cache_dir

        cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    with open(cache / ".warm.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            warm_engine_cache()
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


#: glibc's trim threshold, which Dask's nannies set for the workers they spawn (see ``_run_dask``).
MALLOC_TRIM = "MALLOC_TRIM_THRESHOLD_"

#: The periodic callbacks of a Dask worker that run its statistical profiler.
PROFILER_CALLBACKS = ("profile", "profile-cycle")


def stop_worker_profiler(worker: Any) -> None:
    """Stop a Dask worker's statistical profiler (see the module docstring).

    The plugin's ``setup`` runs on the worker's event loop, where its periodic callbacks
    may be stopped.
    """
    callbacks = getattr(worker, "periodic_callbacks", {})
    for name in PROFILER_CALLBACKS:
        pc = callbacks.pop(name, None)
        if pc is not None:
            pc.stop()


class WorkerSetup(WorkerPlugin):
    """Worker plugin: a PyTensor compile folder per worker, the engine cache, no threads, no profiler.

    Registered by :func:`run_many` on every current and future worker of the cluster
    (``Client.register_plugin``); ``setup`` runs in the worker process before its first
    task.

    Parameters
    ----------
    bayesaero_cache : str or None
        ``BAYESAERO_CACHE`` for the workers (the parent's, for local workers: the kernels
        it compiled are then only loaded); None keeps the worker's own default.
    compile_root : str or None
        Parent folder of the per-worker PyTensor folders; default
        ``<tempdir>/bayesaero-pytensor`` on the worker's machine.
    warm : bool
        Warm the engine cache in ``setup`` (under a file lock): for remote workers, whose
        cache the parent cannot fill.
    """

    name = PLUGIN_NAME
    idempotent = False

    def __init__(self, bayesaero_cache: str | None = None, compile_root: str | None = None, warm: bool = False):
        self.bayesaero_cache = bayesaero_cache
        self.compile_root = compile_root
        self.warm = warm

    def setup(self, worker: Any) -> None:
        root = Path(self.compile_root or Path(tempfile.gettempdir()) / "bayesaero-pytensor")
        label = _SAFE.sub("_", f"{socket.gethostname()}-{worker.name}")
        if "pytensor" in sys.modules:
            # Too late to move the compile folder of this process; its tasks say so.
            os.environ["BAYESAERO_PYTENSOR_LATE"] = "1"
        _set_pytensor_compiledir(root / label)
        # One thread per worker process: numba/BLAS threads would compete with the other workers.
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        stop_worker_profiler(worker)
        if self.bayesaero_cache:
            os.environ["BAYESAERO_CACHE"] = self.bayesaero_cache
        if self.warm:
            locked_warm_engine_cache()



# --------------------------------------------------------------------------- the driver


def check_scheduler(scheduler: str, origin: str = "--scheduler") -> str:
    """``"local"``, ``"none"`` or an address ``[tcp|tls|ucx|inproc]://host:port``; InputError otherwise."""
    if scheduler in SCHEDULERS:
        return scheduler
    if re.fullmatch(r"(tcp|tls|ucx|inproc|ws|wss)://[^\s/]+(:\d+)?/?", scheduler or "") or \
            re.fullmatch(r"[A-Za-z0-9.\-]+:\d+", scheduler or ""):
        return scheduler
    raise InputError(Problem(origin, f"must be 'local', 'none' or a scheduler address such as tcp://host:8786, got "
                                     f"{scheduler!r}"))


def _printer(progress: bool | Callable[[str], None]) -> Callable[[str], None]:
    if callable(progress):
        return progress
    if progress:
        return lambda line: print(line, file=sys.stderr, flush=True)
    return lambda line: None


def _tally(results: Mapping[str, TaskResult], total: int, running: int, label: str) -> str:
    done = sum(r.status == DONE for r in results.values())
    failed = sum(r.status == FAILED for r in results.values())
    reused = sum(r.reused for r in results.values())
    line = f"{label}: {done + failed}/{total} finished ({done} done, {running} running, {failed} failed)"
    return line + (f", {reused} reused" if reused else "")


def _from_call(doc: dict, fingerprint: str) -> TaskResult:
    return TaskResult(doc["key"], doc["status"], doc["value"], doc["reason"], doc["kind"], doc["wall_s"],
                      doc["worker"], fingerprint, False, doc["traceback"], doc["notes"])


def run_many(
    tasks: Iterable[Task], fn: Callable[[Any], Any], *, scheduler: str = "local", workers: int | None = None,
    out_dir: str | os.PathLike | None = None, progress: bool | Callable[[str], None] = True, label: str = "tasks",
    retry_failed: bool = False, warm: bool = True,
) -> RunSummary:
    """Run independent tasks ``fn(task.args)``, in parallel on Dask or serially.

    Parameters
    ----------
    tasks : iterable of Task
        Unique keys.
    fn : callable
        ``fn(args) -> document`` (JSON data: dict, list, numbers, str, bool, None; numpy
        arrays are converted). A module-level function, so that it pickles to workers.
        Inside a worker it must not start processes (see the module docstring).
    scheduler : {"local", "none"} or address
        See the module docstring.
    workers : int, optional
        Worker processes of the local cluster (default: one per core, at most one per task).
    out_dir : path, optional
        Result files (``<key>.json``), written as tasks finish and reused by a re-run.
    progress : bool or callable
        Progress lines to stderr, or to this callable.
    label : str
        Names the run in progress lines.
    retry_failed : bool
        Also redo stored tasks that failed in ``fn`` (default: they are final).
    warm : bool
        Build the engine's numba cache in this process before the workers start.

    Returns
    -------
    RunSummary

    Raises
    ------
    InputError
        Duplicate keys or a bad scheduler.
    KeyboardInterrupt
        After cancelling the running tasks; finished results are on disk.
    """
    t_start = time.perf_counter()
    scheduler = check_scheduler(scheduler)
    tasks = list(tasks)
    seen: set[str] = set()
    for t in tasks:
        if t.key in seen:
            raise InputError(Problem("tasks", f"task key {t.key!r} given twice"))
        seen.add(t.key)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    say = _printer(progress)
    results: dict[str, TaskResult] = {}
    todo: list[Task] = []
    for t in tasks:
        stored = _read_result(result_path(out, t.key), t) if out is not None else None
        if stored is not None and not (stored.status == FAILED and (retry_failed or stored.kind == "infrastructure")):
            results[t.key] = stored
        else:
            todo.append(t)
    order = [t.key for t in tasks]
    if results:
        say(_tally(results, len(tasks), 0, label))

    def finish(n_workers: int) -> RunSummary:
        return RunSummary({k: results[k] for k in order if k in results}, scheduler, n_workers,
                          time.perf_counter() - t_start)

    if not todo:
        return finish(0)
    if warm:
        warm_engine_cache()
    if scheduler == "none":
        from threadpoolctl import threadpool_limits

        # BLAS on one thread, as in every worker (WorkerSetup): a serial run's wall time is one
        # core's, the measure the workers' speed-up is taken against. Serial and worker NUTS
        # replicates were equal in the three benchmark runs since (8 of 8 each, 2026-12-22).
        with threadpool_limits(limits=1):
            for t in todo:
                results[t.key] = r = _from_call(_call(fn, t.key, t.args), t.fingerprint)
                _write_result(out, r)
                say(_tally(results, len(tasks), 0, label))
        return finish(1)
    return _run_dask(todo, fn, scheduler, workers, out, results, len(tasks), say, label, finish)


def _run_dask(todo, fn, scheduler, workers, out, results, total, say, label, finish) -> RunSummary:
    import dask
    from distributed import Client, LocalCluster, as_completed

    from .engine.codegen import cache_dir

    cluster = None
    if scheduler == "local":
        n = workers or os.cpu_count() or 1
        n = max(1, min(n, len(todo)))
        # Worker logs are silenced: a task's failure comes back as its result (with the
        # traceback), and closing the cluster makes workers log lost heartbeats.
        # The scheduler's HTTP server (metrics) starts even without a dashboard, by default on
        # port 8787: with another cluster on the machine it warns and moves, and the warning is
        # an error under the tests' filterwarnings. A free port (":0") avoids both.
        # Without the nannies' trim threshold (module docstring). A None drops the key from
        # the nannies' pre-spawn environment; a value in this process's environment is still
        # passed on (distributed.nanny._get_env_variables).
        with dask.config.set({f"distributed.nanny.pre-spawn-environ.{MALLOC_TRIM}": None}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},
                                   silence_logs=logging.CRITICAL)
        client = Client(cluster)
        setup = WorkerSetup(bayesaero_cache=str(cache_dir()), warm=False)
    else:
        client = Client(scheduler)
        setup = WorkerSetup(warm=True)
    futures = {}
    try:
        client.register_plugin(setup, name=PLUGIN_NAME)
        n_workers = len(client.scheduler_info().get("workers", {}))
        by_future = {}
        for t in todo:
            f = client.submit(_call, fn, t.key, t.args, pure=False, key=f"{label}-{t.key}-{os.urandom(4).hex()}")
            futures[t.key] = f
            by_future[f.key] = t
        for f in as_completed(list(futures.values())):
            t = by_future[f.key]
            try:
                r = _from_call(f.result(), t.fingerprint)
            except Exception as exc:  # noqa: BLE001 - a task the cluster lost (killed worker, closed comm)
                r = TaskResult(t.key, FAILED, None, f"{type(exc).__name__}: {exc}", "infrastructure",
                               fingerprint=t.fingerprint)
            results[t.key] = r
            _write_result(out, r)
            try:
                running = _executing(client.processing(), client.nthreads())
            except Exception:  # noqa: BLE001 - the count is cosmetic
                running = 0
            say(_tally(results, total, running, label))
        return finish(n_workers)
    except KeyboardInterrupt:
        client.cancel([f for f in futures.values() if not f.done()])
        say(f"{label}: interrupted; {sum(1 for k in results if not results[k].reused)} finished results kept")
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _executing(processing: Mapping[str, Sequence[Any]], nthreads: Mapping[str, int]) -> int:
    """Tasks executing now: a worker's tasks beyond its threads are queued on it, not running.

    (The scheduler sends each worker a little more than it has threads, so ``processing``
    alone counted 4 tasks "running" on 2 single-threaded workers.)
    """
    return sum(min(len(tasks), int(nthreads.get(w, 1))) for w, tasks in processing.items())


def fingerprint(*parts: Any) -> str:
    """A short stable hash of JSON-ready parts (the settings a task's result depends on)."""
    text = json.dumps(jsonable(list(parts)), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


__all__ = ["DONE", "FAILED", "RunSummary", "Task", "TaskResult", "WorkerSetup", "check_scheduler", "fingerprint",
           "in_worker", "jsonable", "locked_warm_engine_cache", "result_path", "run_many", "warm_engine_cache"]
