"""Sections of the results folders: identifiability, fit, posterior, sensitivity; and the
provenance of every input.

Each folder kind is one :func:`~bayesaero.report.document.folder_section` function,
recognised by the files it contains. The posterior's Bayesian plots (rank, forest, pair
plot of the most correlated weights, posterior predictive check) are arviz-plots'
(``arviz_plots``, matplotlib backend); the thesis-style figures are ours
(:mod:`bayesaero.report.identifiability`, :mod:`bayesaero.report.posterior`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..blocks import (Block, ReportContext, ResultFolder, Section, TableBlock, bullets, figure, folder_section,
                        report_section, text)


def _strategy(path: Path) -> str | None:
    import json

    try:
        return json.loads((path / "estimates.json").read_text(encoding="utf-8")).get("strategy")
    except (OSError, ValueError, AttributeError):
        return None


# ----------------------------------------------------------------------------- identifiability


@folder_section("identifiability", title="Identifiability", files=("identifiability.json",), order=50)
def identifiability_section(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
    """gamma_K against K, the sensitivity measures and the verdict (thesis figures 3.4, 3.5)."""
    from ..identifiability import plot_collinearity, plot_sensitivity_measures

    d = folder.json("identifiability.json")
    col = d.get("collinearity") or {}
    blocks: list[Block] = [text(
        f"A posteriori identifiability ({d.get('stage') or 'combined'} stage, outputs {', '.join(d.get('outputs', []))},"
        f" normalization {d.get('normalization')}): identifiable subset {', '.join(d.get('identifiable_subset') or [])}"
        f" (γ = {d.get('identifiable_gamma', float('nan')):.3g}, {d.get('identifiable_class', '')}, bound "
        f"{d.get('gamma_max')}); insensitive (fail C1): {', '.join(d.get('insensitive') or []) or 'none'}. "
        f"Fisher information rank {(d.get('fim') or {}).get('rank')} of {(d.get('fim') or {}).get('n_parameters')}.")]
    blocks.append(figure(f"{folder.id}-collinearity", "Collinearity index γ_K of the best subset of each size K "
                         "(thesis figure 3.5); dotted: the thresholds of eq. 3.17; circled: the identifiable subset.",
                         lambda: {"by_size": col["by_size"], "thresholds": col.get("thresholds"),
                                  "identifiable_subset": d.get("identifiable_subset")},
                         lambda x: plot_collinearity(x["by_size"], thresholds=x["thresholds"],
                                                     identifiable_subset=x["identifiable_subset"])))
    c1 = d.get("c1") or {}
    blocks.append(figure(f"{folder.id}-measures", "Sensitivity measures per parameter and output (thesis figure "
                         "3.4); red labels: insensitive parameters.",
                         lambda: {"measures": d["measures"], "measure": c1.get("measure", "msqr"),
                                  "threshold": c1.get("threshold") if c1.get("normalization") == d.get("normalization")
                                  else None, "insensitive": d.get("insensitive") or []},
                         lambda x: plot_sensitivity_measures(x["measures"], measure=x["measure"],
                                                             threshold=x["threshold"], insensitive=x["insensitive"])))
    rows = [[b["k"], b.get("gamma"), ", ".join(b.get("best_subset") or [])] for b in col.get("by_size", [])]
    blocks.append(TableBlock(f"{folder.id}-gamma", ["K", "γ_K", "best subset"], rows, "Best subset per size"))
    if d.get("notes"):
        blocks.append(bullets(d["notes"]))
    return blocks


# ----------------------------------------------------------------------------- fit


@folder_section("fit", title="Least-squares fit", files=("estimates.json",), order=60,
                accepts=lambda p: _strategy(p) in ("single", "multiple"))
def fit_section(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
    """Convergence, costs per trial (J/N of thesis tables 4.1/4.2), noise, stability, correlation."""
    from ..posterior import plot_posterior_correlation

    est = folder.json("estimates.json")
    blocks: list[Block] = [text(
        f"{est.get('strategy')} fit {'converged' if est.get('converged') else 'NOT converged'}"
        f"{' (' + str(est['message']).rstrip('.') + ')' if est.get('message') else ''}; iterations {est.get('iterations')}"
        + (f", function evaluations {est['nfev']}" if est.get("nfev") is not None else "")
        + (f", reduced χ² {est['reduced_chi2']:.3g}" if isinstance(est.get("reduced_chi2"), float) else "")
        + (f", collinearity index of the fitted weights {est['collinearity_index']:.3g}"
           if isinstance(est.get("collinearity_index"), float) else "")
        + (f", Σ J/N (radar) {est['JN']:.4g} (m/s)²" if isinstance(est.get("JN"), float) else "") + ".")]
    if est.get("note"):
        blocks.append(text(str(est["note"])))
    cost, noise = est.get("cost") or {}, est.get("noise") or {}
    rows = []
    for tid, t in (est.get("trials") or {}).items():
        c, n, s = cost.get(tid) or {}, noise.get(tid) or {}, t.get("stability") or {}
        rows.append([tid, t.get("mach_mean"), t.get("alpha_t_mean_deg"), c.get("radar_per_sample"),
                     c.get("magnetometer_per_sample"), c.get("radar_chi2_per_sample"),
                     c.get("magnetometer_chi2_per_sample"), n.get("radar_m_s"), n.get("magnetometer"),
                     s.get("statically_stable"), s.get("dynamically_stable")])
    blocks.append(TableBlock(f"{folder.id}-costs", ["trial", "mean Mach", "mean αt (deg)", "radar J/N ((m/s)²)",
                                                    "mag. J/N", "radar χ²/N", "mag. χ²/N", "σ radar (m/s)",
                                                    "σ mag.", "statically stable", "dynamically stable"], rows,
                             "Costs per sample (thesis tables 4.1/4.2), noise and stability along each flight"))
    undetermined = [(n, p.get("reason", "")) for n, p in (est.get("parameters") or {}).items()
                    if isinstance(p, dict) and p.get("sd") is None]
    if undetermined:
        blocks.append(TableBlock(f"{folder.id}-undetermined", ["weight", "reason"], undetermined,
                                 "Weights the data do not determine"))
    corr = est.get("correlation") or {}
    weights = [n for n in corr.get("names", []) if "." not in n]
    if len(weights) > 1:
        def data():
            idx = [corr["names"].index(n) for n in weights]
            m = np.array([[np.nan if corr["matrix"][i][j] is None else corr["matrix"][i][j] for j in idx]
                          for i in idx], float)
            return {"names": weights, "correlation": m}
        blocks.append(figure(f"{folder.id}-correlation", "Correlation of the fitted weights (Cramér-Rao).", data,
                             lambda x: plot_posterior_correlation(x["correlation"], x["names"],
                                                                  title="Correlation of the least-squares estimates")))
    if est.get("strategy") == "single":
        rows = [[tid, name, e.get("estimate"), e.get("sd"), t.get("mach_mean")]
                for tid, t in (est.get("trials") or {}).items() for name, e in (t.get("coefficients") or {}).items()]
        blocks.append(TableBlock(f"{folder.id}-single", ["trial", "coefficient", "estimate", "sd", "mean Mach"], rows,
                                 "Single fits: coefficients at each trial's mean Mach number"))
    return blocks


# ----------------------------------------------------------------------------- posterior


def worst_weights(diag: Mapping[str, Any], names: Sequence[str], n: int = 6) -> list[str]:
    """The ``n`` weights of ``names`` with the largest R-hat (``diagnostics.json`` ``rhat``)."""
    rh = diag.get("rhat") or {}

    def r(w: str) -> float:
        v = rh.get(f"aero[{w}]", rh.get(w))
        return float(v) if isinstance(v, (int, float)) else -np.inf
    return sorted(names, key=r, reverse=True)[:n]


def most_correlated(ident: Mapping[str, Any], n: int = 4) -> list[str]:
    """Up to ``n`` weights taken pair by pair in order of decreasing |posterior correlation|."""
    names = list(ident["names"])
    C = np.nan_to_num(np.abs(np.asarray(ident["correlation"], float)))
    iu, ju = np.triu_indices(len(names), 1)  # each pair once, (i < j)
    out: list[str] = []
    for k in np.argsort(-C[iu, ju], kind="stable"):
        i, j = iu[k], ju[k]
        for k in (i, j):
            if names[k] not in out and len(out) < n:
                out.append(names[k])
        if len(out) >= n:
            break
    return out


def _arviz(plot: str, *args: Any, **kwargs: Any) -> Any:
    """The matplotlib Figure of ``arviz_plots.<plot>(*args, backend="matplotlib", **kwargs)``.

    arviz-plots' own deprecation notices (xarray's renamed methods it still calls) are
    silenced here: they are not ours to fix and would fail a run with warnings as errors.
    """
    import warnings

    import arviz_plots as azp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        pc = getattr(azp, plot)(*args, backend="matplotlib", **kwargs)
    fig = pc.get_viz("figure")
    fig = fig.item() if hasattr(fig, "item") else fig
    return getattr(fig, "figure", fig)


def _standardized_tree(folder: ResultFolder, names: Sequence[str]) -> Any:
    """The posterior of ``names`` in units of the start's scale around its centre:
    ``(weight - centre) / scale`` (``constant_data``: the least-squares estimate and sd)."""
    import xarray as xr

    tree = folder.datatree
    a = tree["posterior"]["aero"].sel(parameter=list(names))
    cd = tree["constant_data"].to_dataset() if "constant_data" in tree.children else None
    if cd is not None and "center_aero" in cd:
        c = cd["center_aero"].rename(free_parameter="parameter").sel(parameter=list(names))
        s = cd["scale_aero"].rename(free_parameter="parameter").sel(parameter=list(names))
        a = (a - c) / s
    return xr.DataTree.from_dict({"posterior": xr.Dataset({"aero": a})})


def arviz_rank(folder: ResultFolder, names: Sequence[str]) -> Any:
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    return _arviz("plot_rank", folder.datatree, var_names=["aero"], coords={"parameter": list(names)},
                  col_wrap=cols, figure_kwargs={"figsize": (4.2 * cols, 3.4 * rows)})


def arviz_forest(folder: ResultFolder, names: Sequence[str]) -> Any:
    return _arviz("plot_forest", _standardized_tree(folder, names), var_names=["aero"], combined=False,
                  figure_kwargs={"figsize": (8.0, 1.2 + 0.32 * len(names))})


def arviz_pair(folder: ResultFolder, names: Sequence[str]) -> Any:
    n = len(names)
    return _arviz("plot_pair", folder.datatree, var_names=["aero"], coords={"parameter": list(names)},
                  marginal=True, marginal_kind="kde", figure_kwargs={"figsize": (2.6 * n, 2.4 * n)})


#: Predicted curves drawn per panel by the posterior predictive check (ArviZ's default).
PPC_CURVES = 50


def arviz_ppc(folder: ResultFolder, var_names: Sequence[str]) -> Any:
    # A short posterior holds fewer predictive draws than ArviZ's default 50 curves, which
    # ArviZ would warn about (and the report's warnings-as-failures would drop the figure).
    pp = folder.datatree["posterior_predictive"]
    n = int(pp.sizes.get("chain", 1) * pp.sizes.get("draw", 1))
    return _arviz("plot_ppc_dist", folder.datatree, var_names=list(var_names), num_samples=min(PPC_CURVES, n))


@folder_section("sample", title="Posterior", files=("posterior.nc", "diagnostics.json", "estimates.json"), order=70)
def posterior_section(folder: ResultFolder, ctx: ReportContext) -> list[Section]:
    """Convergence (R-hat, ESS, divergences), the ArviZ plots, posterior identifiability, hierarchy."""
    from ..posterior import plot_contraction, plot_posterior_correlation

    est = folder.json("estimates.json")
    diag = folder.json("diagnostics.json")
    ident = folder.json("posterior_identifiability.json") or {}
    s = diag.get("settings") or {}
    ok = bool(diag.get("converged"))
    free = [n for n, p in (est.get("parameters") or {}).items() if not p.get("fixed")]
    conv: list[Block] = [text(
        f"Posterior {'converged' if ok else 'NOT converged: ' + '; '.join(diag.get('problems') or [])}. "
        f"{s.get('chains')} chains × {s.get('draws')} draws after {s.get('tune')} tuning steps ({s.get('sampler')}, "
        f"seed {s.get('seed')}); worst R-hat {diag.get('max_rhat', float('nan')):.4g}, smallest ESS bulk "
        f"{diag.get('min_ess_bulk', float('nan')):.4g}, tail {diag.get('min_ess_tail', float('nan')):.4g}; "
        f"{diag.get('divergences')} divergent transitions ({100 * float(diag.get('divergence_fraction') or 0):.2f} %); "
        f"wall time {diag.get('wall_time_s', float('nan')):.1f} s. Likelihood {est.get('likelihood')}; started from "
        f"{est.get('start')}.")]
    if diag.get("warnings"):
        conv.append(bullets(f"warning: {w}" for w in diag["warnings"]))
    rh, eb, et = diag.get("rhat") or {}, diag.get("ess_bulk") or {}, diag.get("ess_tail") or {}
    worst = sorted(rh, key=lambda k: -(rh[k] if isinstance(rh[k], (int, float)) else -np.inf))[:12]
    conv.append(TableBlock(f"{folder.id}-rhat", ["variable", "R-hat", "ESS bulk", "ESS tail"],
                           [[k, rh.get(k), eb.get(k), et.get(k)] for k in worst], "The variables of largest R-hat"))
    cov = diag.get("predictive_coverage_90")
    if cov:
        chans = list(next(iter(cov.values())))
        conv.append(TableBlock(f"{folder.id}-coverage", ["trial", *chans], [[t, *(c.get(k) for k in chans)]
                                                                              for t, c in cov.items()],
                               "Share of the measurements inside the 90 % posterior predictive band"))
    if free:
        sel = worst_weights(diag, free)
        conv.append(figure(f"{folder.id}-rank", "Rank plots (ArviZ, fractional-rank Δ-ECDF per chain) of the weights of "
                           "largest R-hat: every chain inside the envelope means the chains agree.",
                           lambda: {"names": sel}, lambda x: arviz_rank(folder, x["names"])))
        conv.append(figure(f"{folder.id}-forest", "Forest plot (ArviZ) of every sampled weight per chain, in units of "
                           "the least-squares sd around the least-squares estimate (the sampler's start and scale): "
                           "0 is the fit, ±1 its 1σ.", lambda: {"names": free},
                           lambda x: arviz_forest(folder, x["names"])))
    out = [Section(f"{folder.id}-convergence", "Convergence", conv)]

    idb: list[Block] = []
    if ident:
        pair = most_correlated(ident) if len(ident.get("names", [])) > 1 else []
        if len(pair) >= 2:
            idb.append(figure(f"{folder.id}-pair", f"Pair plot (ArviZ) of the most correlated weights "
                              f"({', '.join(pair)}).", lambda: {"names": pair},
                              lambda x: arviz_pair(folder, x["names"])))
        idb.append(figure(f"{folder.id}-correlation", "Posterior correlation of the sampled weights.",
                          lambda: {"names": ident["names"], "correlation": np.asarray(ident["correlation"], float)},
                          lambda x: plot_posterior_correlation(x["correlation"], x["names"])))
        idb.append(figure(f"{folder.id}-contraction", "Posterior contraction 1 − var_post / var_prior (below 0.1: the "
                          "prior decides).", lambda: dict(ident["contraction"]), plot_contraction))
        ps = ident.get("power_scaling") or {}
        con = ident.get("contraction") or {}
        idb.append(TableBlock(f"{folder.id}-power-scaling", ["weight", "contraction", "prior sensitivity",
                                                             "likelihood sensitivity", "prior offset (sd)", "verdict"],
                              [[n, con.get(n), (ps.get("prior") or {}).get(n), (ps.get("likelihood") or {}).get(n),
                                (ps.get("prior_offset_sd") or {}).get(n), (ps.get("diagnosis") or {}).get(n)]
                               for n in ident.get("names", [])],
                              f"Contraction and power-scaling sensitivity ({ps.get('method', 'not computed')}; "
                              f"threshold {ps.get('threshold', '')})"))
        cn = ident.get("condition_numbers") or {}
        if cn:
            idb.append(TableBlock(f"{folder.id}-condition", ["K", "best cond.", "best subset", "worst cond.",
                                                             "worst subset"],
                                  [[int(k), v["best"][0], ", ".join(v["best"][1]), v["worst"][0],
                                    ", ".join(v["worst"][1])] for k, v in cn.items()],
                                  "Condition numbers of posterior correlation sub-matrices (the analogue of γ_K)"))
    tree = folder.datatree
    if tree is not None and "posterior_predictive" in tree.children:
        radar = [v for v in tree["posterior_predictive"].data_vars if str(v).startswith("radar_")]
        if radar:
            idb.append(figure(f"{folder.id}-ppc", "Posterior predictive check (ArviZ): distribution of the radar "
                              "velocity samples of each trial, predicted (thin) against measured (thick).",
                              lambda: {"var_names": radar}, lambda x: arviz_ppc(folder, x["var_names"])))
    if idb:
        out.append(Section(f"{folder.id}-identifiability", "Posterior identifiability and predictive check", idb))
    hier = est.get("hierarchy") or {}
    hb: list[Block] = []
    for n, h in hier.items():
        hb.append(TableBlock(f"{folder.id}-hierarchy-{n}", ["model", "trials", "mean", "sd", "deviation"],
                             [[m, h["trials_per_model"].get(m), e["mean"], e["sd"], h["deviation"][m]["mean"]]
                              for m, e in h["per_model"].items()],
                             f"Per-model {n} (partial pooling; scale τ = {h['tau']['mean']:.3g} ± {h['tau']['sd']:.3g})"))
    if hb:
        out.append(Section(f"{folder.id}-hierarchy", "Hierarchy", hb))
    return out


# ----------------------------------------------------------------------------- sensitivity


@folder_section("sensitivity", title="Prior sensitivity", files=("sensitivity.json",), order=80)
def sensitivity_section(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
    """How far each weight moves per prior variant, in baseline sds."""
    from ..posterior import plot_prior_sensitivity

    d = folder.json("sensitivity.json")
    lim = d.get("limits") or {}
    blocks: list[Block] = [text(
        f"{len(d.get('variants', []))} variants ({d.get('method')}), baseline '{d.get('baseline')}'. Prior-sensitive "
        f"weights (shift > {lim.get('shift_sd')} sd or sd ratio beyond {lim.get('sd_ratio')}): "
        f"{', '.join(d.get('prior_sensitive') or []) or 'none'}.")]
    blocks.append(figure(f"{folder.id}-shifts", "Shift of each weight's posterior mean per variant, in baseline "
                         "posterior sds (shaded: the limit).", lambda: d, plot_prior_sensitivity))
    variants = [v for v in d.get("variants", []) if v != d.get("baseline")]
    ratio = d.get("sd_ratio") or {}
    rows = [[n, *((d.get("shift_sd") or {}).get(v, {}).get(n) for v in variants),
             *((ratio.get(v) or {}).get(n) for v in variants)] for n in d.get("parameters", [])]
    blocks.append(TableBlock(f"{folder.id}-table", ["weight", *(f"shift {v} (sd)" for v in variants),
                                                    *(f"sd ratio {v}" for v in variants)], rows,
                             "Shifts and sd ratios against the baseline"))
    return blocks


@folder_section("leave-one-out", title="Leave-one-trial-out", files=("loo.json",), order=82)
def leave_one_out_section(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
    """Each trial predicted from the posterior of the others: scores, the verdict, what each trial moves."""
    from ..posterior import plot_leave_one_out

    d = folder.json("loo.json")
    named = d.get("disagreeing") or []
    frac = float(d.get("condition_fraction") or 1.0)
    how = ("its x0 estimated from its own samples at every draw of the others' weights, every sample scored"
           if frac >= 1.0 else f"its x0 from the first {100 * frac:.0f} % of its free flight, the rest scored")
    blocks: list[Block] = [text(
        f"{len(d.get('trials', []))} trials, each predicted from the {d.get('method')} posterior of the others "
        f"({how}; {d.get('predictive_draws')} draws). Rule: {d.get('rule')}. "
        + (f"Disagreeing: {', '.join(named)} (worst {d.get('worst')})." if named else "No trial disagrees."))]
    blocks.append(figure(f"{folder.id}-scores", "Left: held-out surprise per sample (log predictive density less "
                         "what the prediction expects of itself) minus the other trials' median, nats; dashed: the "
                         "limit. Right: share of each channel's samples in the 90 % predictive interval; dashed: "
                         "the limit. Red: disagreeing trials.", lambda: d, plot_leave_one_out))
    rows = []
    for t in d.get("trials", []):
        v = (d.get("per_trial") or {}).get(t)
        sc = (d.get("scores") or {}).get(t)
        if v is None or sc is None:
            rows.append([t, "failed", (d.get("failed") or {}).get(f"without-{t}"), None, None, None, None])
            continue
        ch = sc["channels"]
        rows.append([t, "disagrees" if v["disagrees"] else "", v["surprise_per_sample"], v["gap"], v["coverage_90"],
                     ", ".join(f"{c} {ch[c]['coverage_90']:.2f}" for c in ch if ch[c].get("n")),
                     sc["pooled"]["lpd"]])
    blocks.append(TableBlock(f"{folder.id}-table", ["trial", "verdict", "surprise (nats/sample)",
                                                    "minus others' median", "90 % coverage", "per channel",
                                                    "held-out lpd (nats)"], rows, "Held-out scores per trial"))
    infl = d.get("influence") or {}
    if infl:
        names = sorted({n for v in infl.values() for n in v})
        blocks.append(TableBlock(f"{folder.id}-influence", ["left out", *names],
                                 [[t, *(infl[t].get(n) for n in names)] for t in infl],
                                 "Shift of each weight's posterior mean when the trial is left out, in sds of the "
                                 "posterior of all trials"))
    return blocks


@folder_section("design", title="Next shots (experiment design)", files=("design.json",), order=85)
def design_folder_section(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
    """The chosen shots, the ranking of every candidate, the existing trials' contributions, the coverage plot."""
    from ..design import design_summary, design_tables, plot_coverage

    d = folder.json("design.json")
    blocks: list[Block] = [text(design_summary(d))]
    blocks.append(figure(f"{folder.id}-coverage", "(Mach, alpha_t) along the existing trials and the chosen shots.",
                         lambda: d, plot_coverage))
    blocks += [TableBlock(f"{folder.id}-{tid}", headers, rows, title)
               for tid, title, headers, rows in design_tables(d)]
    return blocks


# ----------------------------------------------------------------------------- provenance

PROVENANCE_KEYS = ("command", "bayesaero", "seed", "created", "python", "numpy", "scipy", "numba", "pymc",
                   "pytensor", "arviz", "nutpie")


@report_section("provenance", title="Provenance of the inputs", order=100)
def provenance_section(ctx: ReportContext) -> list[Block]:
    """Command, versions and seed of every input (the campaign's too)."""
    rows = []
    sources: list[tuple[str, Mapping[str, Any]]] = []
    if ctx.campaign_path is not None:
        from ..blocks import read_json

        p = ctx.campaign_path / "provenance.json"
        sources.append((f"{ctx.campaign_path.name} (campaign)", read_json(p) if p.is_file() else {}))
    sources += [(f.label, f.provenance) for f in ctx.folders]
    for label, prov in sources:
        rows.append([label, *(prov.get(k) if prov.get(k) is not None else ("" if k != "seed" else "none")
                              for k in PROVENANCE_KEYS)])
    return [text("What produced each input: the command (re-run it with the same seed and versions for the same "
                 "numbers), the package versions and the seed ('none': the result draws no random numbers)."),
            TableBlock("provenance", ["input", *PROVENANCE_KEYS], rows)]


__all__ = ["arviz_forest", "arviz_pair", "arviz_ppc", "arviz_rank", "fit_section", "identifiability_section",
           "leave_one_out_section", "most_correlated", "posterior_section", "provenance_section", "sensitivity_section",
           "worst_weights"]
