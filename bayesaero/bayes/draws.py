"""Per-draw quantities of a campaign posterior: functions of a :class:`~.model.CampaignModel`
and its draws.

``post`` is a posterior group (xarray Dataset with ``aero`` (chain, draw, parameter),
``x0`` (chain, draw, trial, state), ``dev_<p>`` (chain, draw, model) per pooled weight and
the noise scales when estimated), from NUTS (:mod:`.sample`) or Laplace (:mod:`.laplace`)
alike. Every function evaluates the model's own formulas on those draws: the weights per
trial with the hierarchy, the log-likelihood and every prior term, the pooling scales,
draws from the priors, the envelope pressure, and the groups of ``posterior.nc`` that come
from the model rather than from the sampler (``observed_data``, ``constant_data``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from ..dynamics import INITIAL_STATE_NAMES
from ..problem import launch_direction_logp
from .model import CampaignModel, pooling_logp, pooling_scale_draws
from .priors import envelope_pressure


def per_trial_values(campaign_model: CampaignModel, post: xr.Dataset) -> np.ndarray:
    """Weights per draw and trial, shape (chain, draw, trial, parameter), hierarchy deviations included."""
    cm = campaign_model
    v = post["aero"].values
    out = np.repeat(v[:, :, None, :], len(cm.trial_ids), axis=2)
    for n, idx in cm.hierarchy.items():
        j = cm.parameter_names.index(n)
        out[:, :, :, j] += post[f"dev_{n}"].values[:, :, np.array(idx)]
    return out


def noise_scales(campaign_model: CampaignModel, post: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Radar (m/s) and magnetometer noise sd per draw and trial, each (chain, draw, trial).

    The draws' ``sigma_radar`` and ``sigma_magnetometer`` when the noise is estimated,
    else the fixed scales repeated.
    """
    cm = campaign_model
    if cm.sigma is None:
        return post["sigma_radar"].values, post["sigma_magnetometer"].values
    shape = post["x0"].shape[:2] + (len(cm.trial_ids),)
    return np.broadcast_to(cm.sigma[:, 0], shape), np.broadcast_to(cm.sigma[:, 1], shape)


def pointwise_loglik(campaign_model: CampaignModel, post: xr.Dataset) -> xr.DataArray:
    """Log-likelihood of every trial at every draw, dims (chain, draw, trial)."""
    cm = campaign_model
    vals = per_trial_values(cm, post)
    x0 = post["x0"].values
    nc, nd = x0.shape[:2]
    sr, sm = noise_scales(cm, post)
    sig = np.stack([sr, sm, sm, sm], axis=-1)  # one magnetometer sd for the three axes, as in the model
    ll = np.empty((nc, nd, len(cm.trial_ids)))
    for c in range(nc):
        for d in range(nd):
            ll[c, d] = cm.op.loglik(vals[c, d], x0[c, d], sig[c, d])
    return xr.DataArray(ll, dims=("chain", "draw", "trial"), coords={"chain": post.chain, "draw": post.draw,
                                                                  "trial": list(cm.trial_ids)})


def observed_data(campaign_model: CampaignModel) -> xr.Dataset:
    """The ``observed_data`` group: radar (m/s) and magnetometer (the file's unit and frame) per trial."""
    data = {}
    for td in campaign_model.trials:
        t = td.case.id
        data[f"radar_{t}"] = xr.DataArray(td.radar, dims=(f"radar_time_{t}",),
                                          coords={f"radar_time_{t}": td.case.radar_time}, attrs={"units": "m/s"})
        data[f"magnetometer_{t}"] = xr.DataArray(
            td.magnetometer, dims=(f"magnetometer_time_{t}", "axis"),
            coords={f"magnetometer_time_{t}": td.case.magnetometer_time, "axis": ["hx", "hy", "hz"]},
            attrs={"frame": td.case.frame})
    return xr.Dataset(data)


def constant_data(campaign_model: CampaignModel) -> xr.Dataset:
    """The ``constant_data`` group: the whitening's center and scale, and each trial's integration step (s)."""
    cm = campaign_model
    return xr.Dataset({
        "center_aero": (("free_parameter",), cm.center_aero), "scale_aero": (("free_parameter",), cm.scale_aero),
        "center_x0": (("trial", "state"), cm.center_x0), "scale_x0": (("trial", "state"), cm.scale_x0),
        "step_s": (("trial",), np.array([t.step_s for t in cm.trials])),
    }, coords={"free_parameter": list(cm.free), "trial": list(cm.trial_ids), "state": list(INITIAL_STATE_NAMES)})


def prior_group(campaign_model: CampaignModel, n: int, seed: int) -> xr.Dataset:
    """The ``prior`` group: ``n`` draws (one chain) of the weights, initial states and pooling scales from their priors.

    Held weights keep their fixed value; seeded by ``seed``.
    """
    cm = campaign_model
    rng = np.random.default_rng(seed)
    full = np.tile(np.array([cm.fixed.get(p, 0.0) for p in cm.parameter_names]), (n, 1))
    full[:, cm.free_index] = cm.aero_prior.draw(n, rng)
    x0 = np.stack([p.mean + p.sd * rng.standard_normal((n, 9)) for p in cm.x0_priors], axis=1)
    taus = {f"tau_{p}": (("chain", "draw"), pooling_scale_draws(np.zeros((1, n, 0)), cm.tau_scale[p], rng))
            for p in cm.hierarchy}
    return xr.Dataset({
        "aero": (("chain", "draw", "parameter"), full[None]),
        "x0": (("chain", "draw", "trial", "state"), x0[None]),
        **taus,
    }, coords={"chain": [0], "draw": np.arange(n), "parameter": list(cm.parameter_names),
               "trial": list(cm.trial_ids), "state": list(INITIAL_STATE_NAMES)})


def with_pooling_scales(campaign_model: CampaignModel, post: xr.Dataset, seed: int) -> xr.Dataset:
    """``post`` with ``tau_<p>`` (chain, draw) for every pooled weight p.

    The model integrates each pooling scale out; one draw of its exact conditional given
    that draw's deviations (:func:`.model.pooling_scale_draws`) makes the pairs draws of the
    joint posterior. Seeded by ``seed``: the same posterior gives the same taus.
    """
    cm = campaign_model
    rng = np.random.default_rng([seed, 0x7a0])
    add = {f"tau_{n}": (("chain", "draw"), pooling_scale_draws(post[f"dev_{n}"].values @ B, cm.tau_scale[n], rng))
           for n, B in cm.hierarchy_basis.items()}
    return post.assign(add) if add else post


def envelope_pressures(campaign_model: CampaignModel, post: xr.Dataset, *,
                       press_threshold: float = 0.05) -> dict[str, Any]:
    """How hard the posterior presses against each imposed envelope (:func:`.priors.envelope_pressure`).

    Per coefficient the fractions of draws near the lower / upper bound (within one
    softness at some grid point) and outside it, and ``pressed`` when a fraction near a
    bound exceeds ``press_threshold`` for the shared curve or, with the hierarchy, for any
    mass-property set's curve (``per_model``).
    """
    cm = campaign_model
    if not cm.envelopes:
        return {}
    shared = post["aero"].values.reshape(-1, post["aero"].shape[-1])
    per_set = {}
    if cm.hierarchy:
        vals = per_trial_values(cm, post)
        idx = next(iter(cm.hierarchy.values()))
        for k, m in enumerate(cm.mass_property_names):
            i = idx.index(k)  # any trial of that set carries its values
            per_set[m] = vals[:, :, i, :].reshape(-1, vals.shape[-1])
    out = {}
    for e in cm.envelopes:
        p = envelope_pressure(e, shared)
        if per_set:
            p["per_model"] = {m: envelope_pressure(e, d) for m, d in per_set.items()}
        worst = [p] + list(p.get("per_model", {}).values())
        p["pressed"] = bool(max(max(q["near_lower"], q["near_upper"]) for q in worst) > press_threshold)
        out[e.coefficient] = p
    return out


#: A direction of the sampler's ``z`` is called curved when the excess kurtosis of the
#: draws along it exceeds this (0 for a Gaussian) ...
CURVED_EXCESS_KURTOSIS = 1.0
#: ... and this many standard errors of the estimate, ``sqrt(24 / ESS)`` for a Gaussian
#: (0.11 for 2000 independent draws; a short run's 1 would be noise).
CURVED_KURTOSIS_STANDARD_ERRORS = 4.0


def latent_names(campaign_model: CampaignModel) -> list[str]:
    """What each coordinate of the sampled vector is, in the order of ``latent``.

    The free weights, each pooled weight's deviation coordinates (``Cma0 contrast k``),
    then every trial's initial states (``x0[trial,state]``): ``center + L z`` in that order.
    """
    cm = campaign_model
    out = list(cm.free)
    for n, B in cm.hierarchy_basis.items():
        out += [f"{n} contrast {k}" for k in range(B.shape[1])]
    out += [f"x0[{t},{s}]" for t in cm.trial_ids for s in INITIAL_STATE_NAMES]
    return out


def whitened_geometry(z: np.ndarray, L: np.ndarray, names: list[str], *, directions: int = 3,
                      listed: int = 6) -> dict[str, Any]:
    """How far a posterior is from the Gaussian its sampler was whitened for.

    ``z`` (chain, draw, n) are draws of the sampler's coordinates, with ``(weights, x0) =
    center + L z`` and ``L`` from the posterior mode's curvature, so that a Gaussian
    posterior has ``cov(z) = I``. The eigen-decomposition of the draws' ``cov(z)`` says
    where it is not. A linear correlation the whitening missed is an eigenvalue far from
    1 along a Gaussian direction, which the sampler's mass matrix corrects. A curved ridge
    shows as heavy tails (excess kurtosis) along a direction, there with a variance
    several times the mode's; no mass matrix (a linear change of coordinates) removes it,
    and NUTS mixes slowly along it. On issue 12's benchmark
    campaigns the widest such direction involves the yaw-drag weights (CD3, CD4), the
    trials' initial yaw and V0 (docs/BAYES.md, "Campaigns unlike the built-in ones").

    Parameters
    ----------
    z : ndarray (chain, draw, n)
    L : ndarray (n, n)
        The whitening factor (:class:`~.model.Whitening`).
    names : list of str
        The physical quantity of each coordinate (:func:`latent_names`).
    directions : int
        Eigen-directions reported, the widest first.
    listed : int
        Physical quantities listed per direction, the most correlated first.

    Returns
    -------
    dict
        ``variance_range`` (smallest and largest eigenvalue of ``cov(z)``); per direction
        ``variance``, ``excess_kurtosis``, ``skewness``, ``ess_bulk`` of the draws'
        projection on it, and ``correlation``: each physical quantity's correlation with
        that projection (the posterior sds it moves by when the draw moves one posterior
        sd along the direction), the strongest first; ``curved`` when a direction's excess
        kurtosis passes :data:`CURVED_EXCESS_KURTOSIS` and
        :data:`CURVED_KURTOSIS_STANDARD_ERRORS` standard errors.
    """
    from arviz_stats.base import array_stats
    from scipy import stats

    z = np.asarray(z, float)
    nc, nd, n = z.shape
    flat = z.reshape(nc * nd, n)
    flat = flat - flat.mean(0)
    cz = np.atleast_2d(np.cov(flat.T))
    w, V = np.linalg.eigh(cz)
    # Posterior sds of the physical quantities: diag(L cov(z) L^T).
    sd_phys = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", L, cz, L), 1e-300))
    out = []
    for k in np.argsort(w)[::-1][:directions]:
        u = flat @ V[:, k]
        corr = (L @ V[:, k]) * math.sqrt(max(w[k], 0.0)) / sd_phys
        top = np.argsort(-np.abs(corr))[:listed]
        out.append({"variance": float(w[k]), "excess_kurtosis": float(stats.kurtosis(u)),
                    "skewness": float(stats.skew(u)), "ess_bulk": float(array_stats.ess(u.reshape(nc, nd), method="bulk")),
                    "correlation": {names[j]: float(corr[j]) for j in top}})
    for d in out:
        se = math.sqrt(24.0 / d["ess_bulk"]) if d["ess_bulk"] > 0 else math.inf
        d["curved"] = bool(d["excess_kurtosis"] > max(CURVED_EXCESS_KURTOSIS, CURVED_KURTOSIS_STANDARD_ERRORS * se))
    return {"variance_range": [float(w.min()), float(w.max())], "directions": out,
            "curved": any(d["curved"] for d in out),
            "thresholds": {"excess_kurtosis": CURVED_EXCESS_KURTOSIS,
                           "kurtosis_standard_errors": CURVED_KURTOSIS_STANDARD_ERRORS}}


def sampler_geometry(campaign_model: CampaignModel, post: xr.Dataset, **kwargs: Any) -> dict[str, Any]:
    """:func:`whitened_geometry` of a NUTS posterior group (its ``z``) with the model's whitening."""
    cm = campaign_model
    return whitened_geometry(post["z"].values, cm.whitening.L, latent_names(cm), **kwargs)


def _normal_logpdf(x, mu, sd):
    return -0.5 * ((x - mu) / sd) ** 2 - np.log(sd) - 0.5 * math.log(2.0 * math.pi)


def _log_sigmoid(x):
    return -np.logaddexp(0.0, -x)


def log_prior_terms(campaign_model: CampaignModel, post: xr.Dataset) -> xr.Dataset:
    """Log prior density of every prior term at every draw, dims (chain, draw[, ...]).

    The ``log_prior`` group: ``aero`` (Gaussian prior of the free weights), ``x0`` and
    ``launch_direction`` per trial, ``hierarchy_<p>`` (the per-model deviation coordinates,
    their pooling scale integrated out as in the model), ``envelope_<coefficient>`` (the smooth envelope
    constraint, unnormalized like the model's potential), ``sigma_radar`` /
    ``sigma_magnetometer`` per trial when the noise is estimated. Evaluated from the
    physical draws with the model's own formulas.
    """
    cm = campaign_model
    a = post["aero"].values
    dims = ("chain", "draw")
    free_idx = cm.free_index
    pr = cm.aero_prior
    d = a[..., free_idx] - pr.mean
    prec = np.linalg.inv(pr.cov)
    _, logdet = np.linalg.slogdet(pr.cov)
    out = {"aero": (dims, -0.5 * np.einsum("...i,ij,...j->...", d, prec, d)
                    - 0.5 * (logdet + len(free_idx) * math.log(2.0 * math.pi)))}
    x0 = post["x0"].values
    mu = np.array([p.mean for p in cm.x0_priors])
    sd = np.array([p.sd for p in cm.x0_priors])
    out["x0"] = (dims + ("trial",), _normal_logpdf(x0, mu, sd).sum(-1))
    gun = np.asarray(cm.launch_direction)
    out["launch_direction"] = (dims + ("trial",), launch_direction_logp([x0[..., j] for j in range(9)], gun[:, 0], gun[:, 1]))
    for n, B in cm.hierarchy_basis.items():
        c = post[f"dev_{n}"].values @ B
        out[f"hierarchy_{n}"] = (dims, pooling_logp(c, cm.tau_scale[n], B.shape[1]))
    for e in cm.envelopes:
        C = a @ e.design.T
        out[f"envelope_{e.coefficient}"] = (dims, (_log_sigmoid((C - e.lower) / e.softness)
                                                  + _log_sigmoid((e.upper - C) / e.softness)).sum(-1))
    if cm.sigma is None:
        for k, j in (("sigma_radar", 0), ("sigma_magnetometer", 1)):
            scale = 2.0 * cm.nominal_sigma[:, j]
            out[k] = (dims + ("trial",), _normal_logpdf(post[k].values, 0.0, scale) + math.log(2.0))
    return xr.Dataset(out, coords={"chain": post.chain, "draw": post.draw, "trial": list(cm.trial_ids)})


__all__ = ["constant_data", "envelope_pressures", "latent_names", "log_prior_terms", "noise_scales", "observed_data",
           "per_trial_values", "pointwise_loglik", "prior_group", "sampler_geometry", "whitened_geometry",
           "with_pooling_scales"]
