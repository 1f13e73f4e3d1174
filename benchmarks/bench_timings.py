#!/usr/bin/env python
"""Timings that the unit tests used to assert, measured here instead (issue 11 item 5).

Usage::

    python benchmarks/bench_timings.py [--out benchmarks/timings.json] [--repeat 5] [--no-structural]

A unit test asserts what a function returns; how long it takes depends on the machine and
on what else runs on it, so a time bound in a test fails a loaded CI machine and proves
nothing on a fast one. The bounds the tests held are kept here as targets, each reported
with pass/fail (the script does not exit non-zero on a failed target, as ``run.py``):

* ``campaign_reader_10k_rows``: :func:`bayesaero.campaign.load_campaign` of a one-trial
  campaign with 10 000 radar and 10 000 magnetometer rows (``tests/campaign_factory.py``),
  target < 0.5 s (was ``tests/unit/test_campaign_reader.py``);
* ``diagnose_basic_finner``: :func:`bayesaero.campaign.faults.diagnose` of the built-in
  Basic Finner campaign (5 trials of 3001 x 3 magnetometer + 151 radar samples, seed 0),
  target < 1 s (was ``tests/unit/test_faults.py``);
* ``find_spikes_10k``: :func:`bayesaero.campaign.faults.find_spikes` on one 10 000-sample
  channel with spikes and a nan run, target < 0.2 s (was ``tests/unit/test_faults.py``);
* ``structural_space_probe_<constants>``: the prime-field observability test of the
  space probe with all 17 weights (26 unknowns), model building included, at the nominal
  constants of model A1 and at generic ones, target < 60 s each (was
  ``tests/reference/test_structural_thesis.py``; one repeat, it takes tens of seconds).

Wall clock (``time.perf_counter``), BLAS limited to one thread; the first call is reported
on its own (imports, caches), then the median and minimum over the repeats. The JSON file
is written atomically.
"""

from __future__ import annotations

import argparse
import os
import sys

# One thread, before numpy is imported: the timing must not depend on the machine's cores.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
             "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # campaign_factory: the tests' data

from campaign_factory import spiky_channel, write_minimal_campaign  # noqa: E402

from bayesaero.campaign import load_campaign  # noqa: E402
from bayesaero.campaign.faults import diagnose, find_spikes  # noqa: E402
from bayesaero.simulate import builtin_plan_path, load_plan, simulate  # noqa: E402
from bayesaero.tomlfile import write_text_atomic  # noqa: E402


def timed(f: Callable[[], object], repeat: int) -> dict:
    """First call on its own, then ``repeat`` more: median and minimum (s)."""
    t0 = time.perf_counter()
    f()
    first = time.perf_counter() - t0
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        samples.append(time.perf_counter() - t0)
    return {"first_call_s": first, "median_s": statistics.median(samples) if samples else first,
            "min_s": min(samples) if samples else first, "repeats": len(samples), "samples_s": samples}


def with_target(stats: dict, target_s: float, what: str, was: str) -> dict:
    measured = stats["median_s"]
    return {**stats, "description": what, "target_s": target_s, "measured_s": measured, "pass": measured < target_s,
            "was_asserted_in": was}


def structural(constants: str) -> None:
    """The space-probe observability test of all its weights (what the reference test checks)."""
    from bayesaero.identifiability.models import free_flight_model
    from bayesaero.identifiability.structural import observability_test

    F, X, G, theta, U = free_flight_model("space_probe", constants=constants)
    r = observability_test(F, X, G, theta, U, seed=3)
    if not (r.identifiable and r.rank == 26):
        raise SystemExit(f"structural test of the space probe ({constants}) gave rank {r.rank}: not the timed result")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="benchmarks/timings.json", help="JSON file to write (atomically)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats after the first call (median and min reported)")
    ap.add_argument("--no-structural", action="store_true", help="skip the structural tests (about a minute)")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    results: dict[str, dict] = {}

    with tempfile.TemporaryDirectory() as tmp:
        camp = write_minimal_campaign(Path(tmp) / "c", trials=("big",), n_radar=10_000, n_magnetometer=10_000)
        results["campaign_reader_10k_rows"] = with_target(
            timed(lambda: load_campaign(camp), args.repeat), 0.5,
            "load_campaign of 10 000 radar + 10 000 magnetometer rows", "tests/unit/test_campaign_reader.py")

    finner = simulate(load_plan(builtin_plan_path("basic-finner")), seed=0)
    results["diagnose_basic_finner"] = with_target(
        timed(lambda: diagnose(finner), args.repeat), 1.0,
        "diagnose of the 5-trial Basic Finner campaign (3001 x 3 + 151 samples per trial)", "tests/unit/test_faults.py")

    t, x, _ = spiky_channel()
    results["find_spikes_10k"] = with_target(
        timed(lambda: find_spikes(x, 15, 6, 7.0, t=t), args.repeat), 0.2,
        "find_spikes on one 10 000-sample channel", "tests/unit/test_faults.py")

    if not args.no_structural:
        for constants in ("nominal", "generic"):
            # One run each: model building (sympy) is part of what is timed, and a repeat
            # would time its caches instead.
            t0 = time.perf_counter()
            structural(constants)
            s = time.perf_counter() - t0
            results[f"structural_space_probe_{constants}"] = with_target(
                {"first_call_s": s, "median_s": s, "min_s": s, "repeats": 1, "samples_s": [s]}, 60.0,
                f"observability test of the space probe, 17 weights + 9 states, {constants} constants, model building "
                "included", "tests/reference/test_structural_thesis.py")

    report = {
        "schema": "bayesaero-benchmark-timings/1",
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
                    "logical_cpus": os.cpu_count(), "threads": 1,
                    "load_average_1_5_15_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
        "settings": {"repeat": args.repeat, "structural": not args.no_structural},
        "timings": results,
        "all_pass": all(r["pass"] for r in results.values()),
        "wall_time_s": time.perf_counter() - start,
    }
    write_text_atomic(Path(args.out), json.dumps(report, indent=2) + "\n")
    for name, r in results.items():
        print(f"{name:34s} median {r['median_s']:.4g} s (first {r['first_call_s']:.4g} s) — target < {r['target_s']:g} s: "
              f"{'PASS' if r['pass'] else 'FAIL'}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
