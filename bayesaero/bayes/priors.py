"""Priors of the Bayesian model: the Cmq envelope on a grid and the range knowledge behind
each trial's initial state.

The aerodynamic prior (defaults, CFD / PRODAS curves) is shared with the fit and the
identifiability analysis and lives in :mod:`bayesaero.problem.priors`; its names are
re-exported here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..aero import AeroDescription
from ..dynamics import INITIAL_STATE_NAMES, magnetometer_body
from ..problem.priors import (CURVE_KEYS, CURVE_MIN_RELATIVE_WIDTH, CURVE_UNCORRELATED_FRACTION, AeroPrior,
                              FlightEnvelope, aero_prior, coefficient_design, curve_prior, default_aero_prior,
                              load_prior_tables, prior_file, transfer_cma_to_reference)
from ..stability import fin_cant_spin
from ..vehicle import Vehicle


# --------------------------------------------------------------------------- envelope
@dataclass(frozen=True)
class EnvelopeGrid:
    """A vehicle's :class:`~bayesaero.vehicle.Envelope` on a grid over the flight envelope.

    ``design @ aero_values`` gives the coefficient on the grid points ``mach``, ``alpha_t``;
    ``lower``/``upper`` are the envelope's bounds there.
    """

    coefficient: str
    mach: np.ndarray
    alpha_t: np.ndarray
    design: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def softness(self) -> float:
        """Width of the smooth edge of the constraint (2 % of the band)."""
        return 0.02 * float(np.min(self.upper - self.lower))


def envelopes(vehicle: Vehicle, env: FlightEnvelope) -> list[EnvelopeGrid]:
    """The vehicle's envelopes (``vehicle.envelopes``) on a 13 x 7 grid over ``env``."""
    m, a = env.grid(13, 7)
    return [EnvelopeGrid(c, m, a, coefficient_design(vehicle.aero, c, m, a), *e.bounds(m))
            for c, e in vehicle.envelopes.items()]


def envelope_pressure(env: EnvelopeGrid, draws: np.ndarray) -> dict[str, float]:
    """How hard posterior draws (n, n_parameters) press against an envelope.

    Returns the fraction of draws with any grid point within one softness of a bound
    (``lower``/``upper``) and the fraction that leave it.
    """
    C = draws @ env.design.T
    s = env.softness
    return {"near_lower": float(np.mean((C < env.lower + s).any(axis=1))),
            "near_upper": float(np.mean((C > env.upper - s).any(axis=1))),
            "outside": float(np.mean(((C < env.lower) | (C > env.upper)).any(axis=1)))}


# --------------------------------------------------------------------------- initial states
@dataclass(frozen=True)
class StatePrior:
    """Independent normal prior on one trial's initial state (``INITIAL_STATE_NAMES``, SI, rad)."""

    mean: np.ndarray
    sd: np.ndarray
    notes: Mapping[str, str]


def _wrap(angle: float) -> float:
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)


def x0_prior(trial, vehicle: Vehicle, aero: AeroDescription, *, window_s: float = 0.01) -> StatePrior:
    """Range knowledge of one trial's initial state.

    - V0: line through the radar samples of the first 20 ms, at t0; sd 3 m/s.
    - alpha0 ~ N(sabot angle, 5 deg), beta0 ~ N(0, 5 deg): the sabot sets the yaw at launch.
    - p0: minus the rate of the radial magnetometer phase ``atan2(hz, hy)`` over the first
      ``window_s`` (body-axis field ``h = R1(phi) h_nr``, so the phase is
      ``atan2(h_nr_z, h_nr_y) - phi``), sd ``max(20 rad/s, 20 %)``; without magnetometer,
      the fin-cant equilibrium spin ``-Cld delta 2V / (Clp d)`` with sd 50 %.
    - q0, r0 ~ N(0, 10 rad/s).
    - phi0 from the phase at t0: ``atan2(h_nr_z, h_nr_y) - atan2(hz, hy)`` with
      ``h_nr = T_BE(0, theta0, psi0) H_E``, sd 10 deg.
    - theta0 ~ N(elevation, 5 deg), psi0 ~ N(azimuth, 5 deg).
    """
    launch = trial.launch
    t0 = launch.free_flight_from_s
    notes = {}
    r = trial.radar_in_flight
    ok = np.isfinite(r.velocity_m_s) & (r.time_s <= t0 + 0.02)
    if ok.sum() >= 2:
        c = np.polyfit(r.time_s[ok] - t0, r.velocity_m_s[ok], 1)
        V0 = float(c[1])
        notes["V0"] = "radar, first 20 ms extrapolated to t0"
    else:
        V0 = trial.nominal_speed_m_s
        notes["V0"] = "nominal Mach (no early radar samples)"
    deg = math.radians
    theta0, psi0 = deg(launch.elevation_deg), deg(launch.azimuth_deg)
    h_nr = np.array(magnetometer_body(0.0, theta0, psi0, trial.earth_field))
    phase_nr = math.atan2(h_nr[2], h_nr[1])
    mag = trial.magnetometer_in_flight
    rows = np.isfinite(mag.values[:, 1:]).all(axis=1) & (mag.time_s <= t0 + window_s)
    p_sd = None
    if rows.sum() >= 3:
        tt = mag.time_s[rows] - t0
        phase = np.unwrap(np.arctan2(mag.values[rows, 2], mag.values[rows, 1]))
        slope, intercept = np.polyfit(tt, phase, 1)
        p0 = float(-slope)
        phi0 = _wrap(phase_nr - intercept)
        p_sd = max(20.0, 0.2 * abs(p0))
        notes["p0"] = "radial magnetometer phase rate"
        notes["phi0"] = "radial magnetometer phase at t0"
    else:
        p0 = fin_cant_spin(aero, trial.model.replace(cant_deg=launch.cant_deg), V0, trial.atmosphere.speed_of_sound_m_s)
        phi0 = 0.0
        p_sd = max(20.0, 0.5 * abs(p0))
        notes["p0"] = "fin-cant equilibrium spin"
        notes["phi0"] = "unknown (no magnetometer): N(0, pi)"
    mean = np.array([V0, deg(launch.alpha0_deg), 0.0, p0, 0.0, 0.0, phi0, theta0, psi0])
    sd = np.array([3.0, deg(5.0), deg(5.0), p_sd, 10.0, 10.0, deg(10.0) if "phase" in notes["phi0"] else math.pi,
                   deg(5.0), deg(5.0)])
    notes.update(alpha0="sabot angle, 5 deg", beta0="0, 5 deg", q0="0, 10 rad/s", r0="0, 10 rad/s",
                 theta0="gun elevation, 5 deg", psi0="azimuth, 5 deg")
    return StatePrior(mean, sd, {n: notes.get(n[:-1] + "0", notes.get(n, "")) for n in INITIAL_STATE_NAMES})


__all__ = ["CURVE_KEYS", "CURVE_MIN_RELATIVE_WIDTH", "CURVE_UNCORRELATED_FRACTION", "AeroPrior", "EnvelopeGrid",
           "FlightEnvelope", "StatePrior", "aero_prior", "coefficient_design", "curve_prior", "default_aero_prior",
           "envelope_pressure", "envelopes", "load_prior_tables", "prior_file", "transfer_cma_to_reference",
           "x0_prior"]
