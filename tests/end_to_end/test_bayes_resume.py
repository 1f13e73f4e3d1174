"""Interrupting ``bayesaero sample`` keeps every finished chain; re-running resumes (issue 6, item 4).

One short Basic Finner trial (0.08 s, 2 kHz), three free weights, two chains sampled one
after the other (``--cores 1``) so that the first is finished while the second runs. The
command is interrupted with SIGINT as soon as the first chain's checkpoint appears.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import xarray as xr

from bayesaero.campaign import write_campaign
from bayesaero.simulate import builtin_plan_path, load_plan, simulate

#: Statistical checks on long posteriors or studies: `make test-long` (and `make bench`) runs them, `make test` does not.
pytestmark = [pytest.mark.slow, pytest.mark.long]

#: Draws per chain: what is checked is the bookkeeping of chains (kept, reused, merged), not
#: the posterior's quality (test_bayes_sample.py, benchmarks/bench_bayes.py); chain 1 still
#: compiles its sampler before drawing, which leaves the interrupt its window.
DRAWS = 100
ARGS = ["--draws", str(DRAWS), "--tune", str(DRAWS), "--chains", "2", "--cores", "1", "--seed", "5",
        "--parameters", "CD0,Cma0,Cmq0"]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = (dataclasses.replace(plan.trials[0], duration_s=0.08, magnetometer_rate_hz=2000.0),)
    path = tmp_path_factory.mktemp("resume") / "campaign"
    write_campaign(simulate(dataclasses.replace(plan, trials=trials), seed=0), path)
    return path


def _cli(*args):
    return [sys.executable, "-m", "bayesaero.cli", *map(str, args)]


def test_sigint_keeps_finished_chain_and_rerun_resumes(campaign, tmp_path):
    """SIGINT during chain 1: exit 130, chain 0's checkpoint complete and readable, no
    half-written file; the same command then resumes (chain 0 reused, not resampled) and
    completes; a third run has nothing to do; other settings are refused."""
    out = tmp_path / "post"
    proc = subprocess.Popen(_cli("sample", campaign, "--out", out, *ARGS), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    chain0 = out / "chains" / "chain_0.nc"
    # A safety net, not a speed check: on a loaded 2-core machine with empty caches the first
    # chain (engine, logp and sampler compiled) took over 600 s.
    deadline = time.time() + 1800
    while not chain0.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if proc.poll() is None and not chain0.exists():
        proc.kill()
        pytest.fail("chain 0 was not finished after 1800 s: nothing to interrupt after it")
    assert proc.poll() is None, "the run ended before it could be interrupted: " + proc.stderr.read()[-2000:]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    assert not (out / "chains" / "chain_1.nc").exists()
    assert not list(out.rglob("*.tmp")) and not list(out.rglob(".*tmp*"))
    with xr.open_datatree(chain0, engine="h5netcdf") as t:
        assert t["posterior"].sizes["draw"] == DRAWS
    mtime = os.stat(chain0).st_mtime_ns
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "running" and run["provenance"]["seed"] == 5

    done = subprocess.run(_cli("sample", campaign, "--out", out, *ARGS), capture_output=True, text=True, timeout=900)
    assert "resuming" in done.stderr, done.stderr[-2000:]
    diag = json.loads((out / "diagnostics.json").read_text())
    # Exit 0 for a converged posterior, 3 with the reasons otherwise: never anything else.
    assert done.returncode == diag_exit(diag), done.stderr[-2000:]
    assert diag["converged"] or diag["problems"]
    assert diag["resumed_chains"] == [0]
    assert os.stat(chain0).st_mtime_ns == mtime
    with xr.open_datatree(out / "posterior.nc", engine="h5netcdf") as t:
        assert t["posterior"].sizes["chain"] == 2 and t["posterior"].sizes["draw"] == DRAWS
    est = json.loads((out / "estimates.json").read_text())
    assert est["provenance"]["seed"] == 5 and "bayesaero" in est["provenance"]
    assert json.loads((out / "run.json").read_text())["status"] == "complete"

    again = subprocess.run(_cli("sample", campaign, "--out", out, *ARGS), capture_output=True, text=True, timeout=300)
    assert again.returncode == diag_exit(diag) and "nothing to do" in again.stdout

    other = subprocess.run(_cli("sample", campaign, "--out", out, *ARGS[:-2], "--parameters", "CD0"),
                           capture_output=True, text=True, timeout=300)
    assert other.returncode == 2 and "other settings" in other.stderr and "parameters" in other.stderr


def diag_exit(diag):
    return 0 if diag["converged"] else 3
