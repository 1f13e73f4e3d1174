"""Posterior predictive signals: radar velocity and magnetometer of every trial, per draw.

For a subset of posterior draws the engine integrates each trial with that draw's weights
(hierarchy deviations included) and initial state, and adds measurement noise with that
draw's noise scales, so the predictive bands hold what a repeated flight of the same
model would record. The ``posterior_predictive`` group uses the variable names and
dimensions of ``observed_data`` (``radar_<trial>`` over ``radar_time_<trial>``,
``magnetometer_<trial>`` over ``magnetometer_time_<trial>`` and ``axis``), as ArviZ's
predictive checks expect.

:func:`predictive_check` reduces it to numbers: per trial and channel the fraction of
measured samples inside the central 90 % predictive band (about 0.9 when model and noise
are right; much less where the model misses the flight, e.g. a clock offset or
unmodelled aerodynamics) and the band itself for the figures.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from ..engine import RK4, solve
from .draws import noise_scales, per_trial_values
from .model import CampaignModel

CHANNELS = ("V", "hx", "hy", "hz")


def draw_indices(n_chain: int, n_draw: int, n_total: int) -> np.ndarray:
    """Evenly thinned draw indices, ``n_total`` over all chains (at least one per chain)."""
    per_chain = max(1, min(n_draw, int(np.ceil(n_total / max(n_chain, 1)))))
    return np.unique(np.linspace(0, n_draw - 1, per_chain).round().astype(int))


def posterior_predictive(campaign_model: CampaignModel, post: xr.Dataset, *, draws: int = 100,
                         seed: int = 0) -> xr.Dataset:
    """Predicted measurements at ``draws`` posterior draws (thinned evenly over every chain).

    Parameters
    ----------
    campaign_model : CampaignModel
        Built by :func:`~bayesaero.bayes.build_model`; its ``aero`` integrates the trials.
    post : xarray.Dataset
        The posterior group (``aero``, ``x0``, hierarchy deviations, noise scales).
    draws : int
        Number of predictive draws in all.
    seed : int
        Seed of the measurement noise.

    Returns
    -------
    xarray.Dataset
        ``radar_<trial>`` (m/s) and ``magnetometer_<trial>`` (the file's unit and frame),
        dims (chain, draw, time[, axis]).
    """
    cm = campaign_model
    vals = per_trial_values(cm, post)
    x0 = post["x0"].values
    n_chain, n_draw = x0.shape[:2]
    idx = draw_indices(n_chain, n_draw, draws)
    sr, sm = noise_scales(cm, post)
    rng = np.random.default_rng(seed)
    data = {}
    for i, td in enumerate(cm.trials):
        t = td.case.id
        n_r, n_m = td.case.radar_time.size, td.case.magnetometer_time.size
        v = np.empty((n_chain, idx.size, n_r))
        m = np.empty((n_chain, idx.size, n_m, 3))
        solver = RK4(step_s=td.step_s)
        for c in range(n_chain):
            for k, d in enumerate(idx):
                s = solve(td.case, cm.aero, vals[c, d, i], x0[c, d, i], solver=solver)[t]
                v[c, k] = s.velocity + sr[c, d, i] * rng.standard_normal(n_r)
                m[c, k] = s.magnetometer + sm[c, d, i] * rng.standard_normal((n_m, 3))
        data[f"radar_{t}"] = xr.DataArray(v, dims=("chain", "draw", f"radar_time_{t}"),
                                          coords={f"radar_time_{t}": td.case.radar_time}, attrs={"units": "m/s"})
        data[f"magnetometer_{t}"] = xr.DataArray(
            m, dims=("chain", "draw", f"magnetometer_time_{t}", "axis"),
            coords={f"magnetometer_time_{t}": td.case.magnetometer_time, "axis": ["hx", "hy", "hz"]},
            attrs={"frame": td.case.frame})
    return xr.Dataset(data, coords={"chain": post.chain.values, "draw": post.draw.values[idx]})


def predictive_check(predictive: xr.Dataset, observed: xr.Dataset, *, prob: float = 0.9) -> dict[str, Any]:
    """Coverage of the measurements by the central ``prob`` predictive band, per trial and channel.

    Returns ``{"prob", "coverage": {trial: {"V", "hx", "hy", "hz"}}, "bands": {trial:
    {channel: {"time", "lower", "median", "upper", "observed"}}}}``; only measured
    (finite) samples count.
    """
    lo_q, hi_q = 0.5 - prob / 2, 0.5 + prob / 2
    coverage, bands = {}, {}
    trials = [k[len("radar_"):] for k in predictive.data_vars if k.startswith("radar_")]
    for t in trials:
        coverage[t], bands[t] = {}, {}
        series = [("V", predictive[f"radar_{t}"].values, observed[f"radar_{t}"].values, f"radar_time_{t}")]
        pm_ = predictive[f"magnetometer_{t}"].values
        om = observed[f"magnetometer_{t}"].values
        series += [(ch, pm_[..., j], om[:, j], f"magnetometer_time_{t}") for j, ch in enumerate(CHANNELS[1:])]
        for ch, pred, obs, tdim in series:
            flat = pred.reshape(-1, pred.shape[-1])
            lo, med, hi = np.quantile(flat, [lo_q, 0.5, hi_q], axis=0)
            ok = np.isfinite(obs)
            inside = (obs >= lo) & (obs <= hi) & ok
            coverage[t][ch] = float(inside.sum() / max(ok.sum(), 1))
            bands[t][ch] = {"time": predictive[tdim].values, "lower": lo, "median": med, "upper": hi, "observed": obs}
    return {"prob": prob, "coverage": coverage, "bands": bands}


__all__ = ["posterior_predictive", "predictive_check"]
