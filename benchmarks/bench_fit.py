#!/usr/bin/env python
"""Benchmark of the output-error fits on the 5-trial Basic Finner campaign, one core.

Usage::

    python benchmarks/bench_fit.py [--out benchmarks/fit.json] [--quick] [--no-variants]

Campaign: ``simulate(load_plan(builtin_plan_path("basic-finner")), seed=0)`` (5 trials,
0.3 s of flight, radar 500 Hz, magnetometer 10 kHz, noise 0.3 m/s and 1e-7). Measured,
wall clock (``time.perf_counter``), one pinned core, one BLAS/numba thread:

* ``single``: the automatic first guesses and single fits of the five trials;
* ``multiple``: the multiple fit (its default: the weights the data determine, 22 of 24 here, + 45 initial states)
  started from those single fits — the number the issue asks for (< 60 s), with its
  iterations (Jacobian evaluations - 1, summed over the least-squares runs) and
  residual evaluations;
* ``pipeline``: both, i.e. from the raw files to the multiple fit.

Variants (skipped by ``--no-variants`` or ``--quick``): the multiple fit with the
block-sparse Jacobian (LSMR trust-region solver) instead of dense/exact, with
``x_scale="jac"`` instead of the expected magnitudes, and the whole pipeline on a campaign
whose true coefficients are 6-25 % off the vehicle's nominal values (so that the automatic
start is not the truth). Every run records convergence and the largest |error| / sd of the
determined weights against the truth. The JSON file is written atomically.
"""

from __future__ import annotations

import argparse
import os
import sys

THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS")


def _setup() -> tuple[argparse.Namespace, dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="benchmarks/fit.json")
    ap.add_argument("--quick", action="store_true", help="main measurement only, on a 0.15 s / 2 kHz campaign")
    ap.add_argument("--no-variants", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    # One core, one thread: before numpy, numba or scipy are imported.
    for var in THREAD_VARIABLES:
        os.environ[var] = "1"
    info = {"threads_env": {v: "1" for v in THREAD_VARIABLES}, "pinned_cpu": None}
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        try:
            os.sched_setaffinity(0, {cpu})
            info["pinned_cpu"] = cpu
        except OSError as exc:  # pragma: no cover
            info["pinning"] = f"failed: {exc}"
    return args, info


if __name__ == "__main__":
    ARGS, PINNING = _setup()

import dataclasses  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402

from bayesaero.aero import split_parameter_name  # noqa: E402
from bayesaero.fit import MultipleFit, SingleFit  # noqa: E402
from bayesaero.simulate import builtin_plan_path, load_plan, simulate  # noqa: E402
from bayesaero.tomlfile import write_text_atomic  # noqa: E402

#: Truth = nominal Mach terms scaled by these factors in the "perturbed" variant.
PERTURBATION = {"CD": 1.06, "CLa": 0.85, "Clp": 1.10, "Cld": 0.92, "Cma": 1.12, "Cmq": 0.80}


def campaign(seed: int, quick: bool, perturbed: bool = False):
    plan = load_plan(builtin_plan_path("basic-finner"))
    if perturbed:
        nominal = plan.vehicle.aero.values
        plan = dataclasses.replace(plan, truth=plan.vehicle.aero.with_values(
            {n: v * PERTURBATION[split_parameter_name(n)[0]] for n, v in nominal.items()
             if split_parameter_name(n)[1] in ("0", "1", "2")}))
    if quick:
        plan = dataclasses.replace(plan, trials=tuple(dataclasses.replace(t, duration_s=0.15, magnetometer_rate_hz=2000.0)
                                                      for t in plan.trials))
    return simulate(plan, seed=seed)


def max_z(fit, truth) -> float:
    tv = truth.values
    z = [abs(fit.estimates_[n] - tv[n]) / fit.sd_[n] for n in fit.parameters_ if fit.sd_[n]]
    return float(max(z)) if z else float("nan")


def run_multiple(c, single, **kw) -> dict:
    t = time.perf_counter()
    fit = MultipleFit(single=single, **kw).fit(c)
    dt = time.perf_counter() - t
    return {"seconds": dt, "iterations": fit.n_iterations_, "nfev_last_run": fit.nfev_, "converged": fit.converged_,
            "message": fit.message_, "n_parameters": len(fit.names_),
            "n_determined_weights": sum(s == "determined" for s in fit.status_.values()),
            "n_weights": len(fit.parameters_), "max_abs_error_over_sd": max_z(fit, c.truth),
            "reduced_chi2": fit.uncertainty_.reduced_chi2, "rejected_proposals": fit.n_rejected_,
            "rows": int(sum(d.n_rows for d in fit.data_.values()))}


def run_pipeline(c) -> dict:
    t = time.perf_counter()
    single = SingleFit().fit(c)
    t_single = time.perf_counter() - t
    out = {"single": {"seconds": t_single, "iterations": int(sum(single.n_iterations_.values())),
                      "iterations_per_trial": single.n_iterations_, "converged": single.converged_}}
    out["multiple"] = run_multiple(c, single)
    out["pipeline_seconds"] = t_single + out["multiple"]["seconds"]
    return out, single


def main() -> int:
    args = ARGS
    # Warm-up: numba kernels load (or compile) on the first engine call.
    t = time.perf_counter()
    SingleFit().fit(campaign(args.seed, True))
    warmup = time.perf_counter() - t
    c = campaign(args.seed, args.quick)
    main_run, single = run_pipeline(c)
    result = {
        "schema": "bayesaero-benchmark-fit/1",
        "machine": {"date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    "platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
                    "scipy": scipy.__version__, **PINNING},
        "campaign": {"plan": "basic-finner", "seed": args.seed, "quick": args.quick, "n_trials": len(c.trials)},
        "warmup_seconds": warmup,
        **main_run,
        "target_multiple_seconds": 60.0,
        "target_met": main_run["multiple"]["seconds"] < 60.0,
    }
    if not (args.quick or args.no_variants):
        result["variants"] = {
            "multiple_sparse_lsmr": run_multiple(c, single, sparse=True),
            "multiple_x_scale_jac": run_multiple(c, single, x_scale="jac"),
        }
        pert, _ = run_pipeline(campaign(args.seed, False, perturbed=True))
        result["variants"]["pipeline_truth_off_nominal"] = pert
    out = Path(args.out)
    write_text_atomic(out, json.dumps(result, indent=1, default=float) + "\n")
    m = result["multiple"]
    print(f"single fits: {result['single']['seconds']:.1f} s, {result['single']['iterations']} iterations")
    print(f"multiple fit: {m['seconds']:.1f} s, {m['iterations']} iterations, converged {m['converged']}, "
          f"max |error|/sd {m['max_abs_error_over_sd']:.2f} ({m['n_determined_weights']}/{m['n_weights']} weights "
          f"determined, {m['rows']} residuals, {m['n_parameters']} parameters)")
    for name, v in result.get("variants", {}).items():
        if "multiple" in v:
            v = v["multiple"]
        print(f"  {name}: {v['seconds']:.1f} s, {v['iterations']} iterations, converged {v['converged']}, "
              f"max |error|/sd {v['max_abs_error_over_sd']:.2f}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
