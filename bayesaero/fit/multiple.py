"""The multiple fit (thesis 3.5, step 2, eq. 3.25): polynomial coefficients shared by all trials.

The criterion is the sum over trials of each trial's noise-weighted output error
(:mod:`bayesaero.fit.residuals`), minimised over the selected weights of the vehicle's
coefficient description (shared) and the initial state of every trial, with
``scipy.optimize.least_squares`` (trust-region reflective, bounds) on the engine's
analytic Jacobian. Coefficients with an ``[envelope.<C>]`` table in the vehicle
description (the space probe's ``Cmq``) are kept inside it over a (Mach, alpha_t) grid
covering the flights (:class:`~bayesaero.fit.residuals.EnvelopePenalty`).

Start. Every trial is first fitted alone (:class:`~bayesaero.fit.single.SingleFit`,
automatic first guesses); its initial state is the start of the multiple fit, and its
tabular coefficients are projected onto the polynomial weights
(:func:`project_tabular`). A single fit that missed its data (:func:`single_fit_matched`)
gives neither: it is left out of the projection, and its trial's initial state is fitted
again under the projected weights (:meth:`SingleFit.initial_state`). Hand-given starts
(``x0``, ``start``) override both.

Which weights (``parameters``). The thesis fits the weights that its identifiability
analysis selects, and so does the default here (issue 12):

* the ``fit.parameters`` list of the vehicle description, when it has one; else
* the weights **this campaign's data determine** against their prior
  (:mod:`bayesaero.problem.determined`: Cramer-Rao sd at most half the prior sd), every
  other weight held at the vehicle's nominal value with its prior sd carried into the
  bounds of the fitted ones (a consider covariance). Held weights are listed in
  ``held_`` with value, source and reason.

Why not a fixed set. The Mach terms alone (``C*0..2``, the incidence terms held) were the
default before: right where the vehicle file's nominal incidence terms are the truth, as
in the built-in campaigns, and biased everywhere else, with sds conditional on held
values that are wrong (issue 12: on a 20 mm finner campaign of two trials at one Mach
number, CD2 came out 14 sds from the truth). In the thesis's flights the total angle of
attack decays within the first tenth of a second (Basic Finner: 6.7 -> 0.4 deg, thesis
4.2.2), so the incidence terms are weakly determined and strongly correlated with the
constant terms; the thesis fixes ``CD4`` and ``Cmq4`` (non identifiable); the rule finds
the same two on the built-in Basic Finner campaign. Whatever the selection, a weight that the
data do not determine at the start or at the optimum (Cramer-Rao analysis) is held at
its start value and reported "not determined", never as a garbage number.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any, Sequence

import numpy as np

from ..aero import TERMS, AeroDescription, basis, split_parameter_name
from ..campaign import Campaign
from ..dynamics import INITIAL_STATE_NAMES
from ..engine import RK4
from ..errors import InputError, IntegrationError, Problem
from ..problem import LAUNCH_DIRECTION_SD_DEG, LaunchDirection, x0_parameter
from ..problem.determined import determined_weights
from ..problem.priors import AeroPrior, aero_prior
from ..vehicle import DEFAULT_TERMS, check_parameters, default_parameters, stated_parameters
from .derived import chi2_per_value, cna_curve, residuals_of, stability_along, trial_costs
from .residuals import EnvelopePenalty, OutputError, fit_selected, flight_ranges, state_grid
from .single import X0_HALF_WIDTH, SingleFit, TrialFit, resolve_bounds, x_scales
from .uncertainty import DETERMINED, NOT_CONVERGED, aero_magnitudes, with_consider, with_held, x0_magnitudes

def project_tabular(single: SingleFit, aero: AeroDescription, free: Sequence[str], *, n_points: int = 25,
                    rcond: float = 1e-6, skip: Collection[str] = ()) -> np.ndarray:
    """Project single-fit coefficients onto polynomial weights (start of the multiple fit).

    For every coefficient with free weights, the difference between each trial's
    single-fit coefficient and ``aero`` is sampled along that trial's fitted flight
    (``n_points`` states: Mach and alpha_t), weighted by the single-fit sd, and fitted by
    the free weights in linear least squares. The solution of minimum norm (in units of
    the weights' expected magnitudes) is taken, so that a direction the single fits do not
    inform (a Mach curvature from two Mach numbers) stays at ``aero``'s value. The trials
    of ``skip`` are left out (single fits that did not match their data:
    :func:`single_fit_matched`).

    Returns
    -------
    ndarray
        Full parameter vector (order ``aero.parameter_names``).
    """
    values = aero.vector.copy()
    names = aero.parameter_names
    machs, alphas = [], []
    for r in single.results_.values():
        x = r.solution.states
        machs.append(x[:, 0] / r.solution.case.constants.a)
        alphas.append(np.arccos(np.clip(np.cos(x[:, 1]) * np.cos(x[:, 2]), -1, 1)))
    mrange = (float(np.min(np.concatenate(machs))), float(np.max(np.concatenate(machs))))
    at_max = float(np.max(np.concatenate(alphas)))
    for coef in aero.tables:
        cols = [n for n in free if split_parameter_name(n)[0] == coef]
        if not cols:
            continue
        table = aero.tables[coef]
        mags = aero_magnitudes(aero, cols, mrange, at_max)
        A, b = [], []
        for tid, r in single.results_.items():
            if tid in skip:
                continue
            e = r.coefficients.get(coef)
            if not e or e.get("status") != DETERMINED or not e.get("sd"):
                continue
            x = r.solution.states
            pick = np.linspace(0, x.shape[0] - 1, min(n_points, x.shape[0])).astype(int)
            m = x[pick, 0] / r.solution.case.constants.a
            at = np.arccos(np.clip(np.cos(x[pick, 1]) * np.cos(x[pick, 2]), -1, 1))
            target = r.aero.evaluate(coef, m, at) - aero.evaluate(coef, m, at)
            B = basis(m, at, table.mach_ref, table.alpha_bar)
            w = 1.0 / (e["sd"] * np.sqrt(pick.size))
            A.append(B[:, [TERMS.index(split_parameter_name(n)[1]) for n in cols]] * mags * w)
            b.append(target * w)
        if not A:
            continue
        z, *_ = np.linalg.lstsq(np.vstack(A), np.concatenate(b), rcond=rcond)
        for n, dz, mg in zip(cols, z, mags):
            values[names.index(n)] += dz * mg
    return values


def _trial_chi2(sel) -> dict[str, float]:
    """Chi^2 per value of every trial at a fit's optimum (:func:`~.derived.chi2_per_value`),
    from the residuals the optimizer ended with (no flight integrated again)."""
    return {t: chi2_per_value(*r) for t, r in sel.problem.split(sel.minimum.evaluation.residual).items()}


#: Largest reduced chi^2 of a converged multiple fit (weighted residuals about twice the
#: noise); above it the fit reports "not converged" (a fit of the right model has about 1).
MISFIT_CHI2 = 4.0


def single_fit_matched(result: TrialFit) -> bool:
    """Did a trial's single fit match its data (converged, reduced chi^2 at most :data:`MISFIT_CHI2`)?

    One that did not (a wrong minimum of the yaw phase) has small sds about wrong values:
    left in the projection of :func:`project_tabular`, it bends every Mach slope towards
    itself (calibration replicate 14 of prior scale 0.25: case3 at reduced chi^2 7e4 gave
    Clp1 = 243 against a true 6.2, and a start that flew no trial).
    """
    return bool(result.converged and result.uncertainty.reduced_chi2 <= MISFIT_CHI2)


class MultipleFit:
    """Multiple fit of a campaign (thesis 3.5, step 2, eq. 3.25).

    Parameters
    ----------
    parameters : sequence of str or "determined", optional
        Weights to fit (``"CD0"``, ``"Cma1"``, ...) or ``"determined"``: the weights the
        data determine against their prior
        (:func:`bayesaero.problem.determined.determined_weights` at the single fits'
        initial states and the nominal weights); the others are held and their prior
        uncertainty enters the bounds (``consider``, default the campaign's prior then).
        Default: the vehicle's ``[fit] parameters`` list when it states one, else
        ``"determined"`` (the free set follows the campaign).
    solver : RK4
    single : SingleFit, optional
        Settings (fitted in place when not fitted yet) or a fitted instance of the single
        fits that give the start; default ``SingleFit(solver=solver)``.
    x0 : mapping trial id -> mapping, optional
        Hand-given initial states, overriding the single fits'.
    start : mapping, optional
        Hand-given start values of weights, overriding the projection.
    bounds : mapping, optional
        ``name -> (lower, upper)`` for weights (``"Cmq0"``) or initial states (``"V0"`` for
        every trial, ``"case1.V0"`` for one).
    envelope : bool
        Impose the vehicle's ``[envelope.<C>]`` tables.
    max_nfev : int
        Residual evaluations per least-squares run.
    x_scale : "magnitude", "jac" or array
    sparse : bool
        Block-sparse Jacobian with the LSMR trust-region solver instead of dense/exact.
    rcond, max_relative_sd : float
        "Not determined" thresholds.
    launch_direction_sd_deg : float or None
        sd of the stated line of fire (:class:`~bayesaero.problem.launch.LaunchDirection`), deg;
        default :data:`~bayesaero.problem.launch.LAUNCH_DIRECTION_SD_DEG`.
    consider : AeroPrior, "auto" or None
        Prior of the weights whose uncertainty the bounds carry for every held weight (a
        consider covariance, :func:`~bayesaero.fit.uncertainty.with_consider`): "auto" the
        campaign's prior (:func:`bayesaero.problem.priors.aero_prior`), None none (the
        bounds are then conditional on the held values). Default: "auto" when the
        determined weights are fitted, else None.

    Attributes
    ----------
    estimates_ : dict
        Fitted weight -> value (``parameters_`` only).
    sd_, status_ : dict
        Weight -> sd (None when not determined) and "determined"/"not determined".
    aero_ : AeroDescription
        The fitted description (held weights at their values).
    x0_ : dict trial id -> ndarray (9,)
    names_ : tuple of str
        Rows of ``covariance_``: weights, then ``<trial>.<x0 name>``.
    covariance_, correlation_ : ndarray
    uncertainty_ : Uncertainty
    cost_ : dict trial id -> dict
        Per-sample costs (:func:`~bayesaero.fit.derived.trial_costs`).
    trial_chi2_ : dict trial id -> float
        Mean squared residual per value in sigma units
        (:func:`~bayesaero.fit.derived.chi2_per_value`; about 1 at the stated noise).
    misfit_trials_ : list of str
        Trials whose ``trial_chi2_`` exceeds ``MISFIT_CHI2``: the fit is then not converged.
    JN_ : float
        Thesis eq. 4.1, ``sum_i J_i / N_i`` on the radar, (m/s)^2.
    noise_ : dict trial id -> (sigma_radar, sigma_magnetometer)
    n_iterations_, nfev_ : int
    converged_ : bool
    envelope_ : list of dict
        Whether each envelope constraint is active.
    solutions_ : dict trial id -> TrialSolution
        Fitted predictions (with states at the radar times).
    stability_ : dict trial id -> dict
    n_rejected_ : int
        Proposals that could not be integrated (tumbling) and were rejected.
    single_ : SingleFit
    held_ : dict
        Held weight -> ``{"value", "source", "reason", "prior_sd", "prior_source"}``: every
        weight of the tables that was not estimated, the value it was held at, where that
        value came from and the prior sd the bounds consider (None without ``consider``).
    determined_ : DeterminedWeights or None
        The selection behind ``parameters="determined"``.
    sd_noise_ : dict
        Weight -> sd from the noise alone (before the consider covariance).
    noise_uncertainty_ : Uncertainty
        ``uncertainty_`` from the noise alone, ``(J^T J)^-1`` (the same object without held weights).
    notes_ : list of str
    """

    def __init__(self, parameters: Sequence[str] | None = None, *, solver: RK4 = RK4(), single: SingleFit | None = None,
                 x0: Mapping[str, Mapping[str, float]] | None = None, start: Mapping[str, float] | None = None,
                 bounds: Mapping[str, tuple[float, float]] | None = None, envelope: bool = True, max_nfev: int = 100,
                 x_scale: str | np.ndarray = "magnitude", sparse: bool = False, rcond: float = 1e-9,
                 max_relative_sd: float = 1.0, launch_direction_sd_deg: float | None = LAUNCH_DIRECTION_SD_DEG,
                 consider: AeroPrior | str | None = None):
        self.parameters = parameters
        self.solver = solver
        self.single = single
        self.x0 = x0
        self.start = start
        self.bounds = bounds
        self.envelope = envelope
        self.max_nfev = max_nfev
        self.x_scale = x_scale
        self.sparse = sparse
        self.rcond = rcond
        self.max_relative_sd = max_relative_sd
        self.launch_direction_sd_deg = launch_direction_sd_deg
        self.consider = consider

    def _check(self, campaign: Campaign, selection: list[str] | str) -> list[str]:
        vehicle = campaign.vehicle
        if selection == "determined":
            names = list(vehicle.aero.parameter_names)  # the candidates; chosen once the single fits are known
        else:
            names = check_parameters(list(selection), vehicle)
        if isinstance(self.consider, str) and self.consider != "auto":
            raise InputError(Problem("consider", f"must be an AeroPrior, 'auto' or None, got {self.consider!r}"))
        problems = []
        for k in (self.start or {}):
            if k not in vehicle.aero.parameter_names:
                problems.append(Problem("start", "not a parameter of the vehicle description", key=k))
        for tid, table in (self.x0 or {}).items():
            if tid not in campaign.trials:
                problems.append(Problem("x0", f"no trial {tid!r} in the campaign", key=tid))
                continue
            problems += [Problem("x0", f"unknown initial state; known: {', '.join(INITIAL_STATE_NAMES)}", key=x0_parameter(tid, n))
                         for n in table if n not in INITIAL_STATE_NAMES]
        known = set(vehicle.aero.parameter_names) | set(INITIAL_STATE_NAMES) | {
            x0_parameter(t, n) for t in campaign.trials for n in INITIAL_STATE_NAMES}
        problems += [Problem("bounds", "unknown parameter: give a weight (CD0, ...) or an initial state (V0, case1.V0)",
                             key=k) for k in (self.bounds or {}) if k not in known]
        if problems:
            raise InputError(problems)
        return names

    def _selection(self, vehicle) -> list[str] | str:
        """The weights to fit, or "determined": ``parameters``, else the vehicle's ``[fit] parameters``, else "determined"."""
        if self.parameters is None:
            stated = stated_parameters(vehicle)
            return "determined" if stated is None else stated
        if isinstance(self.parameters, str) and self.parameters != "determined":
            raise InputError(Problem("parameters", f"must be a list of weights or 'determined', got {self.parameters!r}"))
        return self.parameters if isinstance(self.parameters, str) else list(self.parameters)

    def fit(self, campaign: Campaign) -> "MultipleFit":
        """Fit the campaign; returns self."""
        selection = self._selection(campaign.vehicle)
        free = self._check(campaign, selection)
        vehicle = campaign.vehicle
        envelope = dict(vehicle.envelopes) if self.envelope else {}
        single = self.single if self.single is not None else SingleFit(solver=self.solver,
                                                                        launch_direction_sd_deg=self.launch_direction_sd_deg)
        if not hasattr(single, "results_"):
            single.fit(campaign)
        self.single_ = single
        notes: list[str] = []
        data = [single.results_[tid].data for tid in campaign.trials]
        aero = vehicle.aero
        launch = ({tid: LaunchDirection.of_trial(campaign.trials[tid], self.launch_direction_sd_deg) for tid in campaign.trials}
                  if self.launch_direction_sd_deg else {})
        determined = selection == "determined"
        consider = self.consider if self.consider is not None else ("auto" if determined else None)
        prior = aero_prior(campaign) if consider == "auto" else consider
        self.determined_ = None
        if determined:
            self.determined_ = determined_weights(data, aero, {t: single.results_[t].x0 for t in campaign.trials},
                                                  prior, launch=launch, solver=self.solver)
            free = list(self.determined_.free)
        def with_start(base: np.ndarray) -> np.ndarray:
            """``base`` weights with the user's ``start`` values put in."""
            out = base.copy()
            for k, v in (self.start or {}).items():
                out[aero.parameter_names.index(k)] = float(v)
            return out

        # Single fits that missed their data neither shape the start weights nor give their
        # trial's start state (unless every one missed: then there is nothing better).
        missed = [t for t, r in single.results_.items() if not single_fit_matched(r)]
        if len(missed) == len(single.results_):
            missed = []
        values = with_start(project_tabular(single, aero, free, skip=missed))
        start_aero = aero.with_values(dict(zip(aero.parameter_names, values)))
        x0 = {tid: single.results_[tid].x0.copy() for tid in campaign.trials}
        for tid in missed:
            r = single.results_[tid]
            why = (f"the single fit of {tid} missed its data (reduced chi-square {r.uncertainty.reduced_chi2:.3g}"
                   f"{'' if r.converged else ', not converged'})")
            try:
                x0[tid] = single.initial_state(campaign.trials[tid], start_aero,
                                               {tid: launch[tid]} if tid in launch else {})
            except IntegrationError as exc:
                notes.append(f"{why}: left out of the start weights; no initial state flies them ({exc.reason}), "
                             "so its single fit's state starts the multiple fit")
            else:
                notes.append(f"{why}: left out of the start weights, its initial state fitted again under them")
        for tid, table in (self.x0 or {}).items():
            for n, v in table.items():
                x0[tid][INITIAL_STATE_NAMES.index(n)] = float(v)
        mrange, at_max = flight_ranges({t: r.solution for t, r in single.results_.items()})
        penalties = [EnvelopePenalty.on_grid(e, (max(mrange[0] - 0.05, 0.0), mrange[1] + 0.05), 1.1 * at_max)
                     for c, e in envelope.items() if any(split_parameter_name(n)[0] == c for n in free)]
        for p in penalties:
            c = p.values(start_aero, values)
            if max(p.excess(c)) > 0:
                notes.append(f"the start of {p.coefficient} leaves its envelope {p.envelope.describe()} "
                             f"({c.min():.3g} ... {c.max():.3g}); the penalty pulls it in")
        weight_magnitude = dict(zip(free, aero_magnitudes(aero, free, mrange, at_max)))

        def run_selected(start_aero, x0, left_out=()):
            magnitude = dict(weight_magnitude)
            defaults = {}
            for tid in campaign.trials:
                magnitude.update(zip((x0_parameter(tid, n) for n in INITIAL_STATE_NAMES), x0_magnitudes(x0[tid])))
                for i, n in enumerate(INITIAL_STATE_NAMES):
                    w = X0_HALF_WIDTH.get(n)
                    if w:
                        defaults[x0_parameter(tid, n)] = (x0[tid][i] - w, x0[tid][i] + w)
                defaults[x0_parameter(tid, "V0")] = (0.8 * x0[tid][0], 1.2 * x0[tid][0])

            def make_problem(free_now, data_now, x0_now):
                return OutputError(data_now, start_aero, free_now, x0_now, solver=self.solver, launch=launch,
                                   penalties=penalties, sparse=self.sparse)

            return fit_selected(make_problem, [d for d in data if d.trial_id not in left_out], free,
                                {t: v for t, v in x0.items() if t not in left_out}, magnitude,
                                lambda names, th: resolve_bounds(names, th, self.bounds, defaults),
                                lambda mags: x_scales(mags, self.x_scale), max_nfev=self.max_nfev, rcond=self.rcond,
                                max_relative_sd=self.max_relative_sd)

        def start_without(left_out):
            """The other trials fitted from the projection, then the left-out trials'
            initial states fitted under their weights: a start that flies them all."""
            sel_o = run_selected(projected_aero, projected_x0, left_out)
            vals_o, x0_o = sel_o.problem.unpack(sel_o.minimum.theta)
            aero_o = aero.with_values(dict(zip(aero.parameter_names, vals_o)))
            x0_new = {t: v.copy() for t, v in projected_x0.items()} | {t: np.array(v) for t, v in x0_o.items()}
            for t in left_out:
                x0_new[t] = single.initial_state(campaign.trials[t], aero_o, {t: launch[t]} if t in launch else {})
            return aero_o, x0_new

        # A trial's single-fit state belongs to its own weights: a slowly spinning trial
        # near roll-yaw resonance tumbles under projected weights a little off (calibration
        # replicates 17 and 177 of prior scale 0.25, case1 at p0 = 14-60 rad/s). Its state
        # fitted again under the projection can land in a wrong minimum of the yaw phase
        # (replicate 177: magnetometer chi^2 12.6), so the other trials are fitted first and
        # its state is fitted under their weights.
        projected_aero, projected_x0 = start_aero, {tid: v.copy() for tid, v in x0.items()}
        left_out: list[str] = []
        while True:
            try:
                sel = run_selected(start_aero, x0)
                break
            except IntegrationError as exc:
                why = (f"the single fits' projection does not fly {exc.trial} ({exc.reason} at t = "
                       f"{exc.time_s:.4g} s)")
                if exc.trial in campaign.trials and exc.trial not in left_out and len(left_out) + 2 <= len(data):
                    left_out.append(exc.trial)
                    try:
                        start_aero, x0 = start_without(left_out)
                    except IntegrationError:
                        pass
                    else:
                        notes.append(f"{why} from its single fit's initial state: the multiple fit started from a "
                                     f"fit without {', '.join(left_out)}, whose initial state was then fitted under "
                                     "its weights")
                        continue
                # Otherwise (a bad single fit, e.g. on faulty data) start from the vehicle
                # description; if that fails too, the start is an input problem and the error stands.
                values = with_start(aero.vector)
                start_aero = aero.with_values(dict(zip(aero.parameter_names, values)))
                notes.append(f"{why}; the multiple fit started from the vehicle's nominal weights")
                sel = run_selected(start_aero, projected_x0)
                break
        # A trial left in a wrong minimum of its yaw phase although its single fit found the
        # right one (calibration replicate 284 of prior scale 0.25: case1 at p0 = -1.7 rad/s,
        # chi^2 per value 10, the others 1.0-1.1): the other trials fitted first, its state
        # fitted under their weights, then all of them again; kept when it fits better.
        chi2 = _trial_chi2(sel)
        misfit = [t for t, c in chi2.items()
                  if c > MISFIT_CHI2 and t not in missed and single_fit_matched(single.results_[t])]
        if misfit and len(misfit) < len(data):
            try:
                again = run_selected(*start_without(misfit))
            except IntegrationError:
                again = None
            better = again is not None and again.minimum.cost < sel.minimum.cost
            notes.append(f"{', '.join(misfit)} misfit the data after the fit (chi^2 per value "
                         f"{', '.join(f'{chi2[t]:.3g}' for t in misfit)}) although their single fits "
                         f"matched: fitted again from a fit without them, "
                         f"{'which fits better and was kept' if better else 'which did not fit better'}")
            if better:
                sel = again
        problem, m = sel.problem, sel.minimum
        vals, x0_fit = problem.unpack(m.theta)
        fitted = aero.with_values(dict(zip(aero.parameter_names, vals)))
        all_names = list(free) + [x0_parameter(tid, n) for tid in campaign.trials for n in INITIAL_STATE_NAMES]
        base_unc = sel.uncertainty
        held_weights = [n for n in aero.parameter_names
                        if n not in base_unc.names or not np.isfinite(base_unc.sd[base_unc.names.index(n)])]
        self.sd_noise_ = {}
        if prior is not None and held_weights:
            k = problem.n_information_rows
            held_problem = OutputError(sel.data, fitted, held_weights, x0_fit, x0_free=(), launch=launch)
            J_held = held_problem.evaluate(held_problem.pack(), raise_on_failure=True).jacobian[:k]
            base_unc, sd_noise = with_consider(base_unc, m.evaluation.jacobian[:k], J_held,
                                               prior.subset(tuple(held_weights)).cov, held_weights)
            self.sd_noise_ = {n: (float(v) if np.isfinite(v) else None) for n, v in zip(base_unc.names, sd_noise)
                              if n in aero.parameter_names}
        held_values = dict(zip(aero.parameter_names, vals))
        # Linearised estimates made at the optimum (the radar clock offsets) need (J^T J)^-1.
        self.noise_uncertainty_ = with_held(sel.uncertainty, sel.held, all_names, held_values)
        unc = (self.noise_uncertainty_ if base_unc is sel.uncertainty
               else with_held(base_unc, sel.held, all_names, held_values))
        ev = problem.evaluate(m.theta, sensitivities=False, state_time={d.trial_id: state_grid(d.case) for d in sel.data})
        self.parameters_ = list(free)
        self.aero_ = fitted
        self.values_ = fitted.values
        self.estimates_ = {n: float(self.values_[n]) for n in free}
        self.uncertainty_ = unc
        self.names_ = unc.names
        self.covariance_ = unc.covariance
        self.correlation_ = unc.correlation
        self.sd_ = {n: unc.entry(n)["sd"] for n in free}
        self.x0_ = x0_fit
        self.data_ = {d.trial_id: d for d in sel.data}
        self.solutions_ = ev.solutions
        self.noise_ = {d.trial_id: (d.sigma_radar, d.sigma_magnetometer) for d in sel.data}
        residuals = {t: residuals_of(self.data_[t], s) for t, s in self.solutions_.items()}
        self.cost_ = {t: trial_costs(self.data_[t], *r) for t, r in residuals.items()}
        self.trial_chi2_ = {t: chi2_per_value(*r) for t, r in residuals.items()}
        # An optimizer that stops at a point the model cannot fit (a local minimum, data
        # faults left in) has converged to nothing a range engineer can use: the weighted
        # residuals must be of the size of the noise, in every trial. One trial in a wrong
        # minimum of its yaw phase hides in the campaign's chi^2 (calibration replicates 177
        # and 284 of prior scale 0.25: campaign chi^2 below the limit, posterior 4e4 nats
        # below the truth's log-likelihood).
        self.misfit_trials_ = [t for t, c in self.trial_chi2_.items() if np.isfinite(c) and c > MISFIT_CHI2]
        self.misfit_ = bool((np.isfinite(unc.reduced_chi2) and unc.reduced_chi2 > MISFIT_CHI2) or self.misfit_trials_)
        self.converged_ = bool(m.converged and not self.misfit_)
        # A fit that stopped early has no Cramer-Rao meaning: never call it "determined".
        self.status_ = {n: self.entry(n)["status"] for n in free}
        self.JN_ = float(sum(c["radar_per_sample"] for c in self.cost_.values()))
        self.n_iterations_ = sel.n_iterations
        self.nfev_ = m.nfev
        self.message_ = m.message
        self.n_rejected_ = sel.failures
        self.envelope_ = [p.report(fitted, vals) for p in penalties]
        self.stability_ = {t: stability_along(s, fitted, campaign.trials[t].model,
                                              campaign.trials[t].atmosphere.density_kg_m3).summary()
                           for t, s in self.solutions_.items()}
        grid = np.linspace(max(mrange[0], 0.05), mrange[1], 12)
        self.cna_ = cna_curve(fitted, list(unc.names), unc.covariance, grid) if "CD" in fitted.tables else None
        if sel.failures:
            notes.append(f"{sel.failures} proposals could not be integrated (the flight tumbled or left the model's "
                         "domain) and were rejected")
        if not m.converged:
            notes.append(f"not converged: {m.message}")
        elif self.misfit_ and not (unc.reduced_chi2 > MISFIT_CHI2):
            worst = ", ".join(f"{t} {self.trial_chi2_[t]:.3g}" for t in self.misfit_trials_)
            notes.append(f"not converged: the residuals of {', '.join(self.misfit_trials_)} are far larger than the "
                         f"noise (chi^2 per value {worst}; > {MISFIT_CHI2:g}) while the campaign's reduced chi^2 is "
                         f"{unc.reduced_chi2:.3g}: a wrong minimum for those trials (their yaw phase) or a data fault "
                         "in them")
        elif self.misfit_:
            notes.append(f"not converged: the optimizer stopped at reduced chi^2 {unc.reduced_chi2:.3g} (> "
                         f"{MISFIT_CHI2:g}): the residuals are far larger than the noise, so this is no minimum of a "
                         "model that fits the data (look for data faults left in, a wrong vehicle or wrong held terms)")
        for e in self.envelope_:
            if e["active"]:
                notes.append(f"envelope of {e['coefficient']} is active (range on the grid {e['min_on_grid']:.3g} ... "
                             f"{e['max_on_grid']:.3g})")
        self.held_ = self._held(campaign, sel.held, fitted, prior, free)
        self.notes_ = notes
        return self

    def _held(self, campaign: Campaign, held_in_fit: Mapping[str, str], fitted: AeroDescription,
              prior: AeroPrior | None, free: Sequence[str]) -> dict[str, dict[str, Any]]:
        """Every weight not estimated: its value, where it came from, why, the prior sd considered."""
        vehicle = campaign.vehicle
        sds = dict(zip(prior.names, prior.sd)) if prior is not None else {}
        sources = dict(prior.sources) if prior is not None else {}
        where = str(vehicle.path or vehicle.name)
        out = {}
        for n in vehicle.aero.parameter_names:
            if n in free and n not in held_in_fit:
                continue
            if n in held_in_fit:
                reason, source = f"held by the fit: {held_in_fit[n]}", "start of the fit"
            elif self.determined_ is not None and n in self.determined_.held:
                reason, source = f"not determined by the data: {self.determined_.held[n]}", f"nominal value, {where}"
            else:
                reason = ("not in --parameters" if self.parameters is not None else
                          "not in the vehicle's [fit] parameters")
                source = f"nominal value, {where}"
            if self.start and n in self.start and n not in held_in_fit:
                source = "start given by the user"
            out[n] = {"value": float(fitted.values[n]), "source": source, "reason": reason,
                      "prior_sd": float(sds[n]) if n in sds else None, "prior_source": sources.get(n)}
        return out

    def entry(self, name: str) -> dict[str, Any]:
        """``{"estimate", "sd", "status"}`` of a weight or ``<trial>.<x0 name>``.

        When the optimizer did not converge, "determined" reads "not converged".
        """
        e = dict(self.uncertainty_.entry(name))
        if name in getattr(self, "sd_noise_", {}):
            e["sd_noise"] = self.sd_noise_[name]
        if not self.converged_ and e.get("status") == DETERMINED:
            e["status"] = NOT_CONVERGED
        return e


__all__ = ["DEFAULT_TERMS", "MISFIT_CHI2", "MultipleFit", "check_parameters", "default_parameters", "project_tabular"]
