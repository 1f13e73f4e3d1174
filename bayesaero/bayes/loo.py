"""Leave-one-trial-out: every trial predicted from the posterior of the other trials, and scored.

For each trial ``k`` of a campaign the posterior of the shared weights is estimated
from the other trials alone (Laplace by default, NUTS as an option: the same model,
:func:`~bayesaero.bayes.model.build_model`, on the campaign without ``k``), and trial
``k``'s signals are predicted from it. A trial whose signals the others cannot predict
disagrees with the rest: a wrong mass-property set or c.g., a damaged round, a
mislabelled trial, a sensor fault the data check did not see, or aerodynamics the
model does not describe.

The held-out trial's initial state
----------------------------------
``x0`` of trial ``k`` is not in the others' posterior: it is a per-trial parameter, and
the others say nothing about how trial ``k`` left the gun. At every posterior draw of
the shared weights, ``x0`` is therefore estimated from trial ``k``'s own samples with
those weights held fixed: the mode of its likelihood times the range-knowledge prior of
``x0`` (:func:`.priors.x0_prior`) and the launch-direction term, the prior terms the
model gives every trial, found by Levenberg-Marquardt on the engine's exact
sensitivities; its Gauss-Newton covariance there is its uncertainty, and one ``x0`` is
drawn from that Gaussian. The engine then integrates the trial at that draw's weights
and initial state, and the measurement noise is added: the predictive distribution of
the trial's signals.

Which samples fix ``x0`` is ``condition_fraction``, the share of the free flight from
its start:

* 1 (default, :data:`CONDITION_FRACTION`): the whole flight, and every sample is
  scored. Nine initial states cannot follow a wrong yaw frequency or damping over the
  several yaw cycles of a trial, so what the others' weights get wrong stays in the
  residuals, and the predictive is as narrow as the data allow. Measured on the
  four-trial test campaign of tests/end_to_end/test_sensitivity_parallel_and_loo.py (0.1 s
  trials): a consistent campaign's trials score within 0.03 nats per sample of each
  other with 90 % coverage 0.90-0.93; a trial flown with Cma0 1.2 % off (8 posterior
  sds) 0.6 nats per sample below the others, coverage 0.72.
* below 1: the first part fixes ``x0`` (as :func:`.priors.x0_prior` reads the first
  samples) and only the rest is scored, a true forecast ("given how the round left
  the gun, where did it go?"). It is more honest about the states and weaker: the
  propagated uncertainty of ``x0`` widens the predictive and varies from trial to trial
  with the yaw amplitude (same campaigns, 0.25: consistent trials spread over 0.25 nats
  per sample, one of them past the limit; 0.5: 0.18).

Noise of the held-out trial: the trial file's ``[noise]`` when given (simulated
campaigns, calibrated sensors); otherwise, at every draw, the mean of the other trials'
noise scales in that draw (the same sensors on every round). Weights of the held-out
trial with the hierarchy: the deviation of its mass-property set where the others
include that set, else a deviation drawn from the pooling scale ``tau`` of the draw
(a new set, partial pooling's prediction), else (no hierarchy among the others) the
shared weights. A trial that alone covers a Mach number or a mass-property set is
predicted by extrapolation: it may be named although nothing is wrong with it (read
``influence``, what leaving it out moves).

Scores, per trial and channel (V, hx, hy, hz) and pooled over the channels
-----------------------------------------------------------------------------
``lpd``
    Held-out log predictive density, summed over the scored samples: per sample the log
    of the predictive density (a mixture of the draws' Gaussians, ``log mean_s N(y |
    f_s, sigma_s^2)``; the pointwise form of Vehtari et al. 2017, stable with a few
    hundred draws), nats.
``lpd_per_sample``, ``noise_lpd_per_sample``, ``excess_per_sample``
    ``lpd`` per scored sample; what a perfect model would score (the noise alone:
    ``-0.5 log(2 pi sigma^2) - 0.5``); their difference (about ``-0.5 e^2/sigma^2`` for a
    model error of rms ``e``, less the cost of the predictive's own width).
``expected_lpd_per_sample``, ``surprise_per_sample``
    The same score of replicate signals drawn from the predictive itself (what the
    prediction expects), and ``lpd`` less it: about 0 when the trial looks like the
    others' prediction of it, whatever the noise and however wide the prediction;
    negative when the trial is further from it than its own spread.
``coverage_90``
    Share of the scored samples inside the central 90 % predictive interval (from the
    predictive CDF of each sample, ``mean_s Phi((y - f_s)/sigma_s)`` between 0.05 and
    0.95: exact for the mixture, no noise draws): about 0.9 when the others predict the
    trial.

The rule (:func:`name_disagreeing`)
-----------------------------------
A trial **disagrees with the rest** when its pooled surprise per sample is more than
:data:`LPD_GAP` nats below the median of the other trials' surprise, or its pooled 90 %
coverage is below :data:`COVERAGE_LIMIT`. The first is relative: a trial that disagrees
also spoils the folds of the others (it is in their training set), and the median of the
others cancels that and any misfit all trials share. The second is absolute: coverage
that low is a misfit of about ``sigma`` on every sample, whatever the others do. When
the disagreeing trial carries much of the information on a weight, the trials that
share that information with it are spoiled too and may be named after it: ``worst``
(the largest gap) is the one to look at first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from ..dynamics import INITIAL_STATE_NAMES
from ..engine import RK4, solve
from ..errors import IntegrationError
from ..problem import LaunchDirection, TrialData, initial_state_estimates
from .draws import noise_scales
from .model import CampaignModel
from .predictive import CHANNELS, draw_indices
from .priors import x0_prior

if TYPE_CHECKING:
    from ..campaign import Campaign, Trial

#: Share of the free flight (from its start) whose samples fix the held-out trial's x0; 1: all of them.
CONDITION_FRACTION = 1.0
#: Central predictive interval whose coverage is scored.
PROB = 0.9
#: A trial disagrees when its pooled surprise per sample is this many nats below the median
#: of the other trials' (0.2 nats: a model error of rms ~0.6 sigma on every sample) ...
LPD_GAP = 0.2
#: ... or its pooled 90 % predictive coverage is below this.
COVERAGE_LIMIT = 0.75
#: Default number of posterior draws that predict the held-out trial.
PREDICTIVE_DRAWS = 200


def campaign_without(campaign: Campaign, trial_id: str) -> Campaign:
    """The campaign without one trial (the others' data, the same vehicle and range)."""
    from ..campaign import Campaign

    others = {t: tr for t, tr in campaign.trials.items() if t != trial_id}
    if len(others) == len(campaign.trials):
        raise KeyError(f"trial {trial_id!r} is not in campaign {campaign.name}")
    return Campaign(campaign.name, campaign.vehicle, others, campaign.atmosphere, campaign.earth_field,
                    path=campaign.path, truth=campaign.truth)


def held_out_values(campaign_model: CampaignModel, post: xr.Dataset, trial: Trial, idx: np.ndarray,
                    rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """Weights of a trial that is not in the model, at draws ``idx`` of chain-flattened ``post``.

    Returns ``(values (len(idx), n_weights), how)``: the shared weights plus, per pooled
    weight, the deviation of the trial's mass-property set when the model has it, else one
    drawn from the draw's pooling scale (module docstring).
    """
    cm = campaign_model
    flat = post.stack(sample=("chain", "draw"))
    vals = flat["aero"].transpose("sample", "parameter").values[idx].copy()
    how = []
    for n in cm.hierarchy:
        j = cm.parameter_names.index(n)
        if trial.model.name in cm.mass_property_names:
            k = cm.mass_property_names.index(trial.model.name)
            vals[:, j] += flat[f"dev_{n}"].transpose("sample", "model").values[idx, k]
            how.append(f"{n}: deviation of set {trial.model.name}")
        else:
            tau = flat[f"tau_{n}"].values[idx]
            vals[:, j] += tau * rng.standard_normal(idx.size)
            how.append(f"{n}: new set {trial.model.name}, deviation drawn from the pooling scale")
    return vals, "; ".join(how) or "shared weights"


def held_out_noise(campaign_model: CampaignModel, post: xr.Dataset, trial: Trial,
                   idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """Radar (m/s) and magnetometer noise sd of the held-out trial at draws ``idx``.

    The trial's own ``[noise]`` when it gives both; else the mean over the model's trials
    in each draw, the magnetometer's in body-axis field units (each trial's divided by its
    sensor gain) and then in the held-out trial's unit: a raw trial reads volts, some
    2e4 times its field noise, so a plain mean over frames is meaningless.
    """
    n = idx.size
    if trial.noise.is_known:
        return (np.full(n, float(trial.noise.radar_m_s)), np.full(n, float(trial.noise.magnetometer)),
                "the trial's [noise]")
    sr, sm = noise_scales(campaign_model, post)
    gains = np.array([td.case.noise_gain for td in campaign_model.trials])
    sr = sr.reshape(-1, sr.shape[-1]).mean(axis=-1)[idx]
    sm = (sm.reshape(-1, sm.shape[-1]) / gains).mean(axis=-1)[idx] * trial.magnetometer_calibration.noise_gain
    if trial.noise.radar_m_s is not None:
        sr = np.full(n, float(trial.noise.radar_m_s))
    if trial.noise.magnetometer is not None:
        sm = np.full(n, float(trial.noise.magnetometer))
    return np.asarray(sr, float), np.asarray(sm, float), "the other trials' noise in each draw"


def condition_x0(window: TrialData, aero, values: np.ndarray, start: np.ndarray, prior, launch: LaunchDirection,
                 sigma_r: float, sigma_m: float, *, max_iter: int = 30) -> tuple[np.ndarray, np.ndarray, bool]:
    """Mode and Gauss-Newton covariance of a trial's x0 given its window samples and fixed weights.

    Minimizes ``0.5 |r|^2`` over the window's weighted residuals (noise ``sigma_r`` m/s,
    ``sigma_m`` in the magnetometer's unit), the x0 prior ``(x0 - mean)/sd`` and the
    launch-direction residuals by Levenberg-Marquardt on the engine's exact output
    sensitivities.

    Returns
    -------
    x0 : ndarray (9,)
        SI, rad.
    cov : ndarray (9, 9)
    converged : bool
        False when ``max_iter`` iterations still lowered the cost (the last iterate is returned).

    Raises
    ------
    IntegrationError
        When the flight cannot be integrated at the start.
    """
    solver = RK4(step_s=window.step_s)
    mean, sd = np.asarray(prior.mean, float), np.asarray(prior.sd, float)
    window = window.with_noise(sigma_r, sigma_m)
    no_weights = np.zeros((len(aero.parameter_names), 0))  # only x0 is estimated here
    x0_index = np.arange(len(INITIAL_STATE_NAMES))

    def system(x):
        sol = solve(window.case, aero, values, x, solver=solver, sensitivities=True)[window.case.id]
        rl, Jl = launch.residual_and_jacobian(x)
        res = np.concatenate([window.weighted_residual(sol), (x - mean) / sd, rl])
        jac = np.concatenate([window.weighted_jacobian(sol, no_weights, x0_index), np.diag(1.0 / sd), Jl])
        return res, jac

    x = np.asarray(start, float).copy()
    res, jac = system(x)
    cost = 0.5 * res @ res
    lam = 1e-3
    converged = False
    for _ in range(max_iter):
        g = jac.T @ res
        H = jac.T @ jac
        d = np.sqrt(np.diag(H)) + 1e-300
        Hs = H / np.outer(d, d)
        step = -np.linalg.solve(Hs + lam * np.eye(x.size), g / d) / d
        try:
            res_new, jac_new = system(x + step)
            cost_new = 0.5 * res_new @ res_new
        except IntegrationError:
            cost_new = math.inf
        if cost_new < cost:
            converged = cost - cost_new <= 1e-9 * max(cost, 1.0)
            x, res, jac, cost = x + step, res_new, jac_new, cost_new
            lam = max(lam / 10.0, 1e-9)
            if converged:
                break
        else:
            lam *= 10.0
            if lam > 1e8:  # no step lowers the cost any more: a minimum to rounding
                converged = True
                break
    H = jac.T @ jac
    d = np.sqrt(np.diag(H))
    cov = np.linalg.pinv(H / np.outer(d, d), hermitian=True) / np.outer(d, d)
    return x, 0.5 * (cov + cov.T), converged


def _logsumexp(a: np.ndarray, axis: int = 0) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    return np.squeeze(m, axis) + np.log(np.sum(np.exp(a - m), axis=axis))


def _channel_score(obs: np.ndarray, pred: np.ndarray, sigma: np.ndarray, prob: float,
                   rng: np.random.Generator, replicates: int = 32) -> dict[str, Any]:
    """Scores of one channel: ``obs`` (n,), ``pred`` (S, n) noise-free predictions, ``sigma`` (S,)."""
    from scipy.special import ndtr

    ok = np.isfinite(obs)
    y, f = obs[ok], pred[:, ok]
    s = sigma[:, None]
    n, n_s = int(ok.sum()), pred.shape[0]
    if n == 0:
        return {"n": 0}

    def pointwise(values):  # log predictive density of each sample (mixture over the draws)
        z = (values[None, :] - f) / s
        return _logsumexp(-0.5 * z**2 - np.log(s), 0) - 0.5 * math.log(2.0 * math.pi) - math.log(n_s)

    lpd = float(pointwise(y).sum())
    # What the prediction expects of itself: the same score of replicate signals drawn from it.
    picks = rng.choice(n_s, size=min(replicates, n_s), replace=False)
    expected = float(np.mean([pointwise(f[r] + sigma[r] * rng.standard_normal(n)).sum() for r in picks]))
    noise = float(np.mean(-np.log(sigma) - 0.5 * math.log(2.0 * math.pi) - 0.5))
    pit = ndtr((y[None, :] - f) / s).mean(axis=0)
    lo, hi = 0.5 - prob / 2.0, 0.5 + prob / 2.0
    sd = np.sqrt(f.var(axis=0) + np.mean(sigma**2))
    return {"n": n, "lpd": lpd, "lpd_per_sample": lpd / n, "noise_lpd_per_sample": noise,
            "excess_per_sample": lpd / n - noise, "expected_lpd_per_sample": expected / n,
            "surprise_per_sample": (lpd - expected) / n,
            "coverage_90": float(np.mean((pit >= lo) & (pit <= hi))),
            "predictive_sd_over_noise": float(np.mean(sd) / np.sqrt(np.mean(sigma**2))),
            "rms_standardized": float(np.sqrt(np.mean(((y - f.mean(axis=0)) / sd) ** 2)))}


def _pooled(channels: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    got = [c for c in channels.values() if c["n"]]
    n = sum(c["n"] for c in got)
    out = {"n": n, "lpd": sum(c["lpd"] for c in got)}
    out["lpd_per_sample"] = out["lpd"] / n
    for k in ("noise_lpd_per_sample", "excess_per_sample", "expected_lpd_per_sample", "surprise_per_sample",
              "coverage_90"):
        out[k] = sum(c[k] * c["n"] for c in got) / n
    return out


def predict_held_out(campaign_model: CampaignModel, post: xr.Dataset, trial: Trial, vehicle, *,
                     draws: int = PREDICTIVE_DRAWS, seed: int = 0, condition_fraction: float = CONDITION_FRACTION,
                     start_x0: Sequence[float] | None = None, prob: float = PROB) -> dict[str, Any]:
    """Predict a trial that is not in ``campaign_model`` from its posterior ``post``, and score it.

    Parameters
    ----------
    campaign_model : CampaignModel
        The model of the other trials.
    post : xarray.Dataset
        Its posterior group (NUTS or Laplace).
    trial : Trial
        The held-out trial.
    vehicle : Vehicle
    draws : int
        Posterior draws that predict it (thinned evenly).
    seed : int
        Seeds the x0 draws (and new-set deviations).
    condition_fraction : float
        Share of the free flight, from its start, whose samples fix x0 (0 < f <= 1); below
        1 only the samples after it are scored.
    start_x0 : sequence of 9, optional
        Where the x0 iteration starts (SI, rad); default the range-knowledge prior mean.
    prob : float
        Central predictive interval scored.

    Returns
    -------
    dict
        ``{"trial", "n_draws", "n_failed_draws", "failures", "n_x0_unconverged", "window_s", "weights", "noise",
        "channels": {V, hx, hy, hz: scores}, "pooled": scores, "x0_window": {state: mean}}``
        (scores: module docstring).
    """
    if not 0.0 < condition_fraction <= 1.0:
        raise ValueError(f"condition_fraction must be in (0, 1], got {condition_fraction!r}")
    cm = campaign_model
    aero = cm.aero
    rng = np.random.default_rng([seed, 0x1001])
    n_chain, n_draw = post.sizes["chain"], post.sizes["draw"]
    per_chain = draw_indices(n_chain, n_draw, draws)
    idx = (np.arange(n_chain)[:, None] * n_draw + per_chain[None, :]).ravel()
    values, how = held_out_values(cm, post, trial, idx, rng)
    sig_r, sig_m, noise_source = held_out_noise(cm, post, trial, idx)
    prior = x0_prior(trial, vehicle, aero)
    launch = LaunchDirection.of_trial(trial)
    start = np.asarray(start_x0 if start_x0 is not None else prior.mean, float)
    td = TrialData.of_trial(trial, vehicle, sigma_radar=float(np.mean(sig_r)), sigma_magnetometer=float(np.mean(sig_m)),
                            x0=start).with_calibrated_step(aero, start, values.mean(axis=0))
    case = td.case
    t_c = case.t0 + condition_fraction * (case.t_end - case.t0)
    in_r, in_m = case.radar_time <= t_c, case.magnetometer_time <= t_c
    # Scored: the samples after the window; with the whole flight as window, all of them.
    score_r, score_m = (~in_r, ~in_m) if condition_fraction < 1.0 else (in_r, in_m)
    window = TrialData(td.trial_id, case.with_times(case.radar_time[in_r], case.magnetometer_time[in_m]),
                       td.radar[in_r], td.magnetometer[in_m], td.sigma_radar, td.sigma_magnetometer, step_s=td.step_s)
    solver = RK4(step_s=td.step_s)
    preds_r, preds_m, sr_ok, sm_ok, x_mode = [], [], [], [], []
    failures: dict[str, int] = {}
    x_start = start
    unconverged = 0
    for s in range(idx.size):
        try:
            x_map, cov, ok = condition_x0(window, aero, values[s], x_start, prior, launch, sig_r[s], sig_m[s])
            unconverged += not ok
            w, V = np.linalg.eigh(cov)
            x = x_map + V @ (np.sqrt(np.clip(w, 0.0, None)) * rng.standard_normal(9))
            sol = solve(case, aero, values[s], x, solver=solver)[case.id]
        except (IntegrationError, np.linalg.LinAlgError) as exc:
            key = f"{type(exc).__name__}: {getattr(exc, 'reason', exc)}"
            failures[key] = failures.get(key, 0) + 1
            continue
        x_start = x_map  # the next draw's weights are close: start there
        x_mode.append(x_map)
        preds_r.append(sol.velocity[score_r])
        preds_m.append(sol.magnetometer[score_m])
        sr_ok.append(sig_r[s])
        sm_ok.append(sig_m[s])
    if not preds_r:
        raise RuntimeError(f"trial {trial.id}: no posterior draw of the others predicts it ({failures})")
    pr, pm_ = np.array(preds_r), np.array(preds_m)
    sr_a, sm_a = np.array(sr_ok), np.array(sm_ok)
    channels = {"V": _channel_score(td.radar[score_r], pr, sr_a, prob, rng)}
    for j, ch in enumerate(CHANNELS[1:]):
        channels[ch] = _channel_score(td.magnetometer[score_m, j], pm_[..., j], sm_a, prob, rng)
    return {"trial": trial.id, "n_draws": int(len(preds_r)), "n_failed_draws": int(idx.size - len(preds_r)),
            "failures": failures, "n_x0_unconverged": int(unconverged), "window_s": [float(case.t0), float(t_c)], "scored_s": [float(t_c if condition_fraction < 1.0 else case.t0), float(case.t_end)],
            "condition_fraction": float(condition_fraction), "weights": how, "noise": noise_source,
            "channels": channels, "pooled": _pooled(channels),
            "x0_window": dict(zip(INITIAL_STATE_NAMES, np.mean(x_mode, axis=0).tolist()))}


def name_disagreeing(scores: Mapping[str, Mapping[str, Any]], *, lpd_gap: float = LPD_GAP,
                     coverage_limit: float = COVERAGE_LIMIT) -> dict[str, Any]:
    """The rule of the module docstring over every trial's :func:`predict_held_out` result.

    Returns
    -------
    dict
        ``{"per_trial": {trial: {"surprise_per_sample", "others_median", "gap", "coverage_90",
        "low_lpd", "low_coverage", "disagrees"}}, "disagreeing": [trials, worst gap first],
        "worst": trial or None, "limits": {...}}``. With one trial nothing can be compared
        (``disagreeing`` empty, ``note`` says so).
    """
    out: dict[str, Any] = {}
    ids = list(scores)
    surprise = {t: scores[t]["pooled"]["surprise_per_sample"] for t in ids}
    for t in ids:
        others = [surprise[o] for o in ids if o != t]
        med = float(np.median(others)) if others else None
        gap = None if med is None else surprise[t] - med
        cov = scores[t]["pooled"]["coverage_90"]
        low_lpd = gap is not None and gap < -lpd_gap
        low_cov = cov < coverage_limit
        out[t] = {"surprise_per_sample": surprise[t], "others_median": med, "gap": gap, "coverage_90": cov,
                  "low_lpd": bool(low_lpd), "low_coverage": bool(low_cov), "disagrees": bool(low_lpd or low_cov)}
    flagged = sorted((t for t in ids if out[t]["disagrees"]), key=lambda t: (out[t]["gap"] or 0.0, t))
    doc = {"per_trial": out, "disagreeing": flagged, "worst": flagged[0] if flagged else None,
           "limits": {"lpd_gap": lpd_gap, "coverage_90": coverage_limit, "prob": PROB},
           "rule": (f"a trial disagrees when its pooled held-out surprise per sample is more than {lpd_gap:g} nats "
                    f"below the median of the other trials', or its pooled {PROB:.0%} predictive coverage is below "
                    f"{coverage_limit:g}")}
    if len(ids) < 2:
        doc["note"] = "one trial: nothing to compare it with"
    return doc


def start_states(init: Mapping[str, Any] | None, trial_id: str) -> np.ndarray | None:
    """The held-out trial's x0 in a start fit's ``estimates.json`` (where the x0 iteration starts), or None."""
    if not init:
        return None
    got = initial_state_estimates(init).get(trial_id) or {}
    if not isinstance(got, Mapping) or any(got.get(n) is None for n in INITIAL_STATE_NAMES):
        return None
    return np.array([float(got[n]) for n in INITIAL_STATE_NAMES])


def fold_task(args: Mapping[str, Any]) -> dict:
    """One task of a leave-one-trial-out study (:func:`bayesaero.parallel.run_many`).

    ``args``: ``campaign``, ``held_out`` (a trial id, or None for the posterior of every
    trial), ``options`` (:func:`build_model` keywords), ``init`` (start fit document),
    ``method`` ("laplace" or "nuts"), ``draws``, ``tune``, ``chains``, ``seed``,
    ``predictive``, ``condition_fraction``, ``cores``.

    The posterior of the other trials, then the held-out trial predicted and scored
    (:func:`predict_held_out`). Inside a Dask worker NUTS samples its chains one after
    the other in the worker's process (a daemonic process may not fork).
    """
    from .estimate import estimate_posterior

    t0 = time.perf_counter()
    campaign, k = args["campaign"], args["held_out"]
    fold = campaign if k is None else campaign_without(campaign, k)
    init = args.get("init")
    cm, tree, est = estimate_posterior(fold, args["method"], init=init, options=args.get("options"), draws=args["draws"],
                                       tune=args["tune"], chains=args["chains"], seed=args["seed"],
                                       cores=args.get("cores"), prior_draws=10)
    post = tree["posterior"].to_dataset()
    doc: dict[str, Any] = {"held_out": k, "trials": list(fold.trials), "method": args["method"],
                           "estimates": {"parameters": est["parameters"], "hierarchy": est.get("hierarchy") or {},
                                         "converged": est.get("converged")}}
    if k is not None:
        doc["prediction"] = predict_held_out(cm, post, campaign.trials[k], campaign.vehicle, draws=args["predictive"],
                                             seed=args["seed"], condition_fraction=args["condition_fraction"],
                                             start_x0=start_states(init, k))
    doc["wall_s"] = time.perf_counter() - t0
    return doc


__all__ = ["CONDITION_FRACTION", "COVERAGE_LIMIT", "LPD_GAP", "PREDICTIVE_DRAWS", "campaign_without", "condition_x0",
           "fold_task", "held_out_noise", "held_out_values", "name_disagreeing", "predict_held_out", "start_states"]
