"""Processes a job starts itself: they must not outlive it.

A base-layer module (standard library only), so that the sampler's chain processes and
the Dask path share it without the sampler importing Dask.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys


def die_with_parent() -> bool:
    """Make the calling process exit (SIGKILL) when its parent process dies, SIGKILL included.

    For the processes a job forks itself (the sampler's chain processes): a job killed by
    a batch system's time limit must not leave them running. (A LocalCluster's nannies and
    workers already exit with the job: tests/unit/test_die_with_parent.py.) Linux
    ``prctl(PR_SET_PDEATHSIG)``; elsewhere nothing is set and False is returned. If the
    parent is already gone when this runs, the process exits at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    parent = os.getppid()
    libc = ctypes.CDLL(None, use_errno=True)
    PR_SET_PDEATHSIG = 1
    if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
        return False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    return True


__all__ = ["die_with_parent"]
