"""Jobs that chain an analysis with its report: the back ends of the command line.

This layer sits after the analyses (identifiability, fit, bayes) and the report, so that
none of those imports another or the figures: each job here runs an analysis and hands
its result to the matching figures.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .campaign import Campaign, load_campaign
from .identifiability.analysis import IdentifiabilityResult, analyse, write_identifiability_json
from .predict import cli_states, load_coefficients
from .problem.transfer import cg_transfer, cg_transfer_notes


def write_identifiability(result: IdentifiabilityResult, out_dir: str | os.PathLike, *, dpi: float = 100.0,
                          command: str | None = None) -> list[Path]:
    """Write ``identifiability.json``, ``collinearity.png`` and ``sensitivity_measures.png``.

    Every file is written atomically. Returns the paths, JSON first. ``command`` is
    recorded in the JSON's ``provenance`` (default ``sys.argv``).
    """
    from .report.identifiability import write_identifiability_figures

    path = write_identifiability_json(result, out_dir, command=command)
    return [path] + write_identifiability_figures(result.to_dict(), Path(out_dir), gammas=result.collinearity.gammas, dpi=dpi)


def run_identifiability(
    campaign: Campaign | str | os.PathLike, out_dir: str | os.PathLike, *, parameters: Sequence[str] | str | None = None,
    outputs: Sequence[str] | str = ("radar", "magnetometer"), trials: Sequence[str] | str | None = None,
    coefficients: str | os.PathLike | None = None, states: str = "truth", command: str | None = None, **options: Any,
) -> IdentifiabilityResult:
    """Back end of ``bayesaero identifiability``: load, analyse, write ``out_dir``.

    Parameters
    ----------
    campaign : Campaign or path
        A campaign folder is loaded (and validated) with :func:`~bayesaero.campaign.load_campaign`.
    out_dir : path
        Receives ``identifiability.json`` and the figures.
    parameters, outputs, trials : comma-separated str or sequences
        As in :func:`~bayesaero.identifiability.analyse`.
    coefficients : path, optional
        Weights from a coefficient file (DATA_FORMAT.md layout); default the campaign truth
        or the vehicle's nominal tables.
    states : str
        ``"truth"`` or a results file with the initial states (as ``bayesaero predict``).
    command : str, optional
        Recorded in the ``provenance`` of ``identifiability.json`` (default ``sys.argv``).
    **options
        Any other option of :func:`~bayesaero.identifiability.analyse`.
    """
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    values = load_coefficients(coefficients, campaign) if coefficients is not None else None
    x0 = cli_states(states, campaign) if states != "truth" else None
    result = analyse(campaign, parameters=parameters, outputs=outputs, trials=trials, values=values, x0=x0, **options)
    write_identifiability(result, out_dir, command=command)
    return result


def run_fit(campaign_path_or_campaign: str | os.PathLike | Campaign, strategy: str, out_dir: str | os.PathLike,
            parameters: str | Sequence[str] | None = None, *, solver=None, options: Mapping[str, Any] | None = None,
            plots: bool = True, command: str | None = None, clean: bool = True, correct_clock: bool = False) -> dict:
    """Back end of ``bayesaero fit``: diagnose, clean, fit, write ``estimates.json``, predictions and figures.

    See :func:`bayesaero.fit.fit_campaign` for the parameters; ``plots`` adds the
    residual figures per trial (``residuals/``) and the coefficient and correlation
    figures. Returns the ``estimates.json`` document.

    Data faults (docs/FAULTS.md) are acted on first
    (:func:`bayesaero.campaign.faults.prepare_campaign`): a trial with too few samples is
    refused (:class:`~bayesaero.errors.InputError` naming trial, file and rule); with
    ``clean`` (default) spike and clipped samples are blanked and the cleaned campaign is
    fitted (its predictions and figures too). After the fit the radar clock offset of
    every trial relative to its magnetometer is estimated
    (:func:`~bayesaero.fit.clock.fitted_clock_offsets`); with ``correct_clock`` the
    radar stamps of flagged trials are shifted by the estimate and the campaign is fitted
    again. ``estimates.json`` gets the report under ``"data"`` and one line per finding
    and flagged offset in ``"notes"``.
    """
    from .campaign.faults import prepare_campaign, shift_radar_clock
    from .fit.clock import fitted_clock_offsets
    from .errors import InputError, Problem
    from .fit import fit_campaign
    from .fit.derived import figure_data
    from .fit.results import STRATEGIES
    from .problem.estimates import ESTIMATES_FILE, write_estimates

    if strategy not in STRATEGIES:  # before loading, so that the option is what is named
        raise InputError(Problem("--strategy", f"must be one of {', '.join(STRATEGIES)}, got {strategy!r}", key="strategy"))
    campaign = (campaign_path_or_campaign if isinstance(campaign_path_or_campaign, Campaign)
                else load_campaign(campaign_path_or_campaign))
    prepared, report = prepare_campaign(campaign, clean=clean)

    def fit_once(c: Campaign):
        return fit_campaign(c, strategy, out_dir, parameters, solver=solver, options=options, command=command)

    fit, doc, solutions = fit_once(prepared)
    report = report.with_clock_offsets(fitted_clock_offsets(fit, report.thresholds, seed=report.trigger_flagged))
    if correct_clock and report.clock_flagged:
        shift = {t: report.clock_offsets[t]["radar_offset_s"] for t in report.clock_flagged}
        prepared = shift_radar_clock(prepared, shift)
        fit, doc, solutions = fit_once(prepared)
        report = report.with_clock_correction(shift, fitted_clock_offsets(fit, report.thresholds, seed=tuple(shift)))
    doc["data"] = report.as_dict()
    transfer = cg_transfer(prepared)
    doc["cg_transfer"] = transfer
    doc["notes"] = list(doc.get("notes") or []) + report.notes() + cg_transfer_notes(transfer)
    write_estimates(Path(out_dir) / ESTIMATES_FILE, doc)
    if plots:
        from .report.fit import write_fit_figures
        from .report.flight import write_flight_report

        title = f"{prepared.name}: {strategy} fit"
        out = Path(out_dir)
        write_flight_report(prepared, solutions, out / "residuals", title=title)
        write_fit_figures(out, figure_data(fit, title))
    return doc


# ------------------------------------------------------------------ resumable result folders
#: Manifest of a resumable job's result folder: job, settings, provenance, status.
RUN_FILE = "run.json"


def _canonical(settings: Mapping[str, Any]) -> dict[str, Any]:
    """Settings as JSON values (paths absolute), so two runs compare equal when they mean the same."""
    import json

    def conv(v):
        if isinstance(v, os.PathLike):
            return str(Path(v).resolve())
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return json.loads(json.dumps({k: conv(v) for k, v in settings.items()}, default=str))


def open_run(out_dir: str | os.PathLike, job: str, settings: Mapping[str, Any], *, force: bool = False,
             command: str | None = None, seed: int | None = None) -> str:
    """Prepare the result folder of a resumable job (fit, sample, sensitivity).

    ``out_dir`` absent or empty: a new run. A folder holding this job's ``run.json`` with
    the same settings: the run is resumed (finished results are kept and not recomputed),
    or is already complete. Anything else is refused unless ``force`` (then emptied), so
    results are never overwritten by accident.

    Returns
    -------
    {"new", "resume", "complete"}

    Raises
    ------
    InputError
        Naming ``--out`` and the rule (and the settings that differ).
    """
    import json
    import shutil

    from .errors import InputError, Problem
    from .provenance import provenance
    from .tomlfile import write_atomic

    out = Path(out_dir)
    want = _canonical(settings)
    manifest = out / RUN_FILE
    state = "new"
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        old = None
        if manifest.is_file():
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError):
                old = None
        same = isinstance(old, dict) and old.get("job") == job and old.get("settings") == want
        if same and not force:
            state = "complete" if old.get("status") == "complete" else "resume"
        elif force:
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        elif isinstance(old, dict) and old.get("job") == job:
            diff = sorted(k for k in set(want) | set(old.get("settings", {}))
                          if want.get(k) != old.get("settings", {}).get(k))
            raise InputError(Problem(str(out), f"--out holds a {job} run with other settings ({', '.join(diff)}): "
                                                "re-run with the same options to resume, choose another folder or "
                                                "pass --force", key="--out"))
        else:
            raise InputError(Problem(str(out), "--out exists and is not empty: choose another folder or pass --force",
                                     key="--out"))
    out.mkdir(parents=True, exist_ok=True)
    if state != "complete":
        doc = {"job": job, "settings": want, "status": "running", "provenance": provenance(command, seed)}
        write_atomic(manifest, lambda p: p.write_text(json.dumps(doc, indent=2, default=str)))
    return state


def close_run(out_dir: str | os.PathLike) -> None:
    """Mark a result folder's run complete (its results are all written)."""
    import json

    from .tomlfile import write_atomic

    manifest = Path(out_dir) / RUN_FILE
    doc = json.loads(manifest.read_text())
    doc["status"] = "complete"
    write_atomic(manifest, lambda p: p.write_text(json.dumps(doc, indent=2, default=str)))


# ------------------------------------------------------------------ sampling job
def _figure_failed(diag: dict, name: str, exc: BaseException) -> None:
    """Note a figure that could not be drawn (the results are written already; the run goes on)."""
    diag.setdefault("warnings", []).append(f"figure {name} not drawn: {type(exc).__name__}: {exc}")
    print(f"warning: figure {name} not drawn: {type(exc).__name__}: {exc}", file=sys.stderr)


def _figure_data(diag: dict, name: str, compute):
    """``compute()``, or None (noted in ``diag``) when it fails: a figure never ends a finished run."""
    try:
        return compute()
    except Exception as exc:  # noqa: BLE001 - any failure of a figure is reported, none is fatal
        _figure_failed(diag, name, exc)
        return None


def run_sample(campaign: Campaign | str | os.PathLike, out_dir: str | os.PathLike, *, draws: int = 1000,
               tune: int = 1000, chains: int = 2, seed: int = 0, sampler: str = "nutpie",
               init: str | os.PathLike | None = None, predictive: int = 0, cores: int | None = None,
               command: str | None = None, plots: bool = True, clean: bool = True,
               progress: Callable[[str], None] | None = None, progress_every_s: float = 15.0,
               **model_kwargs: Any) -> dict:
    """Back end of ``bayesaero sample``: least-squares start, posterior, files and figures.

    0. The data faults are handled as by the fit (:func:`run_fit`; ``clean``): the report
       goes into ``estimates.json`` under ``"data"`` and ``"notes"``.

    1. Without ``init`` the multiple fit of the same free weights runs first
       (``out_dir/fit/estimates.json``, kept for a re-run); its estimates start the chains
       and its Cramer-Rao sds scale them.
       A fit that did not converge is not used: the sampler then starts from the nominal
       weights (said in ``estimates.json`` under ``start``).
    2. Sampling (:func:`bayesaero.bayes.sample.sample`): finished chains are checkpointed
       in ``out_dir/chains`` and reused by a re-run with the same settings; ``progress``
       receives a line (draws per chain, divergences, time left) every
       ``progress_every_s`` seconds.
    3. ``posterior.nc``, ``estimates.json``, ``diagnostics.json``,
       ``posterior_identifiability.json`` and, with ``plots``, the figures in
       ``out_dir/figures`` (correlation, contraction, Cmq bands, predictive bands) and
       ``out_dir/report.html``, the page to hand on (:func:`bayesaero.report.html.posterior_index`).

    Returns the diagnostics (with ``converged`` and ``problems``).
    """
    import json

    from .bayes.predictive import predictive_check
    from .bayes.sample import sample
    from .provenance import provenance

    from .bayes.sample import write_json
    from .campaign.faults import prepare_campaign

    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    out = Path(out_dir)
    prov = provenance(command, seed, campaign=str(campaign.path) if getattr(campaign, "path", None) else campaign.name)
    # The same data as the fit: refused trials, spikes and clipped samples blanked (docs/FAULTS.md).
    campaign, report = prepare_campaign(campaign, clean=clean)
    start_note = None
    if init is None:
        init, start = _start_fit(campaign, out, model_kwargs.get("free"), command)
        start_note = start.note
    tree = sample(campaign, out, draws=draws, tune=tune, chains=chains, seed=seed, sampler=sampler, init=init,
                  cores=cores, predictive=predictive, provenance=prov, progress=progress,
                  progress_every_s=progress_every_s, **model_kwargs)
    diag = json.loads((out / "diagnostics.json").read_text())
    est = json.loads((out / "estimates.json").read_text())
    est["data"] = report.as_dict()
    transfer = cg_transfer(campaign)
    est["cg_transfer"] = transfer
    est["notes"] = (list(est.get("notes") or []) + report.notes() + cg_transfer_notes(transfer)
                    + ([start_note] if start_note else []))
    write_json(out / "estimates.json", est)
    if start_note:
        diag.setdefault("warnings", []).append(start_note)
        write_json(out / "diagnostics.json", diag)
    if plots:
        from .bayes.priors import FlightEnvelope, envelopes
        from .bayes.summary import coefficient_bands
        from .report.posterior import write_posterior_figures

        # Computed by sample() already (the subset condition numbers are the costly part).
        ident = json.loads((out / "posterior_identifiability.json").read_text())
        envs = {e.coefficient: e for e in envelopes(campaign.vehicle, FlightEnvelope.of_campaign(campaign))}
        check = None
        if "posterior_predictive" in tree.children:
            check = predictive_check(tree["posterior_predictive"].to_dataset(), tree["observed_data"].to_dataset())
        aero = campaign.vehicle.aero
        bands = None
        if "Cmq" in aero.tables:
            bands = _figure_data(diag, "Cmq band", lambda: coefficient_bands(
                tree, aero, envelope=envs.get("Cmq"), truth=getattr(campaign, "truth", None)))
        figs = write_posterior_figures(ident, out / "figures", cmq_bands=bands, predictive=check,
                                       on_error=lambda name, exc: _figure_failed(diag, name, exc))
        write_json(out / "diagnostics.json", diag)
        from .report.html import posterior_index
        from .tomlfile import write_text_atomic

        write_text_atomic(out / "report.html", posterior_index(
            f"Posterior of campaign {campaign.name}", est, diag, ident, [f.relative_to(out).as_posix() for f in figs]))
    return diag


# ------------------------------------------------------------------ prior-sensitivity job
def _start_fit(campaign: Campaign, out: Path, free, command: str | None, folder: str = "fit"):
    """The multiple fit that starts and scales a posterior, run once into ``out/folder`` (kept).

    Returns its ``estimates.json`` (None when it cannot start the posterior) and the
    :class:`~bayesaero.fit.results.PosteriorStart`, which says why.
    """
    import json

    from .fit.results import posterior_start

    path = out / folder / "estimates.json"
    if path.is_file():
        start = posterior_start(lambda: json.loads(path.read_text()))
    else:
        start = posterior_start(lambda: run_fit(
            campaign, "multiple", out / folder, list(free) if free is not None and free != "all" else None,
            plots=False, command=command))
    return (path if start.estimates is not None else None), start


def run_design_job(campaign: Campaign | str | os.PathLike, candidates: str | os.PathLike, out_dir: str | os.PathLike,
                   **kwargs: Any) -> dict:
    """:func:`bayesaero.design.run_design`, then its page and figure (``report.html``, ``coverage.png``).

    ``kwargs`` go to ``run_design``. The design document is written before the figures,
    so a failing figure never loses the scores.
    """
    from .design import run_design
    from .report.design import write_design_report

    doc = run_design(campaign, candidates, out_dir, **kwargs)
    write_design_report(doc, Path(out_dir))
    return doc


def run_calibrate_job(plan: Any, out_dir: str | os.PathLike, *, replicates: int, seed: int = 0,
                      command: str | None = None, plots: bool = True, **kwargs: Any) -> dict:
    """Back end of ``bayesaero calibrate``: :func:`bayesaero.calibrate.run_calibration`, then its page.

    ``calibration.json`` and the replicate files are written before the figures
    (``ecdf_*.png``, ``ranks_*.png``) and ``report.html``, so a failing figure never loses
    a result; ``kwargs`` go to ``run_calibration``.
    """
    from .calibrate import run_calibration
    from .provenance import provenance

    doc = run_calibration(plan, out_dir, replicates=replicates, seed=seed,
                          provenance=provenance(command, seed), **kwargs)
    if plots:
        from .report.calibration import write_calibration_report

        try:
            write_calibration_report(doc, Path(out_dir))
        except Exception as exc:  # noqa: BLE001 - the results are written; a figure never ends the run
            print(f"warning: calibration figures not drawn: {type(exc).__name__}: {exc}", file=sys.stderr)
    return doc

def _free_set_folder(free) -> str:
    """Folder of the start fit of a free set: ``fit`` for the default set, ``fit-<hash>`` for another."""
    import hashlib

    if free is None:
        return "fit"
    return "fit-" + hashlib.sha256(repr(free if free == "all" else sorted(free)).encode()).hexdigest()[:10]


def _start_document(campaign: Campaign, out: Path, free, command: str | None, folder: str):
    """:func:`_start_fit`'s ``estimates.json`` as a document (workers need no shared files), or None,
    and its :class:`~bayesaero.fit.results.PosteriorStart`."""
    import json

    path, start = _start_fit(campaign, out, free, command, folder)
    return (None if path is None else json.loads(path.read_text())), start


def _stored_values(out_dir: Path, tasks) -> dict[str, Any]:
    """The tasks finished in ``out_dir`` by an earlier (or interrupted) :func:`run_many`."""
    from .parallel import DONE, stored_results

    return {k: r for k, r in stored_results(out_dir, tasks).items() if r.status == DONE}


def _run_record(run, t_start: float) -> dict:
    """The ``run`` entry of a study document: :meth:`~bayesaero.parallel.RunSummary.summary`, with the
    study's wall time since ``t_start`` (start fits included) and ``reused`` (finished before)."""
    import time

    return run.summary() | {"wall_s": time.perf_counter() - t_start, "reused": run.n_reused}


def run_sensitivity(campaign: Campaign | str | os.PathLike, sweep: str | os.PathLike, out_dir: str | os.PathLike, *,
                    cores: int | None = None, command: str | None = None, plots: bool = True,
                    progress=None, scheduler: str = "local", workers: int | None = None) -> dict:
    """Back end of ``bayesaero sensitivity --sweep``: every variant of a sweep file, then the comparison.

    Each variant (:mod:`bayesaero.bayes.sweep`) is estimated by the sweep's method
    (Laplace or NUTS) from the least-squares fit of its free weights (``out_dir/fit`` for the
    default set, ``out_dir/fit-<hash>`` for another). The start fits run first, once per
    free set, in this process; then the variants are the tasks of
    :func:`bayesaero.parallel.run_many` (``scheduler``, ``workers``: a Dask LocalCluster by
    default, ``"none"`` serially, or a running scheduler's address), one task per variant
    (:func:`bayesaero.bayes.sweep.variant_task`). A finished variant's result is written at
    once to ``out_dir/variants/<name>.json``, and its ``estimates.json`` and ``variant.json``
    to ``out_dir/variants/<name>/`` (a NUTS variant also its sampling output, written by
    the worker), so an interrupted study keeps the finished variants and a re-run
    computes only the others (a NUTS variant also reuses its finished chains). A variant
    that fails is reported with its reason (``failed`` in ``sensitivity.json``) and left
    out of the comparison; a failed baseline stops the study. Then ``sensitivity.json``
    (shifts in baseline sds, sd ratios, the prior-sensitive weights) and
    ``prior_sensitivity.png``.

    ``cores``: chains sampled at once by a NUTS variant run serially (``scheduler="none"``);
    in a Dask worker every variant samples its chains one after the other.
    """
    import time

    from .bayes.sample import write_json
    from .bayes.sweep import compare, load_sweep, model_options, variant_task
    from .errors import BayesaeroError
    from .parallel import Task, check_scheduler, fingerprint, run_many
    from .problem.estimates import parameter_estimates, parameter_sds
    from .provenance import provenance

    from .campaign.faults import prepare_campaign

    check_scheduler(scheduler)
    sw = load_sweep(sweep)
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    campaign, _ = prepare_campaign(campaign)  # the same data as fit and sample
    out = Path(out_dir)
    prov = provenance(command, sw.seed, sweep=str(Path(sweep).resolve()))
    say = progress or (lambda line: None)
    t_start = time.perf_counter()
    # The start fits first, once per free set, here: every variant of a set starts from it.
    starts: dict[str, dict | None] = {}
    tasks = []
    for v, spec in zip(sw.variants, sw.settings()["variants"]):
        opts = model_options(v, campaign)
        folder = _free_set_folder(opts.get("free"))
        if folder not in starts:
            starts[folder] = _start_document(campaign, out, opts.get("free"), command, folder)[0]
        init = starts[folder]
        args = {"campaign": campaign, "options": opts, "init": init, "method": sw.method, "draws": sw.draws,
                "tune": sw.tune, "chains": sw.chains, "seed": sw.seed, "cores": cores,
                "out_dir": str(out / "variants" / v.name), "provenance": prov}
        start = None if init is None else [parameter_estimates(init), parameter_sds(init)]
        tasks.append(Task(v.name, args, fingerprint(spec, sw.method, sw.draws, sw.tune, sw.chains, sw.seed, start,
                                                    campaign.name, sorted(campaign.trials))))
    task_dir = out / "variants"
    for key in _stored_values(task_dir, tasks):
        say(f"{key}: finished before (kept)")

    def keep_finished() -> None:
        """Each finished variant's estimates.json and variant.json in its folder (also after Ctrl-C)."""
        for key, r in _stored_values(task_dir, tasks).items():
            marker = task_dir / key / "variant.json"
            if not marker.is_file():
                write_json(task_dir / key / "estimates.json", r.value)
                write_json(marker, {"name": key, "method": sw.method, "status": "complete",
                                    "wall_time_s": r.wall_s, "worker": r.worker})

    try:
        run = run_many(tasks, variant_task, scheduler=scheduler, workers=workers, out_dir=task_dir,
                       progress=progress or False, label="sensitivity")
    finally:
        keep_finished()
    results = run.values()
    failed = {k: r.reason for k, r in run.failed().items()}
    for k, r in run.results.items():
        if r.status == "done" and not r.reused:
            say(f"{k}: done in {r.wall_s:.1f} s ({r.worker})")
    for k, reason in failed.items():
        say(f"{k}: FAILED: {reason}")
    if sw.baseline not in results:
        raise BayesaeroError(f"the baseline variant {sw.baseline!r} failed: {failed.get(sw.baseline)}; "
                             "nothing to compare with")
    timing = {k: r.wall_s for k, r in run.results.items() if r.status == "done"}
    summary = compare(results, sw.baseline) | {
        "method": sw.method, "wall_time_s": timing, "failed": failed,
        "run": _run_record(run, t_start),
        "provenance": prov}
    write_json(out / "sensitivity.json", summary)
    if plots:
        from .report.flight import save_figure_atomic
        from .report.posterior import plot_prior_sensitivity

        save_figure_atomic(plot_prior_sensitivity(summary), out / "prior_sensitivity.png", 120.0)
    return summary


#: Result file of a leave-one-trial-out study.
LOO_FILE = "loo.json"


def run_leave_one_out(campaign: Campaign | str | os.PathLike, out_dir: str | os.PathLike, *, method: str = "laplace",
                      draws: int = 1000, tune: int = 1000, chains: int = 2, seed: int = 0, predictive: int | None = None,
                      condition_fraction: float | None = None, free: Sequence[str] | str | None = None,
                      cores: int | None = None, scheduler: str = "local", workers: int | None = None,
                      command: str | None = None, plots: bool = True, progress=None) -> dict:
    """Back end of ``bayesaero sensitivity --leave-one-out``: every trial predicted from the others.

    1. The data faults are handled as by the fit; the campaign needs two trials or more.
    2. The multiple fit of the whole campaign (``out_dir/fit``, kept) runs once, here: it
       starts every fold (the start places and scales the sampler; the fold's posterior
       does not depend on it) and the held-out trial's x0 iteration.
    3. Tasks of :func:`bayesaero.parallel.run_many`, one per trial (its fold: the posterior
       of the other trials, by ``method``, then the trial predicted and scored,
       :func:`bayesaero.bayes.loo.fold_task`) and one for the posterior of all trials (what
       each trial moves: ``influence``); results in ``out_dir/folds/`` (resumable).
    4. ``loo.json``: per trial and channel the held-out log predictive density and the
       90 % predictive coverage, the rule's verdict (:func:`bayesaero.bayes.loo.name_disagreeing`:
       ``disagreeing``, ``worst``), the shift of every weight when the trial is left out, in
       sds of the all-trial posterior; and ``loo.png``.

    Parameters
    ----------
    method : {"laplace", "nuts"}
    draws, tune, chains : int
        Laplace draws, or NUTS draws and tuning steps per chain and chains.
    predictive : int, optional
        Posterior draws that predict each held-out trial (default
        :data:`bayesaero.bayes.loo.PREDICTIVE_DRAWS`).
    condition_fraction : float, optional
        Share of each held-out trial's free flight that conditions its x0 (default
        :data:`bayesaero.bayes.loo.CONDITION_FRACTION`).
    free : weights or "all", optional
        Sampled weights (default the vehicle's default set).
    scheduler, workers
        :func:`bayesaero.parallel.run_many`.
    """
    import json
    import time

    from .bayes import loo
    from .bayes.sample import write_json
    from .bayes.sweep import compare
    from .errors import BayesaeroError, InputError, Problem
    from .parallel import Task, check_scheduler, fingerprint, run_many
    from .problem.estimates import parameter_estimates, parameter_sds
    from .provenance import provenance

    from .campaign.faults import prepare_campaign

    check_scheduler(scheduler)
    if method not in ("laplace", "nuts"):
        raise InputError(Problem("--method", f"must be laplace or nuts, got {method!r}"))
    predictive = loo.PREDICTIVE_DRAWS if predictive is None else int(predictive)
    fraction = loo.CONDITION_FRACTION if condition_fraction is None else float(condition_fraction)
    if not 0.0 < fraction <= 1.0:
        raise InputError(Problem("--condition-fraction", f"must be in (0, 1], got {fraction!r}"))
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    campaign, _ = prepare_campaign(campaign)
    if len(campaign.trials) < 2:
        raise InputError(Problem(str(campaign.path or campaign.name), "leave-one-trial-out needs at least two trials, "
                                                                     f"the campaign has {len(campaign.trials)}"))
    free = list(free) if free is not None and free != "all" else free
    options = {} if free is None else {"free": free if free == "all" else tuple(free)}
    out = Path(out_dir)
    prov = provenance(command, seed)
    say = progress or (lambda line: None)
    t_start = time.perf_counter()
    init, start_fit = _start_document(campaign, out, free, command, "fit")
    common = {"campaign": campaign, "options": options, "init": init, "method": method, "draws": draws,
              "tune": tune, "chains": chains, "seed": seed, "predictive": predictive,
              "condition_fraction": fraction, "cores": cores}
    start = None if init is None else [parameter_estimates(init), parameter_sds(init)]
    settings = [method, draws, tune, chains, seed, predictive, fraction, options, start, campaign.name,
                sorted(campaign.trials)]
    keys = {None: "all"} | {t: f"without-{t}" for t in campaign.trials}
    tasks = [Task(key, common | {"held_out": t}, fingerprint(*settings, t)) for t, key in keys.items()]
    run = run_many(tasks, loo.fold_task, scheduler=scheduler, workers=workers, out_dir=out / "folds",
                   progress=progress or False, label="leave-one-out")
    failed = {k: r.reason for k, r in run.failed().items()}
    for k, reason in failed.items():
        say(f"{k}: FAILED: {reason}")
    values = run.values()
    scores = {t: values[keys[t]]["prediction"] for t in campaign.trials if keys[t] in values}
    if not scores:
        raise BayesaeroError(f"every leave-one-out fold failed: {failed}")
    verdict = loo.name_disagreeing(scores)
    influence = {}
    if "all" in values:
        ests = {"all": values["all"]["estimates"]} | {t: values[keys[t]]["estimates"] for t in scores}
        cmp = compare(ests, "all")
        influence = {t: cmp["shift_sd"][t] for t in scores}
    doc = {
        "schema": "bayesaero-loo/1", "campaign": campaign.name, "trials": list(campaign.trials), "method": method,
        "draws": draws, "predictive_draws": predictive, "condition_fraction": fraction,
        "start": "multiple fit of all trials (fit/estimates.json)" if start_fit.reason is None else start_fit.origin,
        **verdict,
        "scores": scores,
        "influence": influence,
        "fold_estimates": {k: v["estimates"] for k, v in values.items()},
        "failed": failed,
        # A NUTS fold whose chains did not converge scores a posterior it does not have.
        "warnings": [f"fold {k}: the posterior did not converge (R-hat, ESS or divergences)"
                     for k, v in values.items() if v["estimates"].get("converged") is False],
        "wall_time_s": {k: r.wall_s for k, r in run.results.items() if r.status == "done"},
        "run": _run_record(run, t_start),
        "provenance": prov,
    }
    doc = json.loads(json.dumps(doc, default=float))
    write_json(out / LOO_FILE, doc)
    if plots:
        from .report.flight import save_figure_atomic
        from .report.posterior import plot_leave_one_out

        save_figure_atomic(plot_leave_one_out(doc), out / "loo.png", 120.0)
    return doc
