"""The ``bayesaero design`` job: current estimate(s), parallel scoring, greedy picks, files.

Current estimate (what the candidates are simulated at):

* ``fit=DIR``: a multiple fit's ``estimates.json`` (estimated and held weights, every
  trial's fitted initial state, the noise it used); one point;
* ``posterior=DIR``: ``draws`` draws spread evenly over the chains of a posterior's
  ``posterior.nc`` (weights ``aero`` and initial states ``x0``), the free weights of its
  ``estimates.json``; every score is averaged over them;
* neither: a simulated campaign's truth (``truth.toml`` and the trials' ``[truth]``), else
  the vehicle's nominal tables (then every trial needs a ``[truth]`` block).

The estimated weights are those of the fit or posterior (``parameters`` overrides),
else the vehicle's defaults (:func:`bayesaero.vehicle.default_parameters`). Each existing
trial and each candidate is one task of :func:`bayesaero.parallel.run_many` (all its
draws), so candidates are scored in parallel and an interrupted design resumes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..campaign import Campaign, load_campaign
from ..dynamics import INITIAL_STATE_NAMES
from ..errors import InputError, IntegrationError, Problem
from ..parallel import Task, fingerprint, jsonable, run_many
from ..problem.estimates import ESTIMATES_FILE, initial_state_estimates, load_json, read_estimates, weight_values
from ..tomlfile import write_text_atomic
from ..vehicle import check_parameters, default_parameters
from .candidates import Candidate, CandidateSet, load_candidates
from .criteria import CRITERIA, contributions, greedy, parse_targets, score, target_sd, weight_sd
from .information import LAUNCH_SD_DEG, trial_information, weight_scales

SCHEMA = "bayesaero-design/1"
FILE_NAME = "design.json"
#: Default prior sd of every weight, relative to its scale: known within a factor of ten, so weak
#: that it changes no determined sd (the fit has no prior) and keeps every criterion finite.
PRIOR_SD = 10.0
#: Trial id of a candidate while it is scored.
CANDIDATE_TRIAL = "candidate"


@dataclasses.dataclass(frozen=True)
class Estimate:
    """Where the design is evaluated.

    Attributes
    ----------
    source : str
    free : tuple of str
        Estimated weights.
    values : ndarray (n_draws, n_weights_of_vehicle)
    x0 : list of dict trial -> ndarray (9,)
        Per draw.
    noise : dict trial -> {"radar_m_s", "magnetometer"}
        Noise of the fit (for trials that give none).
    """

    source: str
    free: tuple[str, ...]
    values: np.ndarray
    x0: list[dict[str, np.ndarray]]
    noise: dict[str, dict[str, float]]

    @property
    def n_draws(self) -> int:
        return self.values.shape[0]


def estimate_from_fit(campaign: Campaign, fit_dir: str | os.PathLike) -> Estimate:
    """The estimate of a multiple fit's ``estimates.json`` (read as a file: no fit import)."""
    path = Path(fit_dir) / "estimates.json" if Path(fit_dir).is_dir() else Path(fit_dir)
    doc = read_estimates(path)
    if doc.get("strategy") != "multiple":
        raise InputError(Problem(str(path), "design needs the shared weights of a multiple fit "
                                            f"(strategy 'multiple'), got {doc.get('strategy')!r}", key="strategy"))
    aero = campaign.vehicle.aero
    values = dict(aero.values)
    params = doc.get("parameters")
    if not isinstance(params, dict) or not params:
        raise InputError(Problem(str(path), "missing or empty", key="parameters"))
    unknown = [n for n in list(params) + list(doc.get("fixed") or {}) if n not in values]
    if unknown:
        raise InputError([Problem(str(path), f"not a weight of vehicle {campaign.vehicle.name}", key=n) for n in unknown])
    values.update(weight_values(doc))
    states = initial_state_estimates(doc)  # complete: read_estimates checked every state
    x0 = {}
    for tid in campaign.trials:
        if tid not in states:
            raise InputError(Problem(str(path), f"the fit has no trial {tid} of campaign {campaign.name}", key="trials"))
        x0[tid] = np.array([states[tid][n] for n in INITIAL_STATE_NAMES])
    noise = {tid: {k: v for k, v in (doc.get("noise") or {}).get(tid, {}).items() if k in ("radar_m_s", "magnetometer")}
             for tid in campaign.trials}
    vec = np.array([values[n] for n in aero.parameter_names])[None]
    return Estimate(f"fit {path}", tuple(params), vec, [x0], noise)


def estimate_from_posterior(campaign: Campaign, posterior_dir: str | os.PathLike, draws: int) -> Estimate:
    """``draws`` posterior draws (evenly spread over chains and draws) of ``posterior.nc``."""
    import xarray as xr

    folder = Path(posterior_dir)
    nc = folder / "posterior.nc"
    if not nc.is_file():
        raise InputError(Problem(str(nc), "file is missing (give the folder of a `bayesaero sample` run)"))
    # Only which weights were sampled is read here (the draws come from posterior.nc).
    est = load_json(folder / ESTIMATES_FILE)
    if not isinstance(est, dict):
        raise InputError(Problem(str(folder / ESTIMATES_FILE), "must be a JSON object (a sampler's estimates.json)"))
    params = est.get("parameters") if isinstance(est.get("parameters"), dict) else {}
    free = tuple(n for n, e in params.items() if isinstance(e, dict) and not e.get("fixed"))
    if not free:
        raise InputError(Problem(str(folder / "estimates.json"), "no free weights", key="parameters"))
    try:
        tree = xr.open_datatree(nc, engine="h5netcdf")
        post = tree["posterior"].to_dataset()
        aero_d = post["aero"].stack(sample=("chain", "draw")).transpose("sample", "parameter")
        x0_d = post["x0"].stack(sample=("chain", "draw")).transpose("sample", "trial", "state")
        names = [str(n) for n in aero_d["parameter"].values]
        trials = [str(t) for t in x0_d["trial"].values]
        A, X = aero_d.values, x0_d.values
        tree.close()
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(Problem(str(nc), f"not a posterior with variables aero and x0: {exc}")) from None
    aero = campaign.vehicle.aero
    missing = [t for t in campaign.trials if t not in trials]
    if missing:
        raise InputError(Problem(str(nc), f"no draws of the initial states of trials {', '.join(missing)}", key="x0"))
    pick = np.unique(np.linspace(0, A.shape[0] - 1, min(draws, A.shape[0])).round().astype(int))
    base = aero.values
    values = np.array([[float(A[i, names.index(n)]) if n in names else base[n] for n in aero.parameter_names]
                       for i in pick])
    x0 = [{t: np.asarray(X[i, trials.index(t)], float) for t in campaign.trials} for i in pick]
    noise = {tid: {k: v for k, v in (est.get("noise") or {}).get(tid, {}).items() if k in ("radar_m_s", "magnetometer")}
             for tid in campaign.trials} if isinstance(est.get("noise"), dict) else {}
    return Estimate(f"posterior {folder} ({pick.size} draws)", free, values, x0, noise)


def estimate_from_truth(campaign: Campaign) -> Estimate:
    """A simulated campaign's truth, else the vehicle's nominal weights with the trials' [truth] states."""
    aero = campaign.vehicle.aero
    base = dict(aero.values)
    source = "nominal coefficient tables of the vehicle"
    if campaign.truth is not None:
        base.update({k: v for k, v in campaign.truth.values.items() if k in base})
        source = "truth of the simulated campaign"
    x0 = {}
    problems = []
    for tid, t in campaign.trials.items():
        if t.truth_x0 is None:
            problems.append(Problem(tid, "no initial state: the trial has no [truth] block; design from a fit "
                                         "(--fit DIR) or a posterior (--posterior DIR)", key="x0"))
        else:
            x0[tid] = np.asarray(t.truth_x0, float)
    if problems:
        raise InputError(problems)
    vec = np.array([base[n] for n in aero.parameter_names])[None]
    return Estimate(source, tuple(default_parameters(campaign.vehicle)), vec, [x0], {})


# --------------------------------------------------------------------------- tasks (run on workers)


def _coefficient_envelopes(vehicle) -> dict[str, tuple[float, float]]:
    """Scalar ``[envelope.<C>] lower/upper`` of the vehicle (validated by the vehicle reader)."""
    raw = vehicle.extra.get("envelope", {}) if isinstance(vehicle.extra, Mapping) else {}
    out = {}
    for c, table in (raw or {}).items():
        if isinstance(table, Mapping) and all(isinstance(table.get(k), (int, float)) for k in ("lower", "upper")):
            out[c] = (float(table["lower"]), float(table["upper"]))
    return out


def _outside(info: Mapping, values: np.ndarray, vehicle, domain: Mapping[str, float]) -> str | None:
    """Why a flight leaves the envelope (domain of the file, coefficient bounds of the vehicle), or None."""
    mach, alpha = np.asarray(info["mach"]), np.asarray(info["alpha_t_deg"])
    if "mach_min" in domain and mach.min() < domain["mach_min"]:
        return f"Mach {mach.min():.3g} below mach_min {domain['mach_min']:g}"
    if "mach_max" in domain and mach.max() > domain["mach_max"]:
        return f"Mach {mach.max():.3g} above mach_max {domain['mach_max']:g}"
    if "alpha_t_max_deg" in domain and alpha.max() > domain["alpha_t_max_deg"]:
        return f"alpha_t {alpha.max():.3g} deg above alpha_t_max_deg {domain['alpha_t_max_deg']:g}"
    aero = vehicle.aero.with_values(dict(zip(vehicle.aero.parameter_names, map(float, values))))
    for c, (lo, hi) in _coefficient_envelopes(vehicle).items():
        v = aero.evaluate(c, mach, np.radians(alpha))
        if v.min() < lo or v.max() > hi:
            return f"{c} leaves its envelope [{lo:g}, {hi:g}] ({v.min():.3g} ... {v.max():.3g})"
    return None


def _candidate_campaign(args: Mapping, candidate: Candidate, values: np.ndarray) -> tuple[Campaign, np.ndarray]:
    """The candidate flown at one estimate: a campaign of one simulated trial."""
    from ..simulate import Plan, simulate

    vehicle = args["vehicle"]
    aero = vehicle.aero.with_values(dict(zip(vehicle.aero.parameter_names, map(float, values))))
    atm = args["atmosphere"]
    model = vehicle.models[candidate.plan.model]
    x0 = candidate.x0_for(aero, model, atm.speed_of_sound_m_s)
    # A neutral trial id: the analysis names initial-state columns "<trial>.<state>", and
    # a grid id ("mach[mach0=1.3]") holds dots.
    tp = dataclasses.replace(candidate.plan, id=CANDIDATE_TRIAL, x0=x0)
    plan = Plan(f"candidate {candidate.id}", vehicle, aero, atm, np.asarray(args["earth_field"], float), (tp,))
    return simulate(plan, seed=0), x0


def information_task(args: Mapping[str, Any]) -> dict:
    """One existing trial or candidate at every draw: its information and its flight.

    A draw where the candidate's flight cannot be integrated (it tumbles, stalls) has no
    information (``None``) and its reason in ``status``.
    """
    weights, scales = args["weights"], np.asarray(args["scales"], float)
    infos, status, outside, path = [], [], [], None
    for d, values in enumerate(np.asarray(args["values"], float)):
        try:
            if args["kind"] == "candidate":
                campaign, x0 = _candidate_campaign(args, args["candidate"], values)
                tid = CANDIDATE_TRIAL
            else:
                campaign, tid = args["campaign"], args["trial"]
                x0 = np.asarray(args["x0"][d], float)
            info = trial_information(campaign, tid, weights, values, x0, scales, noise=args.get("noise"),
                                     launch_sd_deg=args["launch_sd_deg"])
        except IntegrationError as exc:
            infos.append(None)
            status.append(f"does not fly: {exc.reason} (t = {exc.time_s:.3f} s)")
            outside.append(None)
            continue
        infos.append(info["information"])
        status.append("ok")
        outside.append(_outside(info, values, campaign.vehicle, args.get("domain") or {}))
        if path is None:
            path = {k: info[k] for k in ("mach", "alpha_t_deg", "mach_min", "mach_max", "alpha_t_max_deg") if k in info}
    return {"information": infos, "status": status, "outside": outside, "path": path}


# --------------------------------------------------------------------------- the job


def _stack(doc: Mapping, p: int, n_draws: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(d, p, p) information (zeros where the flight failed), the flying mask, reasons."""
    F = np.zeros((n_draws, p, p))
    ok = np.zeros(n_draws, bool)
    for d, m in enumerate(doc["information"]):
        if m is not None:
            F[d] = np.asarray(m, float)
            ok[d] = True
    return F, ok, doc["status"]


def run_design(
    campaign: str | os.PathLike | Campaign, candidates: str | os.PathLike, out_dir: str | os.PathLike, *,
    fit: str | os.PathLike | None = None, posterior: str | os.PathLike | None = None,
    parameters: Sequence[str] | None = None, targets: Sequence[str] | str | None = None, n: int = 3,
    criterion: str | None = None, draws: int = 20, prior_sd: float = PRIOR_SD, launch_sd_deg: float = LAUNCH_SD_DEG,
    scheduler: str = "local", workers: int | None = None, progress: bool | Callable[[str], None] = True,
    command: str | None = None,
) -> dict:
    """Score candidate shots, pick the best ``n`` greedily, write ``design.json``.

    The page and figure (``report.html``, ``coverage.png``) are the report layer's:
    :func:`bayesaero.pipeline.run_design_job` writes both.

    Parameters
    ----------
    campaign : path or Campaign
    candidates : path
        Candidate file (:mod:`bayesaero.design.candidates`).
    out_dir : path
        ``design.json``, ``report.html``, ``coverage.png``, ``tasks/`` (one file per
        scored trial or candidate: a re-run resumes).
    fit, posterior : path, optional
        Where the current estimate comes from (module docstring); at most one.
    parameters : names, optional
        Estimated weights (default: the fit's or posterior's, else the vehicle's defaults).
    targets : names, optional
        :func:`~bayesaero.design.criteria.parse_targets`.
    n : int
        Shots picked greedily.
    criterion : {"D", "A", "targets"}, optional
        Ranking; default "targets" when targets are given, else "D".
    draws : int
        Posterior draws averaged over.
    prior_sd : float
        Prior sd of every weight relative to its scale (keeps every criterion finite).
    launch_sd_deg : float
        sd of the line of fire of every trial, deg.
    scheduler, workers
        :func:`bayesaero.parallel.run_many`.

    Returns
    -------
    dict
        The content of ``design.json``.
    """
    from ..provenance import provenance

    t_start = time.perf_counter()
    if fit is not None and posterior is not None:
        raise InputError(Problem("--fit/--posterior", "give one current estimate: a fit or a posterior, not both"))
    camp = campaign if isinstance(campaign, Campaign) else load_campaign(campaign)
    if fit is not None:
        est = estimate_from_fit(camp, fit)
    elif posterior is not None:
        est = estimate_from_posterior(camp, posterior, draws)
    else:
        est = estimate_from_truth(camp)
    vehicle = camp.vehicle
    central_aero = vehicle.aero.with_values(dict(zip(vehicle.aero.parameter_names, map(float, est.values[0]))))
    cset: CandidateSet = load_candidates(candidates, camp, central_aero)
    weights = list(check_parameters(list(parameters), vehicle) if parameters else est.free)
    tlist = parse_targets(targets, vehicle.aero, weights)
    criterion = criterion or ("targets" if tlist else "D")
    if criterion not in CRITERIA:
        raise InputError(Problem("--criterion", f"must be one of {', '.join(CRITERIA)}, got {criterion!r}"))
    if criterion == "targets" and not tlist:
        raise InputError(Problem("--criterion", "criterion 'targets' needs --targets"))
    if not (prior_sd > 0 and math.isfinite(prior_sd)):
        raise InputError(Problem("--prior-sd", f"must be a positive number, got {prior_sd!r}"))
    scales = weight_scales(camp, weights, est.values[0])
    atm = camp.atmosphere or next(iter(camp.trials.values())).atmosphere
    earth = camp.earth_field if camp.earth_field is not None else next(iter(camp.trials.values())).earth_field
    common = {"weights": weights, "scales": scales.tolist(), "values": est.values.tolist(),
              "launch_sd_deg": launch_sd_deg, "domain": cset.envelope}
    tasks = []
    for tid in camp.trials:
        sub = Campaign(camp.name, vehicle, {tid: camp.trials[tid]}, camp.atmosphere, camp.earth_field, truth=camp.truth)
        x0 = [x[tid].tolist() for x in est.x0]
        args = {**common, "kind": "trial", "campaign": sub, "trial": tid, "x0": x0, "noise": est.noise.get(tid)}
        tasks.append(Task(f"trial-{tid}", args, fingerprint(common, "trial", tid, x0, est.noise.get(tid), str(camp.path))))
    for c in cset.candidates:
        args = {**common, "kind": "candidate", "candidate": c, "vehicle": vehicle, "atmosphere": atm,
                "earth_field": np.asarray(earth, float).tolist()}
        tasks.append(Task(f"candidate-{c.id}", args, fingerprint(common, "candidate", c.id, c.settings,
                                                                 np.asarray(earth, float), atm.speed_of_sound_m_s,
                                                                 atm.density_kg_m3)))
    out = Path(out_dir)
    run = run_many(tasks, information_task, scheduler=scheduler, workers=workers, out_dir=out / "tasks",
                   progress=progress, label="design")
    failed = run.failed()
    lost = [k for k in failed if k.startswith("trial-")]
    if lost:
        raise InputError([Problem(k[len("trial-"):], f"the existing trial could not be scored: {failed[k].reason}")
                          for k in lost])
    p, nd = len(weights), est.n_draws
    prior = np.broadcast_to(np.eye(p) / prior_sd**2, (nd, p, p)).copy()
    trial_info, paths = {}, {}
    for tid in camp.trials:
        doc = run.results[f"trial-{tid}"].value
        F, ok, status = _stack(doc, p, nd)
        if not ok.all():
            bad = next(s for s, o in zip(status, ok) if not o)
            raise InputError(Problem(tid, f"the existing trial cannot be integrated at the estimate: {bad}"))
        trial_info[tid], paths[tid] = F, doc["path"]
    F0 = prior + sum(trial_info.values())
    cand_info, cand_rows = {}, {}
    for c in cset.candidates:
        r = run.results[f"candidate-{c.id}"]
        if r.status != "done":
            cand_rows[c.id] = {"id": c.id, "failed": r.reason}
            continue
        F, ok, status = _stack(r.value, p, nd)
        outside = [o for o in r.value["outside"] if o]
        cand_info[c.id] = F
        paths[c.id] = r.value["path"]
        cand_rows[c.id] = {"id": c.id, "settings": c.settings, "n_draws": nd,
                           "tumble_fraction": float(1.0 - ok.mean()),
                           "tumble_reasons": sorted({s for s, o in zip(status, ok) if not o}),
                           "envelope_fraction": float(len(outside) / nd), "envelope_reasons": sorted(set(outside)),
                           "scoring_s": r.wall_s, "scoring_s_per_draw": r.wall_s / nd,
                           "mach_range": [paths[c.id]["mach_min"], paths[c.id]["mach_max"]] if paths[c.id] else None,
                           "alpha_t_max_deg": paths[c.id].get("alpha_t_max_deg") if paths[c.id] else None}
    ranked = []
    for cid, F in cand_info.items():
        s = score(F0, F, tlist, scales, weights, criterion)
        ranked.append((s.key, cid, s))
    ranked.sort(key=lambda x: (x[0], x[1]))
    ranking = [{"rank": i + 1, **cand_rows[cid], **s.to_dict()} for i, (_, cid, s) in enumerate(ranked)]
    picks = greedy(F0, cand_info, n, tlist, scales, weights, criterion)
    contrib = contributions(prior, trial_info, tlist, scales, weights, criterion)
    # Dropping a trial costs what it adds to the others; the least cost is the largest
    # remaining key (least information, or least sd shrinkage lost).
    cost_order = sorted(contrib, key=lambda t: (-contrib[t].key, t))
    c0 = np.linalg.inv(F0)
    before_t = target_sd(c0, tlist, scales)
    before_w = weight_sd(c0, scales).mean(axis=0)
    timing = [r["scoring_s"] for r in cand_rows.values() if "scoring_s" in r]
    doc = {
        "schema": SCHEMA, "campaign": camp.name, "vehicle": vehicle.name, "candidates_file": str(cset.path),
        "candidates_name": cset.name, "estimate": est.source, "n_draws": nd, "criterion": criterion,
        "weights": weights, "scales": dict(zip(weights, map(float, scales))), "prior_sd_relative": prior_sd,
        "launch_sd_deg": launch_sd_deg, "envelope": cset.envelope,
        "targets": [{"name": t.name, "description": t.description} for t in tlist],
        "existing": {
            "trials": list(camp.trials), "weight_sd": dict(zip(weights, map(float, before_w))),
            "target_sd": {k: float(v.mean()) for k, v in before_t.items()},
            "contributions": {t: {**contrib[t].to_dict(), "cost_rank": cost_order.index(t) + 1} for t in camp.trials},
            "least_cost_drop": cost_order[0] if cost_order else None,
        },
        "ranking": ranking,
        "failed": {cid: r["failed"] for cid, r in cand_rows.items() if "failed" in r},
        "selection": [{"step": i + 1, "id": cid, **cand_rows[cid], **s.to_dict()} for i, (cid, s) in enumerate(picks)],
        "paths": paths,
        "timing": {"scheduler": run.scheduler, "n_workers": run.n_workers, "wall_s": time.perf_counter() - t_start,
                   "n_candidates": len(cset.candidates), "reused_tasks": run.n_reused,
                   "per_candidate_s_mean": float(np.mean(timing)) if timing else None,
                   "per_candidate_per_draw_s_mean": float(np.mean(timing)) / nd if timing else None},
        "provenance": provenance(command, seed=None),
    }
    doc = jsonable(doc)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / FILE_NAME, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return doc
