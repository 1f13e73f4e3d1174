"""Posterior identifiability, the Bayesian counterpart of the collinearity diagnostics:
correlation matrix, contraction per parameter, condition numbers of correlation
sub-matrices per subset size (the analogue of gamma_K), prior-dominated parameters, and
ArviZ's power-scaling prior and likelihood sensitivity (:func:`power_scaling`)."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import xarray as xr


def posterior_correlation(tree: xr.DataTree, names: list[str]) -> np.ndarray:
    """Correlation matrix of the weights ``names`` over all draws."""
    a = tree["posterior"]["aero"].sel(parameter=names).stack(s=("chain", "draw")).transpose("parameter", "s").values
    return np.atleast_2d(np.corrcoef(a))


def contraction(tree: xr.DataTree, names: list[str]) -> dict[str, float]:
    """``1 - var_post / var_prior`` per weight (prior variance from the ``prior`` group)."""
    post = tree["posterior"]["aero"].sel(parameter=names).var(("chain", "draw")).values
    prior = tree["prior"]["aero"].sel(parameter=names).var(("chain", "draw")).values
    return {n: float(1.0 - p / q) for n, p, q in zip(names, post, prior)}


def subset_condition_numbers(corr: np.ndarray, names: list[str], *, max_size: int = 6,
                             max_subsets: int = 20000) -> dict[int, dict]:
    """Best and worst 2-norm condition number of correlation sub-matrices per subset size.

    Returns ``{k: {"best": (cond, names), "worst": (cond, names)}}``; enumeration stops at
    ``max_subsets`` subsets per size.
    """
    out = {}
    for k in range(2, min(max_size, len(names)) + 1):
        best, worst = (np.inf, ()), (0.0, ())
        for i, idx in enumerate(combinations(range(len(names)), k)):
            if i >= max_subsets:
                break
            c = float(np.linalg.cond(corr[np.ix_(idx, idx)]))
            sub = tuple(names[j] for j in idx)
            best = min(best, (c, sub))
            worst = max(worst, (c, sub))
        out[k] = {"best": best, "worst": worst}
    return out


#: Power-scaling sensitivity above which the prior (or likelihood) counts as informative
#: (Kallioinen et al. 2024, the value ArviZ uses).
POWER_SCALING_THRESHOLD = 0.05


def power_scaling(tree: xr.DataTree, names: list[str], *,
                  threshold: float = POWER_SCALING_THRESHOLD) -> dict | None:
    """Power-scaling prior and likelihood sensitivity of the weights ``names`` from one posterior.

    How much each weight's posterior would change if the prior (or the likelihood) were
    raised to a power near 1, estimated by Pareto-smoothed importance sampling from the
    ``log_prior`` and ``log_likelihood`` groups (``arviz_stats.psense``; Kallioinen et al.,
    Stat Comput 34, 57, 2024): no refit. ``diagnosis`` per weight, in ArviZ's words:
    ``"potential prior-data conflict"`` (both above ``threshold``: an informative prior
    that the data pull away from, or that merely narrows them; ``prior_offset_sd`` tells
    which), ``"potential strong prior / weak likelihood"`` (only the prior above: the
    prior decides), else ``"likelihood-dominated"``. ``prior_offset_sd``: (prior mean -
    posterior mean) / prior sd, from the ``prior`` group. None when the tree lacks the
    log groups (a Laplace result).
    """
    if "log_prior" not in tree.children or "log_likelihood" not in tree.children:
        return None
    import warnings

    import arviz_stats as azs

    coords = {"parameter": list(names)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        prior = azs.psense(tree, var_names=["aero"], coords=coords, group="prior")["aero"]
        lik = azs.psense(tree, var_names=["aero"], coords=coords, group="likelihood")["aero"]
    p = {n: float(prior.sel(parameter=n)) for n in names}
    q = {n: float(lik.sel(parameter=n)) for n in names}

    def diagnosis(a: float, b: float) -> str:
        if a >= threshold and b >= threshold:
            return "potential prior-data conflict"
        return "potential strong prior / weak likelihood" if a >= threshold else "likelihood-dominated"

    out = {"prior": p, "likelihood": q, "diagnosis": {n: diagnosis(p[n], q[n]) for n in names},
           "threshold": threshold, "method": "power-scaling sensitivity (Kallioinen et al. 2024, arviz_stats.psense)"}
    if "prior" in tree.children:
        pr = tree["prior"]["aero"].sel(parameter=names)
        post = tree["posterior"]["aero"].sel(parameter=names).mean(("chain", "draw"))
        off = (pr.mean(("chain", "draw")) - post) / pr.std(("chain", "draw"))
        out["prior_offset_sd"] = {n: float(off.sel(parameter=n)) for n in names}
    return out


def identifiability(tree: xr.DataTree, names: list[str], *, threshold: float = 0.1) -> dict:
    """All posterior identifiability measures of the sampled weights ``names``.

    ``prior_dominated`` lists the weights whose contraction is below ``threshold``;
    ``power_scaling`` (:func:`power_scaling`) is present when the tree holds the
    ``log_prior`` and ``log_likelihood`` groups.
    """
    corr = posterior_correlation(tree, names)
    con = contraction(tree, names)
    out = {"names": list(names), "correlation": corr.tolist(), "contraction": con,
           "condition_numbers": {k: {kk: [vv[0], list(vv[1])] for kk, vv in v.items()}
                                 for k, v in subset_condition_numbers(corr, names).items()},
           "prior_dominated": [n for n, c in con.items() if c < threshold]}
    ps = power_scaling(tree, names)
    if ps is not None:
        out["power_scaling"] = ps
    return out
