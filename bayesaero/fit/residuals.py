"""Weighted output-error residuals of one or several trials and their analytic Jacobian.

The criterion of a trial is the thesis's eq. 3.1, ``J_i = sum_k e(t_k)^T e(t_k)``, with
the output error ``e = y_measured - y_model``; the multiple fit sums it over the trials
(eq. 3.25). Here every channel is divided by its 1-sigma noise, so that the residuals are
in sigma units and ``sum r^2`` is the chi-square (the maximum-likelihood criterion for
Gaussian noise, and the form the Cramer-Rao bounds need)::

    r = [ (V_meas - V) / sigma_radar ;  (H_meas - H)[present] / sigma_magnetometer ]

Missing samples (``nan``) are left out. The derivatives come from the engine's forward
sensitivities (exact derivatives of the discrete RK4 solution), so the Jacobian is the
same to round-off as finite differences of the residual would be, without their cost.

Layout of the parameter vector ``theta`` of :class:`OutputError`::

    [ free aerodynamic weights (shared by all trials) | free x0 of trial 1 | trial 2 | ... ]

(:class:`~bayesaero.problem.layout.ParameterLayout`), so the Jacobian is block-sparse:
every trial's rows touch the shared columns and its own x0 block only. :meth:`OutputError.jacobian` returns it dense (default) or as a
``scipy.sparse`` CSR matrix. Dense is the default because at these sizes it is much
faster: on the 10 kHz Basic Finner campaign (5 trials, 45 770 residuals, 59 parameters)
the exact trust-region solver on the dense matrix (one SVD per iteration, about 0.2 s)
converges in 7 iterations (3 s on one quiet core), while the LSMR solver that a sparse matrix
implies had not converged after 99 iterations (13 s); see ``benchmarks/bench_fit.py``.

The data of a trial (samples after free flight, masks, noise) are a
:class:`~bayesaero.problem.data.TrialData`. The stated line of fire is added as two
pseudo-measurements per trial (:class:`~bayesaero.problem.launch.LaunchDirection`, sd
:data:`~bayesaero.problem.launch.LAUNCH_DIRECTION_SD_DEG`, the same term as the
posterior's): it fixes the one attitude combination that the magnetometer and the radar
cannot see, without affecting anything the sensors determine.

A proposal that the engine cannot integrate (the flight tumbles, V -> 0, beta or theta
near 90 deg: :class:`~bayesaero.errors.IntegrationError`) gets a large finite residual,
so that the trust-region method rejects the step and shrinks its radius instead of
crashing; every such rejection is recorded in :attr:`OutputError.failures`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from ..aero import TERMS, AeroDescription, basis, parameter_name
from ..engine import RK4, FlightCase, TrialSolution, solve
from ..errors import InputError, IntegrationError, Problem
from ..names import INITIAL_STATE_NAMES
from ..problem import LaunchDirection, ParameterLayout, TrialData
from ..vehicle import Envelope

if TYPE_CHECKING:
    from .uncertainty import Uncertainty

#: Factor between the rms residual of a failed proposal and the best rms seen so far:
#: the cost of a failed proposal is ``FAILED_COST_FACTOR**2`` times the best cost.
FAILED_COST_FACTOR = 10.0


# --------------------------------------------------------------------------- penalty


@dataclass(frozen=True, eq=False)
class EnvelopePenalty:
    """A coefficient kept between a lower and an upper bound on a (Mach, alpha_t) grid.

    The residual of grid point ``g`` is ``max(0, C_g - upper_g, lower_g - C_g) / tolerance``:
    zero inside the envelope, so it changes nothing where the constraint is not active,
    and a steep (but smooth in its square) wall outside. ``tolerance`` is a small fraction
    of the envelope width, so that a violation of one tolerance costs as much as one
    sigma of data misfit per grid point.

    Attributes
    ----------
    envelope : Envelope
        The vehicle's ``[envelope.<C>]`` table (:attr:`bayesaero.vehicle.Vehicle.envelopes`).
    mach, alpha_t : ndarray
        Grid points (flattened), alpha_t in rad.
    lower, upper : ndarray
        The bounds at the grid points.
    tolerance : float
    """

    envelope: Envelope
    mach: np.ndarray
    alpha_t: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    tolerance: float

    @property
    def coefficient(self) -> str:
        return self.envelope.coefficient

    @classmethod
    def on_grid(cls, envelope: Envelope, mach_range: tuple[float, float], alpha_t_max: float, n_mach: int = 15,
                n_alpha: int = 8, tolerance_fraction: float = 1e-3) -> "EnvelopePenalty":
        """Penalty on a regular grid covering Mach ``mach_range`` and alpha_t ``[0, alpha_t_max]`` (rad).

        ``tolerance`` is ``tolerance_fraction`` of the narrowest width of the envelope on the grid.
        """
        m, a = np.meshgrid(np.linspace(mach_range[0], mach_range[1], n_mach),
                           np.linspace(0.0, max(alpha_t_max, 1e-6), n_alpha), indexing="ij")
        lower, upper = envelope.bounds(m.ravel())
        return cls(envelope, m.ravel(), a.ravel(), lower, upper,
                   tolerance_fraction * max(float(np.min(upper - lower)), 1e-12))

    def values(self, aero: AeroDescription, values: np.ndarray) -> np.ndarray:
        """The coefficient on the grid for parameter vector ``values`` (order ``aero.parameter_names``)."""
        table = aero.tables[self.coefficient]
        B = basis(self.mach, self.alpha_t, table.mach_ref, table.alpha_bar)
        w = _table_weights(aero, values, self.coefficient)
        return B @ w

    def excess(self, c: np.ndarray) -> tuple[float, float]:
        """Largest excess of grid values ``c`` above the upper and below the lower bound (<= 0 inside)."""
        return float(np.max(c - self.upper)), float(np.max(self.lower - c))

    def residual_and_jacobian(self, aero: AeroDescription, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (n_grid,) and their derivatives w.r.t. all of ``aero.parameter_names``."""
        table = aero.tables[self.coefficient]
        B = basis(self.mach, self.alpha_t, table.mach_ref, table.alpha_bar)
        c = B @ _table_weights(aero, values, self.coefficient)
        over, under = c - self.upper, self.lower - c
        r = np.maximum(0.0, np.maximum(over, under)) / self.tolerance
        sign = np.where(over > 0, 1.0, np.where(under > 0, -1.0, 0.0)) / self.tolerance
        J = np.zeros((c.size, len(aero.parameter_names)))
        for k, term in enumerate(TERMS):
            if term in table.weights:
                J[:, aero.parameter_names.index(parameter_name(self.coefficient, term))] = sign * B[:, k]
        return r, J

    def report(self, aero: AeroDescription, values: np.ndarray) -> dict:
        """Whether the constraint is active at ``values``: extreme values on the grid and the largest violation.

        ``lower``/``upper`` as in the vehicle file (numbers, or lists over ``mach``).
        """
        c = self.values(aero, values)
        viol = float(np.max(np.maximum(0.0, np.maximum(c - self.upper, self.lower - c)), initial=0.0))
        return {
            "coefficient": self.coefficient, **self.envelope.as_dict(),
            "min_on_grid": float(c.min()), "max_on_grid": float(c.max()), "max_violation": viol,
            # Active: the optimum presses on the wall (within a few tolerances).
            "active": bool(np.any(c > self.upper - 3 * self.tolerance) or np.any(c < self.lower + 3 * self.tolerance)),
            "grid": {"mach": [float(self.mach.min()), float(self.mach.max())],
                     "alpha_t_deg": [0.0, float(np.degrees(self.alpha_t.max()))], "points": int(self.mach.size)},
        }


def _table_weights(aero: AeroDescription, values: np.ndarray, coefficient: str) -> np.ndarray:
    table = aero.tables[coefficient]
    names = aero.parameter_names
    return np.array([values[names.index(parameter_name(coefficient, t))] if t in table.weights else 0.0 for t in TERMS])


# --------------------------------------------------------------------------- problem


@dataclass
class Failure:
    """A proposal the engine could not integrate."""

    trial: str
    time_s: float
    reason: str


@dataclass
class Evaluation:
    """Residuals (and Jacobian) at one parameter vector."""

    residual: np.ndarray
    jacobian: np.ndarray | sp.csr_matrix | None
    solutions: dict[str, TrialSolution] = field(default_factory=dict)
    failure: Failure | None = None


class OutputError:
    """Weighted output-error least-squares problem over one or several trials.

    Parameters
    ----------
    data : sequence of TrialData
        The trials (one for a single fit).
    aero : AeroDescription
        Coefficient description; its weights are the start and the values of every
        parameter that is not free.
    aero_free : sequence of str, or mapping name -> mapping
        The estimated aerodynamic parameters (shared by all trials): names of
        ``aero.parameter_names`` (the weights themselves), or linear combinations of
        weights ``{"CD": {"CD0": 1.0}, "dCD/dM": {"CD0": -2.4, "CD1": 1.0}}``, whose
        values are corrections to ``aero`` (zero at the start). The single fit uses the
        latter to fit each coefficient's value and slope at the trial's mean Mach number,
        well-conditioned where the raw weights are nearly collinear.
    x0 : mapping trial id -> (9,)
        Start (and fixed values) of the initial states.
    x0_free : sequence of str or mapping trial id -> sequence
        Names of :data:`~bayesaero.dynamics.INITIAL_STATE_NAMES` estimated per trial.
    solver : RK4
        The step of every trial is fixed at construction (the solver's choice at the
        start, unless it gives ``step_s``) so that the criterion is a smooth function of
        the parameters: an automatic step would jump as the parameters move.
    launch : mapping trial id -> LaunchDirection, optional
        Line-of-fire pseudo-measurements (rows after the data rows).
    penalties : sequence of EnvelopePenalty
        Constraint rows (last; not information, excluded from the bounds).
    sparse : bool
        Return the Jacobian as CSR (block-sparse) instead of dense.

    Rows of the residual vector: every trial's radar then magnetometer rows
    (:attr:`n_data_rows` in all), the launch rows (:attr:`n_launch_rows`), the penalty rows.
    """

    def __init__(self, data: Sequence[TrialData], aero: AeroDescription, aero_free: Sequence[str],
                 x0: Mapping[str, np.ndarray], x0_free: Sequence[str] | Mapping[str, Sequence[str]] = INITIAL_STATE_NAMES,
                 *, solver: RK4 = RK4(), launch: Mapping[str, LaunchDirection] | None = None,
                 penalties: Sequence[EnvelopePenalty] = (), sparse: bool = False):
        self.data = list(data)
        self.aero = aero
        self.layout = ParameterLayout(aero, aero_free, [d.trial_id for d in self.data], x0, x0_free)
        self.aero_free = self.layout.aero_free
        self.base_values = self.layout.base_values
        self.base_x0 = self.layout.base_x0
        self.x0_free = self.layout.x0_free
        self.penalties = list(penalties)
        self.launch = {t: v for t, v in (launch or {}).items() if t in self.base_x0}
        self.sparse = sparse
        self.solvers = {}
        for d in self.data:
            h = solver.step_for(d.case, self.base_x0[d.trial_id], aero, self.base_values)
            self.solvers[d.trial_id] = replace(solver, step_s=h)
        self.n_parameters = self.layout.n_parameters
        self.n_data_rows = sum(d.n_rows for d in self.data)
        self.n_launch_rows = 2 * len(self.launch)
        self.n_penalty_rows = sum(p.mach.size for p in self.penalties)
        self.failures: list[Failure] = []
        self.n_evaluations = 0
        self._best_ms = math.inf
        self._cache_key: bytes | None = None
        self._cache: Evaluation | None = None

    # ------------------------------------------------------------------ layout
    @property
    def n_information_rows(self) -> int:
        """Rows that carry information (data and launch rows): the Cramer-Rao rows."""
        return self.n_data_rows + self.n_launch_rows

    @property
    def parameter_names(self) -> list[str]:
        """Names of ``theta``: aerodynamic weights, then ``<trial>.<x0 name>``."""
        return self.layout.names

    def pack(self, x0: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The start ``theta`` (aerodynamic parameters at the start, initial states ``x0`` or the start)."""
        return self.layout.pack(x0)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Full aerodynamic vector and initial states of every trial from ``theta``."""
        return self.layout.unpack(theta)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, theta: np.ndarray, *, sensitivities: bool = True, raise_on_failure: bool = False,
                 state_time: Mapping[str, np.ndarray] | None = None) -> Evaluation:
        """Residuals in sigma units (data rows, then penalty rows) and their Jacobian.

        Parameters
        ----------
        theta : ndarray
        sensitivities : bool
            Also compute the Jacobian.
        raise_on_failure : bool
            Raise the :class:`IntegrationError` instead of returning the large residual.
        state_time : mapping, optional
            Also return states at these times in the solutions.
        """
        values, x0 = self.unpack(theta)
        self.n_evaluations += 1
        res, rows, sols = [], [], {}
        n = self.n_parameters
        n_aero = len(self.aero_free)
        for d in self.data:
            tid = d.trial_id
            try:
                s = solve(d.case, self.aero, values, x0={tid: x0[tid]}, solver=self.solvers[tid],
                          sensitivities=sensitivities, state_time=None if state_time is None else {tid: state_time[tid]})[tid]
            except IntegrationError as exc:
                if raise_on_failure:
                    raise
                failure = Failure(exc.trial, exc.time_s, exc.reason)
                self.failures.append(failure)
                return self._failed(failure, sensitivities)
            sols[tid] = s
            res.append(d.weighted_residual(s))
            if sensitivities:
                # [aerodynamic parameters (through A) | this trial's free x0]
                rows.append((d.weighted_jacobian(s, self.layout.A, self.layout.x0_index[tid]), self.layout.offsets[tid]))
        for tid, prior in self.launch.items():
            r_l, J_l = prior.residual_and_jacobian(x0[tid])
            res.append(r_l)
            if sensitivities:
                rows.append((np.hstack([np.zeros((2, n_aero)), J_l[:, self.layout.x0_index[tid]]]), self.layout.offsets[tid]))
        for p in self.penalties:
            r_p, J_p = p.residual_and_jacobian(self.aero, values)
            res.append(r_p)
            if sensitivities:
                rows.append((J_p @ self.layout.A, None))
        r = np.concatenate(res)
        self._best_ms = min(self._best_ms, float(np.mean(r * r)) if r.size else 0.0)
        J = self._assemble(rows, n, n_aero) if sensitivities else None
        return Evaluation(r, J, sols)

    def _assemble(self, rows, n: int, n_aero: int):
        """Stack the per-trial blocks ``[shared | own x0]`` into the full Jacobian."""
        if not self.sparse:
            J = np.zeros((sum(b.shape[0] for b, _ in rows), n))
            i = 0
            for block, offset in rows:
                m = block.shape[0]
                J[i:i + m, :n_aero] = block[:, :n_aero]
                if offset is not None:
                    J[i:i + m, offset:offset + block.shape[1] - n_aero] = block[:, n_aero:]
                i += m
            return J
        vals, ri, ci = [], [], []
        i = 0
        for block, offset in rows:
            m, w = block.shape
            cmap = np.arange(n_aero)
            if offset is not None:
                cmap = np.concatenate([cmap, offset + np.arange(w - n_aero)])
            vals.append(block.ravel())
            ri.append(np.repeat(np.arange(i, i + m), w))
            ci.append(np.tile(cmap, m))
            i += m
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(i, n))

    def _failed(self, failure: Failure, sensitivities: bool) -> Evaluation:
        m = self.n_data_rows + self.n_launch_rows + self.n_penalty_rows
        level = FAILED_COST_FACTOR * math.sqrt(max(self._best_ms, 1.0)) if math.isfinite(self._best_ms) else 1e6
        r = np.full(m, level)
        J = None
        if sensitivities:
            J = sp.csr_matrix((m, self.n_parameters)) if self.sparse else np.zeros((m, self.n_parameters))
        return Evaluation(r, J, {}, failure)

    def _cached(self, theta: np.ndarray) -> Evaluation:
        key = np.asarray(theta, float).tobytes()
        if key != self._cache_key:
            self._cache = self.evaluate(theta)
            self._cache_key = key
        return self._cache

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """For ``scipy.optimize.least_squares`` ``fun`` (computes and caches the Jacobian too)."""
        return self._cached(theta).residual

    def jacobian(self, theta: np.ndarray):
        """For ``scipy.optimize.least_squares`` ``jac``."""
        return self._cached(theta).jacobian

    def split(self, r: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per trial ``(radar residuals, magnetometer residuals (n_m, 3) with nan where missing)``, sigma units."""
        out = {}
        i = 0
        for d in self.data:
            rv = r[i:i + d.n_radar]
            i += d.n_radar
            mask = d.magnetometer_mask
            k = int(mask.sum())
            rm = np.full(mask.shape, np.nan)
            rm[mask] = r[i:i + k]
            i += k
            out[d.trial_id] = (rv, rm)
        return out


# --------------------------------------------------------------------------- bounds, grids


#: States per trial on the uniform grid of fitted predictions (figures, stability, mean Mach).
STATE_SAMPLES = 1500


def state_grid(case: FlightCase, n: int = STATE_SAMPLES) -> np.ndarray:
    """Uniform times from free flight to the last sample of a case, s."""
    return np.linspace(case.t0, case.t_end, n)


def flight_ranges(solutions: Mapping[str, TrialSolution]) -> tuple[tuple[float, float], float]:
    """Mach range and largest total angle of attack (rad) of solutions that carry states."""
    machs, alphas = [], []
    for s in solutions.values():
        x = s.states
        machs.append(x[:, 0] / s.case.constants.a)
        alphas.append(np.arccos(np.clip(np.cos(x[:, 1]) * np.cos(x[:, 2]), -1.0, 1.0)))
    m = np.concatenate(machs)
    return (float(m.min()), float(m.max())), float(np.concatenate(alphas).max())


def check_bounds(names: Sequence[str], start: np.ndarray, lower: np.ndarray, upper: np.ndarray, origin: str = "bounds") -> None:
    """Raise a clear :class:`InputError` when bounds are empty or exclude the start."""
    problems = []
    for n, x, lo, hi in zip(names, start, lower, upper):
        if not lo < hi:
            problems.append(Problem(origin, f"lower bound {lo:g} must be below the upper bound {hi:g}", key=n))
        elif not lo <= x <= hi:
            problems.append(Problem(origin, f"bounds [{lo:g}, {hi:g}] exclude the start value {x:.6g}: widen them or give "
                                            "a start inside", key=n))
    if problems:
        raise InputError(problems)


# --------------------------------------------------------------------------- minimisation


@dataclass
class Minimum:
    """Outcome of :func:`minimize`.

    Attributes
    ----------
    theta : ndarray
    evaluation : Evaluation
        Residuals and Jacobian at ``theta``.
    nfev, njev : int
        Residual evaluations and Jacobian evaluations (iterations + 1).
    status : int
        ``scipy.optimize.least_squares`` status (> 0 converged, 0 evaluation limit).
    message : str
    failures : int
        Proposals rejected because the engine could not integrate them.
    """

    theta: np.ndarray
    evaluation: Evaluation
    nfev: int
    njev: int
    status: int
    message: str
    failures: int

    @property
    def converged(self) -> bool:
        return self.status > 0

    @property
    def n_iterations(self) -> int:
        return max(self.njev - 1, 0)

    @property
    def cost(self) -> float:
        """``sum r^2`` over data and penalty rows (chi-square plus penalty)."""
        r = self.evaluation.residual
        return float(r @ r)


def minimize(problem: OutputError, theta0: np.ndarray, lower: np.ndarray, upper: np.ndarray, x_scale: np.ndarray | str,
             *, max_nfev: int = 200, ftol: float = 1e-8, xtol: float = 1e-8, gtol: float = 1e-8) -> Minimum:
    """Trust-region-reflective least squares (``scipy.optimize.least_squares``, ``method="trf"``).

    The start must integrate (its :class:`IntegrationError` is raised: a start that tumbles
    is an input problem, not an optimiser's); later proposals that do not integrate are
    rejected through their large residual. With a dense Jacobian the trust-region
    subproblem is solved exactly (SVD), with a sparse one by LSMR.
    """
    from scipy.optimize import least_squares

    theta0 = np.clip(np.asarray(theta0, float), lower, upper)
    start = problem.evaluate(theta0, raise_on_failure=True)
    problem._cache_key, problem._cache = theta0.tobytes(), start
    n_fail = len(problem.failures)
    sol = least_squares(problem.residual, theta0, jac=problem.jacobian, bounds=(lower, upper), x_scale=x_scale,
                        method="trf", tr_solver="lsmr" if problem.sparse else "exact", max_nfev=max_nfev,
                        ftol=ftol, xtol=xtol, gtol=gtol)
    ev = problem._cached(sol.x)
    if ev.failure is not None:  # cannot happen for an accepted step; keep the start then
        sol.x, ev = theta0, start
    return Minimum(np.asarray(sol.x, float), ev, int(sol.nfev), int(sol.njev or 0), int(sol.status), str(sol.message),
                   len(problem.failures) - n_fail)


def refit_noise(data: TrialData, rv: np.ndarray, rm: np.ndarray) -> TrialData:
    """Noise levels re-estimated from fit residuals (sigma units) where the trial gives none.

    ``sigma_new = sigma_old * rms(residual)`` per instrument: equivalent to scaling the
    Cramer-Rao covariance by the reduced chi-square of that channel.
    """
    sr, sm = data.sigma_radar, data.sigma_magnetometer
    if data.radar_noise_estimated and rv.size:
        sr *= float(np.sqrt(np.mean(rv * rv)))
    if data.magnetometer_noise_estimated and np.isfinite(rm).any():
        sm *= float(np.sqrt(np.nanmean(rm * rm)))
    return data.with_noise(sr, sm)


@dataclass
class SelectedFit:
    """Outcome of :func:`fit_selected`."""

    problem: OutputError
    minimum: Minimum
    uncertainty: "Uncertainty"
    held: dict[str, str]
    data: list[TrialData]
    n_iterations: int
    failures: int


def fit_selected(make_problem, data: Sequence[TrialData], free, x0: Mapping[str, np.ndarray],
                 magnitude: Mapping[str, float], bounds, x_scale, *, max_nfev: int, rcond: float,
                 max_relative_sd: float, max_rounds: int = 3) -> SelectedFit:
    """Least squares over the aerodynamic parameters the data determine (and every free x0).

    1. At the start, the Cramer-Rao analysis of all ``free`` parameters names those that
       the data cannot determine; they are held at their start values.
    2. The rest is fitted (:func:`minimize`); noise levels that the trial files do not
       give are re-estimated from the residuals and the fit repeated once from there.
    3. If the bounds at the optimum flag further parameters, they are held at their
       start values too and the fit is repeated from the last point (at most
       ``max_rounds`` rounds).

    Parameters
    ----------
    make_problem : callable
        ``(free, data, x0) -> OutputError`` with ``free`` a subset of ``free`` (same kind:
        names or mapping), always on the same start description, so that a parameter's
        value means the same in every round.
    data : sequence of TrialData
    free : sequence of str or mapping
        Candidate aerodynamic parameters (see :class:`OutputError`).
    x0 : mapping
        Start initial states per trial.
    magnitude : mapping
        Expected magnitude of every parameter name of the problems (``CD0``, ``case1.V0``).
    bounds : callable
        ``(names, theta) -> (lower, upper)``.
    x_scale : callable
        ``(magnitudes) -> x_scale``.
    """
    from .uncertainty import cramer_rao

    def subset(keep):
        return {k: free[k] for k in keep} if isinstance(free, Mapping) else list(keep)

    data = list(data)
    probe = make_problem(subset(list(free)), data, x0)
    theta = dict(zip(probe.parameter_names, probe.pack()))
    ev = probe.evaluate(probe.pack(), raise_on_failure=True)
    names = probe.parameter_names
    mags = np.array([magnitude[n] for n in names])
    pre = cramer_rao(ev.jacobian[: probe.n_information_rows], names, probe.pack(), mags, rcond=rcond,
                     max_relative_sd=max_relative_sd, holdable=list(free))
    held = {n: r for n, r in pre.reasons.items() if n in free}
    iterations = failures = 0

    def run(problem):
        nonlocal iterations, failures
        names = problem.parameter_names
        th0 = np.array([theta[n] for n in names])
        lo, hi = bounds(names, th0)
        m = minimize(problem, th0, lo, hi, x_scale(np.array([magnitude[n] for n in names])), max_nfev=max_nfev)
        iterations += m.n_iterations
        failures += m.failures
        theta.update(zip(names, m.theta))
        return m

    for _ in range(max_rounds):
        current = [n for n in free if n not in held]
        _, x0_now = probe.unpack(np.array([theta[n] for n in probe.parameter_names]))
        problem = make_problem(subset(current), data, x0_now)
        m = run(problem)
        if any(d.radar_noise_estimated or d.magnetometer_noise_estimated for d in data):
            parts = problem.split(m.evaluation.residual)
            data = [refit_noise(d, *parts[d.trial_id]) for d in data]
            _, x0_now = problem.unpack(m.theta)
            problem = make_problem(subset(current), data, x0_now)
            m = run(problem)
        names = problem.parameter_names
        k = problem.n_information_rows
        unc = cramer_rao(m.evaluation.jacobian[:k], names, m.theta, np.array([magnitude[n] for n in names]),
                         residual=m.evaluation.residual[:k], rcond=rcond, max_relative_sd=max_relative_sd,
                         holdable=current)
        new = {n: r for n, r in unc.reasons.items() if n in current}
        if not new:
            break
        held.update(new)
        reached = {n: theta[n] for n in new}
        for n in new:  # back to the start value
            theta[n] = dict(zip(probe.parameter_names, probe.pack()))[n]
        _, x0_try = probe.unpack(np.array([theta[n] for n in probe.parameter_names]))
        nxt = make_problem(subset([n for n in free if n not in held]), data, x0_try)
        try:
            nxt.evaluate(np.array([theta[n] for n in nxt.parameter_names]), sensitivities=False, raise_on_failure=True)
        except IntegrationError:
            # The start values of the newly held parameters do not fly with the others' fitted
            # values (e.g. the flight tumbles): hold them where this round left them instead.
            theta.update(reached)
    return SelectedFit(problem, m, unc, held, data, iterations, failures)
