"""Model logp+gradient time next to the engine's loglik+gradient time, same run.

Writes ``benchmarks/bayes.json``. ``--full`` also samples the 5-trial Basic Finner
posterior (2 chains x 1000 draws after 1000 tuning steps) and records its wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from bayesaero.bayes import build_model
from bayesaero.bayes.sample import TARGET_ACCEPT
from bayesaero.bayes.summary import truth_coverage
from bayesaero.engine import RK4, loglik
from bayesaero.simulate import builtin_plan_path, load_plan, simulate
from bayesaero.tomlfile import write_text_atomic


def _best(f, n: int = 20) -> float:
    f()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def analyse(camp, out_dir: Path) -> dict:
    """Targets of the issue from a full run's files: R-hat, ESS, divergences, coverage, CNa."""
    est = json.loads((out_dir / "estimates.json").read_text())
    diag = json.loads((out_dir / "diagnostics.json").read_text())
    truth = camp.truth.values
    params = est["parameters"]
    shared = [n for n, e in params.items() if not e.get("fixed")]
    cover = truth_coverage(est, truth)
    ess_shared = {n: diag["ess_bulk"][f"aero[{n}]"] for n in shared}
    rhat_shared = {n: diag["rhat"][f"aero[{n}]"] for n in shared}
    aero = camp.vehicle.aero
    cna = {}
    for key, e in est["CNa"].items():  # the posterior's CNa (estimates.json), against the truth
        cna[key] = {"mean": e["mean"], "sd": e["sd"], "hdi_90": e["hdi_90"],
                    "truth": float(aero.normal_force_design(e["mach"])[0] @ camp.truth.vector)}
    return {
        "max_rhat": diag["max_rhat"], "min_ess_bulk": diag["min_ess_bulk"], "min_ess_tail": diag["min_ess_tail"],
        "divergences": diag["divergences"], "divergence_fraction": diag["divergence_fraction"],
        "tree_depth": diag["tree_depth"], "sampling_wall_s": diag["wall_time_s"],
        "shared_max_rhat": max(rhat_shared.values()), "shared_min_ess_bulk": min(ess_shared.values()),
        "coverage_90": sum(cover.values()) / len(cover), "not_covered": [n for n, c in cover.items() if not c],
        "CNa": cna, "envelope_pressure": diag.get("envelope_pressure"),
        "targets_met": {"rhat<=1.01": diag["max_rhat"] <= 1.01, "ess_bulk>=400": min(ess_shared.values()) >= 400,
                        "divergences<0.5%": diag["divergence_fraction"] < 0.005,
                        "coverage>=85%": sum(cover.values()) / len(cover) >= 0.85},
        "full_estimates": params,
    }


def laplace_vs_nuts(camp, out_dir: Path) -> dict:
    """The Laplace approximation (what `bayesaero sensitivity` uses) against the converged NUTS run.

    Same model, same fit start; per free weight the Laplace mean's offset in NUTS sds and
    the ratio of the sds.
    """
    from bayesaero.bayes.laplace import laplace

    est = json.loads((out_dir / "estimates.json").read_text())["parameters"]
    campaign_model = build_model(camp, init=_fit_start(camp))
    t = time.perf_counter()
    tree = laplace(campaign_model, draws=4000, seed=1, prior_draws=0)
    wall = time.perf_counter() - t
    a = tree["posterior"]["aero"]
    shift, ratio = {}, {}
    for n in campaign_model.free:
        d = a.sel(parameter=n).values.ravel()
        shift[n] = round(float((d.mean() - est[n]["mean"]) / est[n]["sd"]), 4)
        ratio[n] = round(float(d.std(ddof=1) / est[n]["sd"]), 4)
    return {"wall_s": wall, "mean_shift_in_nuts_sd": shift, "sd_ratio": ratio,
            "max_abs_shift": max(abs(v) for v in shift.values()),
            "sd_ratio_range": [min(ratio.values()), max(ratio.values())]}


def analyse_space_probe(camp, out_dir: Path) -> dict:
    """Issue 5 on the space probe: Cmq inside its envelope, unstable near Mach 1, stable at 2.5-3."""
    import xarray as xr

    diag = json.loads((out_dir / "diagnostics.json").read_text())
    est = json.loads((out_dir / "estimates.json").read_text())
    tree = xr.open_datatree(out_dir / "posterior.nc", engine="h5netcdf")
    a = tree["posterior"]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter").values
    aero = camp.vehicle.aero
    cmq = {}
    for mach in (1.0, 1.2, 1.5, 2.0, 2.5, 3.0):
        G = aero.design("Cmq", mach, 0.0)[0]
        d = a @ G
        cmq[f"M{mach}"] = {"mean": float(d.mean()), "eti_90": [float(q) for q in np.quantile(d, [0.05, 0.95])],
                           "p_positive": float((d > 0).mean()), "truth": float(G @ camp.truth.vector)}
    cover = truth_coverage(est, camp.truth.values)
    return {"max_rhat": diag["max_rhat"], "min_ess_bulk": diag["min_ess_bulk"], "min_ess_tail": diag["min_ess_tail"],
            "divergence_fraction": diag["divergence_fraction"], "sampling_wall_s": diag["wall_time_s"],
            "envelope_pressure": diag.get("envelope_pressure"), "Cmq_over_mach_alpha0": cmq,
            "coverage_90": sum(cover.values()) / len(cover), "not_covered": [n for n, c in cover.items() if not c],
            "unstable_near_mach1": cmq["M1.0"]["p_positive"] > 0.95,
            "stable_mach_2p5_to_3": max(cmq["M2.5"]["p_positive"], cmq["M3.0"]["p_positive"]) < 0.05}


def _fit_start(camp) -> dict:
    """The least-squares multiple fit's estimates.json content (the sampler's start)."""
    import tempfile

    from bayesaero.fit import fit_campaign

    with tempfile.TemporaryDirectory() as d:
        _, fit_doc, _ = fit_campaign(camp, "multiple", d, None)
    return fit_doc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(Path(__file__).with_name("bayes.json")))
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--full-dir", default=str(Path(__file__).with_name("_bayes_full")),
                    help="where --full writes posterior.nc, estimates.json, diagnostics.json")
    ap.add_argument("--analyse", default=None, help="only analyse an existing --full output folder")
    ap.add_argument("--space-probe", dest="space_probe", default=None, metavar="DIR",
                    help="sample the built-in space-probe campaign into DIR (or analyse DIR if it holds a posterior)")
    ap.add_argument("--adaptation", default="low_rank", choices=["low_rank", "diag"], help="nutpie mass-matrix adaptation")
    ap.add_argument("--target-accept", dest="target_accept", type=float, default=TARGET_ACCEPT)
    ap.add_argument("--single-process", dest="chain_processes", action="store_false",
                    help="both chains in one nutpie process (nutpie then uses one worker thread here)")
    ap.add_argument("--campaign-seed", dest="campaign_seed", type=int, default=0,
                    help="noise draw of the built-in Basic Finner campaign (0: the built-in one; others for calibration)")
    args = ap.parse_args()
    camp = simulate(load_plan(builtin_plan_path("basic-finner")), seed=args.campaign_seed)
    cm = build_model(camp, hierarchical=True)
    g = cm.pymc_model.compile_dlogp()
    ip = cm.pymc_model.initial_point()
    aero = camp.vehicle.aero

    def engine():
        for i, (t, td) in enumerate(zip(camp.trials.values(), cm.trials)):
            loglik(td.case, aero, cm.center_aero if len(cm.free) == len(aero.parameter_names) else aero.vector,
                   cm.center_x0[i], td.radar, td.magnetometer, t.noise.radar_m_s, t.noise.magnetometer,
                   solver=RK4(step_s=td.step_s))

    res = {"engine_loglik_grad_s": _best(engine), "model_dlogp_s": _best(lambda: g(ip)),
           "trials": len(cm.trials), "steps_s": [t.step_s for t in cm.trials]}
    if args.full or args.analyse:
        from bayesaero.bayes.sample import sample

        out_dir = Path(args.analyse or args.full_dir)
        if not args.analyse:
            load0 = os.getloadavg()
            t = time.perf_counter()
            # As `bayesaero sample` does: the multiple fit of the same free weights starts and
            # scales the chains (its time is part of the wall time).
            fit_doc = _fit_start(camp)
            sample(camp, out_dir, draws=1000, tune=1000, chains=2, sampler="nutpie", cores=2, init=fit_doc,
                   chain_processes=args.chain_processes, adaptation=args.adaptation, target_accept=args.target_accept)
            res["adaptation"], res["target_accept"] = args.adaptation, args.target_accept
            res["campaign_seed"] = args.campaign_seed
            res["full_posterior_wall_s"] = time.perf_counter() - t
            res["chain_processes"] = args.chain_processes
            res["load_average_before"] = list(load0)
            res["load_average_after"] = list(os.getloadavg())
        res.update(analyse(camp, out_dir))
        res["laplace_vs_nuts"] = laplace_vs_nuts(camp, out_dir)
    if args.space_probe:
        from bayesaero.bayes.sample import sample

        sp_dir = Path(args.space_probe)
        sp = simulate(load_plan(builtin_plan_path("space-probe")), seed=0)
        if not (sp_dir / "diagnostics.json").is_file():
            fit_doc = _fit_start(sp)
            t = time.perf_counter()
            sample(sp, sp_dir, draws=1000, tune=1000, chains=2, sampler="nutpie", cores=2, init=fit_doc)
            res["space_probe_wall_s"] = time.perf_counter() - t
        res["space_probe"] = analyse_space_probe(sp, sp_dir)
    old = json.loads(Path(args.out).read_text()) if Path(args.out).is_file() else {}
    old.update(res)
    write_text_atomic(args.out, json.dumps(old, indent=2))
    print(json.dumps({k: v for k, v in res.items() if k != "full_estimates"}, indent=2))


if __name__ == "__main__":
    main()
