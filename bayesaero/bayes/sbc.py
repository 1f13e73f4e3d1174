"""The statistics of simulation-based calibration (Talts et al. 2018; Modrák et al. 2023).

What :mod:`bayesaero.calibrate` needs from the Bayesian stack, kept here because ArviZ is
imported only in ``bayes/`` and ``report/`` (docs/ARCHITECTURE.md, rule 3):

- :func:`truth_rank`: the rank of a true value among posterior draws, whether the 50 %
  and 90 % highest-density intervals of the draws hold it, and its randomized PIT;
- :func:`thin_for_ranks`: NUTS draws thinned to about one per effective draw (ranks
  assume independent draws; autocorrelated draws make the rank histogram U-shaped
  although the posterior is right);
- :func:`draw_loglik`, :func:`loglik_at`: the campaign log-likelihood per draw and at the
  truth, the data-dependent quantity of Modrák et al. (2023), which sees a
  misspecification that moves no single parameter;
- :func:`uniformity`: a quantity's PIT values against U(0, 1): the simultaneous ECDF band
  of Säilynoja et al. (2022) (``arviz_stats.ecdf_utils.ecdf_pit``), whether the ECDF leaves
  it, and ArviZ's ``pot_c`` uniformity test p-value;
- :func:`in_central`: whether the central interval of the draws' ranks holds the truth,
  from its PIT (the coverage counted: exact for any number of draws, which the
  highest-density interval of a few hundred draws is not);
- :func:`coverage`: a coverage count with its Clopper-Pearson interval and the binomial
  band of counts a calibrated method gives.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import xarray as xr

from .draws import pointwise_loglik
from .model import CampaignModel
from .summary import hdi

#: Credible levels whose intervals are checked per replicate.
LEVELS = (0.5, 0.9)


def truth_rank(draws: np.ndarray, truth: float, rng: np.random.Generator) -> dict[str, Any]:
    """Rank of ``truth`` among ``draws`` (1-D, independent) and whether the HDIs hold it.

    Returns ``rank`` (number of draws below the truth, 0..L), ``n_draws`` (L), ``pit``
    (``(rank + v) / (L + 1)`` with ``v ~ U(0, 1)``: exactly uniform on (0, 1) when the rank
    is uniform on 0..L, and ties between draw and truth are broken at random),
    ``in_50`` and ``in_90`` (the highest-density intervals of :func:`.summary.hdi`, the
    intervals ``estimates.json`` reports), and the draws' ``mean`` and ``sd``.
    """
    d = np.asarray(draws, float).ravel()
    d = d[np.isfinite(d)]
    L = int(d.size)
    if L < 2 or not math.isfinite(truth):
        raise ValueError(f"a rank needs a finite truth and at least 2 finite draws (got {L})")
    below = int(np.sum(d < truth))
    ties = int(np.sum(d == truth))
    rank = below + (int(rng.integers(0, ties + 1)) if ties else 0)
    out = {"rank": rank, "n_draws": L, "pit": (rank + float(rng.uniform())) / (L + 1), "truth": float(truth),
           "mean": float(d.mean()), "sd": float(d.std(ddof=1))}
    for level in LEVELS:
        lo, hi = hdi(d, level)
        out[f"in_{round(100 * level)}"] = bool(lo <= truth <= hi)
    return out


def thin_for_ranks(posterior: xr.Dataset, variable: str = "aero", *, min_draws: int = 20) -> int:
    """Thinning step for ranks: total draws over the smallest bulk ESS of ``variable``.

    ``posterior`` has dims (chain, draw, ...). Returns a step k >= 1 such that keeping
    every k-th draw of every chain leaves about one draw per effective draw, but never
    fewer than ``min_draws`` draws in all.
    """
    from arviz_stats import ess

    da = posterior[variable]
    total = int(da.sizes["chain"] * da.sizes["draw"])
    if da.sizes["chain"] * da.sizes["draw"] < 4:
        return 1
    values = np.asarray(ess(da.to_dataset(name=variable), method="bulk")[variable].values, float)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size == 0:
        return 1
    k = max(1, int(math.floor(total / max(float(values.min()), 1.0))))
    return max(1, min(k, total // max(1, min_draws)))


def draw_loglik(campaign_model: CampaignModel, posterior: xr.Dataset) -> np.ndarray:
    """Campaign log-likelihood (all trials) of every draw, shape (chain, draw)."""
    return pointwise_loglik(campaign_model, posterior).values.sum(axis=-1)


def loglik_at(campaign_model: CampaignModel, per_trial_values: np.ndarray, x0: np.ndarray,
              sigma: np.ndarray | None = None) -> float:
    """Campaign log-likelihood at one point (the truth), with the model's data and steps.

    ``per_trial_values`` (trial, parameter): every weight per trial, hierarchy deviations
    included; ``x0`` (trial, 9); ``sigma`` (trial, 4) the noise sds (radar m/s, then the
    magnetometer's per axis), default the model's fixed ones.
    """
    cm = campaign_model
    if sigma is None:
        if cm.sigma is None:
            raise ValueError("the model estimates the noise: give the true sigma")
        sigma = cm.sigma
    return float(np.sum(cm.op.loglik(per_trial_values, x0, sigma)))


def coverage(hits: np.ndarray, level: float, *, confidence: float = 0.95) -> dict[str, Any]:
    """Coverage of intervals of credibility ``level`` from 0/1 ``hits``.

    ``rate`` with its Clopper-Pearson ``interval`` at ``confidence``; ``band``: the
    fractions within which a calibrated method's rate falls with probability
    ``confidence`` (binomial(n, level) quantiles); ``inside_band``. Hits pooled over
    several quantities of one replicate are correlated, so a pooled band is narrower
    than the real spread (it errs towards calling a method miscalibrated).
    """
    from scipy import stats

    h = np.asarray(hits, bool).ravel()
    n, k = int(h.size), int(h.sum())
    if n == 0:
        return {"level": level, "n": 0, "hits": 0, "rate": None, "interval": None, "band": None, "inside_band": None}
    a = (1.0 - confidence) / 2.0
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1.0 - a, k + 1, n - k))
    blo, bhi = stats.binom.interval(confidence, n, level)
    return {"level": level, "n": n, "hits": k, "rate": k / n, "interval": [lo, hi],
            "band": [float(blo) / n, float(bhi) / n], "inside_band": bool(blo <= k <= bhi)}


def uniformity(pit: np.ndarray, *, band_prob: float = 0.99, n_simulations: int = 1000,
               seed: int = 0) -> dict[str, Any]:
    """PIT values of one quantity over replicates against U(0, 1).

    Returns the ECDF ``eval_points``, ``ecdf`` and the simultaneous ``band_prob`` band
    ``lower``/``upper`` (``arviz_stats.ecdf_utils.ecdf_pit``: the ECDF of uniform values
    stays inside it everywhere with that probability), ``outside_band`` (it does not),
    and ``p_value`` of ArviZ's ``pot_c`` uniformity test (Tesso et al. 2026).
    """
    from arviz_stats.base import array_stats
    from arviz_stats.ecdf_utils import ecdf_pit

    u = np.asarray(pit, float)
    u = u[np.isfinite(u)]
    if u.size < 2:
        return {"n": int(u.size), "eval_points": [], "ecdf": [], "lower": [], "upper": [], "outside_band": None,
                "p_value": None, "band_prob": band_prob}
    x, f, lo, hi = ecdf_pit(u, band_prob, n_simulations, rng=np.random.default_rng(seed))
    outside = bool(np.any((f < lo - 1e-12) | (f > hi + 1e-12)))
    p = array_stats.uniformity_test(u, method="pot_c")[0]
    return {"n": int(u.size), "eval_points": np.asarray(x).tolist(), "ecdf": np.asarray(f).tolist(),
            "lower": np.asarray(lo).tolist(), "upper": np.asarray(hi).tolist(), "outside_band": outside,
            "p_value": float(np.asarray(p)), "band_prob": band_prob}


def in_central(pit: np.ndarray, level: float) -> np.ndarray:
    """Does the central ``level`` interval of the draws hold the truth? From the PIT values.

    The truth lies inside the interval between the draws' ``(1 - level)/2`` and
    ``(1 + level)/2`` rank quantiles exactly when its PIT does; the PIT is exactly uniform
    for a calibrated method whatever the number of draws, so these hits are exactly
    Bernoulli(``level``). The coverage of the simulation-based calibration is counted with
    them. The highest-density interval of L draws (what ``estimates.json`` reports) is not
    so: being the shortest of the draws' intervals it is too short on average, and holds
    the truth of an exact Gaussian posterior 0.872 of the time at L = 200, 0.887 at 1000,
    0.900 at 4000 (4000 trials each; ``tests/unit/test_calibration_report.py``).
    """
    u = np.asarray(pit, float)
    return (u >= (1.0 - level) / 2.0) & (u <= (1.0 + level) / 2.0)


def summarize_quantity(rows: list[Mapping[str, Any]], *, band_prob: float = 0.99, seed: int = 0) -> dict[str, Any]:
    """One quantity over replicates: ranks, PITs, coverage of the 50 % and 90 % intervals, uniformity.

    ``coverage_50``, ``coverage_90``: of the central intervals of the draws' ranks
    (:func:`in_central`: exact for any number of draws); ``hdi_coverage_50``,
    ``hdi_coverage_90``: of the draws' highest-density intervals, as reported to users, with
    their finite-draw shortfall (:func:`in_central`).
    """
    pit = np.array([r["pit"] for r in rows], float)
    out = {"n": len(rows), "ranks": [int(r["rank"]) for r in rows], "n_draws": [int(r["n_draws"]) for r in rows],
           "pit": pit.tolist()}
    for level in LEVELS:
        key = f"in_{round(100 * level)}"
        out[f"coverage_{round(100 * level)}"] = coverage(in_central(pit, level), level)
        out[f"hdi_coverage_{round(100 * level)}"] = coverage(np.array([r[key] for r in rows], bool), level)
    out["uniformity"] = uniformity(pit, band_prob=band_prob, seed=seed)
    return out


__all__ = ["LEVELS", "coverage", "draw_loglik", "in_central", "loglik_at", "summarize_quantity", "thin_for_ranks", "truth_rank",
           "uniformity"]
