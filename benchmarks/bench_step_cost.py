#!/usr/bin/env python
"""Where a NUTS step's time goes (issue 12): the gradient against a leapfrog step of nutpie.

Usage::

    python benchmarks/bench_step_cost.py [--campaign finner20-one-mach] [--work DIR]
                                         [--tune 150] [--draws 50] [--out benchmarks/step_cost.json]
                                         [--split-only]

On one of :data:`bench_campaigns.CAMPAIGNS` (simulated and fitted into ``--work`` on first
use, reused afterwards), started from its multiple fit as ``bayesaero sample`` is:

1. the model's log density and gradient (PyTensor's numba graph, the function nutpie
   calls), the engine Op's kernel alone on the same inputs, and its value-only kernel,
   each the median of 20 calls at the start point and at 9 points 0.3 whitened units
   away;
2. nutpie sampling one chain (``--tune`` + ``--draws``, seed 1, target acceptance 0.9) with
   the diagonal and with the low-rank mass matrix, alone on the machine: wall time per
   leapfrog step, tuning included (``save_warmup``);
3. two such low-rank chains in two processes at once (the two chain processes of
   ``bayesaero sample`` on 2 cores);
4. the engine's pass with sensitivities split into what grows with the number of
   sensitivity columns and what does not, and from it a lower bound on an adjoint's cost
   (:func:`sensitivity_split`); ``--split-only`` runs this item alone.

If a step costs about one gradient, the sampler's time is the gradient's cost times the
steps a draw; if it costs much more, the time goes elsewhere (the sampler's own work, or
the processes competing). Numbers are measured, not asserted; the file is written
atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

#: The timed points: the start and these many perturbed ones, this far in whitened units.
PERTURBED, PERTURBATION = 9, 0.3
#: Interleaved timing rounds of :func:`sensitivity_split` (the median of each variant is kept).
SPLIT_ROUNDS = 41


def _prepared(name: str, work: Path):
    """The campaign (data faults handled as ``bayesaero sample`` does) and its fit's estimates file."""
    from bench_campaigns import CAMPAIGNS, build

    from bayesaero.campaign import load_campaign
    from bayesaero.campaign.faults import prepare_campaign
    from bayesaero.pipeline import run_fit

    by_name = {c.name: c for c in CAMPAIGNS}
    if name not in by_name:
        raise SystemExit(f"--campaign must be one of {', '.join(by_name)}, got {name!r}")
    folder = work / name
    estimates = folder / "fit" / "estimates.json"
    if not estimates.is_file():
        build(by_name[name], folder)
        run_fit(load_campaign(folder / "campaign"), "multiple", folder / "fit", None, plots=False,
                command="bench_step_cost")
    campaign, _ = prepare_campaign(load_campaign(folder / "campaign"))
    return campaign, estimates


def _median_ms(fn) -> float:
    """Median wall time of ``fn()``, ms (:func:`bench_bayes._best`: one warm-up call, then 20)."""
    from bench_bayes import _best

    return 1e3 * _best(fn)


def gradient_costs(name: str, work: Path) -> dict:
    """Item 1 of the module docstring."""
    from pytensor.graph.traversal import applys_between

    from bayesaero.bayes.model import build_model
    from bayesaero.bayes.op import CampaignLogLik

    campaign, estimates = _prepared(name, work)
    m = build_model(campaign, init=estimates).pymc_model
    t = time.perf_counter()
    logp_dlogp = m.compile_fn([m.logp(), m.dlogp()], inputs=m.value_vars, on_unused_input="ignore")
    start = m.initial_point()
    logp_dlogp(start)
    compile_s = time.perf_counter() - t
    rng = np.random.default_rng(0)
    points = [start] + [{k: v + PERTURBATION * rng.standard_normal(np.shape(v)) for k, v in start.items()}
                        for _ in range(PERTURBED)]
    node = next(a for a in applys_between(m.value_vars, [m.logp()]) if isinstance(a.op, CampaignLogLik))
    op_inputs = m.compile_fn(list(node.inputs), inputs=m.value_vars, on_unused_input="ignore")
    full, kernel, value = [], [], []
    for p in points:
        args = [np.ascontiguousarray(a, float) for a in op_inputs(p)]
        full.append(_median_ms(lambda: logp_dlogp(p)))
        kernel.append(_median_ms(lambda: node.op.numba_kernel(*args)))
        value.append(_median_ms(lambda: node.op.loglik(*args)))
    return {"n_dim": int(sum(np.size(v) for v in start.values())), "compile_s": round(compile_s, 1),
            "logp_dlogp_ms": [round(x, 2) for x in full], "op_kernel_ms": [round(x, 2) for x in kernel],
            "op_value_only_ms": [round(x, 2) for x in value],
            "median_ms": {"logp_dlogp": round(float(np.median(full)), 2), "op_kernel": round(float(np.median(kernel)), 2),
                          "op_value_only": round(float(np.median(value)), 2)}}


def sensitivity_split(name: str, work: Path) -> dict:
    """Item 4: the engine's log-likelihood pass with sensitivities, split by what it scales with.

    Every trial of the model at its start point and fixed step, through the engine's fused
    log-likelihood (``mode`` 1): without sensitivities, and with sensitivities for the 9
    initial states plus all, half, a quarter or none of the weights (the columns of S).
    The cost that grows with the columns (``Jx S``, the stage updates, the dense output of
    every sample's derivative) is the slope of a least-squares line through the
    sensitivity timings; the intercept is what does not (the Jacobian evaluations, 4 per
    RK4 step, and the states). An adjoint integrates one adjoint column backwards instead
    of the n_p forward ones, but needs the same Jacobians at every stage and a forward
    pass for the states: its cost is bounded below by ``value + intercept + 2 slope``
    (one column for the adjoint states, one for the weight quadratures), which
    ``adjoint_lower_bound_ms`` reports against the forward sensitivities.
    """
    from bayesaero.bayes.model import build_model
    from bayesaero.engine import solver as engine_solver
    from bayesaero.names import DYNAMIC_STATES

    campaign, estimates = _prepared(name, work)
    cm = build_model(campaign, init=estimates)
    aero = cm.aero
    start = dict(cm.fixed) | dict(zip(cm.free, cm.center_aero))
    values = np.array([start[n] for n in aero.parameter_names], float)
    active_all = aero.parameter_index
    n_a = active_all.shape[0]
    subsets = {"all": n_a, "half": n_a // 2, "quarter": n_a // 4, "none": 0}
    n_x = len(DYNAMIC_STATES)
    per_trial, totals = {}, {"value": 0.0} | {k: 0.0 for k in subsets}
    steps = 0
    for i, td in enumerate(cm.trials):
        case, x0 = td.case, cm.center_x0[i]
        limits = engine_solver.RK4().limits(x0)
        # The fused log-likelihood of the model (nan samples are skipped there too).
        data = {"mode": 1, "y_radar": np.asarray(td.radar, float), "y_mag": np.asarray(td.magnetometer, float),
                "w_radar": 1.0 / td.sigma_radar, "w_mag": np.full(3, 1.0 / td.sigma_magnetometer)}

        def run(sens: bool, active: np.ndarray) -> None:
            engine_solver._run(case, aero, x0, values, td.step_s, limits, sens=sens, active=active, **data)

        calls = {"value": lambda: run(False, active_all)} | {
            f"sens_{key}": (lambda n=n: run(True, active_all[:n])) for key, n in subsets.items()}
        times = {key: [] for key in calls}
        for fn in calls.values():  # compiled and warm before any timing
            fn()
        # Interleaved rounds, so that a slow spell of the machine hits every variant alike.
        for _ in range(SPLIT_ROUNDS):
            for key, fn in calls.items():
                t = time.perf_counter()
                fn()
                times[key].append(time.perf_counter() - t)
        row = {"step_s": td.step_s, "rk4_steps": int(np.ceil((case.t_end - case.t0) / td.step_s)),
               "radar_samples": int(case.radar_time.size), "magnetometer_samples": int(case.magnetometer_time.size)} | {
            f"{key}_ms": round(1e3 * float(np.median(v)), 3) for key, v in times.items()}
        per_trial[td.trial_id] = row
        steps += row["rk4_steps"]
        totals["value"] += row["value_ms"]
        for key in subsets:
            totals[key] += row[f"sens_{key}_ms"]
    columns = np.array([n_x + n for n in subsets.values()], float)
    pass_ms = np.array([totals[k] for k in subsets])
    slope, intercept = np.polyfit(columns, pass_ms, 1)
    bound = totals["value"] + intercept + 2 * slope
    return {"n_weights": n_a, "columns": {k: n_x + n for k, n in subsets.items()}, "trials": per_trial,
            "total_ms": {k: round(v, 3) for k, v in totals.items()}, "rk4_steps": steps,
            "per_column_ms": round(float(slope), 4), "not_per_column_ms": round(float(intercept), 3),
            "columns_share_of_sensitivities": round(float(slope * columns[0] / pass_ms[0]), 3),
            # 4 evaluations a step: what a Jacobian evaluation costs beyond a value evaluation.
            "jacobian_over_value_us": round(1e3 * float(intercept - totals["value"]) / (4 * steps), 3),
            "adjoint_lower_bound_ms": round(float(bound), 3),
            "adjoint_bound_over_forward": round(float(bound / pass_ms[0]), 3)}


def step_cost(name: str, work: Path, adaptation: str, tune: int, draws: int) -> dict:
    """One nutpie chain: wall time per leapfrog step (item 2)."""
    import nutpie

    from bayesaero.bayes.model import build_model

    campaign, estimates = _prepared(name, work)
    m = build_model(campaign, init=estimates).pymc_model
    t = time.perf_counter()
    compiled = nutpie.compile_pymc_model(m, backend="numba")
    compile_s = time.perf_counter() - t
    extra = {} if adaptation == "diag" else {"adaptation": adaptation}
    t = time.perf_counter()
    tr = nutpie.sample(compiled, chains=1, cores=1, tune=tune, draws=draws, seed=1, save_warmup=True,
                       progress_bar=False, target_accept=0.9, **extra)
    wall = time.perf_counter() - t
    steps = int(tr.warmup_sample_stats["n_steps"].sum() + tr.sample_stats["n_steps"].sum())
    return {"adaptation": adaptation, "tune": tune, "draws": draws, "compile_s": round(compile_s, 1),
            "wall_s": round(wall, 1), "leapfrog_steps": steps, "ms_per_step": round(1e3 * wall / steps, 2)}


def main(argv=None) -> int:
    from bayesaero.tomlfile import write_text_atomic

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--campaign", default="finner20-one-mach")
    ap.add_argument("--work", type=Path, default=None, help="campaign and fit folders (default: a temporary folder)")
    ap.add_argument("--tune", type=int, default=150)
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "step_cost.json")
    ap.add_argument("--split-only", action="store_true",
                    help="run item 4 alone and replace its entry in --out (the other items are kept)")
    ap.add_argument("--child", choices=("diag", "low_rank"), default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-step-"))
    if args.child:  # one chain of item 3, its result on stdout
        print(json.dumps(step_cost(args.campaign, work, args.child, args.tune, args.draws)))
        return 0
    command = "python benchmarks/bench_step_cost.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.split_only:
        result = json.loads(args.out.read_text()) if args.out.is_file() else {"campaign": args.campaign}
        if result.get("campaign") != args.campaign:
            raise SystemExit(f"{args.out} holds campaign {result.get('campaign')!r}, not {args.campaign!r}")
        result["sensitivity_split"] = sensitivity_split(args.campaign, work) | {"command": command}
        write_text_atomic(args.out, json.dumps(result, indent=1) + "\n")
        print(json.dumps({k: v for k, v in result["sensitivity_split"].items() if k != "trials"}))
        print(f"wrote {args.out}")
        return 0
    result = {"command": command,
              "campaign": args.campaign, "gradient": gradient_costs(args.campaign, work),
              "one_chain_alone": {a: step_cost(args.campaign, work, a, args.tune, args.draws)
                                  for a in ("diag", "low_rank")}}
    # Item 3: separate compile folders, as the chain processes of one run have their own.
    cmd = [sys.executable, str(Path(__file__).resolve()), "--campaign", args.campaign, "--work", str(work),
           "--tune", str(args.tune), "--draws", str(args.draws), "--child", "low_rank"]
    procs = []
    for k in range(2):
        env = dict(os.environ)
        env["PYTENSOR_FLAGS"] = ",".join(filter(None, [env.get("PYTENSOR_FLAGS", ""),
                                                       f"base_compiledir={work / f'pytensor-{k}'}"]))
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env))
    result["two_chains_at_once"] = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    result["sensitivity_split"] = sensitivity_split(args.campaign, work)
    grad = result["gradient"]["median_ms"]["logp_dlogp"]
    result["step_over_gradient"] = {
        "alone_" + a: round(r["ms_per_step"] / grad, 3) for a, r in result["one_chain_alone"].items()} | {
        f"at_once_{k}": round(r["ms_per_step"] / grad, 3) for k, r in enumerate(result["two_chains_at_once"])}
    write_text_atomic(args.out, json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["step_over_gradient"]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
