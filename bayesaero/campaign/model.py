"""What a campaign folder holds, as frozen dataclasses (DATA_FORMAT.md).

Arrays inside are float64 and read-only, so that a loaded campaign cannot be changed by
accident downstream. Missing samples (telemetry dropouts) are ``nan``. Equality compares
arrays element-wise (``nan == nan``) and ignores where a trial or campaign was read from,
so that a written-then-read campaign equals the original.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..aero import AeroDescription
from ..atmosphere import Atmosphere
from ..names import INITIAL_STATE_NAMES
from ..vehicle import MassProperties, Vehicle

#: Magnetometer channels, in column order.
MAGNETOMETER_CHANNELS: tuple[str, ...] = ("hx", "hy", "hz")
#: Earth field components, in order (Earth axes N, E, down).
EARTH_FIELD_COMPONENTS: tuple[str, ...] = ("north", "east", "down")
#: Condition number above which a calibration matrix counts as singular.
MAX_CONDITION_NUMBER = 1e12
FRAMES: tuple[str, ...] = ("body", "raw")


def _frozen_array(value: Any, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """A read-only float64 copy of ``value``; ``None`` in ``shape`` matches any length."""
    arr = np.array(value, dtype=float)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b, equal_nan=True))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    return bool(a == b)


class _ArrayEquality:
    """``==`` over the dataclass fields that take part in comparison, arrays included."""

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _equal(getattr(self, f.name), getattr(other, f.name)) for f in dataclasses.fields(self) if f.compare  # type: ignore[arg-type]
        )


@dataclass(frozen=True, eq=False)
class RadarSeries(_ArrayEquality):
    """Doppler radar velocity samples.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Time from the trigger, s, strictly increasing.
    velocity_m_s : ndarray, shape (n,)
        Speed along the trajectory, m/s; ``nan`` where missing.
    """

    time_s: np.ndarray
    velocity_m_s: np.ndarray

    def __post_init__(self) -> None:
        t = _frozen_array(self.time_s, (None,), "time_s")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "velocity_m_s", _frozen_array(self.velocity_m_s, (len(t),), "velocity_m_s"))

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def valid(self) -> np.ndarray:
        """Mask of the samples that are present, shape (n,)."""
        return np.isfinite(self.velocity_m_s)

    def since(self, t0_s: float) -> "RadarSeries":
        """The samples at or after ``t0_s`` (s)."""
        keep = self.time_s >= t0_s
        return RadarSeries(self.time_s[keep], self.velocity_m_s[keep])


@dataclass(frozen=True, eq=False)
class MagnetometerSeries(_ArrayEquality):
    """3-axis magnetometer samples (columns hx, hy, hz).

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Time from the trigger, s, strictly increasing.
    values : ndarray, shape (n, 3)
        Readings in the unit of the file (body-axis field, or sensor volts for a raw
        frame); ``nan`` where a channel is missing (the other channels of that row stay).
    """

    time_s: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = _frozen_array(self.time_s, (None,), "time_s")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "values", _frozen_array(self.values, (len(t), 3), "values"))

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def valid(self) -> np.ndarray:
        """Mask of the channel samples that are present, shape (n, 3)."""
        return np.isfinite(self.values)

    def since(self, t0_s: float) -> "MagnetometerSeries":
        """The samples at or after ``t0_s`` (s)."""
        keep = self.time_s >= t0_s
        return MagnetometerSeries(self.time_s[keep], self.values[keep])


@dataclass(frozen=True)
class Launch:
    """Nominal launch conditions of one trial (for priors, first guesses and the window).

    Parameters
    ----------
    mach0 : float
        Nominal Mach number at launch.
    alpha0_deg : float
        Sabot (initial) angle of attack, deg.
    cant_deg : float
        Fin cant delta, deg; the reader defaults it to the model's value.
    elevation_deg : float
        Gun elevation (theta of the velocity at launch), deg.
    azimuth_deg : float
        Firing direction from north (psi of the velocity), deg.
    free_flight_from_s : float
        Samples before this time (s from the trigger) are not used.
    """

    mach0: float
    alpha0_deg: float = 0.0
    cant_deg: float = 0.0
    elevation_deg: float = 0.0
    azimuth_deg: float = 0.0
    free_flight_from_s: float = 0.0


def sensor_noise_gain(frame: str, matrix: Any) -> float:
    """Factor from a body-axis field noise to a magnetometer file's unit: 1 in the body
    frame, the largest entry of ``|S D|`` (``matrix``) in the raw one (volts per field unit)."""
    return 1.0 if frame == "body" else float(np.abs(np.asarray(matrix, float)).max())


@dataclass(frozen=True, eq=False)
class MagnetometerCalibration(_ArrayEquality):
    """Sensor model ``Hm = S D H_body + offset`` (MODEL.md, outputs).

    Parameters
    ----------
    frame : {"body", "raw"}
        ``"body"``: the file's columns already are ``H_body`` (the calibration is the
        identity and :meth:`to_body` returns them unchanged); ``"raw"``: sensor volts.
    gain : ndarray, shape (3,)
        Diagonal of S.
    misalignment : ndarray, shape (3, 3)
        D.
    offset : ndarray, shape (3,)
        Sensor offset, in the file's unit.
    """

    frame: Literal["body", "raw"] = "body"
    gain: np.ndarray = field(default_factory=lambda: np.ones(3))
    misalignment: np.ndarray = field(default_factory=lambda: np.eye(3))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        object.__setattr__(self, "gain", _frozen_array(self.gain, (3,), "gain"))
        object.__setattr__(self, "misalignment", _frozen_array(self.misalignment, (3, 3), "misalignment"))
        object.__setattr__(self, "offset", _frozen_array(self.offset, (3,), "offset"))

    @property
    def matrix(self) -> np.ndarray:
        """``S D = diag(gain) @ misalignment``, shape (3, 3)."""
        return np.diag(self.gain) @ self.misalignment

    @property
    def noise_gain(self) -> float:
        """Factor from a body-axis field noise to the file's unit (:func:`sensor_noise_gain`)."""
        return sensor_noise_gain(self.frame, self.matrix)

    @property
    def is_identity(self) -> bool:
        return bool(np.array_equal(self.gain, np.ones(3)) and np.array_equal(self.misalignment, np.eye(3)) and not self.offset.any())

    @property
    def condition_number(self) -> float:
        """2-norm condition number of :attr:`matrix` (inf when singular or not finite)."""
        m = self.matrix
        if not np.all(np.isfinite(m)):
            return float("inf")
        with np.errstate(all="ignore"):
            c = float(np.linalg.cond(m))
        return c if np.isfinite(c) else float("inf")

    @property
    def is_singular(self) -> bool:
        return self.condition_number > MAX_CONDITION_NUMBER

    def to_body(self, values: Any) -> np.ndarray:
        """Body-axis field ``(S D)^-1 (Hm - offset)`` of readings, row-wise, shape (n, 3).

        ``nan`` stays ``nan`` in the channels it reaches (a raw reading mixes channels).
        """
        hm = np.asarray(values, dtype=float)
        if self.frame == "body":
            return hm.copy()
        # Solving instead of inverting keeps the accuracy of a poorly conditioned S D.
        return np.linalg.solve(self.matrix, (hm - self.offset).T).T

    def from_body(self, H: Any) -> np.ndarray:
        """Readings ``S D H + offset`` of a body-axis field, row-wise, shape (n, 3)."""
        h = np.asarray(H, dtype=float)
        if self.frame == "body":
            return h.copy()
        return h @ self.matrix.T + self.offset


@dataclass(frozen=True)
class Noise:
    """Known 1-sigma measurement noise (None: to be estimated).

    Parameters
    ----------
    radar_m_s : float or None
        Radar velocity noise, m/s.
    magnetometer : float or None
        Magnetometer noise per channel, in the unit of the magnetometer file.
    """

    radar_m_s: float | None = None
    magnetometer: float | None = None

    @property
    def is_known(self) -> bool:
        """True when neither value is to be estimated."""
        return self.radar_m_s is not None and self.magnetometer is not None


@dataclass(frozen=True, eq=False)
class Trial(_ArrayEquality):
    """One flight: vehicle model, launch, air, sensors and the measured series.

    Parameters
    ----------
    id : str
        Trial id (its folder name).
    model : MassProperties
        Mass properties of the flown model (a vehicle model with the trial's ``[mass]``
        override applied); ``model.name`` is the vehicle's model id, or the trial id for
        a trial that gives its own ``[mass]`` without a ``model``.
    launch : Launch
    atmosphere : Atmosphere
    earth_field : ndarray, shape (3,)
        Earth magnetic field, Earth axes (N, E, down), unit of the magnetometer.
    magnetometer_calibration : MagnetometerCalibration
    noise : Noise
    radar : RadarSeries
    magnetometer : MagnetometerSeries
        As in the file (see :attr:`magnetometer_body` for calibrated values).
    truth : dict or None
        For simulated trials, the state at ``free_flight_from_s``
        (:data:`~bayesaero.names.INITIAL_STATE_NAMES`, SI units, rad).
    path : Path or None
        Trial folder it was read from (not compared).
    """

    id: str
    model: MassProperties
    launch: Launch
    atmosphere: Atmosphere
    earth_field: np.ndarray
    magnetometer_calibration: MagnetometerCalibration
    noise: Noise
    radar: RadarSeries
    magnetometer: MagnetometerSeries
    truth: Mapping[str, float] | None = None
    path: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "earth_field", _frozen_array(self.earth_field, (3,), "earth_field"))
        if self.truth is not None:
            unknown = set(self.truth) - set(INITIAL_STATE_NAMES)
            if unknown:
                raise ValueError(f"truth keys must be among {INITIAL_STATE_NAMES}, got {sorted(unknown)}")
            object.__setattr__(self, "truth", {k: float(v) for k, v in self.truth.items()})

    @property
    def mach0(self) -> float:
        return self.launch.mach0

    @property
    def free_flight_from_s(self) -> float:
        return self.launch.free_flight_from_s

    @property
    def nominal_speed_m_s(self) -> float:
        """``mach0 * a``, m/s: the nominal launch speed."""
        return self.launch.mach0 * self.atmosphere.speed_of_sound_m_s

    @property
    def magnetometer_body(self) -> MagnetometerSeries:
        """The magnetometer series as body-axis field (calibration applied)."""
        return MagnetometerSeries(self.magnetometer.time_s, self.magnetometer_calibration.to_body(self.magnetometer.values))

    @property
    def radar_in_flight(self) -> RadarSeries:
        """Radar samples at or after ``free_flight_from_s``."""
        return self.radar.since(self.launch.free_flight_from_s)

    @property
    def magnetometer_in_flight(self) -> MagnetometerSeries:
        """Body-axis magnetometer samples at or after ``free_flight_from_s``."""
        return self.magnetometer_body.since(self.launch.free_flight_from_s)

    @property
    def truth_x0(self) -> np.ndarray | None:
        """True initial state in the order of ``INITIAL_STATE_NAMES``, or None unless complete."""
        if self.truth is None or set(self.truth) != set(INITIAL_STATE_NAMES):
            return None
        return np.array([self.truth[n] for n in INITIAL_STATE_NAMES])


@dataclass(frozen=True, eq=False)
class Campaign(_ArrayEquality):
    """A test campaign: one vehicle, its trials, and the range's defaults.

    Parameters
    ----------
    name : str
    vehicle : Vehicle
    trials : dict of Trial
        By trial id, sorted by id (a sequence of trials is accepted and keyed by id).
    atmosphere : Atmosphere or None
        Campaign default (each trial carries its own, possibly overridden, value).
    earth_field : ndarray, shape (3,) or None
        Campaign default Earth field (N, E, down).
    path : Path or None
        Campaign folder it was read from (not compared).
    truth : AeroDescription or None
        Coefficient truth of a simulated campaign (``truth.toml``).
    problems : tuple of Problem
        Notes that did not prevent loading (none at present).
    """

    name: str
    vehicle: Vehicle
    trials: Mapping[str, Trial]
    atmosphere: Atmosphere | None = None
    earth_field: np.ndarray | None = None
    path: Path | None = field(default=None, compare=False)
    truth: AeroDescription | None = None
    problems: tuple = ()

    def __post_init__(self) -> None:
        trials = self.trials
        if not isinstance(trials, Mapping):
            trials = {t.id: t for t in trials}
        for key, trial in trials.items():
            if key != trial.id:
                raise ValueError(f"trial {trial.id!r} is filed under the key {key!r}; the key must be the trial id")
        object.__setattr__(self, "trials", {k: trials[k] for k in sorted(trials)})
        if self.earth_field is not None:
            object.__setattr__(self, "earth_field", _frozen_array(self.earth_field, (3,), "earth_field"))
        object.__setattr__(self, "problems", tuple(self.problems))

    @property
    def trial_ids(self) -> tuple[str, ...]:
        return tuple(self.trials)

    def __len__(self) -> int:
        return len(self.trials)
