"""The ``bayesaero`` command: thin — parse, call the public API, print.

Every command validates its input the way ``bayesaero check`` does; bad input exits with
status 2 and a list of problems (file:line: key: rule), never a traceback. A flight that
cannot be integrated exits with status 3 and says which trial, when and why.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path
from typing import Sequence

from .errors import BayesaeroError, InputError, IntegrationError, Problem

EXIT_INPUT = 2
EXIT_NUMERICAL = 3


def _out_dir(path: str, force: bool, what: str = "--out") -> Path:
    """An output folder that is empty, or emptied with --force (never silently overwritten)."""
    out = Path(path)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        if not force:
            raise InputError(Problem(str(out), f"{what} exists and is not empty: choose another folder or pass --force"))
        if out.is_dir():
            shutil.rmtree(out)
        else:
            out.unlink()
    return out


def _command(args: argparse.Namespace) -> str:
    """The command line of this run (``bayesaero ARGS``), recorded in the provenance of its results."""
    from .provenance import command_line

    return command_line(getattr(args, "argv", sys.argv[1:]), program="bayesaero")


def _load(path: str):
    from .campaign import load_campaign

    return load_campaign(path)


def cmd_check(args: argparse.Namespace) -> int:
    from .campaign import validate_campaign

    problems = validate_campaign(args.campaign)
    if problems:
        for p in problems:
            print(p, file=sys.stderr)
        print(f"{args.campaign}: INVALID ({len(problems)} problem{'s' if len(problems) != 1 else ''})", file=sys.stderr)
        return EXIT_INPUT
    c = _load(args.campaign)
    from .campaign.faults import diagnose

    findings = diagnose(c)
    shown = [f for f in findings if args.verbose or f.severity != "info"]
    for f in shown:
        print(f, file=sys.stderr)
    errors = [f for f in findings if f.severity == "error"]
    if errors:
        print(f"{args.campaign}: INVALID ({len(errors)} trial{'s' if len(errors) != 1 else ''} cannot be fitted)", file=sys.stderr)
        return EXIT_INPUT
    from .problem.transfer import cg_transfer, cg_transfer_notes

    for line in cg_transfer_notes(cg_transfer(c)):
        print(f"note: [c.g. transfer] {line}", file=sys.stderr)
    n_r = sum(int((t.radar.time_s >= t.launch.free_flight_from_s).sum()) for t in c.trials.values())
    n_m = sum(int((t.magnetometer.time_s >= t.launch.free_flight_from_s).sum()) for t in c.trials.values())
    n_warn = sum(f.severity == "warning" for f in findings)
    print(f"{args.campaign}: OK — vehicle {c.vehicle.name}, {len(c.trials)} trials ({', '.join(c.trials)}), "
          f"{n_r} radar and {n_m} magnetometer samples in free flight"
          + (f"; {n_warn} data warning{'s' if n_warn != 1 else ''} (see above)" if n_warn else ""))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import builtin_plan_path, simulate_to

    if (args.plan is None) == (args.builtin is None):
        raise InputError(Problem("command line", "give either a PLAN.toml or --builtin NAME"))
    plan = builtin_plan_path(args.builtin) if args.builtin else args.plan
    out = _out_dir(args.out, args.force)
    campaign = simulate_to(plan, out, seed=args.seed, overwrite=True, command=_command(args))
    print(f"wrote {out}: {len(campaign.trials)} trials of {campaign.vehicle.name} (seed {args.seed})")
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    from .campaign import write_campaign
    from .predict import cli_states, load_coefficients, predict, predicted_campaign

    campaign = _load(args.campaign)
    coefficients = load_coefficients(args.coefficients, campaign)
    states = cli_states(args.states, campaign)
    out = _out_dir(args.out, args.force)
    solution = predict(campaign, coefficients, states)
    write_campaign(predicted_campaign(campaign, solution), out, overwrite=True)
    from .provenance import write_provenance

    write_provenance(out, command=_command(args), seed=None, campaign=str(Path(args.campaign).resolve()),
                     coefficients=str(args.coefficients), states=str(args.states))
    print(f"wrote predictions of {len(solution.trials)} trials to {out}")
    return 0


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [n.strip() for n in text.split(",") if n.strip()]


def cmd_identifiability(args: argparse.Namespace) -> int:
    from .pipeline import run_identifiability

    out = _out_dir(args.out, args.force)
    result = run_identifiability(
        args.campaign, out, parameters=_names(args.parameters), outputs=_names(args.outputs) or ("radar", "magnetometer"),
        trials=_names(args.trials), coefficients=args.coefficients, states=args.states, stage=args.stage,
        prior_known=_names(args.prior_known) or (), definition=args.definition, normalization=args.normalization,
        gamma_max=args.gamma_max, command=_command(args),
    )
    print(f"identifiable subset: {', '.join(result.identifiable_subset) or '(none)'}")
    print(f"insensitive (fail C1): {', '.join(result.insensitive) or '(none)'}")
    print(f"wrote {out / 'identifiability.json'}")
    return 0


def _resumable(args: argparse.Namespace, job: str, settings: dict, seed: int | None, result: str, reused: str,
               run) -> dict:
    """Run a resumable job in ``args.out`` (:func:`bayesaero.pipeline.open_run`): a complete
    run is read back from ``result``, an interrupted one with the same settings resumed;
    returns the job's document (``run()``'s return value, or ``result`` read back)."""
    from .pipeline import close_run, open_run

    out = Path(args.out)
    state = open_run(out, job, settings, force=args.force, command=_command(args), seed=seed)
    if state == "complete":
        print(f"{out}: this {job} run is complete (nothing to do; --force to run it again)")
        return json.loads((out / result).read_text())
    if state == "resume":
        print(f"{out}: resuming ({reused} reused)", file=sys.stderr)
    doc = run()
    close_run(out)
    return doc


def cmd_fit(args: argparse.Namespace) -> int:
    from .pipeline import run_fit

    clean, correct = getattr(args, "clean", True), getattr(args, "correct_clock", False)
    campaign = _load(args.campaign)  # bad input is refused before --out is touched
    settings = {"campaign": Path(args.campaign), "strategy": args.strategy, "parameters": args.parameters,
                "clean": clean, "correct_clock": correct}
    out = Path(args.out)
    command = _command(args)
    # A fit takes seconds: an interrupted one is simply run again (its files are replaced atomically).
    doc = _resumable(args, "fit", settings, None, "estimates.json", "nothing (the fit runs again)",
                     lambda: run_fit(campaign, args.strategy, out, parameters=args.parameters, command=command,
                                     clean=clean, correct_clock=correct))
    if doc.get("data", {}).get("summary"):
        print(doc["data"]["summary"])
    state = "converged" if doc.get("converged") else "NOT converged"
    print(f"{args.strategy} fit {state}; wrote {out / 'estimates.json'}")
    return 0 if doc.get("converged") else EXIT_NUMERICAL


def _progress_printer(args: argparse.Namespace):
    """A progress line printer to stderr, or None when ``--progress-every 0``."""
    if not getattr(args, "progress_every", 0):
        return None
    return lambda line: print(line, file=sys.stderr, flush=True)


def _given(**kwargs):
    """The keyword arguments that were given (not None): the others keep the callee's default."""
    return {k: v for k, v in kwargs.items() if v is not None}


def cmd_sample(args: argparse.Namespace) -> int:
    from .pipeline import run_sample

    free = "all" if args.parameters == "all" else _names(args.parameters)
    settings = {"campaign": Path(args.campaign), "draws": args.draws, "tune": args.tune, "chains": args.chains,
                "seed": args.seed, "sampler": args.sampler, "init": None if args.init is None else Path(args.init),
                "likelihood": args.likelihood, "parameters": free, "predictive": args.predictive,
                "adaptation": args.adaptation, "target_accept": args.target_accept, "start": args.start}
    command = _command(args)
    campaign = _load(args.campaign)  # bad input is refused before --out is touched
    if isinstance(free, list):
        from .vehicle import check_parameters

        check_parameters(free, campaign.vehicle)
    if args.init is not None:
        from .problem import read_init

        read_init(args.init)
    out = Path(args.out)
    diag = _resumable(args, "sample", settings, args.seed, "diagnostics.json", "finished chains and the start fit",
                      lambda: run_sample(campaign, out, draws=args.draws, tune=args.tune, chains=args.chains,
                                         seed=args.seed, sampler=args.sampler, init=args.init,
                                         likelihood=args.likelihood, free=free, predictive=args.predictive,
                                         cores=args.cores, adaptation=args.adaptation, start=args.start,
                                         command=command, **_given(target_accept=args.target_accept),
                                         progress=_progress_printer(args), progress_every_s=args.progress_every))
    print(json.dumps({k: diag[k] for k in diag if k in ("max_rhat", "min_ess_bulk", "divergences", "wall_time_s",
                                                          "resumed_chains")}))
    print(f"wrote {out / 'posterior.nc'}, {out / 'estimates.json'}, {out / 'diagnostics.json'}")
    if not diag.get("converged", False):
        print("posterior NOT converged: " + "; ".join(diag.get("problems", [])), file=sys.stderr)
        return EXIT_NUMERICAL
    for w in diag.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    return 0


#: Options of ``sensitivity`` that set a leave-one-out study (a sweep file carries its own).
LOO_OPTIONS = ("method", "draws", "tune", "chains", "seed", "predictive", "condition_fraction", "parameters")


def cmd_sensitivity(args: argparse.Namespace) -> int:
    from .parallel import check_scheduler

    check_scheduler(args.scheduler)
    if (args.sweep is None) == (not args.leave_one_out):
        raise InputError(Problem("command line", "give either --sweep FILE (prior sensitivity) or --leave-one-out "
                                                 "(each trial predicted from the others)"))
    if args.leave_one_out:
        return _cmd_leave_one_out(args)
    given = [o for o in LOO_OPTIONS if getattr(args, o) is not None]
    if given:
        raise InputError(Problem("command line", f"--{given[0].replace('_', '-')} belongs to --leave-one-out; a sweep "
                                                 "file states its own method, draws and seed"))
    from .bayes.sweep import load_sweep
    from .pipeline import run_sensitivity

    sweep = load_sweep(args.sweep)  # bad sweep files and campaigns are refused before anything is written
    campaign = _load(args.campaign)
    from .bayes.sweep import model_options

    for v in sweep.variants:
        model_options(v, campaign)
    settings = {"campaign": Path(args.campaign), "sweep": Path(args.sweep), "study": sweep.settings()}
    command = _command(args)
    out = Path(args.out)
    summary = _resumable(args, "sensitivity", settings, sweep.seed, "sensitivity.json", "finished variants",
                         lambda: run_sensitivity(campaign, args.sweep, out, cores=args.cores, command=command,
                                                 progress=lambda line: print(line, file=sys.stderr),
                                                 scheduler=args.scheduler, workers=args.workers))
    for name, reason in (summary.get("failed") or {}).items():
        print(f"variant {name} failed: {reason}", file=sys.stderr)
    print(f"prior-sensitive weights (shift > {summary['limits']['shift_sd']} sd or sd ratio beyond "
          f"{summary['limits']['sd_ratio']}): {', '.join(summary['prior_sensitive']) or '(none)'}")
    print(f"wrote {out / 'sensitivity.json'}")
    return 0


def _cmd_leave_one_out(args: argparse.Namespace) -> int:
    from .pipeline import LOO_FILE, run_leave_one_out

    campaign = _load(args.campaign)  # bad input is refused before --out is touched
    free = "all" if args.parameters == "all" else _names(args.parameters)
    if isinstance(free, list):
        from .vehicle import check_parameters

        check_parameters(free, campaign.vehicle)
    if args.condition_fraction is not None and not 0.0 < args.condition_fraction <= 1.0:
        raise InputError(Problem("--condition-fraction", f"must be in (0, 1], got {args.condition_fraction!r}"))
    opts = {"method": args.method or "laplace", "draws": args.draws or 1000, "tune": 1000 if args.tune is None else args.tune,
            "chains": args.chains or 2, "seed": args.seed or 0, "predictive": args.predictive,
            "condition_fraction": args.condition_fraction, "free": free}
    settings = {"campaign": Path(args.campaign), "leave_one_out": True, **opts}
    command = _command(args)
    out = Path(args.out)
    doc = _resumable(args, "leave-one-out", settings, opts["seed"], LOO_FILE, "finished folds and the start fit",
                     lambda: run_leave_one_out(campaign, out, cores=args.cores, scheduler=args.scheduler,
                                               workers=args.workers, command=command,
                                               progress=lambda line: print(line, file=sys.stderr), **opts))
    for key, reason in (doc.get("failed") or {}).items():
        print(f"fold {key} failed: {reason}", file=sys.stderr)
    for w in doc.get("warnings") or []:
        print(f"warning: {w}", file=sys.stderr)
    for t in doc["trials"]:
        v = (doc.get("per_trial") or {}).get(t)
        if v is None:
            continue
        gap = "n/a" if v["gap"] is None else f"{v['gap']:+.3f}"
        print(f"{t}: surprise {v['surprise_per_sample']:+.3f} nats/sample (minus the others' median: {gap}), "
              f"90 % coverage {v['coverage_90']:.2f}" + ("  <- disagrees" if v["disagrees"] else ""))
    named = doc.get("disagreeing") or []
    print(f"trials that disagree with the rest ({doc['rule']}): {', '.join(named) or '(none)'}")
    print(f"wrote {out / LOO_FILE}")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    from .design import load_candidates
    from .parallel import check_scheduler
    from .pipeline import run_design_job

    campaign = _load(args.campaign)  # bad input is refused before --out is touched
    load_candidates(args.candidates, campaign)
    check_scheduler(args.scheduler)
    settings = {"campaign": Path(args.campaign), "candidates": Path(args.candidates), "fit": args.fit,
                "posterior": args.posterior, "parameters": args.parameters, "targets": args.targets, "n": args.n,
                "criterion": args.criterion, "draws": args.draws, "prior_sd": args.prior_sd}
    command = _command(args)
    doc = _resumable(args, "design", settings, None, "design.json", "scored trials and candidates",
                     lambda: run_design_job(campaign, args.candidates, Path(args.out), fit=args.fit,
                                            posterior=args.posterior, parameters=_names(args.parameters),
                                            targets=args.targets, n=args.n, criterion=args.criterion,
                                            draws=args.draws, prior_sd=args.prior_sd, scheduler=args.scheduler,
                                            workers=args.workers, command=command))
    for s in doc["selection"]:
        extra = ", ".join(f"{t} sd x{v['ratio']:.2f}" for t, v in s["targets"].items())
        print(f"{s['step']}. {s['id']}: +{s['information_gain_nats']:.2f} nats" + (f"; {extra}" if extra else ""))
    for cid, reason in doc["failed"].items():
        print(f"not scored: {cid}: {reason}", file=sys.stderr)
    print(f"least costly existing trial to drop: {doc['existing']['least_cost_drop']}")
    print(f"wrote {Path(args.out) / 'design.json'} and {Path(args.out) / 'report.html'}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from .parallel import check_scheduler
    from .pipeline import close_run, open_run, run_calibrate_job
    from .simulate import builtin_plan_path, load_plan

    if (args.plan is None) == (args.builtin is None):
        raise InputError(Problem("command line", "give either a PLAN.toml or --builtin NAME"))
    plan_path = builtin_plan_path(args.builtin) if args.builtin else args.plan
    plan = load_plan(plan_path)  # bad plans are refused before --out is touched
    check_scheduler(args.scheduler)
    free = _names(args.parameters)
    if free is not None:
        from .vehicle import check_parameters

        check_parameters(free, plan.vehicle)
    # --replicates, --scheduler and --workers are left out: replicate i is the same on any
    # scheduler, and a larger --replicates on the same --out reuses every finished one.
    settings = {"plan": Path(plan_path), "method": args.method, "draws": args.draws, "tune": args.tune,
                "chains": args.chains, "noise_only": args.noise_only, "seed": args.seed, "parameters": free,
                "prior_scale": args.prior_scale, "wrong_noise_scale": args.wrong_noise_scale,
                "wrong_prior_shift": args.wrong_prior_shift}
    if args.importance is not None:  # only when given: runs made before the option resume unchanged
        settings["importance"] = args.importance
    if args.moves:  # the same
        settings["moves"] = args.moves
    out = Path(args.out)
    command = _command(args)
    state = open_run(out, "calibrate", settings, force=args.force, command=command, seed=args.seed)
    if state == "complete":
        try:
            doc = json.loads((out / "calibration.json").read_text())
        except (OSError, ValueError):
            doc = {}
        if doc.get("n_replicates") == args.replicates and not args.retry_failed and not any(
                f.get("kind") == "infrastructure" for f in doc.get("failures", {}).values()):
            print(f"{out}: this calibrate run is complete (nothing to do; --force to run it again)")
            return 0 if doc.get("verdict") == "calibrated" else EXIT_NUMERICAL
        open_run(out, "calibrate", settings, command=command, seed=args.seed)  # marks it running again
    elif state == "resume":
        print(f"{out}: resuming (finished replicates reused)", file=sys.stderr)
    doc = run_calibrate_job(plan, out, replicates=args.replicates, seed=args.seed, command=command,
                            method=args.method, draws=args.draws, tune=args.tune, chains=args.chains,
                            noise_only=args.noise_only, scheduler=args.scheduler, workers=args.workers,
                            free=free, prior_scale=args.prior_scale, noise_scale=args.wrong_noise_scale,
                            prior_shift_sd=args.wrong_prior_shift, retry_failed=args.retry_failed,
                            importance=args.importance, moves=args.moves)
    close_run(out)
    for k, c in doc["pooled"].items():
        if c.get("rate") is not None:
            h = doc.get("pooled_hdi", {}).get(k, {}).get("rate")
            print(f"pooled 90 % coverage of the {k.replace('_', ' ')}: {c['rate']:.3f} "
                  f"(binomial 95 % band [{c['band'][0]:.3f}, {c['band'][1]:.3f}])"
                  + (f"; of the draws' HDIs {h:.3f}" if h is not None else ""))
    for key, f in doc["failures"].items():
        print(f"failed: {key}: {f['reason']}", file=sys.stderr)
    print(f"{doc['n_done']} of {doc['n_replicates']} replicates finished, {doc['n_failed']} failed; verdict: "
          f"{doc['verdict']}" + "".join(f"\n  {r}" for r in doc["reasons"]))
    print(f"wrote {out / 'calibration.json'} and {out / 'report.html'}")
    return 0 if doc["verdict"] == "calibrated" else EXIT_NUMERICAL


def cmd_report(args: argparse.Namespace) -> int:
    from .report.document import write_report

    out = Path(args.out) if args.out else Path("report.html")
    result = write_report(args.dirs, out, pdf=args.pdf)
    for p in result["report"].problems:
        print(f"warning: {p}", file=sys.stderr)
    print(f"wrote {result['html']}" + "".join(f", {result[k]}" for k in ("csv", "pdf") if result[k]))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    out = _out_dir(args.out, args.force)
    for line in run_demo(out, seed=args.seed, command=_command(args), draws=args.draws, tune=args.tune,
                         progress=lambda line: print(line, file=sys.stderr, flush=True)):
        print(line)
    return 0


# ---------------------------------------------------------------------------- option types
# argparse calls these on an option's text; an ArgumentTypeError is reported as
# "bayesaero sample: error: argument --draws: must be a positive integer, got '0'" with
# exit status 2 (never a traceback).
MAX_SEED = 2**32 - 1


def _integer(text: str, low: int, what: str, high: int | None = None) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (--draws, --chains, --cores)."""
    return _integer(text, 1, "a positive integer")


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (--tune, --predictive)."""
    return _integer(text, 0, "an integer >= 0")


def seed_int(text: str) -> int:
    """A random seed, 0 ... 2^32 - 1."""
    return _integer(text, 0, f"an integer from 0 to {MAX_SEED}", MAX_SEED)


def _number(text: str, what: str, ok) -> float:
    """A finite float for which ``ok(value)`` holds (argparse type helper; ``what`` says the rule)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0 (--progress-every, seconds)."""
    return _number(text, "a finite number >= 0", lambda v: v >= 0.0)


def acceptance(text: str) -> float:
    """A NUTS target acceptance: a number strictly between 0 and 1 (--target-accept)."""
    return _number(text, "a number between 0 and 1 (exclusive)", lambda v: 0.0 < v < 1.0)


def gamma_bound(text: str) -> float:
    """A collinearity bound: a finite number >= 1 (gamma_K is never below 1)."""
    return _number(text, "a finite number >= 1 (a collinearity index is at least 1)", lambda v: v >= 1.0)


def name_list(text: str) -> str:
    """A comma-separated list of at least one name, none twice (checked against the campaign later)."""
    names = [n.strip() for n in text.split(",")]
    if not any(names) or not all(names):
        raise argparse.ArgumentTypeError(f"must be a comma-separated list of names without empty items, got {text!r}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"names {', '.join(twice)} given twice in {text!r}")
    return text


def output_list(text: str) -> str:
    """--outputs: names of output groups (radar, magnetometer, hx, hy, hz)."""
    from .identifiability.analysis import OUTPUT_GROUPS

    unknown = [n.strip() for n in name_list(text).split(",") if n.strip() not in OUTPUT_GROUPS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown output {', '.join(map(repr, unknown))}; choose among {', '.join(OUTPUT_GROUPS)}")
    return text


def existing_file(text: str) -> str:
    """A path to an existing file (not a folder)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"file not found: {text!r}")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"must be a file, got the folder {text!r}")
    return text


def states_spec(text: str) -> str:
    """--states: 'truth' or an existing results file."""
    return text if text == "truth" else existing_file(text)


def out_folder(text: str) -> str:
    """--out: a folder to write; refused when it, or a folder above it, is a file."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    path = Path(text)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise argparse.ArgumentTypeError(f"must be a folder, got the file {text!r}" if p == path else
                                                 f"cannot be created: {str(p)!r} is a file")
            break
    return text


def _output_options(p: argparse.ArgumentParser, what: str = "folder to write") -> None:
    """--out and --force: results are never written over without being asked."""
    p.add_argument("--out", required=True, type=out_folder, help=what)
    p.add_argument("--force", action="store_true", help="replace a non-empty --out")


def _dask_options(p: argparse.ArgumentParser) -> None:
    """``--scheduler`` and ``--workers``: the one Dask path (:mod:`bayesaero.parallel`)."""
    p.add_argument("--scheduler", default="local", help="local (default: a worker process per core), none (serial) "
                                                        "or the address of a running Dask scheduler")
    p.add_argument("--workers", type=positive_int, default=None, help="local worker processes (default: one per core)")


def _design_parser(sub) -> None:
    """``bayesaero design``: which shots to fire next."""

    def positive_number(text: str) -> float:
        return _number(text, "a positive finite number", lambda v: v > 0)

    p = sub.add_parser("design", help="experiment design: rank candidate shots by the information they add",
                       description="Simulate every candidate shot (grids allowed) at the current estimate, score it "
                                   "by the Fisher information it adds to the campaign (D, A, predicted sd of targets; "
                                   "averaged over posterior draws), pick the best --n greedily and score the existing "
                                   "trials; writes design.json, report.html, coverage.png. Interrupted runs resume.")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--candidates", required=True, type=existing_file,
                   help="candidate file (TOML; examples in models/<vehicle>/candidates/)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--fit", help="folder (or estimates.json) of a multiple fit: the current estimate")
    source.add_argument("--posterior", help="folder of a `bayesaero sample` run: scores averaged over its draws")
    p.add_argument("--parameters", type=name_list, help="comma-separated estimated weights (default: the fit's or "
                                                       "posterior's, else the vehicle's defaults)")
    p.add_argument("--targets", nargs="+", metavar="TARGET",
                   help="weights (Cmq1), coefficients at a point (Cma@1.3 or Cma@1.3/5 for alpha_t 5 deg) or over "
                        "a Mach range (Cmq@1.2-2.6); comma-separated lists allowed")
    p.add_argument("--n", type=positive_int, default=3, help="shots to pick (default 3)")
    p.add_argument("--criterion", choices=["D", "A", "targets"], default=None,
                   help="ranking (default: targets when --targets is given, else D)")
    p.add_argument("--draws", type=positive_int, default=20, help="posterior draws to average over (default 20)")
    p.add_argument("--prior-sd", dest="prior_sd", type=positive_number, default=10.0,
                   help="prior sd of every weight relative to its size (default 10: keeps the criteria finite "
                        "without changing the sd of a determined weight)")
    _dask_options(p)
    _output_options(p)
    p.set_defaults(func=cmd_design)


def _calibrate_parser(sub) -> None:
    """``bayesaero calibrate``: simulation-based calibration of the Bayesian multiple fit."""

    def positive_number(text: str) -> float:
        return _number(text, "a number above 0 and below 100", lambda v: 0 < v < 100)

    def finite_number(text: str) -> float:
        return _number(text, "a finite number (in sds, below 100)", lambda v: abs(v) < 100)

    from .vehicle import builtin_plans

    p = sub.add_parser("calibrate", help="simulation-based calibration: do the posterior's intervals hold the truth?",
                       description="Draw truths from the model's priors, simulate the plan's trials with each, estimate "
                                   "every replicate as `bayesaero sample` would (data check, least-squares start, "
                                   "Laplace or NUTS) and check that the truths' ranks among the posterior draws are "
                                   "uniform and the 50 %% / 90 %% intervals cover (docs/BAYES.md). Writes "
                                   "calibration.json, report.html and figures; runs on Dask; interrupted runs resume. "
                                   "Exit status 3 when the check finds the method miscalibrated.")
    p.add_argument("plan", nargs="?", type=existing_file, help="plan file (TOML)")
    p.add_argument("--builtin", choices=list(builtin_plans()), metavar="NAME", help="a built-in plan (as simulate)")
    p.add_argument("--replicates", type=positive_int, required=True, help="simulated campaigns (400 for the check "
                                                                           "of issue 13)")
    p.add_argument("--method", choices=["laplace", "nuts"], default="laplace")
    p.add_argument("--draws", type=lambda t: _integer(t, 2, "an integer >= 2"), default=200,
                   help="posterior draws (Laplace: in all; NUTS: per chain), default 200")
    p.add_argument("--tune", type=nonnegative_int, default=200, help="NUTS tuning steps per chain (default 200)")
    p.add_argument("--chains", type=positive_int, default=2, help="NUTS chains, sampled one after the other (default 2)")
    p.add_argument("--noise-only", dest="noise_only", action="store_true",
                   help="keep the plan's truth and draw only new noise (coverage at one truth)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--parameters", type=name_list, help="comma-separated free weights (default: the vehicle's [fit] parameters, else its Mach terms)")
    p.add_argument("--prior-scale", dest="prior_scale", type=positive_number, default=1.0,
                   help="aerodynamic prior sds times this, for truths and model alike (default 1: the model of "
                        "`bayesaero sample`)")
    p.add_argument("--wrong-noise-scale", dest="wrong_noise_scale", type=positive_number, default=1.0,
                   help="a deliberately wrong model: it is told this times the simulated noise (0.5: understated 2x)")
    p.add_argument("--wrong-prior-shift", dest="wrong_prior_shift", type=finite_number, default=0.0,
                   help="a deliberately wrong prior: the model's prior has every free weight's mean this many sds "
                        "below the one the truths are drawn from")
    p.add_argument("--retry-failed", dest="retry_failed", action="store_true",
                   help="run the replicates that failed in an earlier run of this --out again (finished ones are "
                        "reused; failures are otherwise final)")
    p.add_argument("--importance", choices=("diagnose", "resample"), default=None,
                   help="Laplace: compare the Gaussian draws with the model's density (PSIS k-hat per replicate), "
                        "or also resample them by their importance weights")
    p.add_argument("--moves", type=int, default=0,
                   help="Laplace: move every Gaussian draw this many preconditioned Crank-Nicolson Metropolis steps "
                        "towards the posterior (0: the Gaussian's draws; 2 calibrates the log-likelihood on the "
                        "built-in Basic Finner)")
    _dask_options(p)
    _output_options(p)
    p.set_defaults(func=cmd_calibrate)


def _report_parser(sub) -> None:
    p = sub.add_parser("report", help="one self-contained report.html (and PDF) of results folders",
                       description="Turn results folders of one campaign (fit, identifiability, sample, sensitivity; "
                                   "or a folder holding them, such as the demo's) into one self-contained HTML page "
                                   "with its figures embedded, the estimated coefficients as CSV beside it and, "
                                   "with --pdf, a PDF printed by headless Chromium (docs/REPORT.md).")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="results folders (and optionally the campaign folder)")
    p.add_argument("--out", metavar="FILE", help="page to write (default report.html)")
    p.add_argument("--pdf", action="store_true", help="also print FILE.pdf with headless Chromium (Debian package chromium)")
    p.set_defaults(func=cmd_report)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bayesaero",
        description="Aerodynamic coefficients with honest uncertainty from free-flight range data.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="validate a campaign folder and list every problem",
                       description="Validate a campaign folder (DATA_FORMAT.md) and diagnose data faults "
                                   "(dropouts, spikes, clipping, clock offset, too few samples; docs/FAULTS.md). "
                                   "Exit status 2 when invalid.")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--verbose", action="store_true", help="also list informational findings (short dropouts, "
                                                         "samples before free flight)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("simulate", help="simulate a campaign from a plan",
                       description="Write a complete simulated campaign (with truth.toml and [truth] blocks).")
    p.add_argument("plan", nargs="?", type=existing_file, help="plan file (TOML)")
    from .vehicle import builtin_plans

    builtins = list(builtin_plans())
    p.add_argument("--builtin", choices=builtins, metavar="NAME",
                   help="a built-in plan: VEHICLE/PLAN (models/VEHICLE/plans/PLAN.toml) or a vehicle's name with '-' for "
                        f"its thesis test matrix; one of {', '.join(builtins)}")
    _output_options(p, "campaign folder to write")
    p.add_argument("--seed", type=seed_int, default=0, help="noise seed (default 0)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("predict", help="predict the signals of a campaign",
                       description="Write per trial radar.csv and magnetometer.csv predicted at the measured "
                                   "time stamps (as a campaign folder).")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--coefficients", required=True, type=existing_file, help="coefficient tables (TOML, DATA_FORMAT.md layout)")
    p.add_argument("--states", default="truth", type=states_spec, help="'truth' (the [truth] blocks) or a results file "
                                                    "(estimates.json, or TOML with a table per trial)")
    _output_options(p)
    p.set_defaults(func=cmd_predict)

    p = sub.add_parser("identifiability", help="a posteriori identifiability: sensitivities, FIM, collinearity",
                       description="Sensitivity measures, Fisher information and collinearity indices gamma_K of "
                                   "all parameter subsets (thesis 3.4.2), for one trial or several.")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--parameters", type=name_list, help="comma-separated parameter names (default: all of the vehicle description)")
    p.add_argument("--outputs", type=output_list, help="comma-separated: radar, magnetometer (or hx, hy, hz); default both")
    p.add_argument("--trials", type=name_list, help="comma-separated trial ids (default all)")
    p.add_argument("--coefficients", type=existing_file, help="coefficient tables (TOML) at which to evaluate (default truth.toml or nominal)")
    p.add_argument("--states", default="truth", type=states_spec, help="'truth' or a results file with initial states")
    p.add_argument("--stage", choices=["combined", "initial", "aero"], default=None,
                   help="two-stage analysis: initial conditions with aero fixed, or aero with x0 fixed")
    p.add_argument("--prior-known", dest="prior_known", type=name_list, help="comma-separated parameters fixed first (prior knowledge)")
    p.add_argument("--definition", choices=["condition", "brun"], default="condition",
                   help="collinearity index: thesis eq. 3.16 (condition) or Brun et al. 2002")
    p.add_argument("--normalization", choices=["mean_abs", "noise", "pointwise"], default="mean_abs",
                   help="sensitivity normalization (default: by the output's mean absolute value)")
    p.add_argument("--gamma-max", dest="gamma_max", type=gamma_bound, default=100.0,
                   help="collinearity bound of an identifiable subset (default 100, the 'moderate' threshold)")
    _output_options(p)
    p.set_defaults(func=cmd_identifiability)

    p = sub.add_parser("fit", help="output-error least squares: single fit per trial or multiple fit",
                       description="Single fit (per trial, coefficients at the trial's mean Mach) or multiple fit "
                                   "(shared polynomial weights, per-trial initial states; thesis 3.5) with "
                                   "automatic first guesses and Cramer-Rao bounds; writes estimates.json.")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--strategy", choices=["single", "multiple"], default="multiple")
    p.add_argument("--parameters", type=name_list, help="multiple: comma-separated weights (CD0,Cma1,...) or 'determined' "
                   "(the default unless the vehicle file has [fit] parameters: the weights the data determine against "
                   "their prior; every other one held with its prior sd carried into the bounds, listed under 'held' "
                   "in estimates.json); single: coefficients (CD,Cma)")
    p.add_argument("--no-clean", dest="clean", action="store_false",
                   help="fit spike and clipped samples as measured (default: blank them; docs/FAULTS.md)")
    p.add_argument("--correct-clock", dest="correct_clock", action="store_true",
                   help="shift the radar time stamps of trials with a flagged radar clock offset and fit again")
    _output_options(p)
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("sample", help="the hierarchical Bayesian multiple fit (PyMC / nutpie)",
                       description="Sample the posterior of the shared aerodynamic weights, per-trial initial "
                                   "conditions and noise; writes posterior.nc, estimates.json, diagnostics.json.")
    p.add_argument("campaign", help="campaign folder")
    _output_options(p)
    p.add_argument("--draws", type=positive_int, default=1000)
    p.add_argument("--tune", type=nonnegative_int, default=1000)
    p.add_argument("--chains", type=positive_int, default=2)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--sampler", choices=["nutpie", "pymc"], default="nutpie")
    p.add_argument("--init", type=existing_file, help="estimates.json of a least-squares fit (start and scale); default: run the "
                                  "multiple fit first (DIR/fit)")
    p.add_argument("--predictive", type=nonnegative_int, default=0, metavar="N",
                   help="also draw N posterior predictive signals (group posterior_predictive, predictive "
                        "coverage in diagnostics.json, figures/predictive_<trial>.png)")
    p.add_argument("--cores", type=positive_int, default=None, help="chains sampled at once (default: min(chains, CPUs))")
    p.add_argument("--progress-every", type=nonnegative_float, default=15.0, metavar="S",
                   help="print a progress line to stderr every S seconds while the chains run (draws per chain, "
                        "divergences so far, time left); 0: none")
    p.add_argument("--adaptation", choices=["low_rank", "diag"], default="low_rank",
                   help="nutpie mass-matrix adaptation; low_rank (the default) also learns correlations the "
                        "whitening leaves (docs/BAYES.md: on the built-in Basic Finner campaign, every weight "
                        "sampled, min ESS bulk 461 instead of 321 with diag)")
    p.add_argument("--start", choices=["mode", "fit"], default="mode",
                   help="where the chains start: at the posterior mode, whitened by its curvature (the default), "
                        "or at the least-squares fit, whitened by the Gauss-Newton covariance there")
    p.add_argument("--target-accept", dest="target_accept", type=acceptance, default=None, metavar="A",
                   help="NUTS target acceptance (default 0.9, bayesaero.bayes.sample.TARGET_ACCEPT); raise it (0.95) when the diagnostics report "
                        "divergent transitions: smaller steps, longer trajectories")
    p.add_argument("--likelihood", choices=["normal", "student_t"], default="normal",
                   help="student_t is robust to outliers such as sky-screen spikes")
    p.add_argument("--parameters", type=name_list, help="comma-separated free aerodynamic weights, or 'all' (the default: every weight "
                                        "of the vehicle's tables, each with its prior)")
    p.set_defaults(func=cmd_sample)

    p = sub.add_parser("sensitivity", help="prior sensitivity (sweep variants) or leave-one-trial-out",
                       description="--sweep: re-estimate the campaign posterior for every [[variant]] of a sweep file "
                                   "(prior widths, no CFD priors, Student-t, no hierarchy ...; Laplace or NUTS) and "
                                   "report how far each weight moves in baseline sds. --leave-one-out: estimate the "
                                   "posterior of every trial's companions, predict that trial from it and score it "
                                   "(held-out log predictive density, 90 %% predictive coverage); name the trials "
                                   "that disagree with the rest (docs/BAYES.md). Runs on Dask (--scheduler); "
                                   "interrupted studies resume.")
    p.add_argument("campaign", help="campaign folder")
    p.add_argument("--sweep", type=existing_file, help="sweep file (TOML; example models/basic_finner/sweeps/prior_sensitivity.toml)")
    p.add_argument("--leave-one-out", dest="leave_one_out", action="store_true",
                   help="leave-one-trial-out instead of a sweep: loo.json, loo.png")
    _output_options(p)
    p.add_argument("--cores", type=positive_int, default=None, help="chains sampled at once by a NUTS run with "
                                                                    "--scheduler none")
    _dask_options(p)
    loo = p.add_argument_group("leave-one-out", "with --leave-one-out (a sweep file states its own)")
    loo.add_argument("--method", choices=["laplace", "nuts"], default=None, help="posterior of each fold (default laplace)")
    loo.add_argument("--draws", type=positive_int, default=None, help="Laplace draws, or NUTS draws per chain (default 1000)")
    loo.add_argument("--tune", type=nonnegative_int, default=None, help="NUTS tuning steps per chain (default 1000)")
    loo.add_argument("--chains", type=positive_int, default=None, help="NUTS chains (default 2)")
    loo.add_argument("--seed", type=seed_int, default=None, help="seed (default 0)")
    loo.add_argument("--predictive", type=positive_int, default=None, metavar="N",
                     help="posterior draws that predict each held-out trial (default 200)")
    loo.add_argument("--condition-fraction", dest="condition_fraction", type=float, default=None, metavar="F",
                     help="share of each held-out trial's free flight whose samples fix its initial state (default 1: "
                          "all, every sample scored; below 1 only the rest is scored, a forecast)")
    loo.add_argument("--parameters", type=name_list, help="comma-separated free weights, or 'all' (the "
                                                         "default)")
    p.set_defaults(func=cmd_sensitivity)

    _design_parser(sub)
    _calibrate_parser(sub)

    p = sub.add_parser("demo", help="the main job on the built-in Basic Finner campaign",
                       description="Simulate the built-in Basic Finner campaign, predict it, write plots, "
                                   "analyse its identifiability, fit it and sample its posterior.")
    p.add_argument("--out", default="reports/demo", type=out_folder, help="report folder (default reports/demo)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--draws", type=positive_int, default=1000, help="posterior draws per chain (default 1000)")
    p.add_argument("--tune", type=positive_int, default=1000, help="tuning steps per chain (default 1000)")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out")
    p.set_defaults(func=cmd_demo)
    _report_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded in the results' provenance
    try:
        return args.func(args)
    except InputError as exc:
        for p in exc.problems:
            print(p, file=sys.stderr)
        return EXIT_INPUT
    except IntegrationError as exc:
        print(f"integration failed: {exc}", file=sys.stderr)
        return EXIT_NUMERICAL
    except BayesaeroError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:  # a file that cannot be read or written (permissions, disk full, a file for a folder)
        print(f"{exc.filename or 'error'}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted: finished files are complete (written atomically)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
