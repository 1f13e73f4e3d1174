#!/usr/bin/env python
"""Simulation-based calibration (issue 13): ``bayesaero calibrate`` at benchmark size.

Usage::

    python benchmarks/bench_sbc.py [--laplace N] [--nuts N] [--serial K] [--workers 2] [--out benchmarks/sbc.json]
                                   [--nuts-trials case1,case2,case5] [--nuts-duration 0.15] [--work DIR]
                                   [--noise-only] [--prior-scale F] [--importance resample]
                                   [--retry-failed] [--wrong-noise-scale K] [--wrong-prior-shift S]
                                   [--two-processes]

1. **Laplace, built-in Basic Finner** (5 trials, 0.3 s, the fit's 14 weights): ``N``
   replicates (issue 13 asks at least 400) on a local cluster of ``--workers`` processes;
   the verdict, pooled 90 % coverage of the shared weights and of the derived quantities
   with their binomial bands, the quantities whose rank ECDF leaves its 99 % band, the
   failures with their reasons, and the wall time per replicate.
2. **NUTS, reduced campaign** (``--nuts-trials``, default case1, case2, case5, cut to
   ``--nuts-duration`` s, default 0.15; chains 2 x 100 after 100):
   ``N`` replicates (issue 13 asks at least 100) with ``--workers`` processes, and the
   first ``--serial K`` of them (default all) with ``--scheduler none`` into a second
   folder: the wall times of the same K replicates both ways, their ratio, and whether
   the replicate documents are equal.
   ``--two-processes`` times the same K replicates once more as two plain processes
   at once, each ``--scheduler none`` on half of them (``nuts-pair-0/``,
   ``nuts-pair-1/``): what two cores of this machine allow without Dask, so the
   speed-up's shortfall from 2x splits into the machine's part and Dask's.
3. **A paired Laplace control** (``--laplace-control N``): Laplace (``--laplace-draws``, 200) on the same
   reduced plan and seeds as the NUTS run, replicates 0..N-1 into ``laplace-control/``.
   Replicate i draws its truth and noise from ``SeedSequence([seed, i])`` whatever the
   method, so the two see the same campaigns: per quantity the median ratio of their
   posterior sds, their mean difference in Laplace sds, their PIT means and 90 % coverages
   on the replicates both finished (``_paired``), and the control's own summary.

``--wrong-noise-scale K`` / ``--wrong-prior-shift S`` run the same with a deliberately wrong
model (told ``K`` times the simulated noise; or its prior's means ``S`` prior sds below the
prior the truths are drawn from):
the check must then say "miscalibrated". ``--importance resample`` gives every Laplace
replicate importance-resampled draws (PSIS k-hat recorded per replicate).

Result folders (``--work``, default a temporary folder) are resumable: run again with the
same options to finish an interrupted benchmark (the NUTS speed-up's two walls, measured
once, are kept there in ``nuts-timing.json``). ``benchmarks/sbc.json`` is written
atomically; numbers are measured, not asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# bayesaero is imported inside main(): Dask's spawned workers re-import this script, and
# pytensor imported there (through bayesaero) would come before each worker sets its own
# compile folder (parallel.run_many notes it in every replicate: measured 2026-12-20).


def _brief(doc: dict, wall: float) -> dict:
    outside = [n for n, q in doc["quantities"].items() if q["uniformity"]["outside_band"]]
    return {"n_replicates": doc["n_replicates"], "n_done": doc["n_done"], "n_failed": doc["n_failed"],
            "failure_reasons": sorted({f["reason"].split(":")[0] for f in doc["failures"].values()}),
            "failures": doc["failures"], "verdict": doc["verdict"], "reasons": doc["reasons"],
            "pooled_coverage_90": {k: {kk: c[kk] for kk in ("rate", "interval", "band", "inside_band")}
                                   for k, c in doc["pooled"].items()},
            "pooled_hdi_coverage_90": {k: {kk: c[kk] for kk in ("rate", "interval", "band", "inside_band")}
                                       for k, c in doc.get("pooled_hdi", {}).items()},
            "outside_99_band": outside,
            "coverage_90": {n: q["coverage_90"]["rate"] for n, q in doc["quantities"].items()},
            "hdi_coverage_90": {n: q["hdi_coverage_90"]["rate"] for n, q in doc["quantities"].items()
                                if "hdi_coverage_90" in q},
            "p_value_pot_c": {n: q["uniformity"]["p_value"] for n, q in doc["quantities"].items()},
            "truths_redrawn": doc["truths_redrawn"]["count"], "fit_not_converged": doc["fit_not_converged"],
            "replicate_wall_s": doc["replicate_wall_s"], "run_wall_s": wall,
            "wall_per_replicate_s": wall / max(1, doc["run"]["n_tasks"] - doc["run"]["n_reused"]),
            "n_reused": doc["run"]["n_reused"], "settings": doc["settings"],
            **{k: doc[k] for k in ("moves", "importance") if doc.get(k)}}


def _paired(nuts_dir: Path, control_dir: Path) -> dict:
    """NUTS against Laplace on the replicates both finished (the same truths and data)."""
    import numpy as np

    rows: dict[str, list[tuple[float, ...]]] = {}
    groups: dict[str, str] = {}
    for path in sorted((control_dir / "replicates").glob("rep-*.json")):
        other = nuts_dir / "replicates" / path.name
        if not other.is_file():
            continue
        lap, nuts = json.loads(path.read_text()), json.loads(other.read_text())
        if lap["status"] != "done" or nuts["status"] != "done":
            continue
        ql, qn = lap["value"]["quantities"], nuts["value"]["quantities"]
        for name, a in ql.items():
            b = qn[name]
            groups[name] = a["group"]
            rows.setdefault(name, []).append((b["sd"] / a["sd"], (b["mean"] - a["mean"]) / a["sd"], a["pit"], b["pit"],
                                              0.05 <= a["pit"] <= 0.95, 0.05 <= b["pit"] <= 0.95))
    per = {}
    for name, r in rows.items():
        x = np.array(r, float)
        per[name] = {"sd_ratio_nuts_over_laplace_median": float(np.median(x[:, 0])),
                     "mean_abs_difference_laplace_sd": float(np.mean(np.abs(x[:, 1]))),
                     "pit_mean_laplace": float(x[:, 2].mean()), "pit_mean_nuts": float(x[:, 3].mean()),
                     "coverage_90_laplace": float(x[:, 4].mean()), "coverage_90_nuts": float(x[:, 5].mean())}
    weights = np.array([r for n, rs in rows.items() if groups[n] == "weight" for r in rs], float).reshape(-1, 6)
    return {"n_pairs": len(next(iter(rows.values()), [])), "per_quantity": per,
            "pooled_coverage_90_weights": {"laplace": float(weights[:, 4].mean()) if len(weights) else None,
                                           "nuts": float(weights[:, 5].mean()) if len(weights) else None,
                                           "n_intervals": int(len(weights))}}


def _serial_part(plan, out_dir: Path, replicates: int, indices: list[int], opts: dict) -> None:
    """One of the ``--two-processes`` halves: a plain ``--scheduler none`` run in a process of its own."""
    from bayesaero.calibrate import run_calibration

    run_calibration(plan, out_dir, replicates=replicates, indices=indices, scheduler="none", **opts)


def _two_processes(plan, work: Path, k: int, opts: dict) -> float:
    """Wall time of the first ``k`` replicates split over two spawned processes that run at once."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # a fresh interpreter each, as a user's two shells would be
    halves = [list(range(0, k, 2)), list(range(1, k, 2))]
    t = time.perf_counter()
    procs = [ctx.Process(target=_serial_part, args=(plan, work / f"nuts-pair-{i}", k, h, opts)) for i, h in enumerate(halves)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    if any(p.exitcode != 0 for p in procs):
        raise SystemExit(f"--two-processes: a half exited with {[p.exitcode for p in procs]}")
    return time.perf_counter() - t


def main(argv=None) -> int:
    from bayesaero.calibrate import run_calibration
    from bayesaero.calibrate.replicate import equal_results
    from bayesaero.simulate import builtin_plan_path, load_plan
    from bayesaero.tomlfile import write_text_atomic

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--laplace", type=int, default=400, help="Laplace replicates (0: skip)")
    ap.add_argument("--nuts", type=int, default=100, help="NUTS replicates (0: skip)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--serial", type=int, default=None,
                    help="NUTS: time the first K replicates on the cluster and with --scheduler none (default: all)")
    ap.add_argument("--two-processes", action="store_true",
                    help="NUTS: time the K replicates also as two plain serial processes at once (the machine's own limit)")
    ap.add_argument("--nuts-trials", default="case1,case2,case5", help="NUTS: the plan's trials kept")
    ap.add_argument("--nuts-duration", type=float, default=0.15, help="NUTS: each kept trial cut to this, s")
    ap.add_argument("--laplace-control", type=int, default=0,
                    help="NUTS: Laplace on the same reduced plan and seeds, this many replicates (0: skip)")
    ap.add_argument("--noise-only", action="store_true", help="keep the plans' truths (new noise only)")
    ap.add_argument("--prior-scale", type=float, default=1.0)
    ap.add_argument("--work", type=Path, default=None, help="result folders (default: a temporary folder)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "sbc.json")
    ap.add_argument("--retry-failed", action="store_true", help="run failed replicates of --work again")
    ap.add_argument("--importance", choices=("diagnose", "resample"), default=None,
                    help="Laplace: PSIS diagnostics per replicate, or importance-resampled draws")
    ap.add_argument("--laplace-draws", type=int, default=200, help="Laplace: draws per replicate")
    ap.add_argument("--moves", type=int, default=0,
                    help="Laplace: preconditioned Crank-Nicolson steps of every draw towards the posterior")
    ap.add_argument("--wrong-noise-scale", type=float, default=1.0,
                    help="a deliberately wrong model, told this times the simulated noise (0.5: understated 2x)")
    ap.add_argument("--wrong-prior-shift", type=float, default=0.0,
                    help="a deliberately wrong prior: the model told every free weight's prior mean this many sds below the truths' prior")
    args = ap.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-sbc-"))
    result = {"command": "python benchmarks/bench_sbc.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "workers": args.workers, "work": str(work)}
    common = dict(noise_only=args.noise_only, prior_scale=args.prior_scale, seed=0, progress=True,
                  retry_failed=args.retry_failed, noise_scale=args.wrong_noise_scale,
                  prior_shift_sd=args.wrong_prior_shift)
    plan = load_plan(builtin_plan_path("basic-finner"))
    if args.laplace:
        t = time.perf_counter()
        doc = run_calibration(plan, work / "laplace", replicates=args.laplace, method="laplace", draws=args.laplace_draws,
                              scheduler="local", workers=args.workers, importance=args.importance,
                              moves=args.moves, **common)
        result["laplace_basic_finner"] = _brief(doc, time.perf_counter() - t)
        write_text_atomic(args.out, json.dumps(result, indent=1, default=float) + "\n")  # a part is kept
    if args.nuts:
        keep = [t.strip() for t in args.nuts_trials.split(",") if t.strip()]
        unknown = sorted(set(keep) - {tp.id for tp in plan.trials})
        if unknown:
            ap.error(f"--nuts-trials: no trial {', '.join(unknown)} in the plan ({', '.join(tp.id for tp in plan.trials)})")
        trials = tuple(dataclasses.replace(tp, duration_s=args.nuts_duration) for tp in plan.trials if tp.id in keep)
        reduced = dataclasses.replace(plan, name="basic-finner-reduced", trials=trials)
        k = args.nuts if args.serial is None else max(1, min(args.serial, args.nuts))
        opts = dict(method="nuts", draws=100, tune=100, chains=2, **common)
        # The speed-up is timed on the same first k replicates both ways; the cluster run then
        # resumes to all of them (the k finished ones are reused, not run again).
        # The two timed runs' walls are kept in the work folder: a resumed benchmark reuses
        # their replicates, so timing them again would time the reuse.
        timing_path = work / "nuts-timing.json"
        timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {"timed_replicates": k}
        if timing.get("timed_replicates", k) != k:  # the walls of another k would be reported as these
            ap.error(f"--serial: {timing_path} holds the walls of {timing['timed_replicates']} replicates; "
                     f"resume with --serial {timing['timed_replicates']}")

        def timed(key, **kw):
            t = time.perf_counter()
            doc = run_calibration(reduced, **kw, **opts)
            wall = time.perf_counter() - t
            if key not in timing and doc["run"]["n_reused"] == 0:  # a wall that timed every replicate
                timing[key] = wall
                write_text_atomic(timing_path, json.dumps(timing, indent=1) + "\n")
            return doc, timing.get(key, wall)

        dask_doc, t_dask = timed("wall_dask_s", out_dir=work / "nuts-dask", replicates=k, scheduler="local",
                                 workers=args.workers)
        serial_doc, t_serial = timed("wall_serial_s", out_dir=work / "nuts-serial", replicates=k, scheduler="none")
        if args.two_processes and "wall_two_processes_s" not in timing:
            timing["wall_two_processes_s"] = _two_processes(reduced, work, k, dict(opts, progress=False))
            write_text_atomic(timing_path, json.dumps(timing, indent=1) + "\n")
        if k < args.nuts:
            t = time.perf_counter()
            dask_doc = run_calibration(reduced, work / "nuts-dask", replicates=args.nuts, scheduler="local",
                                       workers=args.workers, **opts)
            t_rest = time.perf_counter() - t
        def equal_to_serial(folder: str) -> list[bool]:
            """Per finished replicate of ``folder`` that the serial run also has: equal documents?"""
            same = []
            for p in sorted((work / folder / "replicates").glob("rep-*.json")):
                a = json.loads(p.read_text())
                q = work / "nuts-serial" / "replicates" / p.name
                if q.is_file() and a["status"] == "done":
                    b = json.loads(q.read_text())
                    same.append(b["status"] == "done" and equal_results(a["value"], b["value"]))
            return same

        same = equal_to_serial("nuts-dask")
        pair_same = equal_to_serial("nuts-pair-0") + equal_to_serial("nuts-pair-1")
        result["nuts_reduced"] = {"dask": _brief(dask_doc, t_dask if k == args.nuts else t_rest),
                                  "serial": _brief(serial_doc, t_serial), "timed_replicates": k,
                                  "wall_dask_s": t_dask, "wall_serial_s": t_serial,
                                  "speedup": t_serial / t_dask if t_dask > 0 else None,
                                  "replicates_equal": f"{sum(same)} of {len(same)}"}
        if "wall_two_processes_s" in timing:
            t_pair = timing["wall_two_processes_s"]
            result["nuts_reduced"] |= {"wall_two_processes_s": t_pair, "speedup_two_processes": t_serial / t_pair,
                                       "dask_over_two_processes": t_pair / t_dask,
                                       "two_processes_equal_serial": f"{sum(pair_same)} of {len(pair_same)}"}
        if args.laplace_control:
            t = time.perf_counter()
            control = run_calibration(reduced, work / "laplace-control", replicates=args.laplace_control,
                                      method="laplace", draws=args.laplace_draws, scheduler="local", workers=args.workers,
                                      **common)
            result["nuts_reduced"]["laplace_control"] = {"summary": _brief(control, time.perf_counter() - t),
                                                         "paired": _paired(work / "nuts-dask", work / "laplace-control")}
    write_text_atomic(args.out, json.dumps(result, indent=1, default=float) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k in ("laplace_basic_finner", "nuts_reduced")},
                     default=float)[:3000])
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
