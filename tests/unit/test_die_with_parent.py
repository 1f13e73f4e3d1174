"""Chain and worker processes exit when their job dies, SIGKILL included (issue 12, item 4).

Each test starts a job in a subprocess, waits until its children run a task, kills the
job with SIGKILL (as a batch system's time limit does) and checks that no child is left.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")

ROOT = Path(__file__).resolve().parents[2]


def _kill_job_and_count_survivors(script: str, tmp_path: Path, ready, timeout: float = 120.0) -> list[int]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    job = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + timeout
        while not ready() and time.monotonic() < deadline:
            assert job.poll() is None, "the job ended before its children started"
            time.sleep(0.2)
        assert ready(), "the children never started"
        children = [p.pid for p in psutil.Process(job.pid).children(recursive=True)]
        assert children
        job.send_signal(signal.SIGKILL)
        job.wait()
        deadline = time.monotonic() + 20.0
        alive = children
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [pid for pid in children if psutil.pid_exists(pid)
                     and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE]
        for pid in alive:  # a failing test leaves nothing running either
            os.kill(pid, signal.SIGKILL)
        return alive
    finally:
        if job.poll() is None:
            job.kill()


def test_forked_chain_processes_die_with_the_job(tmp_path):
    """The executor ``bayes.sample`` runs chains in: forked, with ``die_with_parent``."""
    script = """
        import multiprocessing as mp, time
        from concurrent.futures import ProcessPoolExecutor
        from pathlib import Path
        from bayesaero.processes import die_with_parent

        def chain(k):
            Path(f"chain{k}.started").touch()
            time.sleep(600)

        with ProcessPoolExecutor(2, mp_context=mp.get_context("fork"), initializer=die_with_parent) as ex:
            list(ex.map(chain, range(2)))
    """
    ready = lambda: all((tmp_path / f"chain{k}.started").exists() for k in range(2))  # noqa: E731
    assert _kill_job_and_count_survivors(script, tmp_path, ready) == []


def test_sample_runs_its_chain_processes_with_die_with_parent():
    """``bayes.sample`` arms every chain process (the mechanism tested above)."""
    import importlib
    import inspect

    sample = importlib.import_module("bayesaero.bayes.sample")
    assert "initializer=die_with_parent" in inspect.getsource(sample._sample_chains)


def test_local_dask_workers_die_with_the_job(tmp_path):
    """The LocalCluster of ``parallel.run_many``: nannies and workers are gone after a SIGKILL of the job."""
    script = """
        import time
        from pathlib import Path
        from bayesaero.parallel import Task, run_many

        def slow(k):
            Path(f"task{k}.started").touch()
            time.sleep(600)

        if __name__ == "__main__":
            run_many([Task(str(k), k) for k in range(2)], slow, scheduler="local", workers=2, progress=False, warm=False)
    """
    ready = lambda: all((tmp_path / f"task{k}.started").exists() for k in range(2))  # noqa: E731
    assert _kill_job_and_count_survivors(script, tmp_path, ready, timeout=240.0) == []
