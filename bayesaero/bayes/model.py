"""The hierarchical PyMC model of a campaign: shared aerodynamic weights, per-trial initial
states and noise, the engine likelihood, the Cmq envelope and per-model deviations.

Standardized parameters. The weights differ by six orders of magnitude (CD0 ~ 1, Cmq4 ~
1e4) and their posterior widths by more, so the sampler never sees them: it samples
``z`` (flat; the priors enter as potentials on the physical values) with
``(weights, x0) = center + L z``, ``center`` the start point and ``L L^T`` the
Gauss-Newton (Laplace) covariance there from the engine's sensitivities and the priors
(marginal sds replaced by the least-squares sds of ``init`` when given). The sampler
then re-builds the model at the posterior mode, whitened by the mode's curvature
(``whitening=``, :func:`bayesaero.bayes.laplace.map_whitening`, :func:`bayesaero.bayes.sample.start_model`):
NUTS starts from an almost isotropic problem where the mass is, and its mass-matrix
adaptation only has to correct the remaining factor.
The physical values are ``pm.Deterministic`` ``aero`` (dims parameter) and ``x0``
(dims trial, state).

Free set. By default every weight of the vehicle's tables is sampled, each with its prior
(issue 12): a term the data hardly inform stays prior-dominated, which the posterior
identifiability report flags (contraction, power scaling), instead of being held at a
nominal value that may be wrong and biasing the weights correlated with it. ``free`` (a
list) samples some and holds the others at ``fixed`` or their start value. What it costs,
on the built-in Basic Finner campaign (seed 0, 2 x 1000 after 1000, fit included): the 14
Mach terms alone 643 s, all 24 weights 906 s (tree depth 3.9 instead of 3), with 3.75 %
divergent transitions at target acceptance 0.8 that the weakly determined ``sin^4`` drag
weight brings: it makes a curved ridge with the yaw of the large-yaw trial, which the
smaller steps of the sampler's default target acceptance (0.9,
:data:`~bayesaero.bayes.sample.TARGET_ACCEPT`) cross without diverging (docs/BAYES.md,
"Results").

Noise. When a trial's noise is known (``trial.noise``, simulated or from the range's
sensor calibration) and ``noise="auto"``, it is fixed; otherwise (or with
``noise="estimate"``) each trial gets ``sigma_radar`` and one ``sigma_magnetometer``
(all three channels), HalfNormal with scale twice the known value (or 1 m/s and 5 % of
|H_E| when unknown, in the magnetometer file's unit: times the sensor gain for a raw
trial).

Hierarchy (``hierarchical=True`` and at least two mass-property sets): the constant
terms of Cma and Cmq get a deviation per mass-property set, ``Cma0[model] = Cma0 +
dev[model]``, partial pooling so models that differ slightly share strength without
being forced equal. The deviations live in the zero-sum subspace (the shared weight is
the models' mean, not a free copy of it, which the non-centred ``Cma0 + tau eta`` of the
first version left on a ridge), and for Cma0 also orthogonal to the models' c.g.
offsets (that direction is the c.g. transfer with CNa; see :func:`hierarchy_basis`).
Their k orthonormal coordinates are ``c ~ N(0, tau^2 I)`` with a learned pooling scale,
``tau^2 ~ InverseGamma(nu/2, nu s^2/2)`` (:data:`POOLING_NU`, ``s`` =
:data:`TAU_RELATIVE` x |nominal weight|). The sampler never sees tau: integrated out,
``c`` is multivariate Student-t (nu, scale s), so there is no funnel between the
contrasts and their scale, and tau is drawn afterwards from its exact conditional
``tau^2 | c ~ InverseGamma((nu + k)/2, (nu s^2 + |c|^2)/2)`` (:func:`pooling_scale_draws`):
the same joint posterior, without the neck that gave the centred form its divergences.

Words. :func:`build_model` returns a :class:`CampaignModel` (in code ``campaign_model``):
the PyMC model (``pymc_model``) with everything sampling and the summaries of its draws
need. A mass-property set (``trial.model``, :class:`~bayesaero.vehicle.MassProperties`)
is what the thesis calls a model (B2, C2, ...); it keeps that name only as the ``model``
dimension of the outputs (``dev_<p>``, ``per_model`` in ``estimates.json``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pymc as pm
import pytensor.tensor as pt

from ..aero import AeroDescription
from ..dynamics import INITIAL_STATE_NAMES
from ..engine import RK4, solve
from ..problem import (LaunchDirection, TrialData, initial_state_estimates, launch_direction_logp, parameter_estimates,
                       parameter_sds, read_init)
from .op import SIGMA_COLUMNS, CampaignLogLik
from .priors import AeroPrior, EnvelopeGrid, FlightEnvelope, StatePrior, aero_prior, envelopes, x0_prior

if TYPE_CHECKING:
    from ..campaign import Campaign
    from ..vehicle import MassProperties, Vehicle

#: Revision of the model's formulas, part of every chain checkpoint's fingerprint: raise it
#: when a change of this module changes the density, so that no chain of the old model is
#: resumed. 2: the pooling scale integrated out (Student-t deviations). 3: the pooling
#: scale's prior relative to the nominal weight (it followed the start point, so the
#: prior moved with the data); ``x0_priors`` may be given. 4: the default prior of the
#: sin^4 weights a quarter as wide (``problem.priors.TERM_WIDTH_FACTOR``). 5: a raw
#: trial's unknown magnetometer noise has its prior in volts (times the sensor gain).
MODEL_REVISION = 5

#: Coefficient weights that get per-model deviations in the hierarchy.
HIERARCHICAL_PARAMETERS: tuple[str, ...] = ("Cma0", "Cmq0")

#: Scale s of each pooling sd's prior (:data:`POOLING_NU`), relative to the nominal weight.
TAU_RELATIVE = 0.05

#: Degrees of freedom of the pooling scale's scaled inverse-chi^2 prior,
#: ``tau^2 ~ InverseGamma(nu/2, nu s^2/2)`` (median tau 1.09 s). Its density vanishes
#: faster than any power at tau = 0 (zero-avoiding, as few groups need: Chung et al.
#: 2013) and it is conjugate, so tau can be integrated out of the sampled density (the
#: contrasts become Student-t with ``nu`` degrees of freedom). Sampled jointly, the
#: centred (c, tau) pair had 0.45 % divergent transitions on the built-in Basic Finner
#: campaign, eight of nine at tau below its 5 % quantile: the funnel's neck.
POOLING_NU = 4.0


@dataclass(frozen=True, eq=False)
class Whitening:
    """The affine map of the sampled vector, ``(weights, deviations, x0) = center + L z``.

    :func:`build_model` computes it at the start point (the Gauss-Newton covariance there);
    :func:`bayesaero.bayes.laplace.map_whitening` gives the one at the posterior mode with
    the mode's own curvature, passed back to :func:`build_model` as ``whitening``.

    Attributes
    ----------
    center : ndarray (n_free + n_deviation + 9 n_trial,)
        Free weights (their units), hierarchy deviation coordinates, initial states per
        trial (SI, rad), the order of ``latent``.
    L : ndarray (n, n)
        Lower-triangular factor of the covariance the sampler's ``z`` is whitened by.
    sigma_start : ndarray (n_trial, 2), optional
        Start of the estimated noise scales (radar m/s, magnetometer), where estimated.
    source : str
        Where the map comes from (recorded as the model's ``start_source``).
    """

    center: np.ndarray
    L: np.ndarray
    sigma_start: np.ndarray | None = None
    source: str = ""


@dataclass(frozen=True, eq=False)
class CampaignModel:
    """The Bayesian multiple fit of one campaign as built: the PyMC model and what
    sampling and every summary of its draws need (returned by :func:`build_model`).

    The post-processing of draws (:mod:`.draws`, :mod:`.summary`, :mod:`.predictive`,
    :mod:`.laplace`) are functions of this object and the draws. Identity equality
    (``eq=False``): two builds of the same campaign are two models.

    Attributes
    ----------
    pymc_model : pm.Model
        Coords ``trial``, ``parameter`` (all weights), ``free_parameter``, ``state``,
        ``channel``, ``model`` (mass-property sets), ``latent``; ``contrast_<p>`` per
        pooled weight.
    aero : AeroDescription
        The vehicle's aerodynamic description (order of ``parameter``).
    parameter_names, free : tuple of str
        All weights, and the sampled ones.
    fixed : dict
        Values of the weights that are not sampled.
    trial_ids : tuple of str
    center_aero, scale_aero : ndarray (n_free,)
        Start point and marginal scale of the sampled weights (units of each weight).
    center_x0, scale_x0 : ndarray (n_trial, 9)
        Start point and scale of the initial states (SI, rad).
    aero_prior : AeroPrior
        Over the free weights.
    x0_priors : tuple of StatePrior
    trials : tuple of TrialData
    op : CampaignLogLik
        The engine likelihood as a pytensor Op.
    sigma : ndarray (n_trial, 4) or None
        Fixed noise scales (None when estimated).
    envelopes : tuple of EnvelopeGrid
        Imposed envelopes (empty with ``envelope=False``).
    hierarchy : dict
        Pooled weight -> mass-property set index per trial (empty without hierarchy).
    mass_property_names : tuple of str
        The campaign's mass-property sets (the thesis's models B2, C2, ...), order of the
        ``model`` dim.
    start_source : str
    likelihood : {"normal", "student_t"}
    hierarchy_basis : dict
        Pooled weight -> orthonormal basis (n_mass_property_sets, k) of its deviations.
    tau_scale : dict
        Pooled weight -> scale ``s`` of its pooling prior (:data:`POOLING_NU`).
    launch_direction : ndarray (n_trial, 2)
        Gun elevation and azimuth per trial, rad.
    nominal_sigma : ndarray (n_trial, 4)
        Known or default noise scales (radar m/s, magnetometer per axis).
    held_sources : dict
        Weight not sampled -> where its held value comes from (``fixed``, the start fit's
        estimate or what that fit held it at, the vehicle file's nominal value).
    whitening : Whitening
        The map from the sampler's ``z`` to the physical values.
    """

    pymc_model: pm.Model
    aero: AeroDescription
    parameter_names: tuple[str, ...]
    free: tuple[str, ...]
    fixed: dict[str, float]
    trial_ids: tuple[str, ...]
    center_aero: np.ndarray
    scale_aero: np.ndarray
    center_x0: np.ndarray
    scale_x0: np.ndarray
    aero_prior: AeroPrior
    x0_priors: tuple[StatePrior, ...]
    trials: tuple[TrialData, ...]
    op: CampaignLogLik
    sigma: np.ndarray | None
    envelopes: tuple[EnvelopeGrid, ...]
    hierarchy: dict[str, tuple[int, ...]]
    mass_property_names: tuple[str, ...]
    start_source: str
    likelihood: str
    hierarchy_basis: dict[str, np.ndarray]
    tau_scale: dict[str, float]
    launch_direction: np.ndarray
    nominal_sigma: np.ndarray
    held_sources: dict[str, str] = field(default_factory=dict)
    whitening: Whitening | None = None

    @property
    def free_index(self) -> list[int]:
        """Positions of the sampled weights in ``parameter_names``."""
        return [self.parameter_names.index(p) for p in self.free]

def hierarchy_basis(mass_properties: Sequence[MassProperties], parameter: str, vehicle: Vehicle,
                    shared: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis (n_set, k) of the per-model deviations of ``parameter``, one row per mass-property set.

    Deviations sum to zero over the sets (the shared weight is their mean, not a
    second, unidentified copy of it). Those of ``Cma0`` are also orthogonal to the
    sets' c.g. offsets: a deviation that grows with the c.g. offset is exactly the
    c.g. transfer ``CNa (Xcg - Xref)/d``, and letting the hierarchy absorb it would take
    CNa away from the two-c.g. campaign (eq. 4.3). With two sets at two c.g.
    positions Cma0 therefore gets no deviation (k = 0).

    ``shared`` (n_set, k), optional: further per-set patterns that shared weights
    already produce, removed from the deviations too. :func:`build_model` passes the
    sets' mean Mach terms (``M*``, ``M*^2`` of the free Mach weights of the
    coefficient, over each set's trials): when the sets were flown at different Mach
    numbers (Basic Finner: B2 at Mach 2.6, D2 at 1.8), a deviation that follows the
    sets' Mach is the Mach slope's job, and leaving it to the hierarchy lets the
    deviations absorb the shared Mach terms (the full-campaign posterior had a B2-D2 Cma0
    deviation of 6 sd and Cma1/Cmq1 many sd off although the truth has no deviation).
    """
    m = len(mass_properties)
    A = [np.ones(m)]
    if parameter.startswith("Cma"):
        dx = np.array([vehicle.cg_offset(mp) for mp in mass_properties])
        A.append(dx)
    if shared is not None:
        shared = np.asarray(shared, float).reshape(m, -1)
        A.extend(shared.T)
    A = np.array(A).T
    # Orthonormal complement of span(A) in R^m.
    U, sv, _ = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(sv > 1e-9 * max(sv.max(), 1e-300)))
    return U[:, rank:]


def pooling_logp(c: Any, scale: float, k: int, xp: Any = np) -> Any:
    """Log density of k deviation coordinates ``c`` (..., k) with the pooling scale integrated out.

    ``c | tau ~ N(0, tau^2 I)``, ``tau^2 ~ InverseGamma(nu/2, nu s^2/2)`` give the
    multivariate Student-t (``nu`` = :data:`POOLING_NU`, location 0, scale ``s``, units
    of the weight). ``xp`` is numpy or pytensor.tensor.
    """
    nu = POOLING_NU
    const = (math.lgamma((nu + k) / 2.0) - math.lgamma(nu / 2.0)
             - 0.5 * k * math.log(nu * math.pi * scale**2))
    return const - 0.5 * (nu + k) * xp.log1p((c**2).sum(axis=-1) / (nu * scale**2))


def pooling_scale_draws(c: np.ndarray, scale: float, rng: np.random.Generator) -> np.ndarray:
    """Draws of the pooling scale tau (units of the weight), one per row of ``c`` (..., k).

    Its exact conditional, ``tau^2 | c ~ InverseGamma((nu + k)/2, (nu s^2 + |c|^2)/2)``:
    paired with posterior draws of ``c`` these are draws of the joint posterior; with
    ``c`` absent (k = 0 rows, the prior) use ``c`` of zeros and ``nu`` alone.
    """
    c = np.asarray(c, float)
    shape_ = 0.5 * (POOLING_NU + c.shape[-1])
    rate = 0.5 * (POOLING_NU * scale**2 + (c**2).sum(axis=-1))
    return np.sqrt(rate / rng.gamma(shape_, 1.0, size=rate.shape))


def laplace_covariance(trials: Sequence[TrialData], aero: AeroDescription, values: np.ndarray, x0: np.ndarray,
                       sigma: np.ndarray, free_idx: np.ndarray, prior_prec_aero: np.ndarray, x0_sd: np.ndarray,
                       launch: Sequence[LaunchDirection], extra: Sequence[tuple[int, np.ndarray]] = (),
                       extra_sd: Sequence[float] = ()) -> np.ndarray:
    """Gauss-Newton posterior covariance at the start point, order (free weights, extra, x0 per trial).

    ``inv(J^T W J + prior precision)`` over the free weights, the hierarchical deviation
    coordinates ``extra`` (``(free column, coefficient per trial)``: the coordinate moves
    that free weight of trial i by ``coefficient[i]``; prior sd ``extra_sd``) and every
    trial's x0, with J the engine's output sensitivities (missing samples dropped); the
    x0 prior and each trial's launch-direction term (``launch``) add their precision.
    """
    n_f, n_t, n_e = free_idx.size, len(trials), len(extra)
    n_a = n_f + n_e
    n = n_a + 9 * n_t
    P = np.zeros((n, n))
    P[:n_f, :n_f] = prior_prec_aero
    for k, sd in enumerate(extra_sd):
        P[n_f + k, n_f + k] += 1.0 / sd**2
    for i, td in enumerate(trials):
        sol = solve(td.case, aero, values, x0[i], solver=RK4(step_s=td.step_s), sensitivities=True)[td.case.id]
        rows = [sol.d_velocity[np.isfinite(td.radar)] / sigma[i, 0]]
        for c in range(3):
            rows.append(sol.d_magnetometer[np.isfinite(td.magnetometer[:, c]), c, :] / sigma[i, 1 + c])
        J = np.concatenate(rows)
        Ja = J[:, 9 + free_idx]
        Je = [Ja[:, c] * coef[i] for c, coef in extra]
        Jf = np.concatenate([Ja, np.array(Je).reshape(-1, J.shape[0]).T, J[:, :9]], axis=1)
        F = Jf.T @ Jf
        sl = np.r_[np.arange(n_a), n_a + 9 * i + np.arange(9)]
        P[np.ix_(sl, sl)] += F
        blk = n_a + 9 * i + np.arange(9)
        P[blk, blk] += 1.0 / x0_sd[i] ** 2
        P[np.ix_(blk, blk)] += launch[i].precision(x0[i])
    # Scale to unit diagonal before inverting: the blocks differ by many orders of magnitude.
    d = 1.0 / np.sqrt(np.diag(P))
    C = np.linalg.pinv(P * d[:, None] * d[None, :], hermitian=True) * d[:, None] * d[None, :]
    return 0.5 * (C + C.T)


def _start_whitening(trials, aero, values, x0, start_sigma, free_idx, prior, x0_sd, launch, extra, extra_sd, est,
                     free, n_c):
    """``(covariance, L, center)`` of the whitening at the start point (:func:`build_model`)."""
    cov = laplace_covariance(trials, aero, values, x0, start_sigma, free_idx, np.linalg.inv(prior.cov), x0_sd,
                             launch, extra, extra_sd)
    sds = parameter_sds(est) if est is not None else {}
    if sds and set(free) <= set(sds):
        # Trust the fit's marginal sds (same correlation structure) only when the fit
        # estimated every sampled weight. Where the sampler frees weights the fit held, the
        # fit's sds of the others are conditional on the held values, the Laplace
        # correlations are not, and the mix is no covariance of anything: on the built-in
        # Basic Finner campaign, all 24 weights sampled from the 14-weight fit, NUTS ran at
        # tree depth 10 (one draw a minute).
        sd_fit = np.sqrt(np.diag(cov)).copy()
        for j, n in enumerate(free):
            sd_fit[j] = sds[n]
        d = np.sqrt(np.diag(cov))
        cov = cov / np.outer(d, d) * np.outer(sd_fit, sd_fit)
    L = np.linalg.cholesky(cov + 1e-12 * np.diag(np.diag(cov)))
    center = np.concatenate([values[free_idx], np.zeros(n_c), x0.ravel()])
    return cov, L, center


def build_model(
    campaign: Campaign,
    *,
    priors: str | Path | Mapping[str, Any] | AeroPrior | None = "auto",
    likelihood: str = "normal",
    hierarchical: bool = True,
    free: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    init: str | Path | Mapping[str, Any] | None = None,
    noise: str = "auto",
    nu: float = 4.0,
    envelope: bool = True,
    step_s: Mapping[str, float] | None = None,
    x0_priors: Sequence[StatePrior] | None = None,
    whitening: Whitening | None = None,
) -> CampaignModel:
    """The Bayesian multiple fit of a campaign: its PyMC model and the decisions behind it.

    Parameters
    ----------
    campaign : Campaign
    priors : "auto", path, mapping of curve tables, AeroPrior or None
        Aerodynamic priors (:func:`bayesaero.bayes.priors.aero_prior`); "auto" reads
        ``models/<vehicle>/priors.toml`` when present, None the defaults only.
    likelihood : {"normal", "student_t"}
        Student-t (``nu`` degrees of freedom, fixed) is robust to outliers such as
        sky-screen spikes.
    hierarchical : bool
        Per-model deviations of Cma0 and Cmq0 (module docstring).
    free : sequence of str or "all", optional
        Weights to sample; the others are held at ``fixed`` or their start value (the
        nominal weights, or ``init``). Default (or ``"all"``): every weight of the
        vehicle's tables, each with its prior (module docstring).
    fixed : mapping, optional
        Values of the weights that are not sampled.
    init : path or dict, optional
        ``estimates.json`` of the least-squares fit: start point (``estimate``) and marginal
        scale (``sd``) of the whitened parameters. Without it the start is the vehicle's
        nominal weights and each trial's truth (simulated) or range-knowledge prior mean,
        and the scale the Laplace sd there.
    noise : {"auto", "fixed", "estimate"}
    nu : float
        Degrees of freedom of the Student-t likelihood.
    envelope : bool
        Impose the vehicle's ``[envelope.*]`` tables as smooth constraints.
    step_s : mapping trial -> step (s), optional
        Fixed integration steps (default: calibrated at the start point).
    x0_priors : sequence of StatePrior, optional
        One per trial (campaign order): the initial-state priors to use instead of the
        range-knowledge rule :func:`~.priors.x0_prior` applied to this campaign's data.
        Simulation-based calibration (:mod:`bayesaero.calibrate`) passes the rule's
        result on a reference campaign, so that its truths and the model share one prior
        that does not depend on the replicate's data.
    whitening : Whitening, optional
        Center and factor of the sampled vector to use instead of the Gauss-Newton
        covariance at the start point (:func:`bayesaero.bayes.laplace.map_whitening`: the
        posterior mode and its curvature). With ``step_s`` from the model it was found on,
        the density is that model's.

    Returns
    -------
    CampaignModel
        ``.pymc_model`` the PyMC model (coords ``trial``, ``parameter`` (all weights),
        ``free_parameter``, ``state``, ``channel``, ``model``), the rest what sampling
        and the summaries of its draws need.
    """
    if likelihood not in ("normal", "student_t"):
        raise ValueError(f"likelihood must be 'normal' or 'student_t', got {likelihood!r}")
    if noise not in ("auto", "fixed", "estimate"):
        raise ValueError(f"noise must be 'auto', 'fixed' or 'estimate', got {noise!r}")
    vehicle = campaign.vehicle
    aero = vehicle.aero
    names = aero.parameter_names
    if free is None or (isinstance(free, str) and free == "all"):
        free = names
    free = tuple(free)
    unknown = set(free) - set(names)
    if unknown:
        raise KeyError(f"parameters not in the vehicle description {vehicle.name}: {sorted(unknown)}")
    free_idx = np.array([names.index(n) for n in free], dtype=int)
    est = read_init(init)
    trial_list = list(campaign.trials.values())
    tids = tuple(t.id for t in trial_list)
    env = FlightEnvelope.of_campaign(campaign)

    # Start point: init estimates, else nominal weights and truth / prior-mean states.
    values = aero.vector.copy()
    if fixed:
        for k, v in fixed.items():
            values[names.index(k)] = float(v)
    # Data-free values: the pooling priors' scales are relative to these, not to the start.
    nominal_values = values.copy()
    if x0_priors is not None:
        xps = list(x0_priors)
        if len(xps) != len(trial_list):
            raise ValueError(f"x0_priors: {len(xps)} priors for {len(trial_list)} trials")
    else:
        xps = [x0_prior(t, vehicle, aero) for t in trial_list]
    x0 = np.array([t.truth_x0 if t.truth_x0 is not None else p.mean for t, p in zip(trial_list, xps)])
    source = "nominal weights; trial truths where known, else range-knowledge prior means"
    if est is not None:
        source = "least-squares estimates (init)"
        for n, v in parameter_estimates(est).items():
            if n in names:
                values[names.index(n)] = v
        states = initial_state_estimates(est)
        for i, t in enumerate(trial_list):
            for j, s in enumerate(INITIAL_STATE_NAMES):
                if states.get(t.id, {}).get(s) is not None:
                    x0[i, j] = float(states[t.id][s])

    # Noise scales.
    known = [t.noise.is_known for t in trial_list]
    estimate_noise = noise == "estimate" or (noise == "auto" and not all(known))
    # The magnetometer's unknown noise is 5 % of |H_E| in the file's unit: volts for a raw
    # trial (a prior in field units there held sigma at a third of its true value).
    nominal_sigma = np.array([
        [t.noise.radar_m_s or 1.0]
        + [t.noise.magnetometer or 0.05 * float(np.linalg.norm(t.earth_field)) * t.magnetometer_calibration.noise_gain] * 3
        for t in trial_list])
    if noise == "fixed" and not all(known):
        raise ValueError("noise='fixed' needs the noise of every trial (trial.noise)")
    # Where the noise is estimated, the fit that starts the chains has estimated it too: its
    # values set the integration step, the whitening and the start of the noise scales.
    # The priors of the noise scales stay on the data-free nominal values above. With the
    # nominal magnetometer noise (5 % of |H_E|, some 15 times the real one) the whitening
    # was that much too wide in every magnetometer-determined direction and the step was
    # calibrated to an error 15 times too large (issue 12).
    start_sigma = nominal_sigma.copy()
    fit_noise = (est or {}).get("noise") or {}
    for i, t in enumerate(trial_list):
        got = fit_noise.get(t.id) or {}
        for cols, key in ((slice(0, 1), "radar_m_s"), (slice(1, 4), "magnetometer")):
            v = got.get(key)
            if getattr(t.noise, key) is None and isinstance(v, (int, float)) and math.isfinite(v) and v > 0:
                start_sigma[i, cols] = float(v)
    if whitening is not None:  # its size is checked below, once the deviation coordinates are known
        wc = np.asarray(whitening.center, float)
        values[free_idx] = wc[:free_idx.size]
        x0 = wc[wc.size - x0.size:].reshape(x0.shape).copy()
        if whitening.sigma_start is not None:
            start_sigma = np.asarray(whitening.sigma_start, float)[:, [0, 1, 1, 1]]
        source = whitening.source or source

    trials = [TrialData.of_trial(t, vehicle, sigma_radar=start_sigma[i, 0], sigma_magnetometer=start_sigma[i, 1],
                                 x0=x0[i]).with_calibrated_step(aero, x0[i], values, step_s=(step_s or {}).get(t.id))
              for i, t in enumerate(trial_list)]
    launch = [LaunchDirection.of_trial(t) for t in trial_list]
    op = CampaignLogLik(trials, aero, nu=nu if likelihood == "student_t" else 0.0)

    if isinstance(priors, AeroPrior):
        full_prior = priors
    else:
        full_prior = aero_prior(campaign, priors=priors, envelope=env)
    prior = full_prior.subset(free)
    x0_sd = np.array([p.sd for p in xps])

    # Whitening of the sampled parameters: the Gauss-Newton (Laplace) covariance at the
    # start point, which is the least-squares covariance when the start is the fit. Its
    # Cholesky factor L maps z ~ "N(0, I)" to (weights, x0): strongly correlated initial
    # states (alpha0 with q0, ...) become nearly independent for NUTS.
    # Hierarchy: per-model deviation coordinates (zero-sum, see hierarchy_basis), in the
    # Laplace covariance with their pooling prior scale, sampled inside the whitened vector.
    # Mass-property sets (trial.model, the thesis's models B2, C2, ...) in order of appearance.
    set_names = tuple(dict.fromkeys(t.model.name for t in trial_list))
    mass_properties = [next(t.model for t in trial_list if t.model.name == mn) for mn in set_names]
    m_idx = np.array([set_names.index(t.model.name) for t in trial_list])
    hier, bases, tau_scale = {}, {}, {}
    extra, extra_sd = [], []
    if hierarchical and len(set_names) >= 2:
        for n in HIERARCHICAL_PARAMETERS:
            if n not in free:
                continue
            coef = n[:-1]
            mref = aero.tables[coef].mach_ref if coef in aero.tables else 0.0
            mstar = np.array([t.launch.mach0 - mref for t in trial_list])
            shared = [np.array([np.mean(mstar[m_idx == k] ** p) for k in range(len(set_names))])
                      for p in (1, 2) if f"{coef}{p}" in free]
            B = hierarchy_basis(mass_properties, n, vehicle, np.array(shared).T if shared else None)
            if B.shape[1] == 0:
                continue
            j = names.index(n)
            hier[n] = tuple(m_idx.tolist())
            bases[n] = B
            # Relative to the nominal weight (module docstring): relative to the start, the
            # least-squares estimate, the prior would depend on the data it is combined with.
            tau_scale[n] = TAU_RELATIVE * max(abs(nominal_values[j]), 1e-3)
            for k in range(B.shape[1]):
                extra.append((free.index(n), B[m_idx, k]))
                extra_sd.append(tau_scale[n])
    n_f = free_idx.size
    n_c = len(extra)  # deviation coordinates, between the weights and the x0 in z
    if whitening is not None:
        n = n_f + n_c + x0.size
        if np.shape(whitening.center) != (n,) or np.shape(whitening.L) != (n, n):
            raise ValueError(f"whitening: center of shape {np.shape(whitening.center)} and L of shape "
                             f"{np.shape(whitening.L)}; the model samples {n} values ({n_f} free weights, {n_c} "
                             f"deviation coordinates, {x0.shape[0]} trials' initial states)")
        L = np.asarray(whitening.L, float)
        center = np.asarray(whitening.center, float).copy()
        cov = L @ L.T
    else:
        cov, L, center = _start_whitening(trials, aero, values, x0, start_sigma, free_idx, prior, x0_sd, launch,
                                          extra, extra_sd, est, free, n_c)
    scale = np.sqrt(np.diag(cov))
    scale_a, scale_x = scale[:n_f], scale[n_f + n_c:].reshape(x0.shape)
    envs = envelopes(vehicle, env) if envelope else []

    coords = {"trial": list(tids), "parameter": list(names), "free_parameter": list(free),
              "state": list(INITIAL_STATE_NAMES), "channel": list(SIGMA_COLUMNS), "model": list(set_names),
              "latent": [f"z{i}" for i in range(len(free) + n_c + 9 * len(tids))]}
    for n, B in bases.items():
        coords[f"contrast_{n}"] = list(range(B.shape[1]))
    with pm.Model(coords=coords) as pymc_model:
        z = pm.Flat("z", dims="latent")
        phys = pt.as_tensor(center) + pt.dot(pt.as_tensor(L), z)
        theta_free = phys[:n_f]
        theta = pt.set_subtensor(pt.as_tensor(values)[free_idx], theta_free)
        aero_v = pm.Deterministic("aero", theta, dims="parameter")
        x0_v = pm.Deterministic("x0", phys[n_f + n_c:].reshape(x0.shape), dims=("trial", "state"))
        pm.Potential("aero_prior", pm.logp(pm.MvNormal.dist(prior.mean, prior.cov), theta_free))
        pm.Potential("x0_prior", pm.logp(pm.Normal.dist(np.array([p.mean for p in xps]), x0_sd), x0_v).sum())
        gun = np.array([[ld.elevation, ld.azimuth] for ld in launch])
        pm.Potential("launch_direction_prior",
                     launch_direction_logp([x0_v[:, j] for j in range(9)], gun[:, 0], gun[:, 1], pt).sum())

        per_trial = pt.tile(aero_v[None, :], (len(tids), 1))
        k0 = n_f
        for n, idx in hier.items():
            j = names.index(n)
            B = bases[n]
            k = B.shape[1]
            c = phys[k0:k0 + k]
            k0 += k
            pm.Potential(f"hierarchy_{n}", pooling_logp(c, tau_scale[n], k, pt))
            dev = pm.Deterministic(f"dev_{n}", pt.dot(pt.as_tensor(B), c), dims="model")
            per_trial = pt.inc_subtensor(per_trial[:, j], dev[np.array(idx)])

        if estimate_noise:
            s_r = pm.HalfNormal("sigma_radar", sigma=2.0 * nominal_sigma[:, 0], dims="trial",
                                initval=start_sigma[:, 0])
            s_m = pm.HalfNormal("sigma_magnetometer", sigma=2.0 * nominal_sigma[:, 1], dims="trial",
                                initval=start_sigma[:, 1])
            sigma = pt.stack([s_r, s_m, s_m, s_m], axis=1)
        else:
            sigma = pt.as_tensor(nominal_sigma)

        ll = op(per_trial, x0_v, sigma)[0]
        pm.Potential("loglik", ll.sum())
        for e in envs:
            C = pt.dot(pt.as_tensor(e.design), aero_v)
            s = e.softness
            pm.Potential(f"envelope_{e.coefficient}",
                         # log sigmoid(u) = -softplus(-u) (pytensor has no log_sigmoid)
                         -(pt.softplus((e.lower - C) / s) + pt.softplus((C - e.upper) / s)).sum())

    return CampaignModel(
        pymc_model=pymc_model, aero=aero, parameter_names=names, free=free,
        fixed={n: float(values[j]) for j, n in enumerate(names) if n not in free},
        trial_ids=tids, center_aero=values[free_idx].copy(), scale_aero=scale_a, center_x0=x0, scale_x0=scale_x,
        aero_prior=prior, x0_priors=tuple(xps), trials=tuple(trials), op=op,
        sigma=None if estimate_noise else nominal_sigma, envelopes=tuple(envs), hierarchy=hier,
        hierarchy_basis=bases, tau_scale=tau_scale, launch_direction=gun, nominal_sigma=nominal_sigma,
        mass_property_names=set_names, start_source=source, likelihood=likelihood,
        held_sources=_held_sources(vehicle, free, fixed, est),
        whitening=Whitening(center=center, L=L, sigma_start=start_sigma[:, :2].copy() if estimate_noise else None,
                            source=source))


def _held_sources(vehicle: Vehicle, free: Sequence[str], fixed: Mapping[str, float] | None,
                  est: Mapping[str, Any] | None) -> dict[str, str]:
    """Where the value of every weight that is not sampled comes from."""
    fit_params = (est or {}).get("parameters") or {}
    fit_held = (est or {}).get("held") or {}
    where = str(vehicle.path or vehicle.name)
    out = {}
    for n in vehicle.aero.parameter_names:
        if n in free:
            continue
        if fixed and n in fixed:
            out[n] = "given (fixed)"
        elif n in fit_params:
            out[n] = "estimate of the least-squares start fit (init)"
        elif isinstance(fit_held.get(n), Mapping) and fit_held[n].get("source"):
            out[n] = f"held by the start fit: {fit_held[n]['source']}"
        else:
            out[n] = f"nominal value, {where}"
    return out
