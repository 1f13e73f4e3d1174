#!/usr/bin/env python
"""Does a better linear preconditioner mend a curved posterior? (issue 12)

Usage::

    python benchmarks/bench_geometry.py [--campaign finner20-one-mach] [--work DIR]
                                        [--tune 300] [--draws 300] [--out benchmarks/geometry.json]
                                        [--geometry-only]

Needs the campaign's full posterior, ``--work/<campaign>/posterior/posterior.nc``, and its
fit, as :mod:`bench_campaigns` leaves them.

1. The geometry of that posterior in the sampler's ``z``
   (:func:`bayesaero.bayes.draws.whitened_geometry`). The factor ``L`` is recovered from
   the draws, in which the physical values are linear in ``z``. The residual of that
   regression is recorded. ``--geometry-only`` recomputes this item alone into the
   existing file (seconds), keeping its runs.
2. Two short runs of the same density, with the integration steps of the full run, two
   chains, seed 1, target acceptance 0.9, low-rank adaptation:
   - ``mode``: the default, chains started at the posterior mode and whitened by its
     curvature (:func:`bayesaero.bayes.sample.start_model`);
   - ``draws_covariance``: centred at the full posterior's mean and whitened by its draws'
     covariance, the best linear preconditioner there is.

   For each it records the leapfrog steps, the final step sizes, the bulk ESS of the
   weights and initial states (:func:`bayesaero.bayes.summary.diagnostics`) and the lowest
   of them per leapfrog step, and the run's own ``sampler_geometry`` (its ``cov(z)``
   eigenvalue range among it).

If a mass matrix could mend the posterior, ``draws_covariance`` would have several times
the ESS per step of ``mode``. The file is written atomically. The numbers are measured,
not asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def physical_draws(cm, post) -> np.ndarray:
    """The sampled vector's physical values per draw, (chain * draw, n), in ``latent`` order."""
    n_draws = post.sizes["chain"] * post.sizes["draw"]
    cols = [post["aero"].sel(parameter=list(cm.free)).values.reshape(n_draws, -1)]
    for n, B in cm.hierarchy_basis.items():
        cols.append(post[f"dev_{n}"].values.reshape(n_draws, -1) @ B)
    cols.append(post["x0"].values.reshape(n_draws, -1))
    return np.concatenate(cols, axis=1)


def recovered_factor(z: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, float]:
    """``L`` of ``X = center + L z`` by least squares, and the largest residual over each column's sd."""
    Z1 = np.column_stack([np.ones(len(z)), z])
    coef, *_ = np.linalg.lstsq(Z1, X, rcond=None)
    resid = np.abs(Z1 @ coef - X).max(axis=0) / np.maximum(X.std(axis=0), 1e-300)
    return coef[1:].T, float(resid.max())


def full_geometry(cm, post) -> tuple[dict, np.ndarray, float]:
    """Item 1: the geometry of a posterior sampled by another build of ``cm``'s density.

    Returns the geometry, the physical draws (:func:`physical_draws`) and the regression's
    largest residual. ``L`` comes from the draws, not from ``cm``, whose whitening may differ
    from the one the draws were sampled with.
    """
    from bayesaero.bayes.draws import latent_names, whitened_geometry

    z = post["z"].values
    X = physical_draws(cm, post)
    L, resid = recovered_factor(z.reshape(-1, z.shape[-1]), X)
    return whitened_geometry(z, L, latent_names(cm)), X, resid


def short_run(cm, tune: int, draws: int) -> dict:
    """Two chains of ``cm`` (item 2): what they cost and how well they mix."""
    from bayesaero.bayes.draws import sampler_geometry
    from bayesaero.bayes.sample import _sample_chains
    from bayesaero.bayes.summary import diagnostics

    kwargs = dict(draws=draws, tune=tune, nuts_sampler="nutpie", progressbar=False, compute_convergence_checks=False,
                  nuts={"target_accept": 0.9, "adaptation": "low_rank"})
    t = time.perf_counter()
    tree, _ = _sample_chains(cm.pymc_model, kwargs, 2, 1, 2, processes=True, chain_dir=None, tags={})
    wall = time.perf_counter() - t
    diag = diagnostics(tree, wall, list(cm.free), var_names=("aero", "x0"))
    stats = tree["sample_stats"].to_dataset()
    steps = [int(s) for s in stats["n_steps"].values.sum(axis=1)]
    ess = diag["ess_bulk"]
    lowest = sorted(ess, key=ess.get)[:5]
    return {"wall_s": round(wall, 1), "leapfrog_steps": steps,
            "steps_per_draw": [round(s / draws, 1) for s in steps],
            "step_size": [float(s) for s in stats["step_size"].values[:, -1]],
            "divergences": diag["divergences"], "min_ess_bulk": diag["min_ess_bulk"],
            "lowest": {k: round(ess[k], 1) for k in lowest}, "min_ess_per_step": diag["min_ess_bulk"] / sum(steps),
            "ess_bulk": ess, "geometry": sampler_geometry(cm, tree["posterior"].to_dataset())}


def main(argv=None) -> int:
    import xarray as xr
    from bench_step_cost import _prepared
    from run import machine_info, write_atomic

    from bayesaero.bayes.model import Whitening, build_model
    from bayesaero.bayes.sample import start_model

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--campaign", default="finner20-one-mach")
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "_campaigns")
    ap.add_argument("--tune", type=int, default=300)
    ap.add_argument("--draws", type=int, default=300)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "geometry.json")
    ap.add_argument("--geometry-only", action="store_true", help="item 1 alone, into the existing --out")
    args = ap.parse_args(argv)
    nc_path = args.work / args.campaign / "posterior" / "posterior.nc"
    if not nc_path.is_file():
        raise SystemExit(f"{nc_path}: no posterior; run benchmarks/bench_campaigns.py --only {args.campaign} "
                         f"--work {args.work} first")
    campaign, estimates = _prepared(args.campaign, args.work)
    with xr.open_datatree(nc_path) as tree:
        post = tree["posterior"].to_dataset().load()
        step_da = tree["constant_data"]["step_s"]
        steps = dict(zip(map(str, step_da["trial"].values), map(float, step_da.values)))

    if args.geometry_only:
        cm = build_model(campaign, init=estimates, step_s=steps)  # the order of the sampled vector
        geometry, _, resid = full_geometry(cm, post)
        payload = json.loads(args.out.read_text()) | {
            "full_posterior_geometry": geometry, "factor_regression_max_residual_over_sd": resid,
            "geometry_machine": machine_info()}
        write_atomic(args.out, payload)
        print(f"{args.campaign}: item 1 recomputed into {args.out}")
        return 0
    # Item 2's first arm gives the model, and with it the order of the sampled vector.
    t = time.perf_counter()
    cm_mode, note = start_model(campaign, estimates, "mode", {"step_s": steps})
    mode_build_s = time.perf_counter() - t
    geometry, X, resid = full_geometry(cm_mode, post)

    cov = np.cov(X.T)
    cm_draws = build_model(campaign, init=estimates, step_s=steps,
                           whitening=Whitening(center=X.mean(axis=0), L=np.linalg.cholesky(cov),
                                               source=f"mean and covariance of the draws of {nc_path}"))
    arms = {"mode": short_run(cm_mode, args.tune, args.draws) | {"build_s": round(mode_build_s, 1),
                                                                 "start_note": note},
            "draws_covariance": short_run(cm_draws, args.tune, args.draws)}
    ratio = arms["draws_covariance"]["min_ess_per_step"] / arms["mode"]["min_ess_per_step"]
    payload = {"campaign": args.campaign, "posterior": str(nc_path), "tune": args.tune, "draws": args.draws,
               "full_posterior_geometry": geometry, "factor_regression_max_residual_over_sd": resid,
               "arms": arms, "min_ess_per_step_ratio_draws_covariance_over_mode": ratio,
               "machine": machine_info()}
    write_atomic(args.out, payload)
    print(f"{args.campaign}: cov(z) eigenvalues of the full posterior {geometry['variance_range'][0]:.2f}-"
          f"{geometry['variance_range'][1]:.1f}, curved {geometry['curved']}")
    for name, a in arms.items():
        print(f"  {name}: steps a draw {a['steps_per_draw']}, min ESS {a['min_ess_bulk']:.0f} "
              f"({next(iter(a['lowest']))}), cov(z) {a['geometry']['variance_range'][0]:.2f}-"
              f"{a['geometry']['variance_range'][1]:.1f}")
    print(f"  min ESS per step, draws' covariance over mode: {ratio:.2f}; written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
