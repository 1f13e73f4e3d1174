"""Posterior summaries: ``estimates.json`` of a campaign model's draws, the sampler's
diagnostics and convergence verdict, CNa, truth coverage, and coefficient bands over Mach.

Functions of a :class:`~.model.CampaignModel` and a posterior (DataTree with the groups of
``posterior.nc``), of NUTS and Laplace alike; the figures of :mod:`bayesaero.report.posterior`
draw what :func:`coefficient_bands` computes here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from ..aero import AeroDescription
from ..dynamics import INITIAL_STATE_NAMES
from .model import CampaignModel

if TYPE_CHECKING:
    from .priors import EnvelopeGrid


def hdi(x: np.ndarray, prob: float = 0.9) -> tuple[float, float]:
    """Shortest interval holding ``prob`` of the samples ``x`` (1-D)."""
    s = np.sort(np.asarray(x, float).ravel())
    n = s.size
    k = max(1, int(math.ceil(prob * n)))
    if k >= n:
        return float(s[0]), float(s[-1])
    widths = s[k - 1:] - s[: n - k + 1]
    i = int(np.argmin(widths))
    return float(s[i]), float(s[i + k - 1])


def _summary(x: np.ndarray) -> dict[str, Any]:
    m, s = float(np.mean(x)), float(np.std(x, ddof=1))
    return {"estimate": m, "mean": m, "sd": s, "hdi_90": list(hdi(x, 0.9))}


def truth_coverage(estimates: Mapping[str, Any], truth: Mapping[str, float]) -> dict[str, bool]:
    """Per sampled weight of an ``estimates.json``: does its ``hdi_90`` hold the known value?

    For simulated campaigns (``campaign.truth.values``); held weights are left out.
    """
    return {n: bool(e["hdi_90"][0] <= truth[n] <= e["hdi_90"][1])
            for n, e in estimates["parameters"].items() if not e.get("fixed")}


def normal_force_slope(aero: AeroDescription, a: np.ndarray, machs: Sequence[float]) -> dict[str, dict[str, Any]]:
    """Posterior of CNa = CD + CLa (per rad, alpha_t = 0) at each Mach number.

    ``a`` (parameter, sample): draws of all weights. CNa is what the two c.g. positions
    determine (eq. 4.3, ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d``); keys ``"M<mach>"``.
    """
    return {f"M{m:g}": {"mach": float(m)} | _summary(aero.normal_force_design(m)[0] @ a) for m in machs}


def estimates(campaign_model: CampaignModel, tree: xr.DataTree, *,
              diagnostics: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``estimates.json`` content in the layout of the least-squares fit.

    Per weight ``estimate`` (= posterior mean), ``mean``, ``sd`` and ``hdi_90``; per
    trial its initial state and mean Mach number; the hierarchy (pooling scale ``tau``,
    per-model ``deviation`` and ``per_model`` value); ``CNa``, the normal-force slope's
    posterior at each launch Mach number of the campaign (rounded to 0.1,
    :func:`normal_force_slope`); the correlation of the sampled weights; the noise. With
    ``diagnostics`` (:func:`diagnostics` plus :func:`convergence`) also ``converged`` and
    ``problems``.
    """
    cm = campaign_model
    post = tree["posterior"].to_dataset()
    a = post["aero"].stack(sample=("chain", "draw")).transpose("parameter", "sample").values
    params = {}
    for j, n in enumerate(cm.parameter_names):
        params[n] = _summary(a[j]) if n in cm.free else {"estimate": cm.fixed[n], "mean": cm.fixed[n], "sd": 0.0,
                                                         "hdi_90": [cm.fixed[n]] * 2, "fixed": True}
    x = post["x0"].stack(sample=("chain", "draw")).transpose("trial", "state", "sample").values
    trials = {}
    for i, t in enumerate(cm.trial_ids):
        td = cm.trials[i]
        v_mean = float(np.mean(x[i, 0]))
        trials[t] = {"mach_mean": v_mean / td.case.constants.a}
        trials[t].update({s: _summary(x[i, j]) for j, s in enumerate(INITIAL_STATE_NAMES)})
    free_idx = cm.free_index
    corr = np.corrcoef(a[free_idx]) if len(free_idx) > 1 else np.ones((1, 1))
    if cm.sigma is None:
        noise = {t: {"radar_m_s": float(post["sigma_radar"].sel(trial=t).mean()),
                     "magnetometer": float(post["sigma_magnetometer"].sel(trial=t).mean())} for t in cm.trial_ids}
    else:
        noise = {t: {"radar_m_s": float(cm.sigma[i, 0]), "magnetometer": float(cm.sigma[i, 1])}
                 for i, t in enumerate(cm.trial_ids)}
    hierarchy = {}
    for n, idx in cm.hierarchy.items():
        j = cm.parameter_names.index(n)
        dev = post[f"dev_{n}"].stack(sample=("chain", "draw")).transpose("model", "sample").values
        hierarchy[n] = {
            "tau": _summary(post[f"tau_{n}"].values.ravel()),
            "deviation": {m: _summary(dev[k]) for k, m in enumerate(cm.mass_property_names)},
            "per_model": {m: _summary(a[j] + dev[k]) for k, m in enumerate(cm.mass_property_names)},
            "trials_per_model": {m: int(sum(1 for i in idx if i == k)) for k, m in enumerate(cm.mass_property_names)},
        }
    machs = sorted({round(tr["mach_mean"], 1) for tr in trials.values()})
    cna = normal_force_slope(cm.aero, a, machs)
    held = {n: {"value": cm.fixed[n], "source": cm.held_sources.get(n, "start value"),
                "reason": "not sampled (outside the sampled set: --parameters, or the default set)"}
            for n in cm.parameter_names if n not in cm.free}
    out = {"strategy": "bayes", "parameters": params, "held": held, "trials": trials, "hierarchy": hierarchy, "CNa": cna,
           "correlation": {"names": list(cm.free), "matrix": np.round(corr, 6).tolist()},
           "noise": noise, "start": cm.start_source, "likelihood": cm.likelihood}
    if diagnostics is not None:
        out["converged"] = bool(diagnostics.get("converged", diagnostics["max_rhat"] <= RHAT_MAX))
        out["problems"] = list(diagnostics.get("problems", []))
    return out


def diagnostics(tree: xr.DataTree, wall_time_s: float, free: list[str] | None = None,
                var_names: Sequence[str] = ("aero", "x0", "sigma_radar", "sigma_magnetometer")) -> dict[str, Any]:
    """R-hat, ESS bulk/tail per sampled quantity, divergences, tree depth, wall time.

    Only the sampled weights ``free`` enter (fixed ones have no variance).
    """
    import arviz as az

    post = tree["posterior"].to_dataset()
    names = [v for v in var_names if v in post]
    sub = post[names]
    if free is not None:
        sub = sub.sel(parameter=list(free))
    sub_tree = xr.DataTree.from_dict({"posterior": sub})
    rhat = az.rhat(sub_tree)
    bulk = az.ess(sub_tree, method="bulk")
    tail = az.ess(sub_tree, method="tail")

    def flat(ds: xr.Dataset, var: str) -> dict[str, float]:
        da = ds[var]
        if da.ndim == 0:
            return {var: float(da)}
        st = da.stack(k=da.dims)
        return {"[".join([var, ",".join(str(c) for c in np.atleast_1d(key))]) + "]": float(v)
                for key, v in zip(st["k"].values, st.values)}

    rh, eb, et = {}, {}, {}
    for v in names:
        rh.update(flat(rhat, v))
        eb.update(flat(bulk, v))
        et.update(flat(tail, v))
    # Fixed weights have zero variance (R-hat nan): leave them out of the extremes.
    finite = lambda d: [x for x in d.values() if np.isfinite(x)]  # noqa: E731
    stats = tree["sample_stats"].to_dataset()
    div = int(stats["diverging"].sum()) if "diverging" in stats else 0
    depth = stats["tree_depth"] if "tree_depth" in stats else stats.get("depth")
    n_samples = int(stats.sizes.get("chain", 1) * stats.sizes.get("draw", 1))
    return {
        "max_rhat": max(finite(rh), default=float("nan")), "min_ess_bulk": min(finite(eb), default=float("nan")),
        "min_ess_tail": min(finite(et), default=float("nan")), "divergences": div,
        "divergence_fraction": div / max(n_samples, 1),
        "tree_depth": {"mean": float(depth.mean()), "max": int(depth.max())} if depth is not None else None,
        "wall_time_s": wall_time_s, "rhat": rh, "ess_bulk": eb, "ess_tail": et,
    }


#: Convergence criteria of a posterior (Vehtari et al. 2021, "Rank-normalization ...").
RHAT_MAX = 1.01
ESS_PER_CHAIN_MIN = 100
DIVERGENCE_FRACTION_MAX = 0.005


def convergence(diag: Mapping[str, Any], chains: int) -> tuple[bool, list[str], list[str]]:
    """Whether a posterior can be used, why not, and what to look at.

    ``problems`` (not converged): R-hat above :data:`RHAT_MAX`, bulk or tail ESS below
    :data:`ESS_PER_CHAIN_MIN` per chain, divergences above :data:`DIVERGENCE_FRACTION_MAX`
    of the draws. ``warnings``: any divergence below that, trees at the maximum depth, a
    curved posterior (``sampler_geometry``, :func:`.draws.whitened_geometry`).
    R-hat needs two chains: a single chain is reported, never called converged.
    """
    problems, warnings_ = [], []
    ess_min = ESS_PER_CHAIN_MIN * chains
    if chains < 2:
        problems.append("one chain: R-hat cannot be assessed (sample at least 2 chains)")
    bad = sorted((v, k) for k, v in diag["rhat"].items() if np.isfinite(v) and v > RHAT_MAX)
    if bad:
        problems.append(f"R-hat above {RHAT_MAX} for {len(bad)} quantit{'y' if len(bad) == 1 else 'ies'} "
                        f"(worst {bad[-1][1]} = {bad[-1][0]:.3f})")
    for kind in ("bulk", "tail"):
        low = sorted((v, k) for k, v in diag[f"ess_{kind}"].items() if np.isfinite(v) and v < ess_min)
        if low:
            problems.append(f"ESS {kind} below {ess_min} ({ESS_PER_CHAIN_MIN} per chain) for {len(low)} "
                            f"quantit{'y' if len(low) == 1 else 'ies'} (lowest {low[0][1]} = {low[0][0]:.0f})")
    if diag["divergence_fraction"] > DIVERGENCE_FRACTION_MAX:
        problems.append(f"{diag['divergences']} divergent transitions ({diag['divergence_fraction']:.2%} of the "
                        f"draws, limit {DIVERGENCE_FRACTION_MAX:.1%}): the sampler could not explore the posterior")
    elif diag["divergences"]:
        warnings_.append(f"{diag['divergences']} divergent transitions ({diag['divergence_fraction']:.2%})")
    depth = diag.get("tree_depth") or {}
    if depth.get("max", 0) >= 10:
        warnings_.append(f"trees reached depth {depth['max']} (the sampler's limit): check the mass matrix")
    geometry = diag.get("sampler_geometry") or {}
    if geometry.get("curved"):
        worst = max((d for d in geometry["directions"] if d.get("curved")), key=lambda d: d["excess_kurtosis"])
        what = ", ".join(list(worst["correlation"])[:4])
        warnings_.append(f"the posterior is curved along a direction of {what} (variance {worst['variance']:.1f} "
                         f"times that of the Gaussian the chains were whitened for, excess kurtosis "
                         f"{worst['excess_kurtosis']:.1f}, ESS {worst['ess_bulk']:.0f}): no mass matrix removes a curved ridge, so NUTS mixes slowly "
                         "along it and more draws, not more tuning, raise its ESS (diagnostics.json, sampler_geometry)")
    return not problems, problems, warnings_


def coefficient_bands(tree: xr.DataTree, aero: AeroDescription, *, mach: Sequence[float] | None = None,
                      alpha_t: float = 0.0, envelope: EnvelopeGrid | None = None,
                      truth: AeroDescription | np.ndarray | None = None, coefficient: str = "Cmq") -> dict[str, Any]:
    """Quantiles of a coefficient over Mach from the posterior (and prior) draws of ``aero``.

    What :func:`bayesaero.report.posterior.plot_cmq_bands` draws (thesis figure 4.12).

    Parameters
    ----------
    tree : DataTree
        ``posterior.nc`` (groups ``posterior`` and optionally ``prior`` with ``aero``).
    aero : AeroDescription
        Gives the design over Mach.
    mach : sequence, optional
        Default: 60 points over the envelope's Mach range or 0.5 ... 3.
    alpha_t : float
        Total angle of attack of the curves, rad.
    envelope : EnvelopeGrid, optional
        Its bounds at the grid points with the smallest alpha_t are returned as
        ``lower``/``upper`` curves over its Mach.
    truth : AeroDescription or vector, optional
    coefficient : str

    Returns
    -------
    dict
        ``coefficient``, ``mach``, ``alpha_t``, quantiles ``q05``, ``q25``, ``q50``,
        ``q75``, ``q95``; ``prior_q05``/``prior_q95`` with a ``prior`` group; ``truth``;
        ``envelope_mach``, ``lower``, ``upper`` with an envelope.
    """
    if mach is None:
        mach = np.linspace(float(np.min(envelope.mach)), float(np.max(envelope.mach)), 60) if envelope is not None \
            else np.linspace(0.5, 3.0, 60)
    mach = np.asarray(mach, float)
    G = aero.design(coefficient, mach, alpha_t)

    def quantiles(group):
        a = tree[group]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter").values
        return np.quantile(a @ G.T, [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)

    q = quantiles("posterior")
    out = {"coefficient": coefficient, "mach": mach, "alpha_t": alpha_t, "q05": q[0], "q25": q[1], "q50": q[2],
           "q75": q[3], "q95": q[4]}
    if "prior" in tree.children:
        qp = quantiles("prior")
        out["prior_q05"], out["prior_q95"] = qp[0], qp[4]
    if isinstance(truth, AeroDescription):
        # The truth on its own terms: a campaign's truth.toml may list fewer terms (or
        # another mach_ref) than the vehicle's tables, so it is evaluated, never laid
        # over the vehicle's parameter vector.
        out["truth"] = truth.design(coefficient, mach, alpha_t) @ truth.vector
    elif truth is not None:
        tv = np.asarray(truth, float)
        if tv.shape != (G.shape[1],):
            raise ValueError(f"truth vector has {tv.size} weights, the description {G.shape[1]}: "
                             "pass the truth as an AeroDescription")
        out["truth"] = G @ tv
    if envelope is not None:
        sel = np.isclose(envelope.alpha_t, np.min(envelope.alpha_t))
        order = np.argsort(envelope.mach[sel])
        out["envelope_mach"] = envelope.mach[sel][order]
        out["lower"] = envelope.lower[sel][order]
        out["upper"] = envelope.upper[sel][order]
    return out


__all__ = ["DIVERGENCE_FRACTION_MAX", "ESS_PER_CHAIN_MIN", "RHAT_MAX", "coefficient_bands", "convergence",
           "diagnostics", "estimates", "hdi", "normal_force_slope", "truth_coverage"]
