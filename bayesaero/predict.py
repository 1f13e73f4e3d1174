"""Predicted signals of a campaign for given coefficients and initial states.

The prediction of a trial is the engine's output at every measured time stamp after
free flight (also where the measurement is missing), in the trial's magnetometer frame
(body axes or sensor volts). Initial states come from the trials' ``[truth]`` blocks or
from a results file: the ``estimates.json`` of a fit (``trials.<id>.<V0...>.estimate``)
or a TOML file with one table per trial (``[case1]`` ``V0 = ...``, SI and rad).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Mapping

import numpy as np

from .aero import AeroDescription
from .campaign import Campaign, MagnetometerSeries, Noise, RadarSeries
from .names import INITIAL_STATE_NAMES
from .engine import FlightCase, Solution, solve
from .errors import InputError, Problem, ProblemCollector
from .problem.estimates import initial_state_estimates, load_json
from .tomlfile import TomlDocument


def load_coefficients(path: str | Path, campaign: Campaign | None = None) -> AeroDescription:
    """Coefficient tables from a TOML file (DATA_FORMAT.md layout; absent terms are zero)."""
    doc = TomlDocument(path)
    if "coefficients" not in doc.data:
        raise InputError(doc.problem("coefficients", "no [coefficients.<C>] tables in this file"))
    desc, problems = AeroDescription.from_toml(doc.data["coefficients"], str(doc.path), doc.line_of)
    if problems:
        raise InputError(problems)
    if campaign is not None and campaign.vehicle.aero.parameter_names:
        extra = set(desc.parameter_names) - set(campaign.vehicle.aero.parameter_names)
        if extra:
            raise InputError([doc.problem("coefficients", f"parameter {n} is not in the vehicle description {campaign.vehicle.name}") for n in sorted(extra)])
    return desc


def _finite_number(value: object) -> float | None:
    """``float(value)`` for a finite number that is not a boolean, else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the float range
        return None
    return value if math.isfinite(value) else None


def load_states(path: str | Path, campaign: Campaign) -> dict[str, np.ndarray]:
    """Initial states per trial from ``estimates.json`` or a TOML table per trial.

    Every trial of the campaign needs all of ``INITIAL_STATE_NAMES`` as finite numbers
    (SI, rad); tables of other trials are ignored (a results file of a larger campaign).
    """
    path = Path(path)
    problems = ProblemCollector()
    if path.suffix == ".json":
        data = load_json(path)
        if not isinstance(data, Mapping) or not isinstance(data.get("trials"), Mapping):
            raise InputError(Problem(str(path), "not a results file: needs an object trials.<id>.<state>.estimate", key="trials"))
        raw: Mapping = initial_state_estimates(data)
        prefix, suffix = "trials.", ".estimate"
        line_of = lambda key: None  # noqa: E731
    else:
        doc = TomlDocument(path)
        raw, line_of, prefix, suffix = doc.data, doc.line_of, "", ""
    out: dict[str, np.ndarray] = {}
    for tid in campaign.trials:
        key = prefix + tid
        table = raw.get(tid)
        if not isinstance(table, Mapping):
            problems.add(path, "no initial state for this trial" if table is None else "must be a table of initial states",
                         line_of(key), key)
            continue
        missing = [n for n in INITIAL_STATE_NAMES if table.get(n) is None]
        if missing:
            problems.add(path, f"missing initial states: {', '.join(missing)} (all of {', '.join(INITIAL_STATE_NAMES)} "
                         "are needed, SI and rad)", line_of(key), key)
        values = []
        for n in INITIAL_STATE_NAMES:
            v = _finite_number(table.get(n))
            if v is None and table.get(n) is not None:
                problems.add(path, f"must be a finite number, got {table[n]!r}", line_of(f"{key}.{n}"), f"{key}.{n}{suffix}")
            values.append(v)
        if all(v is not None for v in values):
            out[tid] = np.array(values, dtype=float)
    problems.raise_if_any()
    return out


def truth_states(campaign: Campaign) -> dict[str, np.ndarray]:
    """Initial states from the trials' ``[truth]`` blocks (simulated campaigns)."""
    problems = ProblemCollector()
    out = {}
    for tid, trial in campaign.trials.items():
        if not trial.truth or any(n not in trial.truth for n in INITIAL_STATE_NAMES):
            where = str(trial.path / "trial.toml") if trial.path else tid
            problems.add(where, "no complete [truth] block: give --states FILE", None, "truth")
            continue
        out[tid] = np.array([trial.truth[n] for n in INITIAL_STATE_NAMES])
    problems.raise_if_any()
    return out


def prediction_cases(campaign: Campaign, states: Mapping[str, np.ndarray]) -> list[FlightCase]:
    """Engine cases at every measured time stamp after free flight."""
    cases = []
    for tid, trial in campaign.trials.items():
        t0 = trial.launch.free_flight_from_s
        case = FlightCase.from_trial(trial, campaign.vehicle, x0=states[tid])
        rt, mt = trial.radar.time_s, trial.magnetometer.time_s
        cases.append(case.with_times(rt[rt >= t0], mt[mt >= t0]))
    return cases


def predict(campaign: Campaign, coefficients: AeroDescription, states: Mapping[str, np.ndarray], *,
            state_samples: int | None = None) -> Solution:
    """Engine solutions of every trial (optionally with states on a dense grid)."""
    cases = prediction_cases(campaign, states)
    st = None
    if state_samples:
        st = {c.id: np.linspace(c.t0, c.t_end, state_samples) for c in cases}
    return solve(cases, coefficients, x0=dict(states), state_time=st)


def predicted_campaign(campaign: Campaign, solution: Solution) -> Campaign:
    """The campaign with its measured series replaced by the (noise-free) prediction."""
    trials = {}
    for tid, trial in campaign.trials.items():
        s = solution[tid]
        trials[tid] = replace(
            trial, radar=RadarSeries(s.case.radar_time, s.velocity), magnetometer=MagnetometerSeries(s.case.magnetometer_time, s.magnetometer),
            noise=Noise(None, None), truth=None, path=None,
        )
    return replace(campaign, name=f"{campaign.name} (predicted)", trials=trials, truth=None, path=None)


def cli_states(spec: str, campaign: Campaign) -> dict[str, np.ndarray]:
    """``truth`` or a results file, for the command line."""
    return truth_states(campaign) if spec == "truth" else load_states(spec, campaign)


