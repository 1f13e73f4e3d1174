"""Truths drawn from the priors the Bayesian model samples from, and campaigns simulated with them.

:class:`ReferencePrior` is the model's prior as built for a plan's campaign, reduced to
arrays (it pickles to Dask workers; no PyMC object): the Gaussian prior of the free weights
and the Cmq envelope's smooth constraint, the held weights, the hierarchy's zero-sum
deviation bases and pooling-scale priors, the initial-state priors and the launch-direction
term, and the noise priors where the model estimates the noise.

Exact draws. The model's prior density is a product of a Gaussian and factors of at most
1 (the envelope ``sigmoid`` terms, the launch-direction term up to its normalization), so
rejection sampling from the Gaussian with acceptance probability equal to those factors
draws from it exactly: :meth:`ReferencePrior.draw`. The pooling scale is drawn from its
inverse-gamma prior and the deviation coordinates given it, which is the Student-t the
model integrates to.

Data-built priors. The model builds the initial-state prior from the data (V0 from the
first 20 ms of radar, p0 and phi0 from the first radial-magnetometer phase;
:func:`bayesaero.bayes.priors.x0_prior`). A truth cannot be drawn from a prior that
depends on the data simulated from it, so the calibration applies that rule once, to the
plan's own campaign (its truth, noise seed 0: the reference), draws every replicate's
initial states from the result, and builds every replicate's model with the same prior
(``build_model(x0_priors=...)``). Model and simulation then share one data-free prior and
the check is exact (docs/BAYES.md, "Simulation-based calibration").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..bayes.model import POOLING_NU, CampaignModel
from ..bayes.priors import AeroPrior, StatePrior
from ..campaign import Campaign, Noise
from ..names import INITIAL_STATE_NAMES
from ..problem import launch_direction_logp
from ..simulate import Plan, simulate

#: Largest number of Gaussian draws tried per accepted truth part before giving up.
MAX_PROPOSALS = 2_000_000


@dataclass(frozen=True)
class Truth:
    """One replicate's true parameters.

    Attributes
    ----------
    values : ndarray (n_parameter,)
        Shared weights (order ``parameter_names``): free ones drawn, held ones at the
        model's fixed values.
    per_trial : ndarray (n_trial, n_parameter)
        Weights of each trial: shared plus its mass-property set's deviation.
    x0 : ndarray (n_trial, 9)
        Initial states (SI, rad).
    sigma : ndarray (n_trial, 2)
        Noise sds simulated: radar (m/s), magnetometer (per axis, the file's unit).
    deviations : dict
        Pooled weight -> per mass-property set deviation.
    """

    values: np.ndarray
    per_trial: np.ndarray
    x0: np.ndarray
    sigma: np.ndarray
    deviations: dict[str, list[float]] = field(default_factory=dict)


@dataclass(frozen=True)
class ReferencePrior:
    """The model's prior for one plan, as arrays (built by :func:`reference_prior`)."""

    parameter_names: tuple[str, ...]
    free: tuple[str, ...]
    fixed_values: np.ndarray
    prior_mean: np.ndarray
    prior_cov: np.ndarray
    envelopes: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, float], ...]
    hierarchy: tuple[tuple[str, np.ndarray, np.ndarray, float], ...]
    mass_property_names: tuple[str, ...]
    x0_mean: np.ndarray
    x0_sd: np.ndarray
    x0_notes: tuple[dict, ...]
    gun: np.ndarray
    estimate_noise: bool
    nominal_sigma: np.ndarray
    trial_ids: tuple[str, ...]
    full_aero_prior: AeroPrior | None = None

    @property
    def free_index(self) -> list[int]:
        return [self.parameter_names.index(p) for p in self.free]

    def state_priors(self, trial_ids: tuple[str, ...] | None = None) -> tuple[StatePrior, ...]:
        """The initial-state priors to build every replicate's model with, in the order of ``trial_ids``
        (default the plan's)."""
        order = [self.trial_ids.index(t) for t in (trial_ids or self.trial_ids)]
        return tuple(StatePrior(self.x0_mean[i].copy(), self.x0_sd[i].copy(), dict(self.x0_notes[i])) for i in order)

    def _free_weights(self, rng: np.random.Generator) -> np.ndarray:
        tried = 0
        while tried < MAX_PROPOSALS:
            batch = rng.multivariate_normal(self.prior_mean, self.prior_cov, size=256, method="eigh")
            tried += len(batch)
            full = np.tile(self.fixed_values, (len(batch), 1))
            full[:, self.free_index] = batch
            logacc = np.zeros(len(batch))
            for design, lower, upper, soft in self.envelopes:
                C = full @ design.T
                logacc += (-np.logaddexp(0.0, (lower - C) / soft) - np.logaddexp(0.0, (C - upper) / soft)).sum(-1)
            ok = np.flatnonzero(np.log(rng.uniform(size=len(batch))) < logacc)
            if ok.size:
                return full[ok[0]]
        raise RuntimeError("no draw of the weights' prior inside the envelope in "
                           f"{MAX_PROPOSALS} proposals: the prior and the envelope hardly overlap")

    def _x0(self, i: int, rng: np.random.Generator) -> np.ndarray:
        # Acceptance exp(launch term) / its maximum: the term's normal density up to 2 pi sd^2.
        from ..problem.launch import LAUNCH_DIRECTION_SD

        const = 2.0 * math.log(LAUNCH_DIRECTION_SD) + math.log(2.0 * math.pi)
        tried = 0
        while tried < MAX_PROPOSALS:
            x = self.x0_mean[i] + self.x0_sd[i] * rng.standard_normal((4096, 9))
            tried += len(x)
            logacc = launch_direction_logp([x[:, j] for j in range(9)], self.gun[i, 0], self.gun[i, 1]) + const
            ok = np.flatnonzero(np.log(rng.uniform(size=len(x))) < logacc)
            if ok.size:
                return x[ok[0]]
        raise RuntimeError(f"no initial state of trial {self.trial_ids[i]} drawn within the launch direction")

    def draw(self, rng: np.random.Generator) -> Truth:
        """A truth from the prior."""
        values = self._free_weights(rng)
        n_t = len(self.trial_ids)
        per_trial = np.tile(values, (n_t, 1))
        deviations = {}
        for name, B, m_idx, s in self.hierarchy:
            k = B.shape[1]
            tau = math.sqrt(0.5 * POOLING_NU * s**2 / rng.gamma(0.5 * POOLING_NU, 1.0))
            dev = B @ (tau * rng.standard_normal(k))
            per_trial[:, self.parameter_names.index(name)] += dev[m_idx]
            deviations[name] = dev.tolist()
        x0 = np.array([self._x0(i, rng) for i in range(n_t)])
        if self.estimate_noise:
            sigma = np.abs(rng.normal(0.0, 2.0 * self.nominal_sigma[:, :2]))
        else:
            sigma = self.nominal_sigma[:, :2].copy()
        return Truth(values, per_trial, x0, sigma, deviations)


def reference_prior(campaign_model: CampaignModel, full_aero_prior: AeroPrior | None = None) -> ReferencePrior:
    """:class:`ReferencePrior` of a model built (without ``init``) for the plan's reference campaign.

    ``full_aero_prior``: the prior over all weights the model was built with
    (``build_model(priors=...)``), passed on to every replicate's model.
    """
    cm = campaign_model
    names = cm.parameter_names
    fixed = np.array([cm.fixed.get(n, 0.0) for n in names])
    idx_of = {n: np.array(i, int) for n, i in cm.hierarchy.items()}
    return ReferencePrior(
        parameter_names=names, free=cm.free, fixed_values=fixed, prior_mean=cm.aero_prior.mean.copy(),
        prior_cov=cm.aero_prior.cov.copy(),
        envelopes=tuple((e.design, e.lower, e.upper, e.softness) for e in cm.envelopes),
        hierarchy=tuple((n, cm.hierarchy_basis[n], idx_of[n], cm.tau_scale[n]) for n in cm.hierarchy),
        mass_property_names=cm.mass_property_names,
        x0_mean=np.array([p.mean for p in cm.x0_priors]), x0_sd=np.array([p.sd for p in cm.x0_priors]),
        x0_notes=tuple(dict(p.notes) for p in cm.x0_priors), gun=np.asarray(cm.launch_direction, float),
        estimate_noise=cm.sigma is None, nominal_sigma=np.asarray(cm.nominal_sigma, float), trial_ids=cm.trial_ids,
        full_aero_prior=full_aero_prior)


def plan_truth(plan: Plan, reference: Campaign, prior: ReferencePrior) -> Truth:
    """The plan's own truth (``--noise-only``): its weights, its initial states, its noise."""
    values = np.array([plan.truth.values[n] for n in prior.parameter_names])
    x0 = np.array([tp.x0 for tp in plan.trials])
    sigma = np.array([[reference.trials[tp.id].noise.radar_m_s, reference.trials[tp.id].noise.magnetometer]
                      for tp in plan.trials])
    return Truth(values, np.tile(values, (len(plan.trials), 1)), x0, sigma, {})


def simulate_truth(plan: Plan, truth: Truth, rng: np.random.Generator) -> Campaign:
    """The plan's trials flown with ``truth`` (each trial its own weights), new noise from ``rng``.

    Each trial is simulated by :func:`bayesaero.simulate.simulate` as a one-trial plan
    (so the integration, the accuracy guard, the dropouts and the recorded noise are the
    simulator's), with its own noise seed; the campaign's ``truth`` is the shared weights.

    Raises
    ------
    IntegrationError
        A truth whose flight the engine cannot integrate (tumbling, stalling).
    """
    names = plan.vehicle.aero.parameter_names
    trials = {}
    for i, tp in enumerate(plan.trials):
        # simulate() scales the magnetometer sd by the raw calibration's gain; truth.sigma is in the file's unit.
        noise = Noise(float(truth.sigma[i, 0]), float(truth.sigma[i, 1]) / tp.calibration.noise_gain)
        one = dataclasses.replace(plan, truth=plan.truth.with_values(dict(zip(names, truth.per_trial[i]))),
                                  trials=(dataclasses.replace(tp, x0=np.asarray(truth.x0[i], float), noise=noise),))
        trials[tp.id] = simulate(one, seed=int(rng.integers(0, 2**31 - 1))).trials[tp.id]
    return Campaign(name=f"{plan.name}-sbc", vehicle=plan.vehicle, trials=trials, atmosphere=plan.atmosphere,
                    earth_field=plan.earth_field, path=None, truth=plan.truth.with_values(dict(zip(names, truth.values))))


def state_dict(x0: np.ndarray, trial_ids: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Initial states per trial as a JSON-ready table."""
    return {t: dict(zip(INITIAL_STATE_NAMES, map(float, x0[i]))) for i, t in enumerate(trial_ids)}


__all__ = ["ReferencePrior", "Truth", "plan_truth", "reference_prior", "simulate_truth", "state_dict"]

