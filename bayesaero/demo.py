"""``make demo``: simulate the built-in Basic Finner campaign, predict it, plot it.

The main job grows with the project; today: the thesis' five Basic Finner trials are
simulated with noise (campaign folder ``<out>/campaign``), checked, predicted from the
true coefficients and initial states (``<out>/prediction``), drawn like thesis figures
4.13-4.24 (``<out>/*.png``, ``index.html``, ``summary.json``), analysed for a posteriori
identifiability of the aerodynamic weights (``<out>/identifiability``) and fitted by the
multiple fit from automatic first guesses (``<out>/fit``: ``estimates.json``, residuals),
then the Bayesian multiple fit started from it (``<out>/posterior``: ``bayesaero sample``'s
files, 2 chains of ``draws`` after ``tune``, 100 posterior predictive flights). It ends with
the report of all of it (``bayesaero report <out>``: ``<out>/report.html`` and the CSV of
the estimated coefficients beside it, :mod:`bayesaero.report.document`) and prints its path.
``<out>/provenance.json`` records the command, the package versions and the seed
(:mod:`bayesaero.provenance`); so do the campaign, ``identifiability.json`` and
``estimates.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Iterator

from .bayes.summary import truth_coverage
from .campaign import load_campaign, write_campaign
from .pipeline import run_fit, run_identifiability, run_sample
from .predict import predict, predicted_campaign, truth_states
from .provenance import write_provenance
from .simulate import builtin_plan_path, simulate_to


def run_demo(out: str | Path, seed: int = 0, command: str | None = None, *, draws: int = 1000,
             tune: int = 1000, progress: Callable[[str], None] | None = None) -> Iterator[str]:
    """Run the demo into ``out``; yields progress lines.

    ``command`` (default ``"bayesaero demo --seed SEED"``) is recorded with the seed in
    every result's provenance. ``draws``, ``tune``: NUTS draws and tuning steps per chain
    of the posterior (the defaults, every weight sampled, take about 16 min on 2 cores: 958 s measured). ``progress`` receives the
    sampler's progress lines (:mod:`bayesaero.bayes.progress`) while the chains run.
    """
    from .report import write_flight_report

    out = Path(out)
    command = f"bayesaero demo --seed {seed}" if command is None else command
    write_provenance(out, command=command, seed=seed)
    simulate_to(builtin_plan_path("basic-finner"), out / "campaign", seed=seed, overwrite=True, command=command)
    yield f"simulated the built-in Basic Finner campaign -> {out / 'campaign'}"
    campaign = load_campaign(out / "campaign")
    yield f"checked: {len(campaign.trials)} trials, vehicle {campaign.vehicle.name}"
    solution = predict(campaign, campaign.truth, truth_states(campaign), state_samples=3000)
    write_campaign(predicted_campaign(campaign, solution), out / "prediction", overwrite=True)
    write_provenance(out / "prediction", command=command, seed=None)  # from the truth: no random numbers
    yield f"predicted at the measured time stamps -> {out / 'prediction'}"
    files = write_flight_report(campaign, solution.trials, out, title="Basic Finner, built-in campaign")
    yield f"report: {len(files)} files -> {out / 'index.html'}"
    ident = run_identifiability(campaign, out / "identifiability", stage="aero", command=command)
    yield (f"identifiability (aero weights, x0 fixed): identifiable subset {', '.join(ident.identifiable_subset)}; "
           f"insensitive {', '.join(ident.insensitive) or 'none'} -> {out / 'identifiability'}")
    doc = run_fit(campaign, "multiple", out / "fit", command=command)
    worst = max((abs(p["estimate"] - campaign.truth.values[n]) / p["sd"] for n, p in doc["parameters"].items()
                 if p.get("sd")), default=float("nan"))
    yield (f"multiple fit {'converged' if doc['converged'] else 'NOT converged'} in {doc['iterations']} iterations; "
           f"largest |estimate - truth| = {worst:.2f} sd -> {out / 'fit' / 'estimates.json'}")
    yield f"sampling the posterior: 2 chains x {draws} draws after {tune} tuning steps ..."
    diag = run_sample(campaign, out / "posterior", draws=draws, tune=tune, chains=2, seed=seed,
                      init=out / "fit" / "estimates.json", predictive=100, command=command,
                      progress=progress)
    post = json.loads((out / "posterior" / "estimates.json").read_text())
    cover = truth_coverage(post, campaign.truth.values)
    cna = ", ".join(f"{e['mean']:.2f} +/- {e['sd']:.2f} at Mach {e['mach']:g}" for e in post["CNa"].values())
    from .report.html import flight_index
    from .tomlfile import write_text_atomic

    summary = json.loads((out / "summary.json").read_text())
    write_text_atomic(out / "index.html", flight_index(summary["title"], summary, links=[
        ("Bayesian multiple fit: posterior report", "posterior/report.html"),
        ("least-squares multiple fit: estimates", "fit/estimates.json"),
        ("identifiability", "identifiability/identifiability.json"),
        ("the whole report: campaign, flights, coefficients, identifiability, diagnostics", "report.html")]))
    yield (f"posterior {'converged' if diag['converged'] else 'NOT converged: ' + '; '.join(diag['problems'])} "
           f"(R-hat <= {diag['max_rhat']:.3f}, {100 * diag['divergence_fraction']:.2f} % divergent); "
           f"on this noise draw 90 % intervals hold the truth for {sum(cover.values())} of {len(cover)} weights "
           f"(coverage is judged over simulated campaigns: bayesaero calibrate); CNa {cna} "
           f"-> {out / 'posterior'}")
    from .report.document import write_report

    written = write_report([out], out / "report.html")
    problems = written["report"].problems
    yield (f"report of every result ({len(written['report'].figures)} figures"
           + (f", {len(problems)} not drawn: " + "; ".join(problems) if problems else "") + f"): {written['html']}")
