"""Calibration of the multiple fit's Cramer-Rao intervals over noise draws of the built-in campaign.

For seeds 0..N-1 the built-in Basic Finner campaign is simulated (same plan, new noise),
fitted, and every weight's error is divided by its reported sd. For honest bounds these
z-scores are N(0, 1): mean 0, rms 1, and 90 % of |z| below 1.645. Writes
``benchmarks/calibration.json`` (per weight mean z, rms z, coverage; the z table).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bayesaero.fit import fit_campaign
from bayesaero.simulate import builtin_plan_path, load_plan, simulate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--plan", default="basic-finner")
    ap.add_argument("--out", default=str(Path(__file__).with_name("calibration.json")))
    args = ap.parse_args()
    plan = load_plan(builtin_plan_path(args.plan))
    z, t0 = {}, time.perf_counter()
    for seed in range(args.seeds):
        camp = simulate(plan, seed=seed)
        with tempfile.TemporaryDirectory() as d:
            _, doc, _ = fit_campaign(camp, "multiple", d, None)
        z[seed] = {n: (e["estimate"] - camp.truth.values[n]) / e["sd"] for n, e in doc["parameters"].items()
                   if e.get("sd")}
    names = list(z[0])
    Z = np.array([[z[s][n] for n in names] for s in z])
    res = {"plan": args.plan, "seeds": args.seeds, "wall_s": time.perf_counter() - t0,
           "mean_z": dict(zip(names, Z.mean(0).round(3).tolist())),
           "rms_z": dict(zip(names, np.sqrt((Z**2).mean(0)).round(3).tolist())),
           "coverage_90": dict(zip(names, (np.abs(Z) < 1.645).mean(0).round(3).tolist())),
           "coverage_90_all": float((np.abs(Z) < 1.645).mean()),
           "z": {str(s): {n: round(v, 4) for n, v in row.items()} for s, row in z.items()}}
    Path(args.out).write_text(json.dumps(res, indent=2))
    print(json.dumps({k: v for k, v in res.items() if k != "z"}, indent=2))


if __name__ == "__main__":
    main()
