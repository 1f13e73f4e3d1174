"""Fisher information of one trial on the aerodynamic weights, from the engine's sensitivities.

This is the only module of :mod:`bayesaero.design` that calls the identifiability
analysis (its global sensitivity matrix and Fisher information), so that the design uses
exactly the sensitivities of ``bayesaero identifiability`` and nothing else.

Units: the weights are scaled by fixed sizes ``scale_j`` (the analysis's parameter
scales at the current estimate, kept for every posterior draw so that criteria are
comparable across draws): ``theta_j = p_j / scale_j``. A trial's information on
``(theta, x0_scaled)`` is ``F = (W^1/2 J diag(scale))^T (W^1/2 J diag(scale))`` with the
1-sigma noise of every sample (thesis eq. 3.7 with noise weights). Its initial state is a
nuisance of that trial alone, so its information on the shared weights is the Schur
complement ``S = F_ww - F_wx (F_xx + P_x)^+ F_xw`` (profiling x0 out, as the multiple fit
does when it estimates x0 with the weights); ``P_x`` is the launch direction known to
``launch_sd_deg`` (the fit's pseudo-measurement of the line of fire: without it, a
rotation of the whole flight about the Earth field is unobservable by the magnetometer).
Summed over trials, the ``S`` of each trial plus the prior gives the campaign's
information on the weights; its inverse is the Cramer-Rao covariance of a multiple fit.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from ..campaign import Campaign
from ..dynamics import INITIAL_STATE_NAMES, total_angle_of_attack
from ..errors import InputError, Problem
from ..identifiability.analysis import CHANNELS, build_global_sensitivity, parameter_scales
from ..identifiability.sensitivity import fisher_information
from ..problem import LAUNCH_DIRECTION_SD_DEG, LaunchDirection

#: Default sd of the line of fire, deg: the one of the fit and the sampler.
LAUNCH_SD_DEG = LAUNCH_DIRECTION_SD_DEG
_N_X0 = len(INITIAL_STATE_NAMES)


def weight_scales(campaign: Campaign, weights: Sequence[str], values: np.ndarray) -> np.ndarray:
    """The analysis's scale of every weight at ``values`` (its ``|value|``, or a typical size)."""
    return parameter_scales(list(weights), campaign, np.asarray(values, float), {})


def launch_direction_precision(x0: np.ndarray, x0_scale: np.ndarray, sd_deg: float) -> np.ndarray:
    """Precision (9x9, scaled initial state) of the line of fire known to ``sd_deg``.

    The fit's and the sampler's term (:class:`bayesaero.problem.LaunchDirection`), in the
    scaled initial state ``x0 / x0_scale`` of the sensitivities.
    """
    if not sd_deg or not math.isfinite(sd_deg):
        return np.zeros((_N_X0, _N_X0))
    # The precision depends on the direction's derivatives only, not on the gun's angles.
    P = LaunchDirection(0.0, 0.0, math.radians(sd_deg)).precision(np.asarray(x0, float))
    s = np.asarray(x0_scale, float)
    return P * np.outer(s, s)


def schur_information(F: np.ndarray, n_weights: int, x0_precision: np.ndarray | None = None) -> np.ndarray:
    """Information on the first ``n_weights`` parameters with the rest (one trial's x0) profiled out."""
    A = F[:n_weights, :n_weights]
    B = F[:n_weights, n_weights:]
    C = F[n_weights:, n_weights:] + (0.0 if x0_precision is None else x0_precision)
    # Symmetric pseudo-inverse: an initial state the trial does not inform at all (a
    # direction with zero information) has no coupling to the weights either.
    lam, U = np.linalg.eigh(0.5 * (C + C.T))
    keep = lam > lam.max(initial=0.0) * 1e-13
    Cinv = (U[:, keep] / lam[keep]) @ U[:, keep].T
    S = A - B @ Cinv @ B.T
    return 0.5 * (S + S.T)


def trial_information(campaign: Campaign, trial: str, weights: Sequence[str], values: np.ndarray, x0: np.ndarray,
                      scales: np.ndarray, *, noise: Mapping[str, float] | None = None,
                      outputs: Sequence[str] = CHANNELS, launch_sd_deg: float = LAUNCH_SD_DEG,
                      n_path: int = 200) -> dict:
    """Information of one trial on the (scaled) weights, and its flight in (Mach, alpha_t).

    Parameters
    ----------
    campaign : Campaign
        Holds the trial (its time stamps, noise, model, range); a simulated candidate is a
        campaign of one trial.
    trial : str
    weights : names
        The estimated weights (columns).
    values : ndarray
        Every weight of the vehicle description (order ``aero.parameter_names``).
    x0 : ndarray (9,)
        The trial's initial state (SI, rad).
    scales : ndarray
        Fixed scale of each of ``weights``.
    noise : mapping, optional
        ``{"radar_m_s", "magnetometer"}`` where the trial gives none (a fit's estimate).
    outputs : channels
        Among ``radar, hx, hy, hz``.
    launch_sd_deg : float
        sd of the line of fire; 0 for none.
    n_path : int
        Points of the returned (Mach, alpha_t) path.

    Returns
    -------
    dict
        ``information`` (p x p, scaled weights), ``mach`` and ``alpha_t_deg`` along the
        flight (``n_path`` points), ``mach_min``, ``mach_max``, ``alpha_t_max_deg``.
    """
    x0 = np.asarray(x0, float)
    columns = list(weights) + [f"{trial}.{s}" for s in INITIAL_STATE_NAMES]
    x0_scale = np.where(x0 != 0, np.abs(x0), 1.0)
    given = dict(zip(weights, map(float, scales))) | {f"{trial}.{s}": float(v)
                                                     for s, v in zip(INITIAL_STATE_NAMES, x0_scale)}
    g, envelope = build_global_sensitivity(campaign, columns, tuple(outputs), [trial], np.asarray(values, float),
                                           {trial: x0}, given)
    sigma = g.sigma.copy()
    missing = ~np.isfinite(sigma)
    if missing.any():
        radar = g.row_channel == CHANNELS.index("radar")
        fill = {"radar_m_s": radar & missing, "magnetometer": ~radar & missing}
        for key, rows in fill.items():
            if rows.any():
                value = (noise or {}).get(key)
                if value is None or not value > 0:
                    raise InputError(Problem(trial, f"noise {key} unknown: give it in the trial's [noise] or design "
                                                    "from a fit (--fit), whose estimates.json holds it", key="noise"))
                sigma[rows] = float(value)
    F = fisher_information(g.jacobian * g.scale, sigma).matrix
    P = launch_direction_precision(x0, x0_scale, launch_sd_deg)
    S = schur_information(F, len(weights), P)
    sol = _path(campaign, trial, values, x0, n_path)
    return {"information": S, **sol, **envelope.get(trial, {})}


def _path(campaign: Campaign, trial: str, values: np.ndarray, x0: np.ndarray, n: int) -> dict:
    """(Mach, alpha_t) at ``n`` times of the flight (for coverage plots and envelope checks)."""
    from ..engine import FlightCase, solve

    t = campaign.trials[trial]
    case = FlightCase.from_trial(t, campaign.vehicle, x0=x0)
    end = max(case.radar_time.max(initial=case.t0), case.magnetometer_time.max(initial=case.t0))
    times = np.linspace(case.t0, end, n)
    st = solve(case, campaign.vehicle.aero, values, {trial: x0}, state_time={trial: times})[trial].states
    return {"time_s": times, "mach": st[:, 0] / t.atmosphere.speed_of_sound_m_s,
            "alpha_t_deg": np.degrees(total_angle_of_attack(st[:, 1], st[:, 2]))}
