"""A posteriori identifiability of a campaign (thesis 3.4.2-3.4.3): matrices, analyses, files.

:func:`analyse` solves the trials with forward sensitivities (the engine), stacks the
outputs of one or several trials into the global sensitivity matrix of eqs. 3.9/3.18 and
runs the array layer (:mod:`bayesaero.identifiability.sensitivity`) on it::

    from bayesaero.identifiability.analysis import analyse
    from bayesaero.pipeline import write_identifiability
    r = analyse(campaign, parameters=["CD0", "CD1", "CD2", "CD3", "CD4", "CD5"], outputs=("radar",))
    r.identifiable_subset, r.insensitive, r.by_size[2].gamma
    write_identifiability(r, "reports/identifiability")   # identifiability.json + PNGs

Global matrix (eq. 3.18)
------------------------
Rows: for every trial, every selected output channel (``radar``, ``hx``, ``hy``, ``hz``;
``magnetometer`` means the three), normalized per trial and channel (eq. 3.6, see
``normalization``). Columns: the aerodynamic weights are shared by all trials; the
initial states belong to one trial each and are named ``<trial>.<state>``
(``case1.V0``), with zero rows on the other trials. Parameters are given by name: an
aerodynamic weight (``CD0``, ``Da``), an initial state of every analysed trial (``V0``) or of
one (``case1.V0``).

Parameter scales
----------------
Sensitivities are taken with respect to relative parameter changes, ``scale_j = |p_j|`` at
the nominal point (the thesis's ``p*_l``). The thesis's normalization is zero for a
parameter whose nominal value is zero (``Cmq4 = 0`` in the space-probe truth, ``q0 = r0 =
phi0 = 0``), which would make it "insensitive" by construction. Such a parameter gets a
typical size instead: an aerodynamic weight the largest ``|weight|`` among the terms 0-5 of
its coefficient (the spline weight ``Da`` is in other units, 1/rad^2), or 1 if they are
all zero; an initial state one SI unit (1 m/s, 1 rad, 1 rad/s). ``scales`` overrides.

Condition C1 (a parameter is sensitive enough)
----------------------------------------------
A parameter passes C1 when its ``msqr`` (eq. 3.10) with the ``"mean_abs"`` normalization
reaches ``c1_threshold`` (default 1e-4) on at least one selected output: a 100 % change
of the parameter moves that output, in rms over the samples, by at least 0.01 % of its mean
magnitude. The thesis gives no number; 1e-4 is below a single sample's noise (radar
0.3 m/s of about 500 m/s is 6e-4; magnetometer about 3e-3) but what hundreds to thousands
of samples can still resolve. It is always evaluated with ``"mean_abs"`` whatever
``normalization`` the measures and the collinearity use, so that the verdict does not
depend on that choice. Failing parameters are :attr:`IdentifiabilityResult.insensitive`.

Identifiable subset (condition C2)
----------------------------------
:attr:`IdentifiabilityResult.identifiable_subset` is the largest subset of the parameters
passing C1 whose gamma_K is below ``gamma_max`` (default 100, the "strong" threshold of
eq. 3.17, i.e. at most moderate collinearity), the smallest gamma among the subsets of
that size. Note that the thesis itself accepts ``[CD0, CD1, CD2]`` with gamma 158 and the
``Cmq`` set with gamma 185, above its own 100 line; :data:`THESIS_GAMMA_MAX` reproduces
that practice (see :mod:`tests.reference.test_identifiability_space_probe`).

Stages and prior knowledge
--------------------------
``stage=None`` analyses initial states and aerodynamic weights together; ``"initial"``
only the initial states (aerodynamic weights fixed at ``values``); ``"aero"`` only the
weights (initial states fixed at ``x0``). :func:`analyse_two_stage` runs both (Banks et
al. 2007, thesis 3.4.2). ``prior_known`` is the thesis's "with a priori knowledge" mode:
those parameters are pre-selected and checked first on ``prior_outputs`` (their gamma and
C1 are reported under ``prior_knowledge``), then considered known (fixed) while the
remaining ones are analysed.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..aero import AeroDescription, split_parameter_name
from ..campaign import Campaign
from ..dynamics import INITIAL_STATE_NAMES, total_angle_of_attack
from ..engine import FlightCase, solve
from ..errors import InputError, Problem
from ..problem import split_x0_parameter, x0_parameter
from ..tomlfile import write_text_atomic
from .sensitivity import (
    BEAM_WIDTH,
    DEFINITIONS,
    MAX_EXHAUSTIVE,
    MEASURES,
    NORMALIZATIONS,
    THRESHOLDS,
    CollinearitySearch,
    CollinearityThresholds,
    FisherInformation,
    SubsetGamma,
    collinearity_index,
    collinearity_search,
    fisher_information,
    largest_identifiable_subset,
    output_scale,
    sensitivity_measures,
)

#: Output channels, in row order of the global matrix.
CHANNELS: tuple[str, ...] = ("radar", "hx", "hy", "hz")
#: Names accepted in ``outputs``.
OUTPUT_GROUPS: dict[str, tuple[str, ...]] = {
    "radar": ("radar",), "magnetometer": ("hx", "hy", "hz"), "hx": ("hx",), "hy": ("hy",), "hz": ("hz",),
}
STAGES: tuple[str, ...] = ("combined", "initial", "aero")
#: Default C1 threshold on msqr ("mean_abs" normalization), see the module docstring.
C1_THRESHOLD = 1e-4
#: The acceptance bound the thesis applies in practice (it accepts gamma = 158 and 185
#: as identifiable, above the strong-collinearity line at 100): half a decade above 100.
THESIS_GAMMA_MAX = 10**2.5
SCHEMA = "bayesaero-identifiability/1"
FILE_NAME = "identifiability.json"


# --------------------------------------------------------------------------- global matrix


@dataclass(frozen=True)
class GlobalSensitivity:
    """The stacked sensitivities of eq. 3.18 before normalization.

    Attributes
    ----------
    parameters : tuple of str
        Column names (``CD0``, ``case1.V0``).
    trials : tuple of str
    row_trial : ndarray (n,) of int
        Index into ``trials`` of every row.
    row_channel : ndarray (n,) of int
        Index into :data:`CHANNELS` of every row.
    jacobian : ndarray (n, p)
        ``dy/dp`` in the outputs' units per parameter unit.
    y : ndarray (n,)
        Model outputs (m/s, magnetometer unit).
    sigma : ndarray (n,)
        1-sigma noise of every row (nan when unknown).
    scale : ndarray (p,)
        Parameter scales (unit of each parameter).
    column_trial : ndarray (p,) of int
        Trial index of an initial-state column, -1 for a shared aerodynamic weight.
    """

    parameters: tuple[str, ...]
    trials: tuple[str, ...]
    row_trial: np.ndarray
    row_channel: np.ndarray
    jacobian: np.ndarray
    y: np.ndarray
    sigma: np.ndarray
    scale: np.ndarray
    column_trial: np.ndarray

    @property
    def column_rows(self) -> np.ndarray:
        """(n, p) bool: the rows each column acts on (its own trial for an initial state)."""
        return (self.column_trial[None, :] < 0) | (self.row_trial[:, None] == self.column_trial[None, :])

    @property
    def noise_known(self) -> bool:
        return bool(self.sigma.size) and bool(np.all(np.isfinite(self.sigma) & (self.sigma > 0)))

    def normalized(self, normalization: str = "mean_abs") -> np.ndarray:
        """Normalized sensitivities (eq. 3.6), each trial and channel with its own scale."""
        c = np.empty_like(self.y)
        for t in np.unique(self.row_trial):
            for ch in np.unique(self.row_channel):
                rows = (self.row_trial == t) & (self.row_channel == ch)
                if rows.any():
                    c[rows] = output_scale(self.y[rows], normalization, self.sigma[rows])
        return self.jacobian * self.scale / c[:, None]

    def select(self, columns: Sequence[int], channels: Sequence[str] | None = None) -> "GlobalSensitivity":
        """A subset of the columns (and of the output channels)."""
        cols = np.asarray(columns, dtype=int)
        rows = np.ones(self.y.shape, bool) if channels is None else np.isin(self.row_channel, [CHANNELS.index(c) for c in channels])
        return GlobalSensitivity(tuple(self.parameters[j] for j in cols), self.trials, self.row_trial[rows],
                                 self.row_channel[rows], self.jacobian[np.ix_(rows, cols)], self.y[rows],
                                 self.sigma[rows], self.scale[cols], self.column_trial[cols])


def _aero_values(campaign: Campaign, values: Any) -> np.ndarray:
    """Nominal weights in the order of the vehicle description: truth, then vehicle."""
    aero = campaign.vehicle.aero
    if values is None:
        base = aero.values
        if campaign.truth is not None:
            base = {**base, **{k: v for k, v in campaign.truth.values.items() if k in base}}
        return np.array([base[n] for n in aero.parameter_names], dtype=float)
    complete = isinstance(values, AeroDescription)
    if complete:
        values = values.values
    if isinstance(values, Mapping):
        unknown = sorted(set(values) - set(aero.parameter_names))
        if unknown:
            raise InputError([Problem("values", f"{n} is not a weight of vehicle {campaign.vehicle.name}") for n in unknown])
        # A coefficient description is complete (its absent terms are zero); a mapping
        # overrides some of the vehicle's nominal weights.
        base = dict.fromkeys(aero.parameter_names, 0.0) if complete else aero.values
        return np.array([float(values.get(n, base[n])) for n in aero.parameter_names])
    v = np.asarray(values, dtype=float)
    if v.shape != (len(aero.parameter_names),):
        raise ValueError(f"values must have the {len(aero.parameter_names)} weights {aero.parameter_names}")
    return v


def _initial_states(campaign: Campaign, trials: Sequence[str], x0: Any) -> dict[str, np.ndarray]:
    out = {}
    problems = []
    for tid in trials:
        given = None if x0 is None else x0.get(tid)
        state = given if given is not None else campaign.trials[tid].truth_x0
        if state is None:
            problems.append(Problem(tid, "no initial state: the trial has no complete [truth] block; pass x0 "
                                         "(--states: e.g. the estimates.json of a fit)", key="x0"))
            continue
        out[tid] = np.asarray(state, dtype=float)
    if problems:
        raise InputError(problems)
    return out


def parameter_scales(names: Sequence[str], campaign: Campaign, values: np.ndarray, x0: Mapping[str, np.ndarray],
                     scales: Mapping[str, float] | None = None) -> np.ndarray:
    """Scale of every column (see the module docstring), unit of each parameter."""
    aero_names = campaign.vehicle.aero.parameter_names
    nominal = dict(zip(aero_names, values))
    out = []
    for name in names:
        if scales and name in scales:
            out.append(abs(float(scales[name])))
            continue
        if split_x0_parameter(name):
            tid, state = split_x0_parameter(name)
            v = float(x0[tid][INITIAL_STATE_NAMES.index(state)])
            out.append(abs(v) if v != 0 else 1.0)
            continue
        v = nominal[name]
        if v != 0:
            out.append(abs(v))
            continue
        coefficient = split_parameter_name(name)[0]
        same = [abs(nominal[n]) for n in aero_names
                if split_parameter_name(n)[0] == coefficient and split_parameter_name(n)[1] != "Da"]
        out.append(max(same) if same and max(same) > 0 else 1.0)
    if scales:
        unknown = sorted(set(scales) - set(names))
        if unknown:
            raise InputError([Problem("scales", f"{n} is not an analysed parameter") for n in unknown])
    return np.array(out)


def _channels(outputs: Sequence[str] | str, origin: str = "--outputs") -> tuple[str, ...]:
    if isinstance(outputs, str):
        outputs = [o.strip() for o in outputs.split(",") if o.strip()]
    chans: list[str] = []
    for o in outputs:
        if o not in OUTPUT_GROUPS:
            raise InputError(Problem(origin, f"unknown output {o!r}; choose among {', '.join(OUTPUT_GROUPS)}"))
        chans += [c for c in OUTPUT_GROUPS[o] if c not in chans]
    if not chans:
        raise InputError(Problem(origin, "no output selected"))
    return tuple(c for c in CHANNELS if c in chans)


def _split(spec: Sequence[str] | str | None) -> list[str] | None:
    if spec is None:
        return None
    if isinstance(spec, str):
        return [s.strip() for s in spec.split(",") if s.strip()]
    return list(spec)


def resolve_parameters(names: Sequence[str] | str | None, campaign: Campaign, trials: Sequence[str],
                       stage: str = "combined", origin: str = "--parameters") -> tuple[str, ...]:
    """Column names for parameter names (see the module docstring), checked against the stage.

    ``origin`` names the option in error messages (``--parameters``, ``--prior-known``).

    ``None`` means every parameter of the stage: the initial states of every trial, then
    every aerodynamic weight of the vehicle.
    """
    aero_names = campaign.vehicle.aero.parameter_names
    x0_cols = [x0_parameter(t, s) for t in trials for s in INITIAL_STATE_NAMES]
    names = _split(names)
    if names is None:
        return tuple(([] if stage == "aero" else x0_cols) + ([] if stage == "initial" else list(aero_names)))
    out: list[str] = []
    problems = []
    for name in names:
        if name in aero_names:
            cols = [name]
        elif name in INITIAL_STATE_NAMES:
            cols = [x0_parameter(t, name) for t in trials]
        elif name in x0_cols:
            cols = [name]
        else:
            problems.append(Problem(origin, f"unknown parameter {name!r}: not a weight of vehicle "
                                                  f"{campaign.vehicle.name} ({', '.join(aero_names)}), nor an initial "
                                                  f"state ({', '.join(INITIAL_STATE_NAMES)}, or <trial>.<state> of "
                                                  f"trials {', '.join(trials)})"))
            continue
        wrong = [c for c in cols if ("." in c) == (stage == "aero") and stage != "combined"]
        if wrong:
            what = "aerodynamic weights" if stage == "aero" else "initial states"
            problems.append(Problem(origin, f"{name}: stage {stage!r} analyses {what} only"))
            continue
        out += [c for c in cols if c not in out]
    if problems:
        raise InputError(problems)
    return tuple(out)


def build_global_sensitivity(campaign: Campaign, parameters: Sequence[str], channels: Sequence[str],
                             trials: Sequence[str], values: np.ndarray, x0: Mapping[str, np.ndarray],
                             scales: Mapping[str, float] | None = None) -> tuple[GlobalSensitivity, dict]:
    """Solve the trials with sensitivities and stack the global matrix (eq. 3.18).

    Returns
    -------
    GlobalSensitivity
    envelope : dict
        Per trial ``{"mach_min", "mach_max", "alpha_t_max_deg"}`` of the nominal flight.
    """
    aero = campaign.vehicle.aero
    cases = [FlightCase.from_trial(campaign.trials[t], campaign.vehicle, x0=x0[t]) for t in trials]
    sol = solve(cases, aero, values, {t: x0[t] for t in trials}, sensitivities=True,
                state_time={c.id: c.radar_time if c.radar_time.size else c.magnetometer_time for c in cases})
    engine_names = sol[trials[0]].parameter_names
    split = [split_x0_parameter(p) for p in parameters]
    column_trial = np.array([trials.index(sp[0]) if sp else -1 for sp in split])
    blocks_j, blocks_y, blocks_s, row_t, row_c = [], [], [], [], []
    envelope = {}
    for ti, tid in enumerate(trials):
        s, trial = sol[tid], campaign.trials[tid]
        take = [engine_names.index(sp[1] if sp else p) for p, sp in zip(parameters, split)]
        own = (column_trial < 0) | (column_trial == ti)
        for ch in channels:
            if ch == "radar":
                y, J, sig = s.velocity, s.d_velocity, trial.noise.radar_m_s
            else:
                c = CHANNELS.index(ch) - 1
                y, J, sig = s.magnetometer[:, c], s.d_magnetometer[:, c, :], trial.noise.magnetometer
            if y.size == 0:
                continue
            blocks_j.append(np.where(own[None, :], J[:, take], 0.0))
            blocks_y.append(y)
            blocks_s.append(np.full(y.shape, np.nan if sig is None else float(sig)))
            row_t.append(np.full(y.shape, ti))
            row_c.append(np.full(y.shape, CHANNELS.index(ch)))
        st = s.states
        if st is not None and st.shape[0]:
            mach = st[:, 0] / trial.atmosphere.speed_of_sound_m_s
            envelope[tid] = {"mach_min": float(mach.min()), "mach_max": float(mach.max()),
                             "alpha_t_max_deg": float(np.degrees(total_angle_of_attack(st[:, 1], st[:, 2]).max()))}
    if not blocks_y:
        raise InputError(Problem("outputs", f"trials {', '.join(trials)} have no samples of {', '.join(channels)}"))
    g = GlobalSensitivity(tuple(parameters), tuple(trials), np.concatenate(row_t), np.concatenate(row_c),
                          np.vstack(blocks_j), np.concatenate(blocks_y), np.concatenate(blocks_s),
                          parameter_scales(parameters, campaign, values, x0, scales), column_trial)
    return g, envelope


# --------------------------------------------------------------------------- result


def _number(x: Any) -> float | None:
    """JSON number: non-finite values (collinear, undefined) become null."""
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class IdentifiabilityResult:
    """Outcome of :func:`analyse` (see :meth:`to_dict` for the JSON layout).

    Attributes
    ----------
    parameters : tuple of str
        Analysed columns.
    measures : dict
        ``{output: {parameter: {"msqr", "mabs", "mean", "max", "min"}}}`` (eqs.
        3.10-3.14) in the chosen normalization; a trial's initial state over its own rows.
    c1_values : dict
        Parameter -> largest "mean_abs" msqr over the outputs (what C1 compares).
    insensitive : tuple of str
        Parameters failing C1.
    fim : FisherInformation
    collinearity : CollinearitySearch
        Over all analysed parameters (indices into :attr:`parameters`).
    identifiable : SubsetGamma or None
        Indices into :attr:`parameters`.
    """

    campaign: str
    trials: tuple[str, ...]
    outputs: tuple[str, ...]
    stage: str
    normalization: str
    definition: str
    parameters: tuple[str, ...]
    scales: dict[str, float]
    measures: dict[str, dict[str, dict[str, float]]]
    c1_values: dict[str, float]
    c1_outputs: dict[str, str]
    c1_threshold: float
    insensitive: tuple[str, ...]
    fim: FisherInformation
    fim_weighting: str
    collinearity: CollinearitySearch
    identifiable: SubsetGamma | None
    gamma_max: float
    thresholds: CollinearityThresholds
    envelope: dict[str, dict[str, float]]
    notes: tuple[str, ...] = ()
    prior_knowledge: dict[str, Any] | None = None

    @property
    def identifiable_subset(self) -> tuple[str, ...]:
        return () if self.identifiable is None else tuple(self.parameters[j] for j in self.identifiable.subset)

    @property
    def by_size(self) -> tuple[SubsetGamma, ...]:
        return self.collinearity.by_size

    def best_subset(self, k: int) -> tuple[str, ...]:
        """Names of the smallest-gamma subset of size k."""
        return tuple(self.parameters[j] for j in self.collinearity.by_size[k - 1].subset)

    def gamma(self, names: Sequence[str]) -> float:
        """gamma_K of a named subset of the analysed parameters (same definition)."""
        return self.collinearity.gamma([self.parameters.index(n) for n in names])

    def to_dict(self) -> dict[str, Any]:
        """The content of ``identifiability.json`` (non-finite numbers as null), less its ``provenance``."""
        by_size = [{"k": b.k, "best_subset": [self.parameters[j] for j in b.subset], "gamma": _number(b.gamma),
                    "log10_gamma": _number(math.log10(b.gamma)) if b.gamma > 0 else None,
                    "class": self.thresholds.classify(b.gamma)} for b in self.collinearity.by_size]
        ident = self.identifiable
        return {
            "schema": SCHEMA,
            "campaign": self.campaign,
            "trials": list(self.trials),
            "outputs": list(self.outputs),
            "stage": self.stage,
            "normalization": self.normalization,
            "parameters": list(self.parameters),
            "parameter_scales": {k: _number(v) for k, v in self.scales.items()},
            "measures": {o: {p: {m: _number(v) for m, v in d.items()} for p, d in per.items()}
                         for o, per in self.measures.items()},
            "c1": {"measure": "msqr", "normalization": "mean_abs", "threshold": self.c1_threshold,
                   "rule": "passes when msqr >= threshold on at least one output",
                   "values": {k: _number(v) for k, v in self.c1_values.items()},
                   "most_sensitive_output": dict(self.c1_outputs)},
            "insensitive": list(self.insensitive),
            "fim": {"rank": self.fim.rank, "n_parameters": len(self.parameters),
                    "condition_number": _number(self.fim.condition_number), "full_rank": self.fim.full_rank,
                    "weighting": self.fim_weighting},
            "collinearity": {"definition": self.definition, "method": self.collinearity.method,
                             "n_subsets_evaluated": int(sum(g.size for g in self.collinearity.gammas)),
                             "thresholds": self.thresholds.lines(), "by_size": by_size},
            "identifiable_subset": list(self.identifiable_subset),
            "identifiable_gamma": None if ident is None else _number(ident.gamma),
            "identifiable_class": None if ident is None else self.thresholds.classify(ident.gamma),
            "gamma_max": self.gamma_max,
            "prior_knowledge": self.prior_knowledge,
            "envelope": self.envelope,
            "notes": list(self.notes),
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text (strict: no NaN or Infinity)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False, ensure_ascii=False) + "\n"


# --------------------------------------------------------------------------- analyses


def _c1(g: GlobalSensitivity, channels: Sequence[str]) -> tuple[dict[str, float], dict[str, str]]:
    """Largest "mean_abs" msqr of every column over the channels, and where."""
    S = g.normalized("mean_abs")
    rows = g.column_rows
    best = np.full(len(g.parameters), -np.inf)
    where = [""] * len(g.parameters)
    for ch in channels:
        r = g.row_channel == CHANNELS.index(ch)
        if not r.any():
            continue
        msqr = np.nan_to_num(sensitivity_measures(S[r], rows[r])["msqr"], nan=-np.inf)
        for j in np.nonzero(msqr > best)[0]:
            best[j], where[j] = msqr[j], ch
    return dict(zip(g.parameters, map(float, best))), dict(zip(g.parameters, where))


def _notes(g: GlobalSensitivity, campaign: Campaign, envelope: Mapping[str, Mapping[str, float]]) -> list[str]:
    """Parameters without any effect on a trial, with the reason for the spline weights."""
    notes = []
    aero = campaign.vehicle.aero
    for j, name in enumerate(g.parameters):
        if g.column_trial[j] >= 0:
            continue
        dead = [t for ti, t in enumerate(g.trials) if not np.any(g.jacobian[g.row_trial == ti, j])]
        if not dead:
            continue
        why = ""
        split = split_parameter_name(name)
        if split and split[1] == "Da":
            start = aero.tables[split[0]].spline_from_deg
            why = (f": the spline term acts above alpha_t = {start:g} deg, the flight stays below "
                   + ", ".join(f"{t} {envelope[t]['alpha_t_max_deg']:.1f} deg" for t in dead))
        notes.append(f"{name} has no effect on {', '.join(dead)}{why}")
    return notes


def analyse(
    campaign: Campaign, *, parameters: Sequence[str] | str | None = None,
    outputs: Sequence[str] | str = ("radar", "magnetometer"), trials: Sequence[str] | str | None = None,
    values: Any = None, x0: Mapping[str, Any] | None = None, stage: str | None = None,
    prior_known: Sequence[str] | str = (), prior_outputs: Sequence[str] | str | None = None,
    normalization: str = "mean_abs", definition: str = "condition", c1_threshold: float = C1_THRESHOLD,
    gamma_max: float = THRESHOLDS.strong, thresholds: CollinearityThresholds = THRESHOLDS,
    scales: Mapping[str, float] | None = None, max_exhaustive: int = MAX_EXHAUSTIVE, beam_width: int = BEAM_WIDTH,
) -> IdentifiabilityResult:
    """A posteriori identifiability of parameters from one trial or several (eq. 3.18).

    Parameters
    ----------
    campaign : Campaign
    parameters : names or comma-separated str, optional
        Aerodynamic weights, initial states (``V0`` for every trial, ``case1.V0``);
        default every parameter of the stage.
    outputs : names or comma-separated str
        Among ``radar``, ``magnetometer``, ``hx``, ``hy``, ``hz``.
    trials : ids or comma-separated str, optional
        Default every trial of the campaign.
    values : mapping, array or AeroDescription, optional
        Nominal aerodynamic weights; default the campaign truth (simulated campaigns), else
        the vehicle's nominal tables.
    x0 : dict trial -> (9,), optional
        Nominal initial states (SI, rad); default the trials' ``[truth]`` blocks.
    stage : {None, "combined", "initial", "aero"}
        None/"combined": initial states and weights; "initial": initial states with the
        weights fixed; "aero": weights with the initial states fixed.
    prior_known : names
        Pre-selected parameters (thesis 3.4.3, "with a priori knowledge"): checked on
        ``prior_outputs`` (default ``outputs``), then fixed for the analysis.
    normalization : {"mean_abs", "noise", "pointwise"}
        Output normalization of the measures and the collinearity (eq. 3.6); see
        :mod:`bayesaero.identifiability.sensitivity`.
    definition : {"condition", "brun"}
        gamma_K of eq. 3.16 or of Brun et al. (2002).
    c1_threshold : float
        C1 bound on the "mean_abs" msqr (dimensionless).
    gamma_max : float
        Acceptance bound of the identifiable subset (default 100, eq. 3.17).
    thresholds : CollinearityThresholds
        Classes of eq. 3.17 (figure lines, JSON classes).
    scales : mapping, optional
        Parameter scales overriding the defaults (unit of each parameter).
    max_exhaustive, beam_width : int
        Subset search (see :func:`~bayesaero.identifiability.sensitivity.collinearity_search`).

    Returns
    -------
    IdentifiabilityResult

    Raises
    ------
    InputError
        Unknown trial, output or parameter, or a trial without initial state.
    IntegrationError
        A trial cannot be integrated at the nominal point.
    """
    stage = "combined" if stage is None else stage
    if stage not in STAGES:
        raise InputError(Problem("--stage", f"unknown stage {stage!r}; choose among {', '.join(STAGES)}"))
    trial_ids = _split(trials) or list(campaign.trials)
    unknown = [t for t in trial_ids if t not in campaign.trials]
    if unknown:
        raise InputError([Problem("--trials", f"no trial {t!r} in campaign {campaign.name} "
                                            f"({', '.join(campaign.trials)})") for t in unknown])
    if normalization not in NORMALIZATIONS:
        raise InputError(Problem("--normalization", f"unknown normalization {normalization!r}; choose among "
                                                  f"{', '.join(NORMALIZATIONS)}"))
    if definition not in DEFINITIONS:
        raise InputError(Problem("--definition", f"unknown definition {definition!r}; choose among {', '.join(DEFINITIONS)}"))
    channels = _channels(outputs)
    prior_channels = channels if prior_outputs is None else _channels(prior_outputs, "prior_outputs")
    vals = _aero_values(campaign, values)
    states = _initial_states(campaign, trial_ids, x0)
    known = resolve_parameters(_split(prior_known) or [], campaign, trial_ids, "combined", "--prior-known") if prior_known else ()
    columns = tuple(c for c in resolve_parameters(parameters, campaign, trial_ids, stage) if c not in known)
    if not columns:
        raise InputError(Problem("--parameters", "no parameter left to analyse"))
    all_channels = tuple(c for c in CHANNELS if c in channels or (known and c in prior_channels))
    full, envelope = build_global_sensitivity(campaign, columns + known, all_channels, trial_ids, vals, states,
                                              scales)
    if normalization == "noise" and not full.noise_known:
        raise InputError(Problem("--normalization", "normalization 'noise' needs the noise levels of every trial "
                                                  "and output; some are unknown (use 'mean_abs')"))
    g = full.select(range(len(columns)), channels)
    S = g.normalized(normalization)
    rows = g.column_rows
    measures = {}
    for ch in channels:
        r = g.row_channel == CHANNELS.index(ch)
        m = sensitivity_measures(S[r], rows[r])
        measures[ch] = {p: {k: float(m[k][j]) for k in MEASURES} for j, p in enumerate(columns)}
    c1_values, c1_outputs = _c1(g, channels)
    passing = [j for j, p in enumerate(columns) if c1_values[p] >= c1_threshold]
    insensitive = tuple(p for j, p in enumerate(columns) if j not in passing)
    if g.noise_known:
        fim, weighting = fisher_information(g.jacobian * g.scale, g.sigma), "noise"
    else:
        fim, weighting = fisher_information(S), f"normalized ({normalization}): sigma unknown"
    search = collinearity_search(S, definition=definition, max_exhaustive=max_exhaustive, beam_width=beam_width)
    ident = largest_identifiable_subset(S, passing, gamma_max, search=search, definition=definition,
                                        max_exhaustive=max_exhaustive, beam_width=beam_width)
    prior = None
    if known:
        pk = full.select(range(len(columns), len(columns) + len(known)), prior_channels)
        pk_values, _ = _c1(pk, prior_channels)
        gamma = collinearity_index(pk.normalized(normalization), definition)
        prior = {"parameters": list(known), "outputs": list(prior_channels), "gamma": _number(gamma),
                 "class": thresholds.classify(gamma),
                 "insensitive": [p for p in known if pk_values[p] < c1_threshold]}
    return IdentifiabilityResult(
        campaign=campaign.name, trials=tuple(trial_ids), outputs=channels, stage=stage, normalization=normalization,
        definition=definition, parameters=columns, scales=dict(zip(columns, map(float, g.scale))), measures=measures,
        c1_values=c1_values, c1_outputs=c1_outputs, c1_threshold=float(c1_threshold), insensitive=insensitive,
        fim=fim, fim_weighting=weighting, collinearity=search, identifiable=ident, gamma_max=float(gamma_max),
        thresholds=thresholds, envelope=envelope, notes=tuple(_notes(g, campaign, envelope)), prior_knowledge=prior,
    )


def analyse_two_stage(campaign: Campaign, **options: Any) -> dict[str, IdentifiabilityResult]:
    """The two stages of thesis 3.4.2: ``{"initial": ..., "aero": ...}``.

    Stage 1 analyses the initial states with the aerodynamic weights fixed, stage 2 the
    weights with the initial states fixed. ``parameters`` may mix both kinds (each stage
    takes its own); every other option is passed to :func:`analyse` for both stages.
    """
    names = _split(options.pop("parameters", None))
    out = {}
    for stage in ("initial", "aero"):
        mine = None
        if names is not None:
            mine = [n for n in names if (n in campaign.vehicle.aero.parameter_names) == (stage == "aero")]
        out[stage] = analyse(campaign, parameters=mine, stage=stage, **options)
    return out


# --------------------------------------------------------------------------- files


def write_identifiability_json(result: IdentifiabilityResult, out_dir: str | os.PathLike, *,
                               command: str | None = None) -> Path:
    """Write ``identifiability.json`` atomically; returns its path.

    The file holds :meth:`IdentifiabilityResult.to_dict` and a ``provenance`` entry
    (:func:`bayesaero.provenance.provenance`: ``command``, default ``sys.argv``, package
    versions, time; ``seed`` null: the analysis draws no random numbers).
    """
    from ..provenance import provenance

    doc = result.to_dict()
    doc["provenance"] = provenance(command, seed=None)
    path = Path(out_dir) / FILE_NAME
    write_text_atomic(path, json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False) + "\n")
    return path
