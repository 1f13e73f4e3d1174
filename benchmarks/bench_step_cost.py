#!/usr/bin/env python
"""Where a NUTS step's time goes (issue 12): the gradient against a leapfrog step of nutpie.

Usage::

    python benchmarks/bench_step_cost.py [--campaign finner20-one-mach] [--work DIR]
                                         [--tune 150] [--draws 50] [--out benchmarks/step_cost.json]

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
   ``bayesaero sample`` on 2 cores).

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
    ap.add_argument("--child", choices=("diag", "low_rank"), default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-step-"))
    if args.child:  # one chain of item 3, its result on stdout
        print(json.dumps(step_cost(args.campaign, work, args.child, args.tune, args.draws)))
        return 0
    result = {"command": "python benchmarks/bench_step_cost.py " + " ".join(argv if argv is not None else sys.argv[1:]),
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
