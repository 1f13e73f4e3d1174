"""What the engine needs to know about one flight, as plain arrays.

:class:`FlightCase` is the bridge between a campaign trial (files, calibration, launch)
and the compiled kernels: constants, Earth field, calibration, the time stamps at which
outputs are wanted, and the first state. It knows nothing of fits or priors, nor of the
coefficient description: the solver takes ``mach_ref`` and the spline starts from the
:class:`~bayesaero.aero.AeroDescription` it is given, so a table with its own ``mach_ref``
is evaluated on it.

:func:`free_flight_samples` is the one selection of the samples an analysis uses (the
cases' time stamps, the fit's and the sampler's data alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..campaign.model import sensor_noise_gain
from ..dynamics import INITIAL_STATE_NAMES, FlightConstants
from ..vehicle import MassProperties, Vehicle


def free_flight_samples(trial: Any) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the samples of a trial that the analyses use.

    Radar samples at or after the start of free flight (``launch.free_flight_from_s``)
    that have a value; magnetometer rows at or after it with any channel present (a
    missing channel of such a row is masked by the likelihood, not dropped).

    Returns
    -------
    radar, magnetometer : ndarray of bool
        Over ``trial.radar.time_s`` and ``trial.magnetometer.time_s``.
    """
    t0 = trial.launch.free_flight_from_s
    rt, rv = trial.radar.time_s, trial.radar.velocity_m_s
    mt, mv = trial.magnetometer.time_s, trial.magnetometer.values
    return (rt >= t0) & np.isfinite(rv), (mt >= t0) & np.isfinite(mv).any(axis=1)


@dataclass(frozen=True)
class FlightCase:
    """One trial, reduced to what the integrator uses.

    Parameters
    ----------
    id : str
        Trial id.
    constants : FlightConstants
        Mass properties, air, fin cant and c.g. offset.
    earth_field : ndarray, shape (3,)
        H_E in Earth axes (N, E, down), any unit.
    t0 : float
        Start of free flight, s from the trigger; the initial state holds here.
    radar_time, magnetometer_time : ndarray
        Time stamps (s, increasing, all >= t0) at which outputs are computed.
    calibration_matrix : ndarray, shape (3, 3)
        ``S . D``: body-axis field to sensor reading (identity for frame "body").
    calibration_offset : ndarray, shape (3,)
    frame : {"body", "raw"}
    x0 : ndarray, shape (9,), optional
        Initial state ``V0, alpha0, beta0, p0, q0, r0, phi0, theta0, psi0`` (SI, rad).
    """

    id: str
    constants: FlightConstants
    earth_field: np.ndarray
    t0: float
    radar_time: np.ndarray
    magnetometer_time: np.ndarray
    calibration_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    calibration_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frame: str = "body"
    x0: np.ndarray | None = None

    @property
    def noise_gain(self) -> float:
        """Factor from a body-axis field noise to the unit of the magnetometer outputs
        (:func:`~bayesaero.campaign.model.sensor_noise_gain`)."""
        return sensor_noise_gain(self.frame, self.calibration_matrix)

    @classmethod
    def from_parts(
        cls, id: str, vehicle: Vehicle, model: MassProperties, *, density_kg_m3: float, speed_of_sound_m_s: float,
        earth_field: Any, t0: float, radar_time: Any, magnetometer_time: Any, cant_deg: float | None = None,
        calibration_matrix: Any = None, calibration_offset: Any = None, frame: str = "body", x0: Any = None,
    ) -> "FlightCase":
        """Build a case from a vehicle, one of its mass-property sets and the range."""
        k = FlightConstants(
            mass=model.mass_kg, Ix=model.Ix, Iy=model.Iy, Iz=model.Iz, d=model.diameter_m,
            rho=density_kg_m3, a=speed_of_sound_m_s,
            delta=math.radians(model.cant_deg if cant_deg is None else cant_deg),
            dx_over_d=vehicle.cg_offset(model),
        )
        return cls(
            id=id, constants=k, earth_field=np.array(earth_field, float), t0=float(t0),
            radar_time=np.array(radar_time, float), magnetometer_time=np.array(magnetometer_time, float),
            calibration_matrix=np.eye(3) if calibration_matrix is None else np.array(calibration_matrix, float),
            calibration_offset=np.zeros(3) if calibration_offset is None else np.array(calibration_offset, float),
            frame=frame, x0=None if x0 is None else np.array(x0, float),
        )

    @classmethod
    def from_trial(cls, trial: Any, vehicle: Vehicle, x0: Any = None) -> "FlightCase":
        """The case of a campaign trial, at the time stamps of :func:`free_flight_samples`."""
        t0 = trial.launch.free_flight_from_s
        radar, mag = free_flight_samples(trial)
        radar_time, mag_time = trial.radar.time_s[radar], trial.magnetometer.time_s[mag]
        cal = trial.magnetometer_calibration
        raw = cal.frame == "raw"
        if x0 is None and trial.truth:
            x0 = [trial.truth[n] for n in INITIAL_STATE_NAMES]
        return cls.from_parts(
            trial.id, vehicle, trial.model,
            density_kg_m3=trial.atmosphere.density_kg_m3, speed_of_sound_m_s=trial.atmosphere.speed_of_sound_m_s,
            earth_field=trial.earth_field, t0=t0, radar_time=radar_time, magnetometer_time=mag_time,
            cant_deg=trial.launch.cant_deg, calibration_matrix=cal.matrix if raw else None,
            calibration_offset=cal.offset if raw else None, frame=cal.frame, x0=x0,
        )

    def with_times(self, radar_time: Any, magnetometer_time: Any) -> "FlightCase":
        from dataclasses import replace

        return replace(self, radar_time=np.asarray(radar_time, float), magnetometer_time=np.asarray(magnetometer_time, float))

    @property
    def t_end(self) -> float:
        ends = [a[-1] for a in (self.radar_time, self.magnetometer_time) if a.size]
        return max(ends) if ends else self.t0
