"""The single fit (thesis 3.5, step 1): every trial on its own, coefficients in tabular form.

Per trial the initial state ``x0`` (9 values) and, for every aerodynamic coefficient of
the vehicle description (``CD, CLa, Clp, Cld, Cma, Cmq``), its value at the trial's mean
Mach number are fitted to the radar and magnetometer, weighted by their noise. The value
reported is the coefficient at the trial's mean Mach number and zero incidence about the
vehicle's reference c.g.; ``Cma`` also about the model's own c.g. (``Cma_cg``), as in
thesis table 4.3 and for eq. 4.3.

How a coefficient may vary *within* the trial:

* ``shape="nominal"`` (default): about its fitted value the coefficient follows the
  vehicle description's Mach and incidence terms; ``shape="constant"`` is the strict
  tabular form (constant over the flight).
* ``slopes=True`` (default): the Mach slope at the mean Mach number is fitted too where
  the trial determines it (otherwise it is held and reported "not determined").

Why: the roll rate of a canted-fin model tracks ``p_eq ~ V Cld / Clp``, and this ratio
changes by a few per cent over a 0.3 s flight. A strictly constant (or wrongly shaped)
model then misses the roll phase by up to several radians at the end of the flight; the
radial magnetometers see the phase to a few milliradians, so the misfit leaks into the
drag and the criterion becomes multimodal (seen on the built-in Basic Finner trials with
coefficients 6-25 % off nominal: reduced chi-square up to 9 without slopes, about 1 with them).

The fitted parameters are the *value* ``C`` and the *slope* ``dC/dM`` at the mean Mach
number, as corrections to the start description (a linear combination of the table's
constant and Mach weights, :class:`~bayesaero.fit.residuals.OutputError`): the raw weights
are nearly collinear over one trial's narrow Mach range.

The fit runs in two stages from :func:`~bayesaero.fit.first_guess.first_guess`: the
initial state alone with the coefficients held (nearly linear, recovers the yaw; started
from the best point of a grid of incidences and rates sized by the yaw the axial
magnetometer shows, :func:`transverse_start`), then
everything (:func:`~bayesaero.fit.residuals.fit_selected`). Before the second stage the
Cramer-Rao analysis at the stage-1 point names the parameters that the trial cannot
determine (``Cld`` without fin cant, ``CLa`` of a model near the reference c.g., slopes);
they are held at their start values and reported "not determined" instead of wandering
off. With known noise, a trial whose reduced chi-square stays above ``restart_chi2`` (a
local minimum from a poor yaw first guess) is fitted again from the vehicle's nominal
moments and the better fit kept; so is a trial whose start from the first guess cannot be
integrated (the model tumbles), whatever its noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..aero import AeroDescription, CoefficientTable
from ..campaign import Campaign
from ..dynamics import body_velocity, euler_to_dcm_EB
from ..engine import RK4, TrialSolution
from ..errors import InputError, IntegrationError, Problem
from ..names import INITIAL_STATE_NAMES
from ..problem import LAUNCH_DIRECTION_SD_DEG, LaunchDirection, TrialData, trial_data, x0_parameter
from ..stability import cma_at_cg
from ..vehicle import Envelope
from .first_guess import FirstGuess, first_guess, nominal_constants
from .derived import residuals_of, trial_costs
from .residuals import (EnvelopePenalty, Minimum, OutputError, check_bounds, fit_selected, flight_ranges, minimize,
                        state_grid)
from .uncertainty import DETERMINED, Uncertainty, coefficient_sd, with_held, x0_magnitudes

#: Default bounds of the initial state about the start: keep proposals physical.
X0_HALF_WIDTH = {"alpha0": 0.6, "beta0": 0.6, "theta0": 0.5, "psi0": 0.5}

#: Levels of the transverse start grid (:func:`transverse_start`), in units of the yaw
#: amplitude seen by the axial magnetometer (angles) and of that amplitude times the fast
#: yaw frequency (rates).
TRANSVERSE_LEVELS = (-1.0, 0.0, 1.0)


def attitude_along(alpha: float, beta: float, phi: float, theta: float, psi: float) -> tuple[float, float]:
    """Pitch and yaw attitude (rad) at which a body with incidence ``alpha``, ``beta`` flies
    along the body x axis of attitude ``(phi, theta, psi)`` (the flight path kept, the body
    turned about an axis normal to it, so the roll changes only to second order).
    """
    v = np.asarray(body_velocity(1.0, alpha, beta), float)
    axis = np.cross([1.0, 0.0, 0.0], v)
    s, c = float(np.linalg.norm(axis)), float(v[0])
    if s < 1e-12:
        return theta, psi
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    Q = np.eye(3) + s * K + (1.0 - c) * (K @ K)       # Rodrigues: Q e_x = v
    R = np.asarray(euler_to_dcm_EB(phi, theta, psi), float) @ Q.T
    return float(-math.asin(np.clip(R[2, 0], -1.0, 1.0))), float(math.atan2(R[1, 0], R[0, 0]))


def transverse_start(stage1: OutputError, tid: str, fg: FirstGuess, trial) -> np.ndarray:
    """Stage 1's start: the first guess's x0 with the best of a grid of incidences and rates.

    The first guess starts alpha0, beta0, q0 and r0 at zero; from there stage 1 (a local
    least-squares search on a periodic signal) stays in a wrong minimum when the model
    leaves the launcher with a large yaw or pitch rate (calibration replicate 15: q0 = -24
    rad/s, beta0 = -6 deg; reduced chi-square 4e4 at the end). The axial magnetometer's yaw
    fit gives the size of the motion: the modes' amplitude in ``hx`` at the start over the
    Earth field across the flight path is the incidence amplitude ``delta``, and the fast
    yaw frequency (rad/s) times it the rate amplitude. The grid is ``TRANSVERSE_LEVELS`` of
    ``delta`` (alpha0, beta0, with the attitude turned so that the flight path stays the
    line of fire: :func:`attitude_along`) and of the rate amplitude (q0, r0): 81
    value-only integrations; the candidate of least cost starts stage 1. Without a yaw
    estimate (no oscillation seen) the zero start stands.
    """
    import itertools

    th = stage1.pack()
    yaw = fg.yaw
    if yaw is None:
        return th
    phi, theta, psi = (float(v) for v in fg.x0[6:9])
    e = np.asarray(euler_to_dcm_EB(phi, theta, psi), float)[:, 0]  # the line of fire (body x axis)
    H = np.asarray(trial.earth_field, float)
    h_perp = float(np.linalg.norm(H - (H @ e) * e))
    if h_perp <= 0.05 * float(np.linalg.norm(H)):
        return th
    delta = min(yaw.amplitude_start / h_perp, X0_HALF_WIDTH["alpha0"])
    rate = yaw.omega_fast * float(fg.x0[0]) * delta
    names = stage1.parameter_names
    at = {n: names.index(x0_parameter(tid, n)) for n in ("alpha0", "beta0", "q0", "r0", "theta0", "psi0")}

    def cost(theta_vec):
        ev = stage1.evaluate(theta_vec, sensitivities=False)
        return math.inf if ev.failure is not None else float(ev.residual @ ev.residual)

    best, best_cost = th, cost(th)
    for la, lb, lq, lr in itertools.product(TRANSVERSE_LEVELS, repeat=4):
        if not (la or lb or lq or lr):
            continue
        cand = th.copy()
        a, b = la * delta, lb * delta
        cand[at["alpha0"]], cand[at["beta0"]] = a, b
        cand[at["q0"]], cand[at["r0"]] = lq * rate, lr * rate
        cand[at["theta0"]], cand[at["psi0"]] = attitude_along(a, b, phi, theta, psi)
        c = cost(cand)
        if c < best_cost:
            best, best_cost = cand, c
    return best


@dataclass
class TrialFit:
    """Single-fit result of one trial.

    Attributes
    ----------
    trial_id : str
    mach_mean : float
        Time mean of ``V / a`` along the flight after stage 1: the Mach number at which
        the values and slopes are fitted and reported.
    alpha_t_mean_deg : float
    x0 : ndarray (9,)
    coefficients : dict
        Coefficient -> ``{"estimate", "sd", "status"}`` at ``(mach_mean, 0)``, reference
        c.g.; plus ``"Cma_cg"`` about the model's c.g.
    uncertainty : Uncertainty
        Over the fitted weights (``CD0``, ...) and ``x0`` names.
    aero : AeroDescription
        The trial's fitted description (its shape and fitted constant terms).
    solution : TrialSolution
        Fitted prediction with states at the radar times.
    data : TrialData
    minimum : Minimum
        Of the last stage.
    first_guess : FirstGuess
    n_iterations : int
        Over both stages.
    notes : list of str
    """

    trial_id: str
    mach_mean: float
    alpha_t_mean_deg: float
    x0: np.ndarray
    coefficients: dict[str, dict]
    uncertainty: Uncertainty
    aero: AeroDescription
    solution: TrialSolution
    data: TrialData
    minimum: Minimum
    first_guess: FirstGuess
    n_iterations: int
    envelope: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def converged(self) -> bool:
        return self.minimum.converged

    @property
    def noise(self) -> tuple[float, float]:
        return self.data.sigma_radar, self.data.sigma_magnetometer


def _sigma_body(trial, sigma: float) -> float:
    """Magnetometer noise in body-axis units (a raw frame scales it by the sensor gain)."""
    return sigma / trial.magnetometer_calibration.noise_gain


def resolve_bounds(names: Sequence[str], start: np.ndarray, user: Mapping[str, tuple[float, float]] | None,
                   defaults: Mapping[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound vectors: user bounds over the defaults, checked against the start.

    A user key applies to the parameter of that name, and ``"V0"`` to every ``<trial>.V0``.
    Default bounds are built around the start and never exclude it.
    """
    lower = np.full(len(names), -np.inf)
    upper = np.full(len(names), np.inf)
    for i, n in enumerate(names):
        if n in defaults:
            lower[i], upper[i] = defaults[n]
    hit = []
    for key, (lo, hi) in (user or {}).items():
        for i, n in enumerate(names):
            if n == key or n.split(".", 1)[-1] == key:
                lower[i], upper[i] = float(lo), float(hi)
                hit.append(i)
    check_bounds([names[i] for i in hit], start[hit], lower[hit], upper[hit])
    return lower, upper


def x_scales(magnitude: np.ndarray, x_scale: str | np.ndarray) -> np.ndarray | str:
    """``x_scale`` for least_squares: ``"magnitude"`` -> 10 % of the expected magnitudes, else passed on."""
    if isinstance(x_scale, str) and x_scale == "magnitude":
        return 0.1 * np.asarray(magnitude, float)
    return x_scale


class SingleFit:
    """Single fit of every trial of a campaign (thesis 3.5, step 1).

    Parameters
    ----------
    coefficients : sequence of str, optional
        Coefficients to fit (default: every coefficient of the vehicle description);
        the others are held at their first guess.
    shape : {"nominal", "constant"}
        Variation of each coefficient within a trial (module docstring).
    slopes : bool
        Also fit each coefficient's Mach slope within the trial (its ``1`` term) where the
        trial determines it (module docstring).
    solver : RK4
    x0 : mapping trial id -> mapping, optional
        Hand-given starts of initial states (``{"case1": {"alpha0": 0.05}}``), overriding
        the automatic first guess.
    start : mapping, optional
        Hand-given starts of coefficients at the mean Mach number, for every trial
        (``{"Cma": -20.0}``) or per trial (``{"case1": {"Cma": -20.0}}``).
    bounds : mapping, optional
        ``name -> (lower, upper)`` for coefficients (``"Cmq"``) or initial states
        (``"V0"`` for every trial, ``"case1.V0"`` for one).
    envelope : bool
        Keep ``Cmq`` (or any coefficient with an ``[envelope.<C>]`` table in the vehicle
        description) inside its envelope along the flight.
    max_nfev : int
        Residual evaluations per stage.
    x_scale : "magnitude", "jac" or array
        Parameter scaling of the trust region.
    rcond, max_relative_sd : float
        "Not determined" thresholds (:func:`~bayesaero.fit.uncertainty.cramer_rao`).
    launch_direction_sd_deg : float or None
        sd of the stated line of fire (:class:`~bayesaero.problem.launch.LaunchDirection`),
        deg; default the posterior's :data:`~bayesaero.problem.launch.LAUNCH_DIRECTION_SD_DEG`.
        None: not used (then one attitude combination is usually not determined).
    restart_chi2 : float or None
        With known noise, a trial whose reduced chi-square ends above this is fitted again
        from the vehicle's nominal ``Cma``, ``Cmq`` (a poor first guess of the yaw can lead
        to a local minimum), and the better fit is kept. None: never.

    Attributes
    ----------
    results_ : dict trial id -> TrialFit
    estimates_ : dict trial id -> dict
        Coefficient values at the mean Mach number and x0 values.
    x0_ : dict trial id -> ndarray (9,)
    coefficients_ : dict trial id -> dict
    covariance_, correlation_ : dict trial id -> ndarray
    cost_ : dict trial id -> dict
    noise_ : dict trial id -> (sigma_radar, sigma_magnetometer)
    n_iterations_ : dict trial id -> int
    converged_ : bool
        Every trial converged.
    """

    def __init__(self, coefficients: Sequence[str] | None = None, *, shape: str = "nominal", solver: RK4 = RK4(),
                 x0: Mapping[str, Mapping[str, float]] | None = None, start: Mapping[str, Any] | None = None,
                 bounds: Mapping[str, tuple[float, float]] | None = None, envelope: bool = True, max_nfev: int = 200,
                 x_scale: str | np.ndarray = "magnitude", rcond: float = 1e-9, max_relative_sd: float = 1.0,
                 launch_direction_sd_deg: float | None = LAUNCH_DIRECTION_SD_DEG, slopes: bool = True,
                 restart_chi2: float | None = 2.0):
        self.coefficients = coefficients
        self.shape = shape
        self.slopes = slopes
        self.restart_chi2 = restart_chi2
        self.solver = solver
        self.x0 = x0
        self.start = start
        self.bounds = bounds
        self.envelope = envelope
        self.max_nfev = max_nfev
        self.x_scale = x_scale
        self.rcond = rcond
        self.max_relative_sd = max_relative_sd
        self.launch_direction_sd_deg = launch_direction_sd_deg

    # ------------------------------------------------------------------ checks
    def _check(self, campaign: Campaign) -> list[str]:
        problems = []
        if self.shape not in ("nominal", "constant"):
            problems.append(Problem("shape", f"must be 'nominal' or 'constant', got {self.shape!r}", key="shape"))
        have = list(campaign.vehicle.aero.tables)
        coefs = list(self.coefficients) if self.coefficients is not None else have
        where = str(campaign.vehicle.path or campaign.vehicle.name)
        for c in coefs:
            if c not in have:
                problems.append(Problem("--parameters", f"coefficient {c!r} is not in the vehicle description {where} "
                                                        f"(it has {', '.join(have)})", key=c))
        for tid in (self.x0 or {}):
            if tid not in campaign.trials:
                problems.append(Problem("x0", f"no trial {tid!r} in the campaign", key=tid))
            else:
                for n in self.x0[tid]:
                    if n not in INITIAL_STATE_NAMES:
                        problems.append(Problem("x0", f"unknown initial state; known: {', '.join(INITIAL_STATE_NAMES)}", key=x0_parameter(tid, n)))
        known = set(have) | set(INITIAL_STATE_NAMES) | {x0_parameter(t, n) for t in campaign.trials for n in INITIAL_STATE_NAMES}
        for k in (self.bounds or {}):
            if k not in known:
                problems.append(Problem("bounds", "unknown parameter: give a coefficient (CD, Cma, ...) or an initial "
                                                  "state (V0, or case1.V0)", key=k))
        if problems:
            raise InputError(problems)
        return coefs

    # ------------------------------------------------------------------ fit
    def fit(self, campaign: Campaign) -> "SingleFit":
        """Fit every trial; returns self."""
        coefs = self._check(campaign)
        envelope = dict(campaign.vehicle.envelopes) if self.envelope else {}
        self.results_: dict[str, TrialFit] = {}
        for tid, trial in campaign.trials.items():
            try:
                result = self._fit_trial(trial, campaign.vehicle, coefs, envelope)
            except IntegrationError as exc:
                # The automatic first guess of the moments can make the start, or stage 2's
                # start, tumble (a pitch stiffness or damping from a yaw fit of few cycles).
                # The vehicle's nominal moments fly a stable model; if they fail too, the start
                # is an input problem and the first error stands.
                try:
                    result = self._fit_trial(trial, campaign.vehicle, coefs, envelope, nominal_moments=True)
                except IntegrationError:
                    raise exc from None
                result.notes.append(f"the start from the automatic first guess could not be integrated ({exc}); "
                                    "started from the nominal moments")
            else:
                chi2 = result.uncertainty.reduced_chi2
                known = not (result.data.radar_noise_estimated or result.data.magnetometer_noise_estimated)
                if known and self.restart_chi2 is not None and chi2 > self.restart_chi2:
                    # A misfit far above the noise: a local minimum from a poor first guess of
                    # the moments. Start again from the vehicle's nominal moments; keep the better.
                    try:
                        again = self._fit_trial(trial, campaign.vehicle, coefs, envelope, nominal_moments=True)
                    except IntegrationError as exc:
                        result.notes.append(f"reduced chi-square {chi2:.3g} from the automatic first guess; the "
                                            f"restart from the nominal moments could not be integrated ({exc})")
                    else:
                        better = again.uncertainty.reduced_chi2 < chi2
                        result = again if better else result
                        result.notes.append(f"reduced chi-square {chi2:.3g} from the automatic first guess; restarted "
                                            f"from the nominal moments ({again.uncertainty.reduced_chi2:.3g}), kept "
                                            f"the {'restart' if better else 'first fit'}")
            self.results_[tid] = result
        self.estimates_ = {t: {**{c: v["estimate"] for c, v in r.coefficients.items()},
                               **dict(zip(INITIAL_STATE_NAMES, map(float, r.x0)))} for t, r in self.results_.items()}
        self.x0_ = {t: r.x0 for t, r in self.results_.items()}
        self.coefficients_ = {t: {c: v["estimate"] for c, v in r.coefficients.items()} for t, r in self.results_.items()}
        self.covariance_ = {t: r.uncertainty.covariance for t, r in self.results_.items()}
        self.correlation_ = {t: r.uncertainty.correlation for t, r in self.results_.items()}
        self.cost_ = {t: trial_costs(r.data, *residuals_of(r.data, r.solution)) for t, r in self.results_.items()}
        self.noise_ = {t: r.noise for t, r in self.results_.items()}
        self.n_iterations_ = {t: r.n_iterations for t, r in self.results_.items()}
        self.converged_ = all(r.converged for r in self.results_.values())
        return self

    def _start_aero(self, vehicle, fg: FirstGuess, tid: str) -> tuple[AeroDescription, dict[str, float]]:
        """Description whose value at ``(mach_mean, 0)`` is the start of every coefficient."""
        start = dict(fg.coefficients)
        hand = dict(self.start or {})
        per_trial = hand.pop(tid, {}) if isinstance(hand.get(tid), Mapping) else {}
        hand = {k: v for k, v in hand.items() if not isinstance(v, Mapping)}
        start.update({k: float(v) for k, v in {**hand, **per_trial}.items()})
        # A Mach slope the signals showed (the roll fit's Clp) corrects the start's shape.
        slope = {c: v for c, v in fg.slope_corrections.items() if c not in hand and c not in per_trial}
        if self.shape == "constant":
            weights = lambda c: {"0": start[c], "1": slope.get(c, 0.0)} if self.slopes else {"0": start[c]}  # noqa: E731
            tables = {c: CoefficientTable(c, weights(c), mach_ref=fg.mach_mean) for c in vehicle.aero.tables}
            return AeroDescription(tables), start
        aero = vehicle.aero
        vals = aero.values
        upd = {f"{c}0": vals.get(f"{c}0", 0.0) + start[c] - float(aero.evaluate(c, fg.mach_mean, 0.0)) for c in aero.tables}
        for c, ds in slope.items():
            if f"{c}1" in vals:  # value at the mean Mach number kept
                upd[f"{c}1"] = vals[f"{c}1"] + ds
                upd[f"{c}0"] -= ds * (fg.mach_mean - aero.tables[c].mach_ref)
        missing = [c for c in aero.tables if f"{c}0" not in vals]
        if missing:
            # A table without a constant term gets one (zero nominal) to carry the fitted value.
            tables = dict(aero.tables)
            for c in missing:
                tables[c] = replace(tables[c], weights={**tables[c].weights, "0": 0.0})
            aero = AeroDescription(tables)
        return aero.with_values(upd), start

    def _fit_trial(self, trial, vehicle, coefs: list[str], envelope: Mapping[str, Envelope],
                   nominal_moments: bool = False) -> TrialFit:
        tid = trial.id
        notes: list[str] = []
        data = trial_data(trial, vehicle)
        fg = first_guess(trial, vehicle, _sigma_body(trial, data.sigma_magnetometer), self.shape, envelope)
        if nominal_moments:
            nominal = nominal_constants(vehicle, fg.mach_mean)
            fg = replace(fg, coefficients={**fg.coefficients, **{c: nominal[c] for c in ("Cma", "Cmq") if c in nominal}})
        notes += list(fg.notes)
        aero, start = self._start_aero(vehicle, fg, tid)
        x0 = self._start_x0(fg, tid)
        mach = fg.mach_mean

        # Stage 1: initial state only.
        launch = {tid: LaunchDirection.of_trial(trial, self.launch_direction_sd_deg)} if self.launch_direction_sd_deg else {}
        stage1, m1, x0_defaults = self._fit_initial_state(trial, data, aero, fg, x0, launch)
        _, x0_map = stage1.unpack(m1.theta)
        x0 = x0_map[tid]
        iterations = m1.n_iterations

        # Stage 2: everything the trial determines, as value and Mach slope of each
        # coefficient at the trial's mean Mach number (corrections to the start).
        sols = stage1.evaluate(m1.theta, sensitivities=False, state_time={tid: state_grid(data.case)}).solutions
        mrange, at_max = flight_ranges(sols)
        mach = float(np.mean(sols[tid].states[:, 0])) / data.case.constants.a
        envelope_coefs = [c for c in envelope if c in coefs]
        penalties = [EnvelopePenalty.on_grid(envelope[c], mrange, at_max) for c in envelope_coefs]
        aero = self._clip_into_envelope(aero, penalties, notes)
        free = self._parameters(aero, coefs, mach)
        magnitude = self._magnitudes(aero, free, mrange, at_max)
        magnitude.update(zip((x0_parameter(tid, n) for n in INITIAL_STATE_NAMES), x0_magnitudes(x0)))
        user = self._coef_bounds(tid, aero, mach)

        def make_problem(free_now, data_now, x0_now):
            return OutputError(data_now, aero, free_now, x0_now, solver=self.solver, launch=launch, penalties=penalties)

        sel = fit_selected(make_problem, [data], free, {tid: x0}, magnitude,
                           lambda names, th: resolve_bounds(names, th, user, x0_defaults),
                           lambda mags: x_scales(mags, self.x_scale), max_nfev=self.max_nfev, rcond=self.rcond,
                           max_relative_sd=self.max_relative_sd)
        problem, m2, held, data = sel.problem, sel.minimum, sel.held, sel.data[0]
        iterations += sel.n_iterations
        values, x0_map = problem.unpack(m2.theta)
        x0 = x0_map[tid]
        fitted = aero.with_values(dict(zip(aero.parameter_names, values)))
        unc = with_held(sel.uncertainty, held, list(free) + [x0_parameter(tid, n) for n in INITIAL_STATE_NAMES],
                        {n: 0.0 for n in free})
        # Fitted prediction with states, for costs, stability and figures.
        sol = problem.evaluate(m2.theta, sensitivities=False, state_time={tid: state_grid(data.case)}).solutions[tid]
        states = sol.states
        at = np.arccos(np.clip(np.cos(states[:, 1]) * np.cos(states[:, 2]), -1, 1))
        coefficients = self._tabular(fitted, unc, trial, vehicle, mach)
        if m1.failures or sel.failures:
            notes.append(f"{m1.failures + sel.failures} proposals could not be integrated and were rejected")
        if not m2.converged:
            notes.append(f"not converged: {m2.message}")
        env = [p.report(fitted, fitted.vector) for p in penalties]
        return TrialFit(tid, mach, float(np.degrees(at.mean())), x0, coefficients, unc, fitted, sol, data, m2, fg,
                        iterations, env, notes)

    def _fit_initial_state(self, trial, data: TrialData, aero: AeroDescription, fg: FirstGuess, x0: np.ndarray,
                           launch: Mapping[str, Any]) -> tuple[OutputError, Minimum, dict[str, tuple[float, float]]]:
        """Stage 1: the initial state alone under ``aero``, from the grid start of :func:`transverse_start`.

        Returns the problem, its minimum and the default x0 bounds (around ``x0``).
        """
        tid = trial.id
        x0_lo = {n: (x0[i] - w, x0[i] + w) for i, n in enumerate(INITIAL_STATE_NAMES) if (w := X0_HALF_WIDTH.get(n))}
        x0_lo["V0"] = (0.8 * x0[0], 1.2 * x0[0])
        x0_defaults = {x0_parameter(tid, n): v for n, v in x0_lo.items()}
        stage1 = OutputError([data], aero, [], {tid: x0}, solver=self.solver, launch=launch)
        th = transverse_start(stage1, tid, fg, trial)
        lo, hi = resolve_bounds(stage1.parameter_names, th, self._x0_bounds(tid), x0_defaults)
        m1 = minimize(stage1, th, lo, hi, x_scales(x0_magnitudes(x0), self.x_scale), max_nfev=self.max_nfev)
        return stage1, m1, x0_defaults

    def initial_state(self, trial, aero: AeroDescription, launch: Mapping[str, Any] | None = None) -> np.ndarray:
        """The trial's initial state (9,) fitted alone under the description ``aero`` (stage 1).

        For a multiple fit whose start weights differ from those of the trial's own single
        fit (:meth:`MultipleFit.fit`, a single fit that did not match its data). Starts
        from the trial's first guess (:attr:`results_`) and the grid of
        :func:`transverse_start`.

        Raises
        ------
        IntegrationError
            When no start of the grid flies under ``aero``.
        """
        r = self.results_[trial.id]
        stage1, m1, _ = self._fit_initial_state(trial, r.data, aero, r.first_guess,
                                                self._start_x0(r.first_guess, trial.id), dict(launch or {}))
        return stage1.unpack(m1.theta)[1][trial.id]

    def _start_x0(self, fg: FirstGuess, tid: str) -> np.ndarray:
        """The first guess's initial state with the user's ``x0`` values put in."""
        x0 = fg.x0.copy()
        for n, v in (self.x0 or {}).get(tid, {}).items():
            x0[INITIAL_STATE_NAMES.index(n)] = float(v)
        return x0

    def _x0_bounds(self, tid: str) -> dict[str, tuple[float, float]]:
        out = {}
        for k, v in (self.bounds or {}).items():
            if k in INITIAL_STATE_NAMES:
                out[k] = v
            elif k.startswith(f"{tid}.") and k.split(".", 1)[1] in INITIAL_STATE_NAMES:
                out[k.split(".", 1)[1]] = v
        return out

    def _coef_bounds(self, tid: str, aero: AeroDescription, mach: float) -> dict[str, tuple[float, float]]:
        """User bounds on coefficient values (at the mean Mach number) as bounds on their corrections.

        Raises
        ------
        InputError
            When the bounds exclude the start value.
        """
        out = self._x0_bounds(tid)
        names, starts, lows, highs = [], [], [], []
        for k, (lo, hi) in (self.bounds or {}).items():
            if k in aero.tables:
                value = float(aero.evaluate(k, mach, 0.0))
                names.append(f"{tid}: {k}")
                starts.append(value)
                lows.append(float(lo))
                highs.append(float(hi))
                out[k] = (float(lo) - value, float(hi) - value)
        check_bounds(names, np.array(starts), np.array(lows), np.array(highs))
        return out

    def _clip_into_envelope(self, aero: AeroDescription, penalties: Sequence[EnvelopePenalty], notes: list[str]) -> AeroDescription:
        """Move a start that lies outside an envelope onto its nearest edge (the penalty's wall is steep)."""
        for p in penalties:
            over, under = p.excess(p.values(aero, aero.vector))
            shift = -over if over > 0 else (under if under > 0 else 0.0)
            if shift:
                name = f"{p.coefficient}0"
                notes.append(f"start of {p.coefficient} moved by {shift:.3g} into its envelope {p.envelope.describe()}")
                aero = aero.with_values({name: aero.values[name] + shift})
        return aero

    def _parameters(self, aero: AeroDescription, coefs: Sequence[str], mach: float) -> dict[str, dict[str, float]]:
        """Stage-2 parameters as combinations of weights: value ``C`` and slope ``dC/dM`` at ``mach``.

        ``C`` moves the constant term; ``dC/dM`` the Mach term with the constant term
        compensating, so that it leaves the value at ``mach`` unchanged.
        """
        out: dict[str, dict[str, float]] = {}
        for c in coefs:
            table = aero.tables[c]
            out[c] = {f"{c}0": 1.0}
            if self.slopes and "1" in table.weights:
                out[f"d{c}/dM"] = {f"{c}1": 1.0, f"{c}0": -(mach - table.mach_ref)}
        return out

    @staticmethod
    def _magnitudes(aero: AeroDescription, free: Mapping[str, Any], mrange: tuple[float, float], at_max: float) -> dict[str, float]:
        """Expected magnitudes: ``max |C|`` over the trial, and that over half the trial's Mach span for a slope."""
        m = np.linspace(mrange[0], mrange[1], 9)
        out = {}
        for name in free:
            c = name[1:-3] if name.startswith("d") and name.endswith("/dM") else name
            c_max = float(np.max(np.abs(aero.evaluate(c, m, np.linspace(0.0, at_max, 9)))))
            c_max = c_max if c_max > 0 else 1.0
            out[name] = c_max if name == c else c_max / max(0.5 * (mrange[1] - mrange[0]), 0.01)
        return out

    def _tabular(self, fitted: AeroDescription, unc: Uncertainty, trial, vehicle, mach: float) -> dict[str, dict]:
        """Coefficient values at ``(mach, 0)`` with their sd, slopes, and ``Cma_cg``.

        The value parameter of a coefficient is its correction at ``mach`` (the slope
        parameter does not move it there), so its sd is the value's sd.
        """
        out = {}
        names = list(unc.names)
        cov = np.nan_to_num(unc.covariance, nan=0.0)
        for c in fitted.tables:
            value = float(fitted.evaluate(c, mach, 0.0))
            if c not in names:
                out[c] = {"estimate": value, "sd": None, "status": "held"}
                continue
            entry = unc.entry(c)
            entry["estimate"] = value
            slope = f"d{c}/dM"
            if slope in names:
                table = fitted.tables[c]
                s_entry = unc.entry(slope)
                s_entry["estimate"] = float(table.weights.get("1", 0.0) + 2 * table.weights.get("2", 0.0) * (mach - table.mach_ref))
                entry["mach_slope"] = s_entry
            out[c] = entry
        if "Cma" in out:
            model = trial.model
            dx = vehicle.cg_offset(model)
            value = float(cma_at_cg(out["Cma"]["estimate"], out.get("CD", {}).get("estimate", 0.0),
                                    out.get("CLa", {}).get("estimate", 0.0), dx))
            g = np.zeros(len(names))
            for c, w in (("Cma", 1.0), ("CD", dx), ("CLa", dx)):
                if c in names and out[c].get("status") == DETERMINED:
                    g[names.index(c)] = w
            determined = out["Cma"].get("status") == DETERMINED
            out["Cma_cg"] = {"estimate": value, "sd": coefficient_sd(g, cov) if determined else None,
                             "status": out["Cma"]["status"], "xcg_from_nose_m": model.xcg_from_nose_m}
        return out


__all__ = ["SingleFit", "TrialFit", "resolve_bounds", "x_scales"]
