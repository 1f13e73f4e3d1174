#!/usr/bin/env python
"""Campaigns unlike the built-in ones (issue 12): does every estimate hold its truth?

Usage::

    python benchmarks/bench_campaigns.py [--work DIR] [--out benchmarks/campaigns.json]
                                         [--only NAME,...] [--fit-only [--mach-terms]] [--draws 1000] [--tune 1000]

Six simulated campaigns (:data:`CAMPAIGNS`) differ from the two built-in ones in calibre
(20 to 80 mm; the finner and the capsule scaled geometrically: lengths k, mass k^3,
inertias k^5), number of trials (2 to 4), models (one or two mass-property sets), Mach
coverage (one to four launch Mach numbers), yaw (total angle of attack up to 20 deg, a
capsule shot at an 8 deg sabot angle), noise (given in the trial files or left to be
estimated), a raw-volts magnetometer trial, telemetry dropouts and sky-screen spikes.
In every one the vehicle file's nominal incidence terms (``sin^2``, ``sin^4``) are *not*
the truth the campaign is simulated with (:data:`FINNER_TRUTH`, :data:`CAPSULE_TRUTH`).

Each campaign runs the jobs a user runs, with their defaults: ``bayesaero fit --strategy
multiple`` (the determined weights estimated, the others held with their prior sd as a
consider covariance) and ``bayesaero sample --draws 1000 --tune 1000`` (every weight
sampled with its prior, 2 chains). Per campaign it records every estimated weight's
error in its stated sd, the held weights, and the posterior's R-hat, ESS, divergences
and wall time, against issue 12's targets (:data:`TARGETS`).

Every campaign's result is written atomically into ``--work`` when it is done; a re-run
with the same ``--work`` reuses the finished ones (an interrupted benchmark resumes).
``benchmarks/campaigns.json`` is written atomically; numbers are measured, not asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bayesaero.campaign import Noise, load_campaign, write_campaign  # noqa: E402
from bayesaero.simulate import load_plan, simulate  # noqa: E402
from bayesaero.tomlfile import dumps, write_text_atomic  # noqa: E402
from bayesaero.vehicle import MODELS_DIR  # noqa: E402

#: Issue 12's targets for every campaign.
TARGETS = {"max_abs_z": 3.0, "max_rhat": 1.01, "min_ess_bulk": 400, "max_divergence_fraction": 0.005,
           "max_posterior_wall_s": 900.0}

#: True incidence terms of the finner campaigns (the vehicle file keeps the built-in
#: nominal CD3 3.0, CLa3 5.0, Cma3 8.0, Cmq3 0, all sin^4 terms 0).
FINNER_TRUTH = {"CD": {"CD3": 4.5, "CD4": 3.0}, "CLa": {"CLa3": 9.0}, "Cma": {"Cma3": -12.0, "Cma4": 20.0},
                "Cmq": {"Cmq3": -900.0}}
#: True incidence terms of the capsule campaigns (nominal CD3 -0.60, CD4 0.20, Cma3 0.10,
#: Cma4 0, Cmq3 1.0, Cmq4 0).
CAPSULE_TRUTH = {"CD": {"CD3": -0.40, "CD4": 0.35}, "Cma": {"Cma3": 0.17, "Cma4": -0.05}, "Cmq": {"Cmq3": 0.6}}

_RANGE = {"free_flight_from_s": 0.03, "elevation_deg": 0.5, "azimuth_deg": 12.0}
_FINNER = {**_RANGE, "duration_s": 0.3, "radar_rate_hz": 500.0, "magnetometer_rate_hz": 10000.0,
           "noise_radar_m_s": 0.3, "noise_magnetometer": 1.0e-7}
_CAPSULE = {**_RANGE, "duration_s": 0.5, "radar_rate_hz": 500.0, "magnetometer_rate_hz": 5000.0,
            "noise_radar_m_s": 0.3, "noise_magnetometer": 1.0e-7, "p0_rad_s": 15.0}
#: A raw-volts magnetometer (about 2e4 V/T, 1 % cross-axis, offsets of 0.1 V).
_RAW = {"frame": "raw", "gain": [2.0e4, 2.1e4, 1.9e4], "offset": [0.10, -0.05, 0.02],
        "misalignment": [[1.0, 0.01, 0.0], [-0.01, 1.0, 0.005], [0.0, -0.005, 1.0]]}


@dataclasses.dataclass(frozen=True)
class BenchCampaign:
    """One simulated campaign: a scaled built-in vehicle, its trials and what makes it unlike the built-in ones."""

    name: str
    base: str                   # built-in vehicle whose shape and nominal tables are scaled
    calibre_m: float
    truth: dict                 # [coefficients.*] of the plan: the truth's incidence terms
    trials: tuple               # plan [[trials]] tables
    noise_estimated: tuple = ()  # trials whose files give no [noise]
    spikes: tuple = ()          # trials given sky-screen spikes in the magnetometer
    seed: int = 0
    what: str = ""


CAMPAIGNS = (
    BenchCampaign(
        "finner40-noise-estimated", "basic_finner", 0.040, FINNER_TRUTH,
        ({**_FINNER, "id": "t1", "model": "C2", "mach0": 2.4, "alpha0_deg": 5.0, "beta0_deg": 3.0, "spin_fraction": 0.7},
         {**_FINNER, "id": "t2", "model": "C2", "mach0": 2.4, "alpha0_deg": -3.0, "beta0_deg": 6.0, "spin_fraction": 0.7,
          "magnetometer_dropouts_s": [[0.12, 0.135]]},
         {**_FINNER, **_RAW, "id": "t3", "model": "C2", "mach0": 1.7, "alpha0_deg": 6.0, "beta0_deg": -2.0,
          "spin_fraction": 0.7, "noise_magnetometer": 1.5e-7},
         {**_FINNER, "id": "t4", "model": "C2", "mach0": 1.7, "alpha0_deg": 2.0, "beta0_deg": 5.0, "spin_fraction": 0.7,
          "radar_dropouts_s": [[0.20, 0.24]]}),
        noise_estimated=("t1", "t2", "t3", "t4"), spikes=("t4",), seed=1,
        what="40 mm finner, 4 trials, one model, Mach 2.4 and 1.7, noise estimated, a raw trial, dropouts, spikes"),
    BenchCampaign(
        "finner20-one-mach", "basic_finner", 0.020, FINNER_TRUTH,
        ({**_FINNER, "id": "a", "model": "C2", "mach0": 2.0, "alpha0_deg": 10.0, "beta0_deg": 6.0, "spin_fraction": 0.8},
         {**_FINNER, "id": "b", "model": "C2", "mach0": 2.0, "alpha0_deg": -4.0, "beta0_deg": -7.0, "spin_fraction": 0.5}),
        seed=2, what="20 mm finner, 2 trials, one model, one Mach number (2.0), alpha_t to 12 deg, noise given"),
    BenchCampaign(
        "finner35-four-mach-two-models", "basic_finner", 0.035, FINNER_TRUTH,
        ({**_FINNER, "id": "m14", "model": "C2", "mach0": 1.4, "alpha0_deg": 4.0, "beta0_deg": 2.0, "spin_fraction": 0.7},
         {**_FINNER, "id": "m19", "model": "D2", "mach0": 1.9, "alpha0_deg": 3.0, "beta0_deg": -4.0, "spin_fraction": 0.7,
          "radar_dropouts_s": [[0.10, 0.13]]},
         {**_FINNER, "id": "m24", "model": "C2", "mach0": 2.4, "alpha0_deg": -5.0, "beta0_deg": 2.0, "spin_fraction": 0.7},
         {**_FINNER, "id": "m29", "model": "D2", "mach0": 2.9, "alpha0_deg": 2.0, "beta0_deg": 5.0, "spin_fraction": 0.7,
          "magnetometer_dropouts_s": [[0.05, 0.06]]}),
        seed=3, what="35 mm finner, 4 trials, two c.g. positions, Mach 1.4 to 2.9 (four values), noise given, dropouts"),
    BenchCampaign(
        "finner28-large-yaw", "basic_finner", 0.028, FINNER_TRUTH,
        ({**_FINNER, "id": "y1", "model": "C2", "mach0": 2.8, "alpha0_deg": 14.0, "beta0_deg": 14.0, "spin_fraction": 0.7,
          "sabot_alpha_deg": 20.0},
         {**_FINNER, **_RAW, "id": "y2", "model": "C2", "mach0": 2.2, "alpha0_deg": 8.0, "beta0_deg": -6.0,
          "spin_fraction": 0.7, "sabot_alpha_deg": 10.0},
         {**_FINNER, "id": "y3", "model": "C2", "mach0": 1.6, "alpha0_deg": -3.0, "beta0_deg": 2.0, "spin_fraction": 0.7}),
        noise_estimated=("y1", "y2", "y3"), seed=4,
        what="28 mm finner, 3 trials, Mach 2.8, 2.2, 1.6, alpha_t to 20 deg, noise estimated, a raw trial"),
    BenchCampaign(
        "capsule60-sabot8", "space_probe", 0.060, CAPSULE_TRUTH,
        ({**_CAPSULE, "id": "s1", "model": "A1", "mach0": 2.0, "alpha0_deg": 8.0, "beta0_deg": 0.5, "sabot_alpha_deg": 8.0,
          "duration_s": 0.3},
         {**_CAPSULE, "id": "s2", "model": "A1", "mach0": 2.0, "alpha0_deg": 2.0, "beta0_deg": -2.0, "duration_s": 0.3},
         {**_CAPSULE, "id": "s3", "model": "A1", "mach0": 2.5, "alpha0_deg": 3.0, "beta0_deg": 2.5, "duration_s": 0.3,
          "magnetometer_dropouts_s": [[0.20, 0.22]]}),
        seed=5, what="60 mm capsule, 3 trials of 0.3 s, one model, Mach 2.0 and 2.5, one shot at an 8 deg sabot angle, noise given"),
    BenchCampaign(
        "capsule80-two-models", "space_probe", 0.080, CAPSULE_TRUTH,
        ({**_CAPSULE, "id": "c1", "model": "A1", "mach0": 1.8, "alpha0_deg": 5.0, "beta0_deg": 3.0},
         {**_CAPSULE, **_RAW, "id": "c2", "model": "D1", "mach0": 1.8, "alpha0_deg": -3.0, "beta0_deg": 4.0,
          "radar_dropouts_s": [[0.30, 0.34]], "magnetometer_dropouts_s": [[0.10, 0.11]]}),
        noise_estimated=("c1", "c2"), seed=6,
        what="80 mm capsule, 2 trials, two mass-property sets, one Mach number (1.8), noise estimated, a raw trial, dropouts"),
)


# ---------------------------------------------------------------------------------------
# Building the campaign folders
# ---------------------------------------------------------------------------------------
def scaled_vehicle(base: str, calibre_m: float, name: str) -> dict:
    """The built-in vehicle ``base`` scaled geometrically to ``calibre_m`` (its tables unchanged)."""
    doc = tomllib.loads((MODELS_DIR / base / "vehicle.toml").read_text())
    k = calibre_m / doc["reference"]["diameter_m"]
    doc["name"] = name
    doc["description"] = f"{doc['description'].split(',')[0]} scaled to {calibre_m * 1e3:.0f} mm (benchmark)"
    for table in (doc["reference"], *doc["models"].values()):
        for key in ("diameter_m", "length_m", "xcg_from_nose_m"):
            if key in table:
                table[key] = table[key] * k
        if "mass_kg" in table:
            table["mass_kg"] *= k ** 3
        for key in ("Ix", "Iy", "Iz"):
            if key in table:
                table[key] *= k ** 5
    return doc


def build(c: BenchCampaign, folder: Path) -> Path:
    """Write the vehicle, the plan and the simulated campaign of ``c`` under ``folder``; returns the campaign folder."""
    vehicle_name = c.name.replace("-", "_")
    vehicle_dir = folder / vehicle_name
    vehicle_dir.mkdir(parents=True, exist_ok=True)
    (vehicle_dir / "vehicle.toml").write_text(dumps(scaled_vehicle(c.base, c.calibre_m, vehicle_name)))
    base = tomllib.loads((MODELS_DIR / c.base / "plans" / "thesis.toml").read_text())
    plan = {"name": c.name, "vehicle": vehicle_name, "atmosphere": base["atmosphere"],
            "earth_field": base["earth_field"], "coefficients": c.truth, "trials": list(c.trials)}
    (folder / "plan.toml").write_text(dumps(plan))
    campaign = simulate(load_plan(folder / "plan.toml"), seed=c.seed)
    trials = dict(campaign.trials)
    for tid in c.noise_estimated:
        trials[tid] = dataclasses.replace(trials[tid], noise=Noise(None, None))
    for tid in c.spikes:
        t = trials[tid]
        m = t.magnetometer.values.copy()
        sigma = 20.0 * campaign.trials[tid].noise.magnetometer  # the simulated noise, given or not
        idx = np.linspace(0.1, 0.8, 4) * len(m)
        m[idx.astype(int), 1] += sigma
        trials[tid] = dataclasses.replace(t, magnetometer=dataclasses.replace(t.magnetometer, values=m))
    write_campaign(dataclasses.replace(campaign, trials=trials), folder / "campaign", overwrite=True)
    return folder / "campaign"


# ---------------------------------------------------------------------------------------
# Running and scoring
# ---------------------------------------------------------------------------------------
def _z_table(parameters: dict, truth: dict, value_key: str) -> dict:
    """Per estimated weight: estimate, sd, truth and error / sd."""
    out = {}
    for n, p in parameters.items():
        sd = p.get("sd")
        if sd is None or not math.isfinite(sd) or sd <= 0:
            out[n] = {"estimate": p.get(value_key), "sd": sd, "truth": truth[n], "z": None}
            continue
        out[n] = {"estimate": p[value_key], "sd": sd, "truth": truth[n], "z": (p[value_key] - truth[n]) / sd}
    return out


def _worst(table: dict) -> tuple[str | None, float | None]:
    zs = {n: abs(r["z"]) for n, r in table.items() if r["z"] is not None}
    if not zs:
        return None, None
    n = max(zs, key=zs.get)
    return n, zs[n]


def run_one(c: BenchCampaign, folder: Path, *, fit_only: bool, draws: int, tune: int, mach_terms: bool = False) -> dict:
    from bayesaero.pipeline import run_fit, run_sample
    from bayesaero.vehicle import default_parameters

    campaign_dir = build(c, folder)
    campaign = load_campaign(campaign_dir)
    truth = dict(campaign.truth.values)
    t = time.perf_counter()
    parameters = default_parameters(campaign.vehicle) if mach_terms else None
    fit = run_fit(campaign, "multiple", folder / ("fit-mach-terms" if mach_terms else "fit"), parameters, plots=False,
                  command="bench_campaigns")
    fit_wall = time.perf_counter() - t
    fz = _z_table(fit["parameters"], truth, "estimate")
    worst, worst_z = _worst(fz)
    result = {"what": c.what, "calibre_m": c.calibre_m, "trials": [t["id"] for t in c.trials],
              "launch_mach": sorted({t["mach0"] for t in c.trials}), "models": sorted({t["model"] for t in c.trials}),
              "noise_estimated": list(c.noise_estimated),
              "nominal_vs_truth": {n: {"nominal": float(campaign.vehicle.aero.values[n]), "truth": truth[n]}
                                   for tab in c.truth.values() for n in tab},
              "fit": {"converged": fit["converged"], "reduced_chi2": fit["reduced_chi2"], "wall_s": round(fit_wall, 1),
                      "n_estimated": len(fz), "held": {n: h.get("value") for n, h in (fit.get("held") or {}).items()},
                      "worst": worst, "max_abs_z": worst_z,
                      "n_outside_3sd": sum(1 for r in fz.values() if r["z"] is not None and abs(r["z"]) > 3.0),
                      "weights": fz}}
    if fit_only:
        return result
    t = time.perf_counter()
    diag = run_sample(campaign, folder / "posterior", draws=draws, tune=tune, chains=2, seed=0, plots=False,
                      command="bench_campaigns", init=folder / "fit" / "estimates.json",
                      progress=lambda line: print(f"  {c.name}: {line}", flush=True), progress_every_s=60.0)
    post_wall = time.perf_counter() - t
    est = json.loads((folder / "posterior" / "estimates.json").read_text())
    pz = _z_table(est["parameters"], truth, "mean")
    worst, worst_z = _worst(pz)
    n_draws = 2 * draws
    result["posterior"] = {
        "converged": diag.get("converged"), "problems": diag.get("problems", []), "wall_s": round(post_wall, 1),
        "sampling_wall_s": diag.get("wall_time_s"), "max_rhat": diag.get("max_rhat"),
        "min_ess_bulk": diag.get("min_ess_bulk"), "min_ess_tail": diag.get("min_ess_tail"),
        "settings": {k: diag.get("settings", {}).get(k) for k in ("adaptation", "target_accept")},
        "divergences": diag.get("divergences"), "divergence_fraction": (diag.get("divergences") or 0) / n_draws,
        "n_sampled": len(pz), "worst": worst, "max_abs_z": worst_z,
        "n_outside_3sd": sum(1 for r in pz.values() if r["z"] is not None and abs(r["z"]) > 3.0), "weights": pz,
        "sampler_geometry": diag.get("sampler_geometry")}
    result["targets_met"] = _met(result)
    return result


def _met(r: dict) -> dict:
    p = r["posterior"]
    T = TARGETS
    return {"fit_within_3sd": r["fit"]["n_outside_3sd"] == 0 and r["fit"]["converged"],
            "posterior_within_3sd": p["n_outside_3sd"] == 0,
            "rhat": p["max_rhat"] is not None and p["max_rhat"] <= T["max_rhat"],
            "ess": p["min_ess_bulk"] is not None and p["min_ess_bulk"] >= T["min_ess_bulk"],
            "divergences": p["divergence_fraction"] < T["max_divergence_fraction"],
            "wall": p["wall_s"] + r["fit"]["wall_s"] <= T["max_posterior_wall_s"]}


def markdown_table(doc: dict) -> str:
    """The table of docs/BAYES.md from a ``campaigns.json`` document (``--table``).

    ESS is rounded down and R-hat up, as the targets are judged: an ESS of 399.5 shows as
    399, never as 400, and an R-hat of 1.01004 as 1.0101, never as 1.0100.
    """
    rows = ["| campaign | fit of the Mach terms (before): max \\|z\\| | default fit: weights, held, max \\|z\\| | "
            "posterior: weights, max \\|z\\| | R-hat | min ESS bulk | divergences | wall (fit + posterior) |",
            "|---|---|---|---|---|---|---|---|"]
    before = doc.get("fit-mach-terms", {})
    for c in CAMPAIGNS:
        r = doc["campaigns"].get(c.name)
        b = before.get(c.name)
        # a campaign measured on another day than the file's run is dated in its row
        day = (r or {}).get("machine", {}).get("date", "")[:10]
        name = c.name + (f" ({day})" if day and day != doc.get("machine", {}).get("date", "")[:10] else "")
        old = "-" if b is None else f"{b['max_abs_z']:.1f} ({b['worst']}; {b['n_outside_3sd']} of {b['n_estimated']} outside 3 sd)"
        f = r["fit"] if r is not None else doc.get("fit", {}).get(c.name)
        if f is None:
            rows.append(f"| {name} | {old} | not run | | | | | |")
            continue
        fit = f"{f['n_estimated']}, {len(f['held'])}, {f['max_abs_z']:.2f} ({f['worst']})"
        p = None if r is None else r.get("posterior")
        if p is None:
            rows.append(f"| {name} | {old} | {fit} | not run | | | | |")
            continue
        rows.append(f"| {name} | {old} | {fit} | {p['n_sampled']}, {p['max_abs_z']:.2f} ({p['worst']}) | "
                    f"{math.ceil(p['max_rhat'] * 1e4) / 1e4:.4f} | {math.floor(p['min_ess_bulk'])} | {p['divergences']} "
                    f"({100 * p['divergence_fraction']:.2f} %) | {f['wall_s'] + p['wall_s']:.0f} s |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "_campaigns"), help="result folders (resumable)")
    ap.add_argument("--out", default=str(Path(__file__).with_name("campaigns.json")))
    ap.add_argument("--only", default=None, help="comma-separated campaign names")
    ap.add_argument("--fit-only", action="store_true", help="the multiple fits only (no posterior)")
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--tune", type=int, default=1000)
    ap.add_argument("--again", action="store_true", help="recompute finished campaigns")
    ap.add_argument("--mach-terms", dest="mach_terms", action="store_true",
                    help="with --fit-only: the fit of the Mach terms alone, incidence terms held (the default before issue 12)")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out and stop")
    args = ap.parse_args(argv)
    if args.table:
        print(markdown_table(json.loads(Path(args.out).read_text())))
        return 0
    from run import machine_info

    names = [c.name for c in CAMPAIGNS]
    chosen = names if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        ap.error(f"unknown campaign(s) {', '.join(unknown)}; known: {', '.join(names)}")
    work = Path(args.work)
    out = Path(args.out)
    doc = json.loads(out.read_text()) if out.exists() else {}
    doc.setdefault("campaigns", {})
    if args.mach_terms and not args.fit_only:
        ap.error("--mach-terms goes with --fit-only")
    mode = ("fit-mach-terms" if args.mach_terms else "fit") if args.fit_only else f"fit+posterior {args.draws}x{args.tune}"
    for c in CAMPAIGNS:
        if c.name not in chosen:
            continue
        folder = work / c.name
        done = folder / f"result-{mode.replace(' ', '-').replace('+', '_')}.json"
        if done.exists() and not args.again:
            result = json.loads(done.read_text())
            print(f"{c.name}: reused {done}")
        else:
            print(f"{c.name}: {c.what}", flush=True)
            result = run_one(c, folder, fit_only=args.fit_only, draws=args.draws, tune=args.tune, mach_terms=args.mach_terms)
            result["mode"] = mode
            # campaigns of one file may be measured on other days, machines and code
            result["machine"] = machine_info()
            write_text_atomic(done, json.dumps(result, indent=1, allow_nan=False))
        f = result["fit"]
        line = (f"{c.name}: fit {len(f['weights'])} weights, max |z| {f['max_abs_z']:.2f} ({f['worst']}), "
                f"chi2 {f['reduced_chi2']:.3f}, {f['wall_s']:.0f} s")
        if "posterior" in result:
            p = result["posterior"]
            line += (f"; posterior {p['n_sampled']} weights, max |z| {p['max_abs_z']:.2f} ({p['worst']}), "
                     f"R-hat {p['max_rhat']:.4f}, ESS {p['min_ess_bulk']:.0f}, {p['divergences']} div, {p['wall_s']:.0f} s")
        print(line, flush=True)
        if args.fit_only:  # beside the full results, never over them
            doc.setdefault(mode, {})[c.name] = {k: v for k, v in result["fit"].items() if k != "weights"}
        else:
            doc["campaigns"][c.name] = result
        doc["targets"] = TARGETS
        # The file-wide machine is that of the campaigns measured before each carried its own
        # (2026-12-23): overwriting it would re-date their rows with this run's machine.
        doc.setdefault("machine", machine_info())
        write_text_atomic(out, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
