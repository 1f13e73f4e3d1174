#!/usr/bin/env python
"""Experiment design (issue 15): does the predicted sd shrinkage of a new shot come true?

Usage::

    python benchmarks/bench_design.py [--out benchmarks/design.json] [--workers 2] [--skip-refit]

1. **Basic Finner** (built-in campaign, seed 0): multiple fit; ``bayesaero design`` from
   that fit with ``models/basic_finner/candidates/next_shots.toml`` (new Mach numbers 1.3 and 2.2,
   repeats of case3 and case4, the aft-c.g. model at larger yaw), targets the Mach terms
   ``CD1, CD2, CLa1, Clp1, Cld1, Cma1, Cma2, Cmq1``. The top-ranked shot is added to the
   plan (same seed: the five existing trials keep their noise), the campaign simulated
   again and refitted; for every target, the fitted sd ratio (after / before) is compared
   with the predicted one (criterion: within 15 %).
2. **Space probe** (built-in campaign, truth): candidates ``models/space_probe/candidates/next_shots.toml``
   (sabot angle 3-15 deg, other Mach numbers, a repeat), weights with the incidence terms
   of Cmq and the spline weight ``Da``; the rank of the larger sabot angles for ``Cmq3``,
   ``Cmq4``, ``Da`` and for the D criterion.
3. **Scoring time per candidate**: the Basic Finner candidates scored serially and on a
   local cluster of ``--workers`` processes (fresh task folders), wall clock.

The JSON file is written atomically. Numbers depend on the machine's load (they are
measured, not asserted).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MACH_TERMS = ["CD1", "CD2", "CLa1", "Clp1", "Cld1", "Cma1", "Cma2", "Cmq1"]
PROBE_WEIGHTS = ["CD0", "CD1", "CD2", "Cma0", "Cma1", "Cma2", "Cmq0", "Cmq1", "Cmq2", "Cmq3", "Cmq4", "Da"]
PROBE_TARGETS = ["Cmq3", "Cmq4", "Da"]


def _fit_sd(campaign, out: Path) -> dict:
    from bayesaero.fit import fit_campaign

    t = time.perf_counter()
    _, doc, _ = fit_campaign(campaign, "multiple", out)
    return {"sd": {n: e["sd"] for n, e in doc["parameters"].items()}, "converged": doc["converged"],
            "wall_s": time.perf_counter() - t}


def with_candidate(plan, candidate, new_id: str = "new"):
    """The plan with one more trial: the candidate flown at the plan's truth."""
    model = plan.vehicle.models[candidate.plan.model]
    x0 = candidate.x0_for(plan.truth, model, plan.atmosphere.speed_of_sound_m_s)
    extra = dataclasses.replace(candidate.plan, id=new_id, x0=x0)
    return dataclasses.replace(plan, trials=plan.trials + (extra,))


def basic_finner(work: Path, workers: int, refit: bool) -> dict:
    from bayesaero.design import load_candidates, run_design
    from bayesaero.simulate import builtin_plan_path, load_plan, simulate

    plan = load_plan(builtin_plan_path("basic-finner"))
    campaign = simulate(plan, seed=0)
    before = _fit_sd(campaign, work / "fit-before")
    cand_file = ROOT / "models/basic_finner/candidates/next_shots.toml"
    t = time.perf_counter()
    doc = run_design(campaign, cand_file, work / "design", fit=work / "fit-before", targets=MACH_TERMS,
                     scheduler="local", workers=workers, progress=False)
    design_wall = time.perf_counter() - t
    top = doc["ranking"][0]
    out = {"campaign": "built-in basic-finner, seed 0", "candidates_file": str(cand_file.relative_to(ROOT)),
           "targets": MACH_TERMS, "criterion": doc["criterion"], "design_wall_s": design_wall,
           "fit_before": before,
           "ranking": [{"rank": r["rank"], "id": r["id"], "information_gain_nats": r["information_gain_nats"],
                        "sd_ratio": {t: r["targets"][t]["ratio"] for t in MACH_TERMS}} for r in doc["ranking"]],
           "selection": [s["id"] for s in doc["selection"]], "top": top["id"],
           "top_is_new_mach": top["id"].startswith("mach["),
           "least_cost_drop": doc["existing"]["least_cost_drop"],
           "predicted_sd_before_vs_fit": {n: doc["existing"]["weight_sd"][n] / before["sd"][n] for n in MACH_TERMS}}
    if not refit:
        return out
    cset = load_candidates(cand_file, campaign, campaign.truth)
    cand = next(c for c in cset.candidates if c.id == top["id"])
    after_campaign = simulate(with_candidate(plan, cand), seed=0)
    after = _fit_sd(after_campaign, work / "fit-after")
    check = {}
    for n in MACH_TERMS:
        predicted = top["targets"][n]["ratio"]
        fitted = after["sd"][n] / before["sd"][n]
        check[n] = {"predicted_ratio": predicted, "fitted_ratio": fitted, "relative_difference": fitted / predicted - 1}
    out["fit_after"] = after
    out["shrinkage_check"] = check
    out["max_relative_difference"] = max(abs(c["relative_difference"]) for c in check.values())
    out["within_15_percent"] = out["max_relative_difference"] <= 0.15
    return out


def space_probe(work: Path, workers: int) -> dict:
    from bayesaero.design import run_design
    from bayesaero.simulate import builtin_plan_path, load_plan, simulate

    campaign = simulate(load_plan(builtin_plan_path("space-probe")), seed=0)
    cand_file = ROOT / "models/space_probe/candidates/next_shots.toml"
    ranks = {}
    docs = {}
    for crit, targets in (("targets", PROBE_TARGETS), ("D", None)):
        doc = run_design(campaign, cand_file, work / f"probe-{crit}", parameters=PROBE_WEIGHTS, targets=targets,
                         criterion=crit, scheduler="local", workers=workers, progress=False)
        docs[crit] = doc
        ranks[crit] = [r["id"] for r in doc["ranking"]]
    per_target = {}
    for t in PROBE_TARGETS:
        order = sorted(docs["targets"]["ranking"], key=lambda r: r["targets"][t]["ratio"])
        per_target[t] = [{"id": r["id"], "sd_ratio": r["targets"][t]["ratio"], "tumble_fraction": r["tumble_fraction"]}
                         for r in order]
    return {"campaign": "built-in space-probe, seed 0 (truth)", "weights": PROBE_WEIGHTS, "targets": PROBE_TARGETS,
            "ranking_targets": ranks["targets"], "ranking_D": ranks["D"], "by_target": per_target,
            "existing_target_sd": docs["targets"]["existing"]["target_sd"],
            "tumbles": {r["id"]: r["tumble_reasons"] for r in docs["targets"]["ranking"] if r["tumble_fraction"] > 0}}


def timing(work: Path, workers: int) -> dict:
    from bayesaero.design import run_design
    from bayesaero.simulate import builtin_plan_path, load_plan, simulate

    campaign = simulate(load_plan(builtin_plan_path("basic-finner")), seed=0)
    cand_file = ROOT / "models/basic_finner/candidates/next_shots.toml"
    out = {}
    for sched, k in (("none", 1), ("local", workers)):
        t = time.perf_counter()
        doc = run_design(campaign, cand_file, work / f"timing-{sched}", targets=MACH_TERMS, scheduler=sched,
                         workers=k, progress=False)
        out[sched] = {"workers": k, "wall_s": time.perf_counter() - t, "n_candidates": doc["timing"]["n_candidates"],
                      "n_existing_trials": len(doc["existing"]["trials"]),
                      "per_candidate_s_mean": doc["timing"]["per_candidate_s_mean"]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks/design.json"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-refit", action="store_true", help="no refit of the extended campaign (fast)")
    ap.add_argument("--work", default=None, help="folder for intermediate results (default: a temporary one)")
    args = ap.parse_args()
    from bayesaero.provenance import provenance
    from bayesaero.tomlfile import write_text_atomic

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        result = {"basic_finner": basic_finner(work, args.workers, not args.skip_refit),
                  "space_probe": space_probe(work, args.workers), "timing": timing(work, args.workers),
                  "load_average_1_5_15_min": list(os.getloadavg()),
                  "provenance": provenance(" ".join(sys.argv), seed=0)}
    write_text_atomic(args.out, json.dumps(result, indent=1, allow_nan=False) + "\n")
    bf = result["basic_finner"]
    print(f"top shot {bf['top']} (new Mach: {bf['top_is_new_mach']}); max |fitted/predicted - 1| "
          f"{bf.get('max_relative_difference', float('nan')):.3f}")
    print(f"space probe ranking (targets): {result['space_probe']['ranking_targets']}")
    print(f"timing: {json.dumps(result['timing'])}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
