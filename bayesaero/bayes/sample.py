"""Sample the campaign posterior and write ``posterior.nc``, ``estimates.json`` and
``diagnostics.json``: the orchestration (chains checkpointed, resumed, merged; the files
written). What is computed from the draws lives in :mod:`.draws` (per-draw quantities and
groups) and :mod:`.summary` (estimates, diagnostics, convergence).

``posterior.nc`` is an ArviZ DataTree with the groups posterior, sample_stats,
log_likelihood (``loglik`` per draw and trial, evaluated with the engine after sampling),
log_prior (every prior term per draw, :func:`.draws.log_prior_terms`), observed_data
(radar and magnetometer per trial), prior (draws of the weights and initial states from
their priors — the prior predictive of the parameters) and constant_data
(standardization and integration steps). ``estimates.json`` has the layout of the
least-squares fit (``estimate`` = posterior mean, ``sd``) plus ``mean`` and ``hdi_90``
(the highest-density 90 % interval; ArviZ's default would be the 89 % ETI), and under
``hierarchy`` per pooled weight the pooling scale ``tau``, the per-model ``deviation`` and
``per_model`` value (shared + deviation) (:func:`.summary.estimates`).
``diagnostics.json`` adds ``envelope_pressure`` (:func:`.draws.envelope_pressures`) and
``sampler_geometry``, how far the posterior is from the Gaussian the chains were whitened
for (:func:`.draws.whitened_geometry`; a curved ridge is a warning).
Every file is written to a temporary name and moved into place with ``os.replace``, so an
interrupted run leaves no half file.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
import time
import weakref
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pymc as pm
import xarray as xr

from ..processes import die_with_parent
from ..problem.estimates import ESTIMATES_FILE, write_estimates
from ..tomlfile import write_atomic
from .draws import (constant_data, envelope_pressures, log_prior_terms, observed_data, pointwise_loglik, prior_group,
                    sampler_geometry, with_pooling_scales)
from .model import CampaignModel, build_model
from .posterior import identifiability
from .predictive import posterior_predictive, predictive_check
from .progress import ProgressReporter, SamplingProgress
from .summary import convergence, diagnostics, estimates

if TYPE_CHECKING:
    from ..campaign import Campaign


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write JSON atomically."""
    write_atomic(path, lambda p: p.write_text(json.dumps(data, indent=2, default=float)))


def write_datatree(path: str | Path, tree: xr.DataTree) -> None:
    """Write a DataTree to netCDF (h5netcdf) atomically."""
    write_atomic(path, lambda p: tree.to_netcdf(p, engine="h5netcdf"))


def _as_tree(res) -> xr.DataTree:
    if isinstance(res, xr.DataTree):
        return res
    return res.to_datatree() if hasattr(res, "to_datatree") else xr.DataTree.from_dict(dict(res.items()))


_FORKED: dict[str, Any] = {}

#: NUTS target acceptance. Every weight sampled, a weakly determined sin^4 drag weight
#: (CD4) couples with the yaw of the large-yaw trial: the radar's information on that yaw
#: grows with CD4, so the posterior is narrow across a curved ridge (in the posterior's own
#: whitened coordinates the largest curvature is 36-89 from draw to draw, the others 3-8,
#: measured on the built-in Basic Finner campaign). At the samplers' 0.8 the step (0.36)
#: is past the leapfrog's stability limit there (2 / sqrt(89) = 0.21 in those units):
#: 75 divergent transitions of 2000. 0.9: step 0.25, 11 of 2000 (0.55 %), 887 s at
#: 1000 + 1000 (1017 s at 0.8). 0.95 at 500 + 500: step 0.19, none, but 832 s where 0.9
#: took 547 s, which would put the benchmark campaigns past 15 minutes. (All with the
#: full-width sin^4 prior; with the quarter width since, 0.9 gives 0 of 2000:
#: problem.priors.TERM_WIDTH_FACTOR.)
TARGET_ACCEPT = 0.9

#: Settings a chain checkpoint must share with the run that reuses it.
CHAIN_KEYS = ("draws", "tune", "seed", "sampler", "adaptation", "target_accept", "start", "fingerprint")

#: Where :func:`sample`'s chains start (``start``).
START_MODES = ("mode", "fit")


def chain_path(chain_dir: str | Path, chain: int) -> Path:
    """File of one finished chain: ``chain_dir/chain_<k>.nc``."""
    return Path(chain_dir) / f"chain_{chain}.nc"


@contextlib.contextmanager
def _interrupt_guard(what: str):
    """Make sure a Ctrl-C during the block stops the run.

    Python drops an exception raised while a finalizer or weakref callback runs, and the
    compilers under pm.sample run many (numba's type-context disposal): measured here, a
    SIGINT that lands there was lost and the chain sampled to the end. The handler notes
    every SIGINT; if the block then ends without a KeyboardInterrupt, one is raised, and
    the chain that was running is not kept. Main thread only (signal handlers live there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []

    def handler(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt(f"{what} interrupted")


def _nutpie_seed(seed: int) -> int:
    """The seed ``pm.sample(nuts_sampler="nutpie", chains=1, random_seed=seed)`` hands nutpie.

    The chains were sampled through ``pm.sample`` before they reported progress; calling
    nutpie with the same derived seed keeps their draws bit-identical.
    """
    return int(np.random.default_rng(seed).spawn(1)[0].integers(2**30))


#: nutpie's compiled form of each PyMC model, built once per process (:func:`compiled_nutpie`).
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def compiled_nutpie(pymc_model: pm.Model) -> Any:
    """nutpie's compiled model of ``pymc_model``, compiled on first use and kept with the model.

    Compiling takes 10-25 s per model even when PyTensor's numba cache holds the logp graph
    (nutpie's C callbacks are rebuilt in every process): chains sampled one after the other
    share one compilation, and forked chains inherit the parent's (:func:`_sample_chains`).
    """
    got = _COMPILED.get(pymc_model)
    if got is None:
        import nutpie

        got = _COMPILED[pymc_model] = nutpie.compile_pymc_model(pymc_model, backend="numba")
    return got


def _run_chain(pymc_model: pm.Model, kwargs: Mapping[str, Any], seed: int, chain: int, chain_dir: Path | None,
               tags: Mapping[str, Any], progress: SamplingProgress | None = None) -> dict[str, xr.Dataset]:
    """Sample one chain (seed ``seed + 7919 * chain``); write its checkpoint when asked.

    nutpie is called directly rather than through ``pm.sample``, which takes nutpie's
    progress callback for its own bar: the chain's draws and divergences go to
    ``progress`` (shared memory, readable by the job while the chain runs in a child).
    """
    kw = dict(kwargs)
    chain_seed = seed + 7919 * chain
    with pymc_model, _interrupt_guard(f"chain {chain}"):
        if kw.get("nuts_sampler") == "pymc":
            kw.update(cores=1, init="adapt_diag")
            if progress is not None:
                kw["callback"] = progress.pymc_callback(chain, int(kw["tune"]))
            tree = _as_tree(pm.sample(chains=1, random_seed=chain_seed, **kw))
        else:
            import nutpie

            compiled = compiled_nutpie(pymc_model)
            tree = _as_tree(nutpie.sample(
                compiled, draws=int(kw["draws"]), tune=max(int(kw["tune"]), 1), chains=1, cores=1,
                seed=_nutpie_seed(chain_seed), save_warmup=False, progress_bar=False,
                progress_callback=None if progress is None else progress.nutpie_callback(chain),
                progress_rate=1000, **dict(kw.get("nuts") or {})))
    groups = {name: tree[name].to_dataset().load() for name in tree.children}
    got = groups["posterior"].sizes.get("draw", 0)
    if got != kwargs["draws"]:  # the sampler stopped early (interrupted): never keep it as a finished chain
        raise KeyboardInterrupt(f"chain {chain} stopped after {got} of {kwargs['draws']} draws")
    if progress is not None:
        progress.mark_finished(chain)
    if chain_dir is not None:
        out = xr.DataTree.from_dict(groups)
        out.attrs.update({k: str(v) for k, v in tags.items()}, chain=str(chain))
        write_datatree(chain_path(chain_dir, chain), out)
    return groups


def _one_chain(chain: int) -> dict[str, xr.Dataset]:
    """Child process: one chain of the PyMC model set up before the fork."""
    f = _FORKED
    return _run_chain(f["pymc_model"], f["kwargs"], f["seed"], chain, f["chain_dir"], f["tags"], f["progress"])


def read_chain(chain_dir: str | Path, chain: int, tags: Mapping[str, Any]) -> dict[str, xr.Dataset] | None:
    """A finished chain's groups, or None when absent or sampled with other settings."""
    p = chain_path(chain_dir, chain)
    if not p.is_file():
        return None
    try:
        tree = xr.open_datatree(p, engine="h5netcdf")
    except (OSError, ValueError):  # unreadable: sample it again
        return None
    with tree:
        if any(tree.attrs.get(k) != str(tags[k]) for k in CHAIN_KEYS):
            return None
        return {name: tree[name].to_dataset().load() for name in tree.children}


def start_model(campaign: Campaign, init: Any, start: str, model_kwargs: Mapping[str, Any]
                ) -> tuple[CampaignModel, str | None]:
    """The model the chains sample, whitened at the fit or at the posterior mode (``start``).

    Returns the model and, when the mode was asked for but not found, why (the chains
    then start at the fit).
    """
    cm = build_model(campaign, init=init, **model_kwargs)
    if start == "fit":
        return cm, None
    from .laplace import LaplaceError, map_whitening

    try:
        whitening, _ = map_whitening(cm)
    except (LaplaceError, np.linalg.LinAlgError) as exc:
        return cm, f"no posterior mode found, the chains start at the fit: {exc}"
    # The steps of the first build: the density stays the one whose mode was found.
    steps = {td.case.id: td.step_s for td in cm.trials}
    kw = dict(model_kwargs) | {"step_s": steps}
    return build_model(campaign, init=init, whitening=whitening, **kw), None


def _sample_chains(pymc_model: pm.Model, kwargs: Mapping[str, Any], chains: int, seed: int, cores: int, *,
                   processes: bool, chain_dir: Path | None, tags: Mapping[str, Any],
                   progress: SamplingProgress | None = None) -> tuple[xr.DataTree, list[int]]:
    """Every chain (reusing finished checkpoints), merged along ``chain``; also the resumed chains.

    With ``processes`` the missing chains run in forked processes, at most ``cores`` at a
    time: nutpie 0.16 runs the chains of this model on one worker thread here (measured:
    the second worker accumulates ~1 s of CPU over a whole run), so on two cores the
    chains are sampled in separate processes. The model (and its compiled engine) is
    inherited by ``fork``, with nutpie's compiled logp (:func:`compiled_nutpie`). Each finished chain is
    written to ``chain_dir`` at once, so an interrupted run keeps it and a re-run with
    the same settings only samples the others.
    """
    parts: dict[int, dict[str, xr.Dataset]] = {}
    if chain_dir is not None:
        Path(chain_dir).mkdir(parents=True, exist_ok=True)
        for c in range(chains):
            got = read_chain(chain_dir, c, tags)
            if got is not None:
                parts[c] = got
    resumed = sorted(parts)
    if progress is not None:
        for c in resumed:
            progress.mark_finished(c)
    todo = [c for c in range(chains) if c not in parts]
    if todo and processes and min(cores, len(todo)) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        if kwargs.get("nuts_sampler") != "pymc":
            # Compiled once here, before the fork: the chains inherit it instead of each compiling its own.
            with _interrupt_guard("compiling the sampler"):
                compiled_nutpie(pymc_model)
        _FORKED.update(pymc_model=pymc_model, kwargs=dict(kwargs), seed=int(seed), chain_dir=chain_dir,
                       tags=dict(tags), progress=progress)
        try:
            with ProcessPoolExecutor(max_workers=min(cores, len(todo)), mp_context=mp.get_context("fork"),
                                     initializer=die_with_parent) as ex:
                parts.update(zip(todo, ex.map(_one_chain, todo)))
        finally:
            _FORKED.clear()
    else:
        for c in todo:
            parts[c] = _run_chain(pymc_model, kwargs, seed, c, chain_dir, tags, progress)
    ordered = [parts[c] for c in range(chains)]
    groups = {}
    for name in ordered[0]:
        ds = [p[name] for p in ordered if name in p]
        if "chain" in ds[0].dims and len(ds) == len(ordered):
            groups[name] = xr.concat([d.assign_coords(chain=[c]) for c, d in enumerate(ds)], dim="chain")
        else:
            groups[name] = ds[0]
    return xr.DataTree.from_dict(groups), resumed


def sample(campaign: Campaign, out_dir: str | Path | None = None, *, draws: int = 1000, tune: int = 1000, chains: int = 2,
           seed: int = 0, sampler: str = "nutpie", init: str | Path | Mapping[str, Any] | None = None,
           cores: int | None = None, progress: Callable[[str], None] | None = None, progress_every_s: float = 15.0,
           prior_draws: int = 500,
           chain_processes: bool | None = None, chain_dir: str | Path | None = None, predictive: int = 0,
           provenance: Mapping[str, Any] | None = None, adaptation: str = "low_rank", target_accept: float = TARGET_ACCEPT,
           start: str = "mode", **model_kwargs: Any) -> xr.DataTree:
    """Sample the posterior of a campaign.

    Parameters
    ----------
    campaign : Campaign
    out_dir : path, optional
        Folder for ``posterior.nc``, ``estimates.json``, ``diagnostics.json`` and
        ``posterior_identifiability.json``.
    draws, tune, chains : int
        NUTS draws and tuning steps per chain.
    seed : int
        Chain k is seeded ``seed + 7919 * k``; the same seed gives the same draws.
    sampler : {"nutpie", "pymc"}
    init : path or dict, optional
        Least-squares ``estimates.json``: start point and scale (see :func:`build_model`).
    cores : int, optional
        Chains run at the same time (default ``min(chains, cpu_count)``).
    progress : callable, optional
        Receives a progress line every ``progress_every_s`` seconds while the chains run
        and one at the end: per chain its phase, draws so far (tuning included) and
        divergences, and the time left (:mod:`.progress`). The command line prints them
        to stderr.
    chain_processes : bool, optional
        One forked process per chain (default: with several chains and cores, see
        :func:`_sample_chains`).
    chain_dir : path, optional
        Checkpoints of finished chains (default ``out_dir/chains`` when ``out_dir`` is
        given): reused by a re-run with the same settings.
    predictive : int
        Number of posterior predictive draws (0: none), group ``posterior_predictive``
        and the check in ``diagnostics.json`` (:mod:`.predictive`).
    provenance : mapping, optional
        Recorded in every file (command, versions, seed).
    adaptation : {"low_rank", "diag"}
        nutpie's mass-matrix adaptation: diagonal plus a low-rank part learned from the
        draws' gradients (for correlations the whitening leaves), or diagonal. Low rank
        is the default since every weight is sampled (issue 12): it mixes better (min ESS
        bulk 461 against 321 on the built-in Basic Finner campaign, 589 against 267 on a
        4-trial 40 mm finner campaign, 2 x 1000 after 1000), though neither removes the
        divergences the sin^4 drag weight brings: the smaller steps of ``target_accept``
        do (docs/BAYES.md, "Results").
    target_accept : float
        NUTS target acceptance (default :data:`TARGET_ACCEPT`, 0.9; the samplers' own
        default is 0.8); higher means smaller steps and fewer divergences.
    start : {"mode", "fit"}
        Where the chains start and how ``z`` is whitened: at the posterior mode with its
        curvature (:func:`~.laplace.map_whitening`, found from the fit's start; default),
        or at ``init`` (the least-squares fit) with the Gauss-Newton covariance there. When
        no mode is found the chains start at the fit, and the ``warnings`` of
        ``diagnostics.json`` say why; its ``start`` says where they started.
    **model_kwargs
        Passed to :func:`build_model` (``free``, ``fixed``, ``likelihood``, ``hierarchical`` ...).

    Returns
    -------
    xarray.DataTree
    """
    if sampler not in ("nutpie", "pymc"):
        raise ValueError(f"sampler must be 'nutpie' or 'pymc', got {sampler!r}")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {', '.join(START_MODES)}, got {start!r}")
    cm, start_note = start_model(campaign, init, start, model_kwargs)
    n_cores = cores or min(chains, os.cpu_count() or 1)
    if chain_processes is None:
        chain_processes = chains > 1 and n_cores > 1
    if chain_dir is None and out_dir is not None:
        chain_dir = Path(out_dir) / "chains"
    if adaptation not in ("diag", "low_rank"):
        raise ValueError(f"adaptation must be 'diag' or 'low_rank', got {adaptation!r}")
    tags = {"draws": draws, "tune": tune, "seed": seed, "sampler": sampler, "adaptation": adaptation,
            "target_accept": target_accept, "start": start,
            "fingerprint": fingerprint(campaign, cm, model_kwargs)}
    t_start = time.perf_counter()
    kwargs = dict(draws=draws, tune=tune, nuts_sampler=sampler, progressbar=False,
                  compute_convergence_checks=False)
    kwargs["nuts"] = {"target_accept": float(target_accept)} | (
        {"adaptation": adaptation} if sampler == "nutpie" and adaptation != "diag" else {})
    bar = SamplingProgress(chains, draws + tune)
    with ProgressReporter(bar, progress, progress_every_s):
        tree, resumed = _sample_chains(cm.pymc_model, kwargs, chains, seed, n_cores, processes=chain_processes,
                                       chain_dir=None if chain_dir is None else Path(chain_dir), tags=tags,
                                       progress=bar)
    wall = time.perf_counter() - t_start
    groups = {name: tree[name].to_dataset() for name in tree.children}
    post = groups["posterior"] = with_pooling_scales(cm, groups["posterior"], seed)
    groups["log_likelihood"] = xr.Dataset({"loglik": pointwise_loglik(cm, post)})
    groups["observed_data"] = observed_data(cm)
    groups["prior"] = prior_group(cm, prior_draws, seed)
    groups["log_prior"] = log_prior_terms(cm, post)
    groups["constant_data"] = constant_data(cm)
    check = None
    if predictive:
        groups["posterior_predictive"] = posterior_predictive(cm, post, draws=predictive, seed=seed)
        check = predictive_check(groups["posterior_predictive"], groups["observed_data"])
    tree = xr.DataTree.from_dict(groups)
    prov = dict(provenance or {})
    tree.attrs.update(campaign=str(campaign.name), sampler=sampler, start=cm.start_source, likelihood=cm.likelihood,
                      wall_time_s=wall, seed=seed, provenance=json.dumps(prov, default=str))
    hier_vars = tuple(f"{k}_{n}" for n in cm.hierarchy for k in ("tau", "dev"))
    diag = diagnostics(tree, wall, list(cm.free), var_names=("aero", "x0", "sigma_radar", "sigma_magnetometer")
                       + hier_vars)
    diag["envelope_pressure"] = envelope_pressures(cm, post)
    diag["sampler_geometry"] = sampler_geometry(cm, post)
    diag["converged"], diag["problems"], diag["warnings"] = convergence(diag, chains)
    diag["resumed_chains"] = resumed
    diag["start"] = cm.start_source
    if start_note:
        diag["warnings"] = list(diag.get("warnings") or []) + [start_note]
    diag["settings"] = {k: (v if k != "fingerprint" else str(v)) for k, v in tags.items()} | {"chains": chains}
    if check is not None:
        diag["predictive_coverage_90"] = check["coverage"]
    diag["provenance"] = prov
    est = estimates(cm, tree, diagnostics=diag)
    est["provenance"] = prov
    ident = identifiability(tree, list(cm.free))
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_datatree(out / "posterior.nc", tree)
        write_estimates(out / ESTIMATES_FILE, est)
        write_json(out / "diagnostics.json", diag)
        write_json(out / "posterior_identifiability.json", ident | {"provenance": prov})
    tree.attrs["_estimates"] = json.dumps(est, default=float)
    return tree


def fingerprint(campaign: Campaign, campaign_model: CampaignModel, model_kwargs: Mapping[str, Any]) -> str:
    """Short hash of what a chain depends on besides the sampler settings (data and model).

    The data, the start and whitening, and the model's content: the priors as built (so
    an edited prior file does not reuse chains of the old one), the hierarchy, the
    envelopes, the noise, and :data:`.model.MODEL_REVISION` for changes of the formulas.
    """
    import hashlib

    from .model import MODEL_REVISION  # read when called: a raised revision must show at once

    cm = campaign_model
    h = hashlib.sha256()
    h.update(repr((MODEL_REVISION, campaign.name, cm.parameter_names, cm.free, cm.trial_ids, cm.likelihood,
                   cm.fixed, sorted(cm.tau_scale.items()), sorted((k, repr(v)) for k, v in model_kwargs.items()))
                  ).encode())
    arrays = [cm.center_aero, cm.center_x0, cm.scale_aero, cm.scale_x0, cm.aero_prior.mean,
              cm.aero_prior.cov, cm.nominal_sigma]
    arrays += [a for p in cm.x0_priors for a in (p.mean, p.sd)]
    arrays += list(cm.hierarchy_basis.values())
    arrays += [a for e in cm.envelopes for a in (e.design, e.lower, e.upper)]
    for td in cm.trials:
        arrays += [td.radar, td.magnetometer]
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:16]
