"""Progress of a running posterior: draws per chain, divergences so far, time left.

The chains of :func:`bayesaero.bayes.sample.sample` run in forked processes (or in this
process), so their progress is kept in a small block of shared memory created before the
fork: each chain writes its own row from the sampler's callback (nutpie's
``progress_callback``, PyMC's per-draw ``callback``) and a reporter thread of the job
reads all rows and sends a line to a callable (the command line prints it to stderr)::

    sample: 1m05s | chain 0 tuning 412/2000, 0 div | chain 1 tuning 398/2000, 1 div | ~3m50s left

The estimate of the time left extrapolates each chain's draws per second since it started
(tuning draws cost more than the later ones as the step size settles, so it errs on the
long side early on); the slowest chain sets it. A chain reused from a checkpoint is shown
as finished from the start.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from typing import Any

#: Columns of a chain's row in the shared block.
_FIELDS = ("finished", "total", "divergences", "tuning", "started_at", "steps")
_F = {name: i for i, name in enumerate(_FIELDS)}


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class SamplingProgress:
    """Shared progress rows of ``chains`` chains of ``total`` draws each (tuning included).

    Create it before the chain processes are forked; the rows live in shared memory
    (``multiprocessing.RawArray``), so a chain's writes in a child are seen by the parent
    without a pipe or a lock (each chain writes only its own row; a torn read of a float
    is at worst one update old).

    Parameters
    ----------
    chains : int
        Number of chains.
    total : int
        Draws per chain, tuning plus kept draws.
    """

    def __init__(self, chains: int, total: int) -> None:
        self.chains = int(chains)
        self.total = int(total)
        self._rows = mp.get_context("fork").RawArray("d", self.chains * len(_FIELDS))
        for c in range(self.chains):
            self._set(c, total=self.total, started_at=0.0, tuning=1.0)
        self.t0 = time.time()

    def _set(self, chain: int, **values: float) -> None:
        base = chain * len(_FIELDS)
        for name, value in values.items():
            self._rows[base + _F[name]] = float(value)

    def row(self, chain: int) -> dict[str, float]:
        """The current row of one chain (finished, total, divergences, tuning, started_at, steps)."""
        base = chain * len(_FIELDS)
        return {name: self._rows[base + i] for i, name in enumerate(_FIELDS)}

    def mark_finished(self, chain: int) -> None:
        """A chain reused from its checkpoint (or done): all its draws count as finished."""
        self._set(chain, finished=self.total, tuning=0.0, started_at=self.row(chain)["started_at"] or time.time())

    def update(self, chain: int, finished: int, divergences: int, tuning: bool, steps: int = 0) -> None:
        """Record a chain's draws so far (called from the sampler's callback, in any process)."""
        if not self.row(chain)["started_at"]:
            self._set(chain, started_at=time.time())
        self._set(chain, finished=finished, divergences=divergences, tuning=float(bool(tuning)), steps=steps)

    def nutpie_callback(self, chain: int) -> Callable[[Any], None]:
        """nutpie's ``progress_callback`` for a run of the one chain ``chain``.

        nutpie calls it on a background thread with a list of ``ChainProgress`` (one per
        chain of that run: here one).
        """
        def callback(progress_list: Any) -> None:
            for p in progress_list:
                if getattr(p, "started", True):
                    self.update(chain, int(p.finished_draws), int(p.divergences), bool(p.tuning),
                                int(getattr(p, "total_num_steps", 0)))

        return callback

    def pymc_callback(self, chain: int, tune: int) -> Callable[..., None]:
        """PyMC's per-draw ``callback(trace, draw)`` for a run of the one chain ``chain``."""
        count = {"draws": 0, "div": 0}

        def callback(trace: Any = None, draw: Any = None) -> None:
            count["draws"] += 1
            stats = getattr(draw, "stats", None) or [{}]
            if any(bool(s.get("diverging", False)) for s in stats):
                count["div"] += 1
            self.update(chain, count["draws"], count["div"], count["draws"] <= tune)

        return callback

    def line(self, now: float | None = None) -> str:
        """One progress line: elapsed time, per chain phase, draws and divergences, time left."""
        now = time.time() if now is None else now
        parts, left = [], 0.0
        for c in range(self.chains):
            r = self.row(c)
            done = int(r["finished"])
            if done >= self.total:
                phase = "done"
            elif not r["started_at"]:
                phase = "waiting"
            else:
                phase = "tuning" if r["tuning"] else "sampling"
            parts.append(f"chain {c} {phase} {done}/{self.total}, {int(r['divergences'])} div")
            if done < self.total:
                if r["started_at"] and done > 0:
                    rate = done / max(now - r["started_at"], 1e-9)
                    left = max(left, (self.total - done) / rate)
                else:
                    left = float("inf")
        tail = "finished" if left == 0 else ("time left unknown" if left == float("inf") else f"~{_clock(left)} left")
        return f"sample: {_clock(now - self.t0)} | " + " | ".join(parts) + f" | {tail}"


class ProgressReporter:
    """A daemon thread that sends :meth:`SamplingProgress.line` to ``say`` every ``every_s`` seconds.

    Used as a context manager around the sampling; the last line is sent when it exits.
    ``say=None`` makes it do nothing.
    """

    def __init__(self, progress: SamplingProgress, say: Callable[[str], None] | None, every_s: float = 15.0) -> None:
        self.progress, self.say, self.every_s = progress, say, float(every_s)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _loop(self) -> None:
        while not self._stop.wait(self.every_s):
            self.say(self.progress.line())

    def __enter__(self) -> ProgressReporter:
        if self.say is not None:
            self._thread = threading.Thread(target=self._loop, name="bayesaero-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self.say(self.progress.line())


__all__ = ["ProgressReporter", "SamplingProgress"]
