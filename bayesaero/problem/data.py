"""One trial's measurements as every estimation sees them: samples, masks and noise.

:class:`TrialData` holds a trial's engine case (constants, Earth field, calibration, the
time stamps of :func:`~bayesaero.engine.flight.free_flight_samples`), the measured radar
speed and magnetometer at those stamps, and the 1-sigma noise of each instrument. The
least-squares fit weights its residuals with that noise (re-estimating it from the
residuals where the trial file gives none), the sampler uses it as the nominal scale of
its noise priors and of the step guard, and both integrate with the fixed step the data
carry once chosen (:meth:`TrialData.with_calibrated_step`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..campaign.faults import MAD_TO_SIGMA
from ..engine import RK4, FlightCase, free_flight_samples
from ..errors import InputError, Problem

#: Fewest samples after free flight that a trial must have in each instrument (fit).
MIN_RADAR_SAMPLES = 5
MIN_MAGNETOMETER_SAMPLES = 20


@dataclass(frozen=True, eq=False)
class TrialData:
    """The measurements of one trial on the engine's time stamps, and their noise.

    Attributes
    ----------
    trial_id : str
    case : FlightCase
        Engine case at the samples of :func:`~bayesaero.engine.flight.free_flight_samples`.
    radar : ndarray (n_r,)
        Measured speed at ``case.radar_time``, m/s.
    magnetometer : ndarray (n_m, 3)
        Measured magnetometer at ``case.magnetometer_time`` in the trial's frame (body
        field unit, or sensor volts for frame "raw"); ``nan`` where a channel is missing.
    sigma_radar : float
        1-sigma radar noise, m/s.
    sigma_magnetometer : float
        1-sigma magnetometer noise per channel, unit of the magnetometer file.
    radar_noise_estimated, magnetometer_noise_estimated : bool
        True when the trial file gives no noise and the value is an estimate.
    source : str
        Where the trial came from (folder or id), for messages.
    step_s : float or None
        Fixed RK4 step of this trial once chosen (:meth:`with_calibrated_step`), s.
    """

    trial_id: str
    case: FlightCase
    radar: np.ndarray
    magnetometer: np.ndarray
    sigma_radar: float
    sigma_magnetometer: float
    radar_noise_estimated: bool = False
    magnetometer_noise_estimated: bool = False
    source: str = ""
    step_s: float | None = None

    @classmethod
    def of_trial(cls, trial: Any, vehicle: Any, *, sigma_radar: float, sigma_magnetometer: float,
                 x0: Any = None) -> "TrialData":
        """The samples of ``trial`` after free flight with the given noise.

        ``radar_noise_estimated``/``magnetometer_noise_estimated`` say whether the trial
        file leaves that noise open (``trial.noise``). ``x0`` (9,) is the case's initial
        state (default the trial's truth, when complete).
        """
        radar, mag = free_flight_samples(trial)
        case = FlightCase.from_trial(trial, vehicle, x0=x0)
        return cls(trial.id, case, np.asarray(trial.radar.velocity_m_s[radar], float),
                   np.asarray(trial.magnetometer.values[mag], float), float(sigma_radar), float(sigma_magnetometer),
                   trial.noise.radar_m_s is None, trial.noise.magnetometer is None, str(trial.path or trial.id))

    @property
    def magnetometer_mask(self) -> np.ndarray:
        """Present channel samples, shape (n_m, 3)."""
        return np.isfinite(self.magnetometer)

    @property
    def n_radar(self) -> int:
        return int(self.radar.size)

    @property
    def n_magnetometer(self) -> int:
        """Number of magnetometer time instants (rows with any channel present)."""
        return int(self.magnetometer.shape[0])

    @property
    def n_rows(self) -> int:
        """Number of residuals of this trial."""
        return self.n_radar + int(self.magnetometer_mask.sum())

    @property
    def noise(self) -> tuple[float, float]:
        """``(sigma_radar, sigma_magnetometer)``."""
        return self.sigma_radar, self.sigma_magnetometer

    def weighted_residual(self, solution: Any) -> np.ndarray:
        """This trial's residuals in sigma units, ``(data - model) / sigma``.

        Rows: the radar samples, then the present magnetometer channel samples (the rows
        of :meth:`weighted_jacobian`). ``solution`` is the engine's solution of this trial.
        """
        r_v = (self.radar - solution.velocity) / self.sigma_radar
        r_m = ((self.magnetometer - solution.magnetometer) / self.sigma_magnetometer)[self.magnetometer_mask]
        return np.concatenate([r_v, r_m])

    def weighted_jacobian(self, solution: Any, A: np.ndarray, x0_index: np.ndarray) -> np.ndarray:
        """Jacobian of this trial's residuals in sigma units, ``(data - model) / sigma``.

        Rows: the radar samples, then the present magnetometer channel samples (the rows
        of the output-error residual). Columns: the aerodynamic parameters mapped by ``A``
        (``d weights / d parameters``, :attr:`ParameterLayout.A`), then the initial states
        ``x0_index`` of this trial. ``solution`` is the engine's solution of this trial
        with forward sensitivities (``d_velocity``, ``d_magnetometer``).
        """
        mask = self.magnetometer_mask
        dv = solution.d_velocity
        dm = solution.d_magnetometer[mask]
        J_v = -np.hstack([dv[:, 9:] @ A, dv[:, x0_index]]) / self.sigma_radar
        J_m = -np.hstack([dm[:, 9:] @ A, dm[:, x0_index]]) / self.sigma_magnetometer
        return np.vstack([J_v, J_m])

    def with_noise(self, sigma_radar: float, sigma_magnetometer: float) -> "TrialData":
        return replace(self, sigma_radar=float(sigma_radar), sigma_magnetometer=float(sigma_magnetometer))

    def with_case(self, case: FlightCase) -> "TrialData":
        return replace(self, case=case)

    def with_calibrated_step(self, aero: Any, x0: np.ndarray, values: np.ndarray, *, step_s: float | None = None,
                             solver: RK4 = RK4()) -> "TrialData":
        """The same data with a fixed integration step: ``step_s``, else the largest step
        whose step-halving error at ``(x0, values)`` is within the solver's guard of this
        trial's noise (:meth:`~bayesaero.engine.solver.RK4.calibrated_step`).

        A step fixed once keeps the likelihood a smooth function of the parameters.
        """
        if step_s is None:
            step_s, _ = solver.calibrated_step(self.case, aero, np.asarray(x0, float), np.asarray(values, float),
                                               self.noise)
        return replace(self, step_s=float(step_s))


def difference_noise(y: np.ndarray, order: int) -> float:
    """Robust 1-sigma of white noise on a smooth signal from its ``order``-th differences.

    The ``k``-th difference of white noise has variance ``C(2k, k) sigma^2`` while a
    smooth signal sampled densely is attenuated by ``(omega dt)^k``; the median absolute
    deviation makes it insensitive to a few spikes. Differences that straddle a missing
    sample are dropped. This is the "high-pass" noise estimate used before any fit; a fit
    then refines it from its residuals.

    Parameters
    ----------
    y : ndarray (n,) or (n, c)
        Samples on a uniform time grid (``nan`` = missing); columns are pooled.
    order : int
        Difference order ``k``.

    Returns
    -------
    float
        Estimated sigma, in the unit of ``y`` (nan when fewer than 10 differences).
    """
    y = np.asarray(y, float)
    y = y.reshape(y.shape[0], -1)
    d = np.diff(y, n=order, axis=0).ravel()
    d = d[np.isfinite(d)]
    if d.size < 10:
        return float("nan")
    mad = float(np.median(np.abs(d - np.median(d))))
    return MAD_TO_SIGMA * mad / math.sqrt(math.comb(2 * order, order))


def _trial_file(trial: Any, name: str) -> str:
    return str(trial.path / name) if getattr(trial, "path", None) else f"trial {trial.id}"


def trial_data(trial: Any, vehicle: Any, *, x0: Any = None) -> TrialData:
    """Measurements of a campaign trial after free flight, with known or estimated noise.

    The noise is the trial file's ``[noise]`` where given, else the high-pass estimate
    :func:`difference_noise` of the series after free flight (radar third, magnetometer
    fourth differences).

    Parameters
    ----------
    trial : Trial
    vehicle : Vehicle
    x0 : array (9,), optional
        Initial state of the case (default the trial's truth, when complete).

    Raises
    ------
    InputError
        When the trial has too few radar or magnetometer samples after free flight, or
        when its noise is neither given nor estimable.
    """
    t0 = trial.launch.free_flight_from_s
    radar, mag = free_flight_samples(trial)
    problems = []
    if int(mag.sum()) < MIN_MAGNETOMETER_SAMPLES:
        problems.append(Problem(
            _trial_file(trial, "magnetometer.csv"),
            f"{int(mag.sum())} magnetometer samples after free flight (t >= {t0:g} s); the fit needs "
            f"at least {MIN_MAGNETOMETER_SAMPLES} to see the attitude (is free_flight_from_s right?)", key="magnetometer"))
    if int(radar.sum()) < MIN_RADAR_SAMPLES:
        problems.append(Problem(
            _trial_file(trial, "radar.csv"),
            f"{int(radar.sum())} radar samples after free flight (t >= {t0:g} s); the fit needs at least "
            f"{MIN_RADAR_SAMPLES} to see the speed and the drag", key="radar"))
    if problems:
        raise InputError(problems)
    rt, rv = trial.radar.time_s, trial.radar.velocity_m_s
    mt, mv = trial.magnetometer.time_s, trial.magnetometer.values
    noise = trial.noise
    # Differences are taken on the full uniform series (gaps stay nan) so that a
    # difference never spans a dropout.
    sr = noise.radar_m_s if noise.radar_m_s is not None else difference_noise(rv[rt >= t0], 3)
    sm = noise.magnetometer if noise.magnetometer is not None else difference_noise(mv[mt >= t0], 4)
    for name, value in (("radar_m_s", sr), ("magnetometer", sm)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(Problem(_trial_file(trial, "trial.toml"),
                                     "noise not given and not estimable from the data (constant or too short series): "
                                     "give it in [noise]", key=f"noise.{name}"))
    return TrialData.of_trial(trial, vehicle, sigma_radar=sr, sigma_magnetometer=sm, x0=x0)


__all__ = ["MIN_MAGNETOMETER_SAMPLES", "MIN_RADAR_SAMPLES", "TrialData", "difference_noise", "trial_data"]
