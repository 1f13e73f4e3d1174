"""The calibration run: replicates on Dask (or serially), then ``calibration.json``.

:func:`run_calibration` builds the plan's reference campaign and the model's prior from
it (:mod:`.truth`), makes one :class:`~.replicate.ReplicateSpec` per replicate and runs
them with :func:`bayesaero.parallel.run_many` (``out_dir/replicates/rep-<i>.json``,
written atomically as each finishes; a re-run with the same settings reuses every
finished replicate, also when ``--replicates`` grows), then :func:`summarize` turns the
finished ones into ``calibration.json``.

A replicate whose simulation, fit or posterior fails is a failed task with its reason:
it is counted and listed (``failures``), never dropped silently; the ranks are those of
the finished replicates (``n_done`` of ``n_replicates``).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import InputError, Problem
from ..parallel import Task, fingerprint, run_many
from ..simulate import Plan, load_plan, simulate
from .replicate import LOGLIK, METHODS, NUTS_START, ReplicateSpec, quantity_rows, run_replicate
from .truth import plan_truth, reference_prior

CALIBRATION_FILE = "calibration.json"
SCHEMA = "bayesaero-calibration/1"
#: Simultaneous band of the rank ECDFs (Modrák et al. 2023 use 95 %; issue 13 asks 99 %).
BAND_PROB = 0.99
#: Seed of the plan's reference campaign, whose data the initial-state prior is built from.
REFERENCE_SEED = 0


def check_settings(replicates: int, method: str, draws: int, tune: int, chains: int) -> None:
    """InputError naming the option when a setting is out of range."""
    if isinstance(replicates, bool) or not isinstance(replicates, int) or replicates < 1:
        raise InputError(Problem("--replicates", f"must be a positive integer, got {replicates!r}"))
    if method not in METHODS:
        raise InputError(Problem("--method", f"must be one of {', '.join(METHODS)}, got {method!r}"))
    for key, value, low in (("--draws", draws, 2), ("--tune", tune, 0), ("--chains", chains, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InputError(Problem(key, f"must be an integer >= {low}, got {value!r}"))


def plan_hash(plan: Plan) -> str:
    """What a replicate's result depends on in the plan: vehicle, truth, trials (as repr)."""
    h = hashlib.sha256()
    h.update(repr((plan.name, plan.vehicle.name, sorted(plan.truth.values.items()), plan.atmosphere,
                   plan.earth_field.tolist())).encode())
    for tp in plan.trials:
        h.update(repr((tp.id, tp.model, tp.mach0, tp.x0.tolist(), tp.launch, tp.duration_s, tp.radar_rate_hz,
                       tp.magnetometer_rate_hz, tp.noise, tp.magnetometer_dropouts_s, tp.radar_dropouts_s,
                       tp.calibration.frame)).encode())
    return h.hexdigest()[:16]


def prepare(plan: Plan, *, noise: str = "auto", prior_scale: float = 1.0, free: Sequence[str] | None = None):
    """The reference campaign, the model's prior as arrays, the ranked quantities and the plan's truth.

    The aerodynamic prior is the one ``bayesaero sample`` builds for the plan's campaign
    (defaults and the vehicle's ``priors.toml``; it depends on the plan's launch Mach
    numbers only, so it is the same for every replicate); ``prior_scale`` multiplies its
    sds (the model of every replicate and the truths share the scaled prior).
    """
    from ..bayes.model import build_model
    from ..bayes.priors import FlightEnvelope, aero_prior
    from ..vehicle import default_parameters

    reference = simulate(plan, seed=REFERENCE_SEED)
    full = aero_prior(reference)
    if prior_scale != 1.0:
        full = full.scaled(prior_scale, f"sd x {prior_scale:g} (calibrate --prior-scale)")
    # Not the sampler's default (every weight): drawn from their wide priors, the incidence
    # terms make flights no range fires, on which the replicate's least-squares start fails
    # far more often than it already does (docs/BAYES.md, "Where the replicates fail").
    cm = build_model(reference, noise=noise, priors=full,
                     free=default_parameters(plan.vehicle) if free is None else list(free))
    prior = reference_prior(cm, full)
    env = FlightEnvelope.of_campaign(reference)
    machs = sorted({round(t.launch.mach0, 1) for t in reference.trials.values()} | {round(env.mach_min, 1)})
    quantities = quantity_rows(plan.vehicle.aero, prior.free, machs)
    return reference, prior, quantities, plan_truth(plan, reference, prior)


def run_calibration(
    plan: Plan | str | os.PathLike, out_dir: str | os.PathLike, *, replicates: int, method: str = "laplace",
    draws: int = 200, tune: int = 200, chains: int = 2, noise_only: bool = False, seed: int = 0,
    scheduler: str = "local", workers: int | None = None, noise_scale: float = 1.0, prior_shift_sd: float = 0.0,
    noise: str = "auto", prior_scale: float = 1.0, free: Sequence[str] | None = None, progress: bool | Callable[[str], None] = True, indices: Sequence[int] | None = None,
    provenance: Mapping[str, Any] | None = None, retry_failed: bool = False, importance: str | None = None,
    moves: int = 0,
) -> dict[str, Any]:
    """Simulation-based calibration of the Bayesian multiple fit on a plan.

    Parameters
    ----------
    plan : Plan or path
    out_dir : path
        ``replicates/`` (one file per replicate) and ``calibration.json``.
    replicates : int
        Replicates 0 .. replicates-1.
    method : {"laplace", "nuts"}
    draws, tune, chains : int
        Posterior draws (Laplace: in all; NUTS: per chain, after ``tune``).
    noise_only : bool
        Keep the plan's truth, draw only new noise (a frequentist coverage check at one
        truth; its ranks need not be uniform).
    seed : int
        Replicate i draws from ``SeedSequence([seed, i])``: the same seed gives the same
        replicates on any scheduler.
    scheduler, workers
        :func:`bayesaero.parallel.run_many`.
    noise_scale, prior_shift_sd : float
        A deliberately wrong model, to show that the check fails: the model is told
        ``noise_scale`` times the simulated noise; its prior has every free weight's mean
        ``prior_shift_sd`` sds below the one the truths are drawn from.
    noise : {"auto", "estimate"}
        The model's noise option; with "estimate" the truths' noise is drawn from its prior.
    prior_scale : float
        The aerodynamic prior's sds times this, for the truths and the model alike (1: the
        model ``bayesaero sample`` builds). The default weakly informative prior lets
        each Mach weight move its coefficient by 50 %: many of its draws are flights no
        range fires (negative drag, statically unstable), where the least-squares start
        fails; a narrower prior checks the inference on plausible vehicles.
    free : sequence of str, optional
        The sampled weights (default the vehicle's fixed set,
        :func:`bayesaero.vehicle.default_parameters`: its ``[fit] parameters`` or its Mach
        terms); the others are held at their nominal values in the truths and the model alike.
    progress : bool or callable
        Progress lines (run_many's).
    indices : sequence of int, optional
        Run only these replicates (the others are left as they are); ``calibration.json``
        then summarizes whatever of 0 .. replicates-1 is finished.
    provenance : mapping, optional
        Recorded in ``calibration.json``.
    retry_failed : bool
        Also run again the replicates that failed before (default: a stored failure is
        final, a deterministic one would fail the same way): after a change to the
        estimation that such failures motivated.
    importance : {None, "diagnose", "resample"}
        Laplace only: :func:`bayesaero.bayes.laplace.laplace_pymc`'s ``importance`` (each
        replicate's PSIS k-hat in its ``sampler`` facts; "resample" ranks the truth among
        importance-resampled draws).
    moves : int
        Laplace only: :func:`bayesaero.bayes.laplace.laplace_pymc`'s ``moves``, the
        preconditioned Crank-Nicolson steps that move the Gaussian's draws towards the
        posterior (0: the Gaussian's draws; 2 corrects the log-likelihood's ranks on the
        built-in Basic Finner, docs/BAYES.md).

    Returns
    -------
    dict
        The ``calibration.json`` document.
    """
    check_settings(replicates, method, draws, tune, chains)
    if noise not in ("auto", "estimate"):
        raise InputError(Problem("noise", f"must be 'auto' or 'estimate', got {noise!r}"))
    if not isinstance(plan, Plan):
        plan = load_plan(plan)
    out = Path(out_dir)
    if not (isinstance(prior_scale, (int, float)) and 0 < prior_scale < 100):
        raise InputError(Problem("--prior-scale", f"must be a number above 0 (and below 100), got {prior_scale!r}"))
    if free is not None:
        from ..vehicle import check_parameters

        check_parameters(list(free), plan.vehicle)
    reference, prior, quantities, truth0 = prepare(plan, noise=noise, prior_scale=float(prior_scale), free=free)
    from ..bayes.model import MODEL_REVISION

    settings = {"plan": plan_hash(plan), "method": method, "draws": draws, "tune": tune if method == "nuts" else None,
                "chains": chains if method == "nuts" else None, "noise_only": noise_only, "seed": seed,
                "noise_scale": noise_scale, "prior_shift_sd": prior_shift_sd, "noise": noise, "prior_scale": prior_scale,
                "free": list(prior.free),
                "model_revision": MODEL_REVISION, "schema": SCHEMA}
    if method == "nuts":  # only for NUTS: the Laplace replicates of earlier runs keep their fingerprints
        settings["start"] = NUTS_START
    if importance is not None:  # only when given: the replicates of runs made before it keep their fingerprints
        from ..bayes.laplace import IMPORTANCE_MODES

        if method != "laplace" or importance not in IMPORTANCE_MODES:
            raise InputError(Problem("importance", f"is 'diagnose' or 'resample', with the Laplace method only "
                                                   f"(got {importance!r} with {method!r})"))
        settings["importance"] = importance
    if moves:  # only when given, as importance
        if method != "laplace" or not (isinstance(moves, int) and moves > 0):
            raise InputError(Problem("moves", f"is a whole number above 0, with the Laplace method only "
                                              f"(got {moves!r} with {method!r})"))
        settings["moves"] = moves
    todo = range(replicates) if indices is None else sorted(set(int(i) for i in indices if 0 <= int(i) < replicates))
    tasks = [Task(f"rep-{i:05d}", ReplicateSpec(plan, prior, quantities, i, seed, method, draws, tune, chains,
                                               noise_only, noise_scale, prior_shift_sd, noise,
                                               truth0 if noise_only else None, importance, moves),
                  fingerprint(settings, i)) for i in todo]
    run = run_many(tasks, run_replicate, scheduler=scheduler, workers=workers, out_dir=out / "replicates",
                   progress=progress, label="calibrate", retry_failed=retry_failed)
    doc = summarize(out, replicates, settings, [q.name for q in quantities] + [LOGLIK],
                    {q.name: q.group for q in quantities} | {LOGLIK: "data"})
    doc["run"] = run.summary()
    doc["plan"] = {"name": plan.name, "path": None if plan.path is None else str(Path(plan.path).resolve()),
                   "vehicle": plan.vehicle.name, "trials": [tp.id for tp in plan.trials]}
    doc["prior"] = {"free": list(prior.free), "x0_prior_from": f"the plan's campaign simulated with its truth, seed "
                    f"{REFERENCE_SEED} (bayesaero.bayes.priors.x0_prior)",
                    "x0_mean": {t: prior.x0_mean[i].tolist() for i, t in enumerate(prior.trial_ids)},
                    "x0_sd": {t: prior.x0_sd[i].tolist() for i, t in enumerate(prior.trial_ids)},
                    "hierarchy": [h[0] for h in prior.hierarchy], "estimate_noise": prior.estimate_noise}
    doc["provenance"] = dict(provenance or {})
    write_calibration(out, doc)
    return doc


def _read_replicates(out: Path, replicates: int, settings: Mapping[str, Any]) -> tuple[list[dict], dict[str, dict]]:
    """Finished replicate documents and failures (index -> reason) of this run's settings."""
    from ..parallel import DONE, Task, stored_results

    keys = [Task(f"rep-{i:05d}", fingerprint=fingerprint(settings, i)) for i in range(replicates)]
    done, failed = [], {}
    for key, r in stored_results(out / "replicates", keys).items():
        if r.status == DONE:
            done.append(r.value)
        else:
            failed[key] = {"reason": r.reason, "kind": r.kind} | ({"notes": list(r.notes)} if r.notes else {})
    return done, failed


#: Largest share of failed replicates with which the ranks can show calibration: the
#: finished replicates' ranks are conditional on the estimation succeeding, so the truths
#: it fails on are missing from them (measured on the built-in Basic Finner with Laplace:
#: 4 of 6 and 6 of 11 failed, in the fit or at a non-Gaussian mode).
MAX_FAILED_FRACTION = 0.05


def verdict_of(pooled: Mapping[str, Mapping[str, Any]], per: Mapping[str, Mapping[str, Any]], n_done: int,
               n_failed: int, n_replicates: int | None = None) -> tuple[str, list[str]]:
    """The verdict of a calibration and its reasons.

    "calibrated": every one of the ``n_replicates`` asked for ran, at most
    :data:`MAX_FAILED_FRACTION` of them failed, both pooled 90 % coverages are inside their
    binomial 95 % bands and no quantity's rank ECDF leaves its simultaneous band.
    "miscalibrated": a coverage or an ECDF says so (naming which), on however many ran.
    "not shown: too many failed replicates": the finished ones look calibrated, but too
    many failed for their ranks to show it. "not shown: replicates not run": they look
    calibrated, but the run is partial (interrupted, or summarized before its end): the
    bands of a few replicates are too wide to show anything. "not enough replicates":
    fewer than 2 finished.
    """
    if n_done < 2:
        return "not enough replicates", []
    reasons = []
    for label, c in pooled.items():
        if c["inside_band"] is False:
            reasons.append(f"pooled 90 % coverage of the {label.replace('_', ' ')} {c['rate']:.3f} is outside "
                           f"the binomial 95 % band [{c['band'][0]:.3f}, {c['band'][1]:.3f}]")
    outside = [n for n, q in per.items() if q["uniformity"]["outside_band"]]
    if outside:
        reasons.append(f"rank ECDF outside its simultaneous {BAND_PROB:.0%} band: {', '.join(outside)}")
    verdict = "miscalibrated" if reasons else "calibrated"
    total = n_done + n_failed
    missing = 0 if n_replicates is None else n_replicates - total
    # Either keeps a calibrated-looking run from being called calibrated; a miscalibration stands.
    for short, reason, not_shown in (
            (n_failed > MAX_FAILED_FRACTION * total,
             f"{n_failed} of {total} replicates failed (more than {MAX_FAILED_FRACTION:.0%}): the ranks of the "
             "others leave out the truths the estimation fails on, so they cannot show calibration",
             "not shown: too many failed replicates"),
            (missing > 0,
             f"{missing} of the {n_replicates} replicates asked for have not run (an interrupted or partial run; "
             "re-running the command resumes it)",
             "not shown: replicates not run")):
        if short:
            reasons.append(reason)
            if verdict == "calibrated":
                verdict = not_shown
    return verdict, reasons


def summarize(out: Path, replicates: int, settings: Mapping[str, Any], names: Sequence[str],
              groups: Mapping[str, str]) -> dict[str, Any]:
    """``calibration.json`` from the replicate files in ``out/replicates``.

    Per quantity (:func:`bayesaero.bayes.sbc.summarize_quantity`): ranks, PIT values,
    coverage of the 50 % and 90 % intervals with Clopper-Pearson intervals and the
    binomial band of a calibrated method, the simultaneous ECDF band and the ``pot_c``
    test. Pooled: the 90 % coverage of the shared weights and of the derived quantities
    (``pooled``: central rank intervals, :func:`bayesaero.bayes.sbc.in_central`, which the
    verdict uses; ``pooled_hdi``: the draws' highest-density intervals, shown for what users
    read, short by construction at a few hundred draws).
    ``verdict``: "calibrated" when both pooled coverages are inside their binomial 95 %
    bands, no quantity's rank ECDF leaves its simultaneous 99 % band and few replicates
    failed (:func:`verdict_of`).
    """
    from ..bayes.sbc import coverage, in_central, summarize_quantity

    done, failed = _read_replicates(out, replicates, settings)
    done.sort(key=lambda r: r["index"])
    per = {}
    for j, name in enumerate(names):
        rows = [r["quantities"][name] for r in done if name in r.get("quantities", {})]
        per[name] = summarize_quantity(rows, band_prob=BAND_PROB, seed=j) | {"group": groups.get(name, "")}
    pooled, pooled_hdi = {}, {}
    for g, label in (("weight", "shared_weights"), ("derived", "derived_quantities")):
        rows = [r["quantities"][n] for r in done for n in names if groups.get(n) == g and n in r.get("quantities", {})]
        pooled[label] = coverage(in_central(np.array([q["pit"] for q in rows], float), 0.9), 0.9)
        pooled_hdi[label] = coverage(np.array([q["in_90"] for q in rows], bool), 0.9)
    verdict, reasons = verdict_of(pooled, per, len(done), len(failed), replicates)
    timing = [r.get("timing_s", {}).get("total") for r in done]
    timing = [t for t in timing if isinstance(t, (int, float))]
    redrawn = sum(len(r.get("rejected_truths") or []) for r in done)
    khat = np.array([r["sampler"]["pareto_k"] for r in done if (r.get("sampler") or {}).get("pareto_k") is not None])
    moved = [r["sampler"] for r in done if (r.get("sampler") or {}).get("moves")]
    return {
        "schema": SCHEMA, "settings": dict(settings), "n_replicates": replicates, "n_done": len(done),
        "n_failed": len(failed), "failures": failed, "verdict": verdict, "reasons": reasons, "pooled": pooled,
        "pooled_hdi": pooled_hdi,
        "band_prob": BAND_PROB,
        "quantities": per,
        "fit_not_converged": sum(not r["fit"]["converged"] for r in done),
        "truths_redrawn": {"count": redrawn, "why": "the flight of a truth drawn from the prior could not be "
                                                     "integrated (tumbling, stalling): drawn again"},
        "importance": None if not khat.size else {
            "n": int(khat.size), "pareto_k_median": float(np.median(khat)), "pareto_k_max": float(khat.max()),
            "share_above_0.7": float(np.mean(khat > 0.7)),
            "why": "PSIS k-hat of the Laplace draws against the model's density, per replicate: above 0.7 the "
                   "Gaussian is no usable proposal for that posterior (Vehtari et al. 2024)"},
        "moves": None if not moved else {
            "n": len(moved), "moves": moved[0]["moves"],
            **{f"{k}_median": float(np.median([m[k] for m in moved]))
               for k in ("move_acceptance", "mean_log_ratio_before", "mean_log_ratio_after")},
            "why": "preconditioned Crank-Nicolson steps from the Laplace draws towards the posterior: the mean log "
                   "ratio of the posterior's density to the Gaussian's over the draws rises as they move"},
        "replicate_wall_s": {"mean": float(np.mean(timing)) if timing else None,
                             "median": float(np.median(timing)) if timing else None,
                             "total": float(np.sum(timing)) if timing else None},
    }


def write_calibration(out: Path, doc: Mapping[str, Any]) -> Path:
    from ..parallel import jsonable
    from ..tomlfile import write_text_atomic

    path = Path(out) / CALIBRATION_FILE
    write_text_atomic(path, json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n")
    return path


__all__ = ["BAND_PROB", "CALIBRATION_FILE", "check_settings", "plan_hash", "prepare", "run_calibration", "summarize",
           "write_calibration"]
