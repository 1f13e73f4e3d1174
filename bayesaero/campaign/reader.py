"""Read and check a campaign folder (DATA_FORMAT.md).

:func:`validate_campaign` checks everything and returns every problem it finds, so that a
range engineer fixes a hand-built campaign in one pass; :func:`load_campaign` runs the
same checks and raises them together, or returns the :class:`Campaign`. Bad data never
gives a traceback: each problem names the file, the line (when there is one), the key or
column, and the rule.

Beyond the syntax, a few physical plausibility checks catch unit slips that would
otherwise make a fit fail far from their cause: magnetometer magnitude against the Earth
field, first radar speed against ``mach0`` times the speed of sound, and mass properties,
atmosphere and Mach number against wide limits.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..aero import AeroDescription
from ..atmosphere import Atmosphere, parse_atmosphere
from ..names import INITIAL_STATE_NAMES
from ..errors import InputError, Problem, ProblemCollector
from ..tomlfile import TomlDocument, get_number
from ..vehicle import MassProperties, Vehicle, load_vehicle, parse_mass_properties, resolve_vehicle_path, vehicle_not_found
from .csvfile import Table, read_series
from .model import (
    EARTH_FIELD_COMPONENTS,
    FRAMES,
    MAGNETOMETER_CHANNELS,
    MAX_CONDITION_NUMBER,
    Campaign,
    Launch,
    MagnetometerCalibration,
    MagnetometerSeries,
    Noise,
    RadarSeries,
    Trial,
)

CAMPAIGN_FILE = "campaign.toml"
TRUTH_FILE = "truth.toml"
TRIALS_DIR = "trials"
TRIAL_FILE = "trial.toml"
RADAR_FILE = "radar.csv"
MAGNETOMETER_FILE = "magnetometer.csv"
RADAR_COLUMN = "velocity_m_s"

CAMPAIGN_KEYS = ("name", "vehicle", "atmosphere", "earth_field")
# A trial may override the campaign's atmosphere (DATA_FORMAT.md) and, for symmetry,
# its Earth field (a campaign spread over two ranges).
TRIAL_KEYS = ("id", "model", "mass", "launch", "magnetometer", "noise", "truth", "atmosphere", "earth_field")
MAGNETOMETER_KEYS = ("frame", "gain", "misalignment", "offset")
NOISE_KEYS = ("radar_m_s", "magnetometer")

#: ``key: (low, high, hint)`` plausibility limits of ``[launch]``.
LAUNCH_LIMITS: dict[str, tuple[float, float, str]] = {
    "mach0": (1e-3, 20.0, " (a speed in m/s instead of a Mach number?)"),
    "alpha0_deg": (-90.0, 90.0, " deg"),
    "cant_deg": (-45.0, 45.0, " deg"),
    "elevation_deg": (-90.0, 90.0, " deg"),
    "azimuth_deg": (-360.0, 360.0, " deg"),
}
LAUNCH_KEYS = (*LAUNCH_LIMITS, "free_flight_from_s")
#: Allowed ratio of the measured magnetometer magnitude to ``|earth_field|`` (the
#: magnitude is invariant under rotation, so only noise and calibration error move it).
FIELD_RATIO = (1 / 3, 3.0)
#: Allowed ratio of the first free-flight radar speed to ``mach0 * a`` (``mach0`` is
#: nominal; a factor 3.3 or 3.6 is a speed in ft/s or km/h).
SPEED_RATIO = (0.5, 2.0)


# ---------------------------------------------------------------------------- API
def validate_campaign(path: str | os.PathLike) -> list[Problem]:
    """Every problem of a campaign folder (an empty list when it is valid).

    Parameters
    ----------
    path : path-like
        The campaign folder (the one holding ``campaign.toml``).

    Returns
    -------
    list of Problem
        Each with file, line (when known), key or column, and rule. Never raises for bad
        data.
    """
    return _read(Path(path))[1]


def load_campaign(path: str | os.PathLike) -> Campaign:
    """Read a campaign folder.

    Parameters
    ----------
    path : path-like
        The campaign folder.

    Returns
    -------
    Campaign

    Raises
    ------
    InputError
        With every problem :func:`validate_campaign` finds.
    """
    campaign, problems = _read(Path(path))
    if problems or campaign is None:
        raise InputError(problems or [Problem(str(path), "campaign could not be read")])
    return campaign


# ---------------------------------------------------------------------------- TOML helpers
def _open(path: Path, problems: ProblemCollector) -> TomlDocument | None:
    try:
        return TomlDocument(path)
    except InputError as exc:
        problems.extend(exc.problems)
        return None


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _check_keys(doc: TomlDocument, table: Mapping[str, Any], prefix: str, allowed: Collection[str], problems: ProblemCollector) -> None:
    """A key outside ``allowed`` is a problem: a typo must not be ignored silently."""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            full = _join(prefix, key)
            problems.add(doc.path, f"unknown key; {hint}known: {', '.join(allowed)}", doc.line_of(full), full)


def _table(doc: TomlDocument, data: Mapping[str, Any], key: str, problems: ProblemCollector, *, required: bool = False) -> Mapping[str, Any] | None:
    """Sub-table ``key`` of ``data``; None (with a problem if required or not a table)."""
    if key not in data:
        if required:
            problems.add(doc.path, f"required table [{key}] is missing", None, key)
        return None
    if not isinstance(data[key], Mapping):
        problems.add(doc.path, "must be a table", doc.line_of(key), key)
        return None
    return data[key]


def _string(doc: TomlDocument, data: Mapping[str, Any], key: str, problems: ProblemCollector, *, required: bool = False) -> str | None:
    if key not in data:
        if required:
            problems.add(doc.path, "required key is missing", None, key)
        return None
    value = data[key]
    if not isinstance(value, str) or not value.strip():
        problems.add(doc.path, f"must be a non-empty string, got {value!r}", doc.line_of(key), key)
        return None
    return value


def _finite(value: Any) -> float | None:
    """``float(value)`` for a finite TOML number (not a boolean), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        f = float(value)
    except OverflowError:  # TOML integers are unbounded
        return None
    return f if math.isfinite(f) else None


def _array(
    doc: TomlDocument, table: Mapping[str, Any], key: str, prefix: str, shape: tuple[int, ...], default: np.ndarray, problems: ProblemCollector
) -> np.ndarray | None:
    """A nested TOML list of finite numbers of the given shape, or ``default`` when absent."""
    if key not in table:
        return default

    def convert(x: Any, dims: tuple[int, ...]) -> Any:
        if not dims:
            return _finite(x)
        if not isinstance(x, list) or len(x) != dims[0]:
            return None
        items = [convert(e, dims[1:]) for e in x]
        return None if any(i is None for i in items) else items

    values = convert(table[key], shape)
    if values is None:
        full = _join(prefix, key)
        what = f"{shape[0]} finite numbers" if len(shape) == 1 else "a 3x3 array of finite numbers, e.g. [[1,0,0],[0,1,0],[0,0,1]]"
        problems.add(doc.path, f"must be {what}, got {_short(table[key])}", doc.line_of(full), full)
        return None
    return np.array(values, dtype=float)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _earth_field(doc: TomlDocument, table: Any, prefix: str, problems: ProblemCollector, defaults: Any = None) -> np.ndarray | None:
    """``[earth_field]`` as (north, east, down); None after recording a problem.

    ``defaults`` is not used: a trial's override gives all three components (it takes it
    to share the signature of :func:`~bayesaero.atmosphere.parse_atmosphere`).
    """
    if not isinstance(table, Mapping):
        problems.add(doc.path, "must be a table with north, east and down", doc.line_of(prefix), prefix)
        return None
    n_before = len(problems.problems)
    _check_keys(doc, table, prefix, EARTH_FIELD_COMPONENTS, problems)
    values = [get_number(doc, table, k, prefix, problems) for k in EARTH_FIELD_COMPONENTS]
    if len(problems.problems) > n_before:
        return None
    field = np.array(values, dtype=float)
    if not field.any():
        problems.add(doc.path, "Earth field must not be zero (north = east = down = 0)", doc.line_of(prefix), prefix)
        return None
    return field


# ---------------------------------------------------------------------------- campaign
@dataclass(frozen=True)
class _Defaults:
    """What campaign.toml gives every trial; ``*_broken``: its problem is already reported."""

    vehicle: Vehicle | None
    atmosphere: Atmosphere | None
    atmosphere_broken: bool
    earth_field: np.ndarray | None
    earth_field_broken: bool


def _read(folder: Path) -> tuple[Campaign | None, list[Problem]]:
    problems = ProblemCollector()
    if not folder.is_dir():
        problems.add(folder, "campaign folder not found" if not folder.exists() else "must be a folder holding campaign.toml")
        return None, problems.problems
    doc = _open(folder / CAMPAIGN_FILE, problems)
    name, vehicle, atmosphere, earth_field = folder.name, None, None, None
    atmosphere_broken = earth_field_broken = doc is None
    if doc is not None:
        data = doc.data
        _check_keys(doc, data, "", CAMPAIGN_KEYS, problems)
        name = _string(doc, data, "name", problems) or folder.name
        vehicle = _vehicle(doc, folder, problems)
        if "atmosphere" in data:
            atmosphere = parse_atmosphere(doc, data["atmosphere"], "atmosphere", problems)
            atmosphere_broken = atmosphere is None
        if "earth_field" not in data:
            problems.add(doc.path, "required table [earth_field] (north, east, down) is missing", None, "earth_field")
        else:
            earth_field = _earth_field(doc, data["earth_field"], "earth_field", problems)
        earth_field_broken = earth_field is None
    truth = _truth(folder / TRUTH_FILE, vehicle, problems) if (folder / TRUTH_FILE).exists() else None
    defaults = _Defaults(vehicle, atmosphere, atmosphere_broken, earth_field, earth_field_broken)
    trials = {tid: _trial(folder / TRIALS_DIR / tid, tid, defaults, problems) for tid in _trial_ids(folder, problems)}
    if problems or vehicle is None:
        return None, problems.problems
    trials = _one_name_per_mass_property_set(trials, vehicle)
    return (
        Campaign(
            name=name, vehicle=vehicle, trials=trials, atmosphere=atmosphere, earth_field=earth_field, path=folder, truth=truth,  # type: ignore[arg-type]
        ),
        [],
    )


def _one_name_per_mass_property_set(trials: dict[str, Trial], vehicle: Vehicle) -> dict[str, Trial]:
    """Trials that give a ``[mass]`` table and no ``model`` name, renamed by their values.

    Such a trial's set is named after the trial, so two trials of one physical model would
    count as two models (the hierarchy gives each its own Cma0/Cmq0 deviation, one trial
    each). Identical mass properties are one model: the vehicle's model with those values
    when there is one, else the first trial that gives them.
    """
    from dataclasses import replace

    def key(m: MassProperties) -> tuple:
        return tuple((f, getattr(m, f)) for f in m.__dataclass_fields__ if f != "name")

    known = {key(m): name for name, m in vehicle.models.items()}
    out = {}
    for tid, t in trials.items():
        if t.model.name == tid and tid not in vehicle.models:  # a [mass] of its own, no model name
            name = known.setdefault(key(t.model), tid)
            if name != t.model.name:
                t = replace(t, model=replace(t.model, name=name))
        out[tid] = t
    return out


def _vehicle(doc: TomlDocument, folder: Path, problems: ProblemCollector) -> Vehicle | None:
    name = _string(doc, doc.data, "vehicle", problems, required=True)
    if name is None:
        return None
    if resolve_vehicle_path(name, relative_to=folder) is None:
        problems.add(
            doc.path,
            vehicle_not_found(name, folder, beside="campaign.toml"),
            doc.line_of("vehicle"),
            "vehicle",
        )
        return None
    try:
        return load_vehicle(name, relative_to=folder)
    except InputError as exc:
        problems.extend(exc.problems)
        return None


def _trial_ids(folder: Path, problems: ProblemCollector) -> list[str]:
    trials = folder / TRIALS_DIR
    if not trials.is_dir():
        problems.add(trials, "folder is missing (one sub-folder per trial: trials/<trial-id>/trial.toml)")
        return []
    # Hidden entries are editor and OS droppings (.DS_Store, .ipynb_checkpoints).
    ids = sorted(p.name for p in trials.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not ids:
        problems.add(trials, "no trials: add trials/<trial-id>/trial.toml, radar.csv and magnetometer.csv")
    return ids


def _truth(path: Path, vehicle: Vehicle | None, problems: ProblemCollector) -> AeroDescription | None:
    """``truth.toml``: coefficient truth, in the vehicle's terms."""
    doc = _open(path, problems)
    if doc is None:
        return None
    n_before = len(problems.problems)
    _check_keys(doc, doc.data, "", ("coefficients",), problems)
    if "coefficients" not in doc.data:
        problems.add(doc.path, "required coefficient tables [coefficients.<C>] are missing", None, "coefficients")
        return None
    truth, found = AeroDescription.from_toml(doc.data["coefficients"], str(doc.path), doc.line_of)
    problems.extend(found)
    if vehicle is not None:
        known = set(vehicle.aero.parameter_names)
        for c, table in truth.tables.items():
            for p in table.parameter_names:
                if p not in known:
                    key = f"coefficients.{c}.{p}"
                    problems.add(doc.path, f"parameter not in the vehicle description {vehicle.name!r}", doc.line_of(key), key)
            own = vehicle.aero.tables.get(c)
            if own is None:
                continue
            for attr in ("mach_ref", "spline_from_deg"):
                if getattr(table, attr) != getattr(own, attr):
                    key = f"coefficients.{c}.{attr}"
                    problems.add(
                        doc.path,
                        f"{getattr(table, attr):g} differs from the vehicle description's {getattr(own, attr):g}; the weights would not be comparable",
                        doc.line_of(key),
                        key,
                    )
    return truth if len(problems.problems) == n_before else None


# ---------------------------------------------------------------------------- trial
def _trial(folder: Path, trial_id: str, defaults: _Defaults, problems: ProblemCollector) -> Trial | None:
    n_before = len(problems.problems)
    if not (folder / TRIAL_FILE).exists() and not any(folder.iterdir()):
        problems.add(folder, "trial folder is empty (expected trial.toml, radar.csv, magnetometer.csv)")
        return None
    doc = _open(folder / TRIAL_FILE, problems)
    radar_table = read_series(folder / RADAR_FILE, (RADAR_COLUMN,), problems, positive=(RADAR_COLUMN,))
    mag_table = read_series(folder / MAGNETOMETER_FILE, MAGNETOMETER_CHANNELS, problems)
    if doc is None:
        return None
    data = doc.data
    _check_keys(doc, data, "", TRIAL_KEYS, problems)
    given_id = data.get("id", trial_id)  # the folder name is the id; ``id`` may repeat it
    if given_id != trial_id:
        problems.add(doc.path, f"id {given_id!r} differs from the trial's folder name {trial_id!r}", doc.line_of("id"), "id")
    model = _model(doc, trial_id, defaults.vehicle, problems)
    launch = _launch(doc, model, problems)
    calibration = _calibration(doc, problems)
    noise = _noise(doc, problems)
    truth = _initial_state(doc, problems)
    atmosphere = _override(doc, "atmosphere", defaults.atmosphere, defaults.atmosphere_broken, problems, parse_atmosphere)
    earth_field = _override(doc, "earth_field", defaults.earth_field, defaults.earth_field_broken, problems, _earth_field)
    parts = (model, launch, calibration, atmosphere, earth_field, radar_table, mag_table)
    if len(problems.problems) > n_before or any(part is None for part in parts):
        return None
    radar = RadarSeries(radar_table.columns["time_s"], radar_table.columns[RADAR_COLUMN])  # type: ignore[union-attr]
    magnetometer = MagnetometerSeries(
        mag_table.columns["time_s"], np.column_stack([mag_table.columns[c] for c in MAGNETOMETER_CHANNELS])  # type: ignore[union-attr]
    )
    trial = Trial(
        id=trial_id, model=model, launch=launch, atmosphere=atmosphere, earth_field=earth_field,  # type: ignore[arg-type]
        magnetometer_calibration=calibration, noise=noise, radar=radar, magnetometer=magnetometer, truth=truth, path=folder,  # type: ignore[arg-type]
    )
    _check_plausible(trial, radar_table, folder, problems)  # type: ignore[arg-type]
    return None if len(problems.problems) > n_before else trial


def _override(doc: TomlDocument, key: str, default: Any, default_broken: bool, problems: ProblemCollector, parse: Any) -> Any:
    """A trial's own table ``key`` (parsed with ``parse``) or the campaign's value."""
    if key in doc.data:
        return parse(doc, doc.data[key], key, problems, default)
    if default is None and not default_broken:
        problems.add(doc.path, f"no [{key}] in this file nor in {CAMPAIGN_FILE}", None, key)
    return default


def _model(doc: TomlDocument, trial_id: str, vehicle: Vehicle | None, problems: ProblemCollector) -> MassProperties | None:
    """The vehicle's model named by ``model``, with the ``[mass]`` override applied."""
    data = doc.data
    name = _string(doc, data, "model", problems)
    mass = data.get("mass")
    if vehicle is None:
        return None  # the vehicle's own problem is reported
    if name is None and "model" in data:
        return None
    if name is None and mass is None:
        problems.add(doc.path, f"give model = one of {', '.join(vehicle.models)}, or a [mass] table", None, "model")
        return None
    if name is not None and name not in vehicle.models:
        problems.add(doc.path, f"unknown model {name!r}; vehicle {vehicle.name!r} has {', '.join(vehicle.models)}", doc.line_of("model"), "model")
        return None
    base = vehicle.models[name] if name is not None else None
    if mass is None:
        return base
    if base is None and isinstance(mass, Mapping):
        # A model of its own: the reference geometry is the vehicle's unless it says otherwise.
        mass = {"diameter_m": vehicle.diameter_m, "length_m": vehicle.length_m, **mass}
    return parse_mass_properties(doc, mass, "mass", name or trial_id, problems, defaults=base)


def _launch(doc: TomlDocument, model: MassProperties | None, problems: ProblemCollector) -> Launch | None:
    table = _table(doc, doc.data, "launch", problems, required=True)
    if table is None:
        return None
    n_before = len(problems.problems)
    _check_keys(doc, table, "launch", LAUNCH_KEYS, problems)
    values: dict[str, float | None] = {}
    for key, (low, high, hint) in LAUNCH_LIMITS.items():
        default = (model.cant_deg if model is not None else 0.0) if key == "cant_deg" else 0.0
        values[key] = get_number(
            doc, table, key, "launch", problems, required=key == "mach0", positive=key == "mach0", default=default, low=low, high=high, unit_hint=hint,
        )
    t0 = get_number(doc, table, "free_flight_from_s", "launch", problems, required=False, default=0.0)
    if t0 is not None and t0 < 0:
        problems.add(doc.path, f"must not be negative (s from the trigger), got {t0:g}", doc.line_of("launch.free_flight_from_s"), "launch.free_flight_from_s")
    if len(problems.problems) > n_before:
        return None
    return Launch(free_flight_from_s=t0, **values)  # type: ignore[arg-type]


def _calibration(doc: TomlDocument, problems: ProblemCollector) -> MagnetometerCalibration | None:
    if "magnetometer" not in doc.data:
        return MagnetometerCalibration()
    table = _table(doc, doc.data, "magnetometer", problems)
    if table is None:
        return None
    n_before = len(problems.problems)
    _check_keys(doc, table, "magnetometer", MAGNETOMETER_KEYS, problems)
    frame = table.get("frame", "body")
    if frame not in FRAMES:
        problems.add(doc.path, f"must be \"body\" or \"raw\", got {_short(frame)}", doc.line_of("magnetometer.frame"), "magnetometer.frame")
    gain = _array(doc, table, "gain", "magnetometer", (3,), np.ones(3), problems)
    misalignment = _array(doc, table, "misalignment", "magnetometer", (3, 3), np.eye(3), problems)
    offset = _array(doc, table, "offset", "magnetometer", (3,), np.zeros(3), problems)
    if len(problems.problems) > n_before:
        return None
    calibration = MagnetometerCalibration(frame, gain, misalignment, offset)
    if calibration.is_singular:
        key = "magnetometer.gain" if not calibration.gain.all() else "magnetometer.misalignment"
        problems.add(
            doc.path,
            f"calibration S D = diag(gain) misalignment is singular (condition number {calibration.condition_number:.3g} > "
            f"{MAX_CONDITION_NUMBER:g}): H_body = (S D)^-1 (Hm - offset) cannot be computed",
            doc.line_of(key),
            key,
        )
        return None
    if frame == "body" and not calibration.is_identity:
        problems.add(
            doc.path,
            "gain, misalignment and offset apply to frame = \"raw\" only; with frame = \"body\" the columns are already H_body",
            doc.line_of("magnetometer.frame"),
            "magnetometer.frame",
        )
        return None
    return calibration


def _noise(doc: TomlDocument, problems: ProblemCollector) -> Noise:
    table = _table(doc, doc.data, "noise", problems)
    if table is None:
        return Noise()
    _check_keys(doc, table, "noise", NOISE_KEYS, problems)
    values = [get_number(doc, table, k, "noise", problems, required=False, positive=True) for k in NOISE_KEYS]
    return Noise(*values)


def _initial_state(doc: TomlDocument, problems: ProblemCollector) -> dict[str, float] | None:
    """``[truth]``: the simulated state at ``free_flight_from_s``."""
    table = _table(doc, doc.data, "truth", problems)
    if table is None:
        return None
    _check_keys(doc, table, "truth", INITIAL_STATE_NAMES, problems)
    truth: dict[str, float] = {}
    for key, value in table.items():
        if key in INITIAL_STATE_NAMES:
            number = _finite(value)
            if number is None:
                problems.add(doc.path, f"must be a finite number, got {_short(value)}", doc.line_of(f"truth.{key}"), f"truth.{key}")
            else:
                truth[key] = number
    return truth


def _check_plausible(trial: Trial, radar_table: Table, folder: Path, problems: ProblemCollector) -> None:
    """Data present in the free-flight window, and in the units the trial says."""
    t0 = trial.free_flight_from_s
    radar_file, mag_file = folder / RADAR_FILE, folder / MAGNETOMETER_FILE
    in_flight = (trial.radar.time_s >= t0) & trial.radar.valid
    if not in_flight.any():
        problems.add(radar_file, f"no radar velocity at or after free_flight_from_s = {t0:g} s (trial.toml)", None, RADAR_COLUMN)
    else:
        first = int(np.argmax(in_flight))
        v, nominal = float(trial.radar.velocity_m_s[first]), trial.nominal_speed_m_s
        if not SPEED_RATIO[0] <= v / nominal <= SPEED_RATIO[1]:
            problems.add(
                radar_file,
                f"first free-flight velocity {v:g} m/s is {v / nominal:.3g} times mach0 * a = {nominal:.4g} m/s; "
                "a speed in ft/s or km/h, or a wrong mach0 in trial.toml?",
                int(radar_table.lines[first]),
                RADAR_COLUMN,
            )
    body = trial.magnetometer_in_flight.values
    if not np.isfinite(body).any():
        problems.add(mag_file, f"no magnetometer sample at or after free_flight_from_s = {t0:g} s (trial.toml)")
        return
    complete = np.isfinite(body).all(axis=1)
    if complete.any():
        measured = float(np.median(np.linalg.norm(body[complete], axis=1)))
        expected = float(np.linalg.norm(trial.earth_field))
        ratio = measured / expected
        if not FIELD_RATIO[0] <= ratio <= FIELD_RATIO[1]:
            problems.add(
                mag_file,
                f"body-axis field magnitude (median {measured:.4g}) is {ratio:.3g} times |earth_field| = {expected:.4g}; "
                "the magnetometer and earth_field must be in the same unit (or set frame = \"raw\" and its calibration)",
                None,
                ",".join(MAGNETOMETER_CHANNELS),
            )
