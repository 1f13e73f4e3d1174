"""Simulated campaigns: plans -> complete campaign folders with truth.

A plan (TOML) names the vehicle, optional coefficient values (``[coefficients.<C>]``
tables as in a vehicle file; default the vehicle's nominal tables), the range (air,
Earth field) and per trial the model, launch, initial state, duration, sample rates,
noise, dropouts and magnetometer frame::

    name = "my-sim"
    vehicle = "basic_finner"
    [atmosphere]
    density_kg_m3 = 1.225
    speed_of_sound_m_s = 340.3
    [earth_field]
    north = 2.1e-5
    east = 0.05e-5
    down = 4.3e-5
    [[trials]]
    id = "case4"
    model = "C2"
    mach0 = 1.8                  # V0 = mach0 * a at free flight
    alpha0_deg = 4.0             # initial state at free flight (small-angle launch frame)
    beta0_deg = 0.0
    spin_fraction = 0.7          # p0 as a fraction of the fin-cant equilibrium spin
    # p0_rad_s, q0_rad_s, r0_rad_s, phi0_deg: explicit values instead
    elevation_deg = 0.0          # theta0 = elevation + alpha0 (phi0 = 0)
    azimuth_deg = 10.0           # psi0 = azimuth - beta0
    free_flight_from_s = 0.03
    duration_s = 0.3
    radar_rate_hz = 500.0
    magnetometer_rate_hz = 10000.0
    noise_radar_m_s = 0.3
    noise_magnetometer = 1.0e-7
    magnetometer_dropouts_s = [[0.12, 0.125]]   # telemetry gaps: samples become nan
    radar_dropouts_s = []
    frame = "body"               # or "raw" with gain, misalignment, offset

Built-in plans (``models/<vehicle>/plans/thesis.toml``) reproduce the thesis test matrices: the five Basic
Finner cases of chapter 4 and the five space-probe cases of table 1.4.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .aero import AeroDescription
from .atmosphere import Atmosphere
from .campaign import Campaign, Launch, MagnetometerCalibration, MagnetometerSeries, Noise, RadarSeries, Trial, write_campaign
from .dynamics import INITIAL_STATE_NAMES
from .engine import FlightCase, solve
from .errors import InputError, Problem, ProblemCollector
from .stability import fin_cant_spin
from .tomlfile import TomlDocument, get_number
from .vehicle import Vehicle, builtin_plans, load_vehicle, resolve_vehicle_path, vehicle_not_found


_PLAN_KEYS = ("name", "description", "vehicle", "coefficients", "atmosphere", "earth_field", "trials")
_TRIAL_KEYS = {
    "id", "model", "mach0", "alpha0_deg", "beta0_deg", "spin_fraction", "p0_rad_s", "q0_rad_s", "r0_rad_s",
    "phi0_deg", "elevation_deg", "azimuth_deg", "free_flight_from_s", "duration_s", "radar_rate_hz",
    "magnetometer_rate_hz", "noise_radar_m_s", "noise_magnetometer", "magnetometer_dropouts_s",
    "radar_dropouts_s", "frame", "gain", "misalignment", "offset", "sabot_alpha_deg",
}
#: The keys of a plan's ``[[trials]]`` table (also those of a design candidate).
TRIAL_KEYS = frozenset(_TRIAL_KEYS)


@dataclass(frozen=True)
class TrialPlan:
    """One planned flight (SI units, rad) — see the module docstring for the keys."""

    id: str
    model: str
    mach0: float
    x0: np.ndarray
    launch: Launch
    duration_s: float
    radar_rate_hz: float
    magnetometer_rate_hz: float
    noise: Noise
    magnetometer_dropouts_s: tuple[tuple[float, float], ...] = ()
    radar_dropouts_s: tuple[tuple[float, float], ...] = ()
    calibration: MagnetometerCalibration = field(default_factory=MagnetometerCalibration)


@dataclass(frozen=True)
class Plan:
    """A simulation plan: vehicle, true coefficients, range and trials."""

    name: str
    vehicle: Vehicle
    truth: AeroDescription
    atmosphere: Atmosphere
    earth_field: np.ndarray
    trials: tuple[TrialPlan, ...]
    path: Path | None = None

    def flight_case(self, trial: TrialPlan, radar_time: Any, magnetometer_time: Any) -> FlightCase:
        """The engine's view of a planned trial at the given time stamps (s)."""
        raw = trial.calibration.frame == "raw"
        return FlightCase.from_parts(
            trial.id, self.vehicle, self.vehicle.models[trial.model], density_kg_m3=self.atmosphere.density_kg_m3,
            speed_of_sound_m_s=self.atmosphere.speed_of_sound_m_s, earth_field=self.earth_field,
            t0=trial.launch.free_flight_from_s, radar_time=radar_time, magnetometer_time=magnetometer_time,
            calibration_matrix=trial.calibration.matrix if raw else None,
            calibration_offset=trial.calibration.offset if raw else None, frame=trial.calibration.frame, x0=trial.x0,
        )


def builtin_plan_path(name: str) -> Path:
    """Path of a built-in plan: ``<vehicle>/<plan>`` (``models/<vehicle>/plans/<plan>.toml``,
    e.g. ``space_probe/thesis``) or a vehicle's name spelt with ``-`` for its thesis test
    matrix (``basic-finner``, ``space-probe``); see :func:`bayesaero.vehicle.builtin_plans`."""
    plans = builtin_plans()
    if name not in plans:
        raise InputError(Problem("--builtin", f"unknown built-in plan {name!r}; choose {', '.join(plans)}"))
    return plans[name]


def _intervals(doc: TomlDocument, raw: Any, key: str, problems: ProblemCollector) -> tuple[tuple[float, float], ...]:
    if raw is None:
        return ()
    ok = isinstance(raw, list) and all(
        isinstance(iv, list) and len(iv) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in iv)
        and iv[0] < iv[1] for iv in raw)
    if not ok:
        problems.add(doc.path, "must be a list of [start_s, end_s] pairs with start < end", doc.line_of(key), key)
        return ()
    return tuple((float(a), float(b)) for a, b in raw)


def _calibration(doc: TomlDocument, t: Mapping[str, Any], pre: str, problems: ProblemCollector) -> MagnetometerCalibration | None:
    """A trial's raw-frame calibration, checked as in a campaign's trial.toml (shapes, finite, not singular)."""
    from .campaign.model import MAX_CONDITION_NUMBER
    from .campaign.reader import _array

    gain = _array(doc, t, "gain", pre, (3,), np.ones(3), problems)
    misalignment = _array(doc, t, "misalignment", pre, (3, 3), np.eye(3), problems)
    offset = _array(doc, t, "offset", pre, (3,), np.zeros(3), problems)
    if gain is None or misalignment is None or offset is None:
        return None
    calibration = MagnetometerCalibration("raw", gain, misalignment, offset)
    if calibration.is_singular:
        key = f"{pre}.gain" if not gain.all() or "misalignment" not in t else f"{pre}.misalignment"
        problems.add(doc.path, f"calibration S D = diag(gain) misalignment is singular (condition number "
                     f"{calibration.condition_number:.3g} > {MAX_CONDITION_NUMBER:g})", doc.line_of(key), key)
        return None
    return calibration


def trial_plan(doc: TomlDocument, t: Mapping[str, Any], pre: str, vehicle: Vehicle | None, truth: AeroDescription,
               atmosphere: Atmosphere | None, problems: ProblemCollector, seen: set[str]) -> TrialPlan | None:
    """One planned trial from a table with the keys of a plan's ``[[trials]]`` (module docstring).

    Every problem is added to ``problems`` with the file, line and dotted key (``pre`` is
    the table's prefix, ``trials.0``); returns None when the trial cannot be built.
    ``seen`` holds the ids taken so far (updated). The spin from ``spin_fraction`` is the
    fin-cant equilibrium spin of ``truth``. Also used by the candidate files of
    :mod:`bayesaero.design`.
    """
    doc.check_keys(problems, t, sorted(_TRIAL_KEYS), pre)
    tid = t.get("id")
    if not isinstance(tid, str) or not tid or "/" in tid or tid in seen:
        problems.add(doc.path, "trial id must be a unique non-empty string without '/'", doc.line_of(f"{pre}.id"), f"{pre}.id")
        return None
    seen.add(tid)
    model_name = t.get("model")
    model = None
    if vehicle is not None:
        if not isinstance(model_name, str) or model_name not in vehicle.models:
            problems.add(doc.path, f"unknown model {model_name!r}; {vehicle.name} has {', '.join(vehicle.models)}", doc.line_of(f"{pre}.model"), f"{pre}.model")
        else:
            model = vehicle.models[model_name]
    num = lambda key, default=None, **kw: get_number(doc, t, key, pre, problems, required=default is None, default=default, **kw)  # noqa: E731
    mach0 = num("mach0", positive=True, low=0.05, high=10.0)
    alpha0 = math.radians(num("alpha0_deg", 0.0, low=-60.0, high=60.0) or 0.0)
    beta0 = math.radians(num("beta0_deg", 0.0, low=-60.0, high=60.0) or 0.0)
    t0 = num("free_flight_from_s", 0.0, low=0.0, high=100.0) or 0.0
    duration = num("duration_s", positive=True, low=1e-3, high=100.0)
    fr = num("radar_rate_hz", positive=True, low=1.0, high=1e6)
    fm = num("magnetometer_rate_hz", positive=True, low=1.0, high=1e6)
    noise = Noise(num("noise_radar_m_s", positive=True, low=1e-9, high=100.0), num("noise_magnetometer", positive=True))
    elevation = num("elevation_deg", 0.0, low=-80.0, high=80.0) or 0.0
    azimuth = num("azimuth_deg", 0.0, low=-360.0, high=360.0) or 0.0
    frame = t.get("frame", "body")
    calibration = MagnetometerCalibration()
    if frame not in ("body", "raw"):
        problems.add(doc.path, "frame must be 'body' or 'raw'", doc.line_of(f"{pre}.frame"), f"{pre}.frame")
    elif frame == "raw":
        calibration = _calibration(doc, t, pre, problems) or calibration
    elif any(k in t for k in ("gain", "misalignment", "offset")):
        key = next(f"{pre}.{k}" for k in ("gain", "misalignment", "offset") if k in t)
        problems.add(doc.path, 'gain, misalignment and offset apply to frame = "raw" only', doc.line_of(key), key)
    mag_gaps = _intervals(doc, t.get("magnetometer_dropouts_s"), f"{pre}.magnetometer_dropouts_s", problems)
    radar_gaps = _intervals(doc, t.get("radar_dropouts_s"), f"{pre}.radar_dropouts_s", problems)
    if model is None or mach0 is None or duration is None or fr is None or fm is None or atmosphere is None:
        return None
    V0 = mach0 * atmosphere.speed_of_sound_m_s
    if "p0_rad_s" in t:
        p0 = num("p0_rad_s", 0.0) or 0.0
    else:
        p0 = (num("spin_fraction", 1.0) or 0.0) * fin_cant_spin(truth, model, V0, atmosphere.speed_of_sound_m_s)
    phi0 = math.radians(num("phi0_deg", 0.0) or 0.0)
    x0 = np.array([V0, alpha0, beta0, p0, num("q0_rad_s", 0.0) or 0.0, num("r0_rad_s", 0.0) or 0.0,
                   phi0, math.radians(elevation) + alpha0, math.radians(azimuth) - beta0])
    launch = Launch(mach0=mach0, alpha0_deg=num("sabot_alpha_deg", 0.0) or math.degrees(alpha0), cant_deg=model.cant_deg,
                    elevation_deg=elevation, azimuth_deg=azimuth, free_flight_from_s=t0)
    return TrialPlan(tid, model_name, mach0, x0, launch, duration, fr, fm, noise, mag_gaps, radar_gaps, calibration)


def load_plan(path: str | Path) -> Plan:
    """Read and check a plan; every problem is reported with file, line and key."""
    from .atmosphere import parse_atmosphere

    doc = TomlDocument(path)
    data = doc.data
    problems = ProblemCollector()
    vehicle = None
    doc.check_keys(problems, data, _PLAN_KEYS)
    for key in ("name", "description"):
        if key in data and (not isinstance(data[key], str) or not data[key].strip()):
            problems.add(doc.path, f"must be a non-empty string, got {data[key]!r}", doc.line_of(key), key)
    if not isinstance(data.get("vehicle"), str):
        problems.add(doc.path, "required key 'vehicle' (a vehicle name, models/<name>/, or a path) is missing or not a string", doc.line_of("vehicle"), "vehicle")
    elif resolve_vehicle_path(data["vehicle"], relative_to=doc.path.parent) is None:
        problems.add(doc.path, vehicle_not_found(data["vehicle"], doc.path.parent, beside="the plan"), doc.line_of("vehicle"), "vehicle")
    else:
        try:
            vehicle = load_vehicle(data["vehicle"], relative_to=doc.path.parent)
        except InputError as exc:
            problems.extend(exc.problems)
    truth = vehicle.aero if vehicle else AeroDescription({})
    if vehicle and "coefficients" in data:
        desc, probs = AeroDescription.from_toml(data["coefficients"], str(doc.path), doc.line_of)
        problems.extend(probs)
        unknown = set(desc.parameter_names) - set(vehicle.aero.parameter_names)
        for name in sorted(unknown):
            problems.add(doc.path, f"parameter not in the vehicle description {vehicle.name}", doc.line_of("coefficients"), name)
        if not probs and not unknown:
            truth = vehicle.aero.with_values(desc.values)
    atmosphere = parse_atmosphere(doc, data.get("atmosphere"), "atmosphere", problems)
    ef = data.get("earth_field")
    earth = np.zeros(3)
    if not isinstance(ef, Mapping):
        problems.add(doc.path, "required table [earth_field] (north, east, down) is missing", doc.line_of("earth_field"), "earth_field")
    else:
        from .campaign.reader import _earth_field

        field = _earth_field(doc, ef, "earth_field", problems)
        earth = earth if field is None else field
    raw_trials = data.get("trials")
    trials: list[TrialPlan] = []
    if not isinstance(raw_trials, list) or not raw_trials:
        problems.add(doc.path, "at least one [[trials]] table is required", None, "trials")
        raw_trials = []
    seen: set[str] = set()
    for i, t in enumerate(raw_trials):
        pre = f"trials.{i}"
        if not isinstance(t, Mapping):
            problems.add(doc.path, "must be a table", doc.line_of(pre), pre)
            continue
        tp = trial_plan(doc, t, pre, vehicle, truth, atmosphere, problems, seen)
        if tp is not None:
            trials.append(tp)
    problems.raise_if_any()
    return Plan(str(data.get("name", doc.path.stem)), vehicle, truth, atmosphere, earth, tuple(trials), doc.path)


def _mask(time: np.ndarray, gaps: tuple[tuple[float, float], ...]) -> np.ndarray:
    hit = np.zeros(time.shape, bool)
    for a, b in gaps:
        hit |= (time >= a) & (time < b)
    return hit


def simulate(plan: Plan, seed: int | None = 0) -> Campaign:
    """Integrate every planned flight and add noise and dropouts.

    The truth is integrated with the step-halving guard on (``accuracy="adapt"``), so the
    simulated signals are accurate to 1 % of the noise. Noise is Gaussian, independent,
    with the plan's 1-sigma levels, from ``numpy.random.default_rng(seed)``; each trial
    draws from its own stream (``seed``, trial index) so adding a trial leaves the others
    unchanged.
    """
    trials: dict[str, Trial] = {}
    for i, tp in enumerate(plan.trials):
        t0 = tp.launch.free_flight_from_s
        rt = t0 + np.arange(int(round(tp.duration_s * tp.radar_rate_hz)) + 1) / tp.radar_rate_hz
        mt = t0 + np.arange(int(round(tp.duration_s * tp.magnetometer_rate_hz)) + 1) / tp.magnetometer_rate_hz
        model = plan.vehicle.models[tp.model]
        case = plan.flight_case(tp, rt, mt)
        # The guard compares with the noise in the output frame.
        mag_sigma = tp.noise.magnetometer * tp.calibration.noise_gain
        sol = solve(case, plan.truth, accuracy="adapt", noise={tp.id: (tp.noise.radar_m_s, mag_sigma)})[tp.id]
        rng = np.random.default_rng([0 if seed is None else seed, i])
        v = sol.velocity + rng.normal(0.0, tp.noise.radar_m_s, rt.shape)
        m = sol.magnetometer + rng.normal(0.0, mag_sigma, mt.shape + (3,))
        v[_mask(rt, tp.radar_dropouts_s)] = np.nan
        m[_mask(mt, tp.magnetometer_dropouts_s)] = np.nan
        trials[tp.id] = Trial(
            id=tp.id, model=model, launch=tp.launch, atmosphere=plan.atmosphere, earth_field=plan.earth_field,
            magnetometer_calibration=tp.calibration, noise=Noise(tp.noise.radar_m_s, mag_sigma),
            radar=RadarSeries(rt, v), magnetometer=MagnetometerSeries(mt, m),
            truth=dict(zip(INITIAL_STATE_NAMES, map(float, tp.x0))),
        )
    return Campaign(name=plan.name, vehicle=plan.vehicle, trials=trials, atmosphere=plan.atmosphere,
                    earth_field=plan.earth_field, path=None, truth=plan.truth)


def simulate_to(plan: Plan | str | Path, out: str | Path, seed: int | None = 0, overwrite: bool = False,
                command: str | None = None) -> Campaign:
    """Simulate a plan (object or file) and write the campaign folder ``out``.

    Beside the campaign files, ``provenance.json`` records the command (default
    ``sys.argv``), the package versions, the seed (``None`` is seed 0) and the plan file
    (:mod:`bayesaero.provenance`); the campaign reader ignores it. The same plan, seed and
    versions give byte-identical ``radar.csv`` and ``magnetometer.csv``.
    """
    from .provenance import provenance, write_provenance

    if not isinstance(plan, Plan):
        plan = load_plan(plan)
    campaign = simulate(plan, seed)
    write_campaign(campaign, out, overwrite=overwrite)
    write_provenance(out, provenance(command, seed=0 if seed is None else seed, plan=None if plan.path is None else
                                     str(Path(plan.path).resolve()), plan_name=plan.name))
    return campaign
