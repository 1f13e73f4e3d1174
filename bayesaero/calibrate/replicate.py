"""One calibration replicate: draw a truth, simulate the plan with it, estimate it as a user would, rank the truth.

:func:`run_replicate` is the task function of :func:`bayesaero.parallel.run_many`
(module level, so that it pickles to Dask workers; all it needs travels in its
:class:`ReplicateSpec`). The estimation is the user's job on a campaign folder:

1. the simulated campaign is written as a campaign folder and read back
   (:func:`bayesaero.campaign.load_campaign`: the data check of ``bayesaero check``), and
   its data faults handled (:func:`bayesaero.campaign.faults.prepare_campaign`, as
   ``bayesaero fit`` and ``bayesaero sample`` do);
2. the multiple fit of the model's free weights (:func:`bayesaero.fit.fit_campaign`)
   starts the posterior. A replicate whose fit did not converge (or could not be
   integrated) fails with :class:`FitNotConverged`, counted and reported with the fit's
   note. ``bayesaero sample`` would go on from the fit's last iterate or the nominal weights
   (:func:`bayesaero.fit.results.posterior_start`), but measured over 400 replicates of the
   built-in Basic Finner at prior scale 0.25 no such start gave a posterior of the truth:
   8 Laplace searches found no mode, and 4 found modes 4e4-4e5 nats of log-likelihood
   below the truth's, with 22-24 of 24 quantities outside their 90 % intervals. Counted as
   done they would bias the ranks without saying so;
3. the Laplace approximation (:func:`bayesaero.bayes.laplace.laplace`) or NUTS
   (:func:`bayesaero.bayes.sample.sample`, chains one after the other in this process:
   a Dask worker is daemonic and may not fork chains).

Every weight's, CNa's, Cma's and Cmq's rank and the log-likelihood's are computed from
the same draws (NUTS draws thinned to about one per effective draw).
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import IntegrationError
from ..problem.priors import AeroPrior
from ..simulate import Plan
from .truth import ReferencePrior, Truth, simulate_truth, state_dict

METHODS = ("laplace", "nuts")
#: Where a NUTS replicate's chains start (:func:`bayesaero.bayes.sample.sample`'s ``start``;
#: part of the run's settings, so replicates of another start are not reused).
NUTS_START = "mode"
#: Truths whose flight cannot be integrated (tumbling, stalling) are drawn again at most this often.
MAX_REDRAWS = 20
#: Name of the data-dependent quantity.
LOGLIK = "loglik"


class FitNotConverged(RuntimeError):
    """The replicate's least-squares fit, which starts its posterior, did not converge."""


@dataclass(frozen=True)
class Quantity:
    """A linear function of the shared weights whose truth is ranked: ``row @ weights``.

    Attributes
    ----------
    name : str
        ``CD0`` (a weight), ``CNa@M2.6``, ``Cma@M1.5/5deg`` ...
    group : {"weight", "derived"}
    row : ndarray (n_parameter,)
    """

    name: str
    group: str
    row: np.ndarray


@dataclass(frozen=True)
class ReplicateSpec:
    """Everything one replicate needs (pickled to a worker).

    Attributes
    ----------
    plan : Plan
    prior : ReferencePrior
    quantities : tuple of Quantity
    index, seed : int
        The replicate's random streams are ``SeedSequence([seed, index])``'s children.
    method : {"laplace", "nuts"}
    draws, tune, chains : int
        Laplace: ``draws`` draws; NUTS: per chain.
    noise_only : bool
        The plan's truth, new noise only.
    noise_scale : float
        Noise the model is told, relative to the simulated one (1: the truth; 0.5: a
        deliberately wrong model that trusts the data twice as much).
    prior_shift_sd : float
        The model's prior with every free weight's mean moved down by this many prior sds
        while the truths come from the unmoved prior (0: the model's prior; 2: a deliberately
        wrong prior, the simulation 2 sd above it). The model's prior moves, not the truths':
        truths all 2 sd off in one direction make flights that tumble (every one of 20 draws
        failed in the first 30 replicates, measured 2026-12-22).
    noise : {"auto", "estimate"}
        As :func:`bayesaero.bayes.model.build_model`.
    reference_truth : Truth, optional
        The plan's truth (:func:`.truth.plan_truth`), needed with ``noise_only``.
    importance : {None, "diagnose", "resample"}
        Laplace: :func:`bayesaero.bayes.laplace.laplace_pymc`'s ``importance``.
    moves : int
        Laplace: :func:`bayesaero.bayes.laplace.laplace_pymc`'s ``moves`` (0: the Gaussian's draws).
    """

    plan: Plan
    prior: ReferencePrior
    quantities: tuple[Quantity, ...]
    index: int
    seed: int
    method: str = "laplace"
    draws: int = 200
    tune: int = 200
    chains: int = 2
    noise_only: bool = False
    noise_scale: float = 1.0
    prior_shift_sd: float = 0.0
    noise: str = "auto"
    reference_truth: Truth | None = None
    importance: str | None = None
    moves: int = 0


def _told_noise(campaign, scale: float):
    """The campaign with every trial's stated noise multiplied by ``scale`` (the data unchanged)."""
    if scale == 1.0:
        return campaign
    trials = {}
    for tid, t in campaign.trials.items():
        n = t.noise
        trials[tid] = dataclasses.replace(t, noise=dataclasses.replace(
            n, radar_m_s=None if n.radar_m_s is None else n.radar_m_s * scale,
            magnetometer=None if n.magnetometer is None else n.magnetometer * scale))
    return dataclasses.replace(campaign, trials=trials)


def _draw_and_simulate(spec: ReplicateSpec, rng_truth, rng_noise) -> tuple[Truth, Any, list[str]]:
    rejected: list[str] = []
    for _ in range(MAX_REDRAWS):
        if spec.noise_only:
            if spec.reference_truth is None:
                raise ValueError("noise_only needs the plan's truth (ReplicateSpec.reference_truth)")
            truth = spec.reference_truth
        else:
            truth = spec.prior.draw(rng_truth)
        try:
            return truth, simulate_truth(spec.plan, truth, rng_noise), rejected
        except IntegrationError as exc:
            if spec.noise_only:
                raise
            rejected.append(str(exc))
            last = exc
    raise IntegrationError(last.trial, last.time_s,
                           f"{last.reason} (none of {MAX_REDRAWS} truths drawn from the prior could be flown)")


def _told_prior(prior: AeroPrior | None, free: tuple[str, ...], shift_sd: float) -> AeroPrior | None:
    """The model's prior with every free weight's mean moved by ``-shift_sd`` of its sds."""
    if not shift_sd:
        return prior
    if prior is None:
        raise ValueError("prior_shift_sd needs the reference prior's full aerodynamic prior "
                         "(reference_prior(..., full_aero_prior=...))")
    return prior.moved(free, -shift_sd, f"mean moved {-shift_sd:+g} sd (calibrate --wrong-prior-shift)")


def _posterior(spec: ReplicateSpec, prepared, init, model_kw: Mapping[str, Any], post_seed: int, tmp: Path):
    """The replicate's posterior: ``(draws, thinning, log-likelihood per draw, sampler facts, model)``."""
    from ..bayes.model import build_model
    from ..bayes.sbc import draw_loglik, thin_for_ranks

    if spec.method == "laplace":
        from ..bayes.laplace import laplace

        cm = build_model(prepared, init=init, **model_kw)
        # No compilation: a replicate's model is new each time, and compiling it with numba
        # cost more than the whole optimization evaluated in Python.
        tree = laplace(cm, draws=spec.draws, seed=post_seed, mode="FAST_COMPILE", importance=spec.importance,
                       moves=spec.moves)
        post = tree["posterior"].to_dataset()
        sampler = {"optimizer": tree.attrs.get("optimizer"), "n_gradient": tree.attrs.get("n_gradient")}
        if spec.importance is not None:
            sampler |= {k: tree.attrs.get(k) for k in ("importance", "pareto_k", "importance_ess", "mean_log_ratio",
                                                       "outside_domain")}
        if spec.moves:
            sampler |= {k: tree.attrs.get(k) for k in ("moves", "persistence", "move_acceptance",
                                                       "mean_log_ratio_before", "mean_log_ratio_after",
                                                       "outside_domain_after")}
        return post, 1, draw_loglik(cm, post), sampler, cm
    import json

    from ..bayes.sample import sample

    out = tmp / "posterior"
    shutil.rmtree(out, ignore_errors=True)
    tree = sample(prepared, out, draws=spec.draws, tune=spec.tune, chains=spec.chains, seed=post_seed,
                  init=init, cores=1, chain_processes=False, start=NUTS_START, **model_kw)
    diag = json.loads((out / "diagnostics.json").read_text())
    sampler = {k: diag.get(k) for k in ("max_rhat", "min_ess_bulk", "min_ess_tail", "divergences",
                                        "divergence_fraction", "converged", "start", "tree_depth")}
    cm = build_model(prepared, init=init, **model_kw)  # the same model, for the truth's log-likelihood
    post = tree["posterior"].to_dataset()
    return post, thin_for_ranks(post), tree["log_likelihood"]["loglik"].values.sum(axis=-1), sampler, cm


def run_replicate(spec: ReplicateSpec) -> dict[str, Any]:
    """One replicate (see the module docstring); a JSON-ready document.

    Keys: ``index``, ``truth`` (free weights, deviations, x0, noise), ``rejected_truths``
    (reasons of redrawn truths), ``fit`` (converged, iterations), ``start``, ``method``,
    ``thin``, ``quantities`` (name -> :func:`bayesaero.bayes.sbc.truth_rank`), ``sampler``
    (NUTS: R-hat, ESS, divergences, converged, start, tree depth), ``timing_s``.
    """
    from ..bayes.sbc import loglik_at, truth_rank
    from ..campaign import load_campaign, write_campaign
    from ..campaign.faults import prepare_campaign
    from ..fit import fit_campaign
    from ..fit.results import posterior_start

    if spec.method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {spec.method!r}")
    t0 = time.perf_counter()
    ss = np.random.SeedSequence([int(spec.seed), int(spec.index)])
    rng_truth, rng_noise, rng_rank, rng_post = (np.random.default_rng(s) for s in ss.spawn(4))
    post_seed = int(rng_post.integers(0, 2**31 - 1))
    truth, simulated, rejected = _draw_and_simulate(spec, rng_truth, rng_noise)
    timing = {"simulate": time.perf_counter() - t0}
    plan_ids = tuple(tp.id for tp in spec.plan.trials)
    with tempfile.TemporaryDirectory(prefix="bayesaero-sbc-") as tmp:
        folder = Path(tmp) / "campaign"
        write_campaign(simulated, folder)
        campaign = _told_noise(load_campaign(folder), spec.noise_scale)
        prepared, report = prepare_campaign(campaign)
        t = time.perf_counter()
        start = posterior_start(lambda: fit_campaign(prepared, "multiple", Path(tmp) / "fit", list(spec.prior.free))[1])
        fit_doc = start.fit
        timing["fit"] = time.perf_counter() - t
        if start.reason is not None:
            said = list(fit_doc.get("notes", ()))
            raise FitNotConverged(f"{start.reason}{': ' + '; '.join(said) if said else ''} (no posterior is started "
                                  "from it)")
        ids = tuple(prepared.trials)
        model_kw = dict(free=list(spec.prior.free), x0_priors=spec.prior.state_priors(ids), noise=spec.noise,
                        priors=_told_prior(spec.prior.full_aero_prior, spec.prior.free, spec.prior_shift_sd) or "auto")
        t = time.perf_counter()
        post, thin, ll, sampler, cm = _posterior(spec, prepared, start.estimates, model_kw, post_seed, Path(tmp))
        timing["posterior"] = time.perf_counter() - t
    order = [plan_ids.index(t) for t in cm.trial_ids]
    a = post["aero"].values[:, ::thin].reshape(-1, post["aero"].shape[-1])
    quantities = {}
    for q in spec.quantities:
        quantities[q.name] = truth_rank(a @ q.row, float(truth.values @ q.row), rng_rank) | {"group": q.group}
    if cm.sigma is None:
        sig = truth.sigma[order][:, [0, 1, 1, 1]]
    else:
        sig = cm.sigma
    ll_truth = loglik_at(cm, truth.per_trial[order], truth.x0[order], sig)
    quantities[LOGLIK] = truth_rank(np.asarray(ll)[:, ::thin].ravel(), ll_truth, rng_rank) | {"group": "data"}
    free = spec.prior.free_index
    timing["total"] = time.perf_counter() - t0
    return {
        "index": spec.index,
        "truth": {"weights": dict(zip(spec.prior.free, truth.values[free].tolist())), "deviations": truth.deviations,
                  "x0": state_dict(truth.x0, plan_ids),
                  "sigma": {t: {"radar_m_s": float(truth.sigma[i, 0]), "magnetometer": float(truth.sigma[i, 1])}
                            for i, t in enumerate(plan_ids)}},
        "rejected_truths": rejected,
        "fit": {"converged": bool(fit_doc.get("converged")), "iterations": fit_doc.get("iterations"),
                "notes": list(fit_doc.get("notes", ()))},
        "start": start.origin,
        "data_notes": report.notes(),
        "method": spec.method, "thin": thin, "sampler": sampler, "quantities": quantities, "timing_s": timing,
    }


def quantity_rows(aero, free: tuple[str, ...], machs: list[float], alpha_t_deg: tuple[float, ...] = (0.0, 5.0)
                  ) -> tuple[Quantity, ...]:
    """The ranked quantities: every free weight, CNa at each Mach of ``machs``, Cma and Cmq at
    (Mach, alpha_t) points.

    An alpha_t point other than 0 is kept only when a free weight makes the coefficient
    there differ from its value at 0 (otherwise its rank repeats the one at 0 exactly).
    """
    import math

    names = aero.parameter_names
    out = [Quantity(n, "weight", np.eye(len(names))[names.index(n)]) for n in free]
    fidx = [names.index(n) for n in free]
    for m in machs:
        out.append(Quantity(f"CNa@M{m:g}", "derived", np.asarray(aero.normal_force_design(m)[0], float)))
    for c in ("Cma", "Cmq"):
        if c not in aero.tables:
            continue
        for m in machs:
            base = np.asarray(aero.design(c, np.array([m]), np.array([0.0]))[0], float)
            for a in alpha_t_deg:
                row = np.asarray(aero.design(c, np.array([m]), np.array([math.radians(a)]))[0], float)
                if a != 0.0 and not np.any(np.abs((row - base)[fidx]) > 0):
                    continue
                out.append(Quantity(f"{c}@M{m:g}/{a:g}deg", "derived", row))
    return tuple(out)


def equal_results(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Two replicate documents equal but for their timing (serial and Dask runs of one seed)."""
    strip = lambda d: {k: v for k, v in d.items() if k != "timing_s"}  # noqa: E731
    return strip(a) == strip(b)


__all__ = ["LOGLIK", "MAX_REDRAWS", "METHODS", "Quantity", "ReplicateSpec", "equal_results", "quantity_rows",
           "run_replicate"]
