"""Calibration of the multiple fit's Cramer-Rao intervals over noise draws of the built-in campaign.

For seeds 0..N-1 the built-in Basic Finner campaign is simulated (same plan, new noise),
fitted, and every weight's error is divided by its reported sd. For honest bounds these
z-scores are N(0, 1): mean 0, rms 1, and 90 % of |z| below 1.645. Writes
``benchmarks/calibration.json`` (per weight mean z, rms z, coverage; the z table).

``--linear N`` adds N noise draws through the fit's exact linear map: at the optimum the
estimate error is ``-(J^T J)^-1 J^T r`` with ``J`` the Jacobian at the truth and ``r``
the residual of the truth on that draw's data (checked: for the first 40 seeds it gives
the full fits' rms z to three decimals), so hundreds of draws take seconds each fit
would take.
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


#: Issue 5's per-campaign target: the 90 % intervals hold the truth for this share of the weights.
CAMPAIGN_TARGET = 0.85


def _summary(Z: np.ndarray, names: list[str]) -> dict:
    covered = np.abs(Z) < 1.645
    per_campaign = covered.mean(1)
    return {"mean_z": dict(zip(names, Z.mean(0).round(3).tolist())),
            "rms_z": dict(zip(names, np.sqrt((Z**2).mean(0)).round(3).tolist())),
            "coverage_90": dict(zip(names, covered.mean(0).round(3).tolist())),
            "coverage_90_all": float(covered.mean()),
            # How often one campaign meets the target although the intervals are what they
            # claim: the weights' errors are correlated (the drag trio misses together).
            "campaigns_meeting_target": float((per_campaign >= CAMPAIGN_TARGET - 1e-12).mean()),
            "campaign_target": CAMPAIGN_TARGET,
            "covered_per_campaign_histogram": np.bincount(covered.sum(1), minlength=len(names) + 1).tolist()}


def linear_map(plan, n_seeds: int) -> dict:
    """z-scores of ``n_seeds`` noise draws through the multiple fit's linear map at the truth."""
    import bayesaero.fit.multiple as multiple
    from bayesaero.fit import MultipleFit

    captured = {}
    fit_selected = multiple.fit_selected

    def capture(*a, **k):  # the fit's problem (its data, parameters and steps)
        captured["sel"] = fit_selected(*a, **k)
        return captured["sel"]

    multiple.fit_selected = capture
    try:
        camp = simulate(plan, seed=0)
        MultipleFit().fit(camp)
    finally:
        multiple.fit_selected = fit_selected
    problem = captured["sel"].problem
    names = problem.parameter_names
    theta = captured["sel"].minimum.theta.copy()
    for i, n in enumerate(names):
        theta[i] = camp.truth.values[n] if "." not in n else camp.trials[n.split(".")[0]].truth[n.split(".")[1]]
    J = problem.evaluate(theta).jacobian
    A = np.linalg.solve(J.T @ J, J.T)
    sd = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    aero = [i for i, n in enumerate(names) if "." not in n]
    t0, Z = time.perf_counter(), []
    for seed in range(n_seeds):
        c = simulate(plan, seed=seed)
        problem.data = [type(d)(**{**d.__dict__, "radar": np.asarray(c.trials[d.trial_id].radar.velocity_m_s, float),
                                   "magnetometer": np.asarray(c.trials[d.trial_id].magnetometer.values, float)})
                        for d in problem.data]
        Z.append((-A @ problem.evaluate(theta, sensitivities=False).residual)[aero] / sd[aero])
    Z = np.array(Z)
    wnames = [names[i] for i in aero]
    return {"seeds": n_seeds, "wall_s": time.perf_counter() - t0, **_summary(Z, wnames),
            "first_40": _summary(Z[:40], wnames) if n_seeds >= 40 else None}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40, help="full fits (0: only the linear map)")
    ap.add_argument("--plan", default="basic-finner")
    ap.add_argument("--out", default=str(Path(__file__).with_name("calibration.json")))
    ap.add_argument("--linear", type=int, default=400, help="noise draws through the linear map (0: none)")
    args = ap.parse_args()
    plan = load_plan(builtin_plan_path(args.plan))
    out = Path(args.out)
    res = json.loads(out.read_text()) if args.seeds == 0 and out.is_file() else {}
    if args.seeds:
        z, t0 = {}, time.perf_counter()
        for seed in range(args.seeds):
            camp = simulate(plan, seed=seed)
            with tempfile.TemporaryDirectory() as d:
                _, doc, _ = fit_campaign(camp, "multiple", d, None)
            z[seed] = {n: (e["estimate"] - camp.truth.values[n]) / e["sd"] for n, e in doc["parameters"].items()
                       if e.get("sd")}
        names = list(z[0])
        Z = np.array([[z[s][n] for n in names] for s in z])
        res = {"plan": args.plan, "seeds": args.seeds, "wall_s": time.perf_counter() - t0, **_summary(Z, names),
               "z": {str(s): {n: round(v, 4) for n, v in row.items()} for s, row in z.items()}}
    elif res.get("z"):  # summaries of the stored full fits, recomputed by this version
        names = list(next(iter(res["z"].values())))
        res.update(_summary(np.array([[row[n] for n in names] for row in res["z"].values()]), names))
    if args.linear:
        res["linear_map"] = linear_map(plan, args.linear)
    out.write_text(json.dumps(res, indent=2))
    print(json.dumps({k: v for k, v in res.items() if k != "z"}, indent=2))


if __name__ == "__main__":
    main()
