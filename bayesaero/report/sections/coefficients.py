"""Coefficient sections: each coefficient against Mach and against alpha_t with its bands,
CNa, and the table of the estimated weights (thesis figures 4.11, 4.12, 4.29-4.34, 4.33).

Bands: 90 % credible bands from the posterior draws (``posterior.nc``), ±1σ Cramér-Rao
bands of a multiple fit (its ``sd`` and ``correlation`` in ``estimates.json``, delta
method: coefficients are linear in the weights). Also drawn: the prior's 90 % band
(``prior`` group of ``posterior.nc``), the vehicle file's nominal tables, the CFD/PRODAS
prior curves (``models/priors``), the truth of a simulated campaign, the Cmq envelope of
the vehicle file and the single fits' values at their mean Mach numbers.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...aero import TERM_DESCRIPTIONS, split_parameter_name
from ..blocks import (ESTIMATES_TABLE, Block, ReportContext, ResultFolder, TableBlock, figure, report_section,
                        text)
from .campaign import estimate_values, flight_range

#: Points of the Mach and alpha_t grids of the curves.
N_GRID = 50
#: Posterior draws used for the bands (thinned evenly).
MAX_DRAWS = 2000
_LEVEL_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")


# ----------------------------------------------------------------------------- sources


def fit_folders(ctx: ReportContext, strategy: str = "multiple") -> list[ResultFolder]:
    return [f for f in ctx.of_kind("fit") if (f.json("estimates.json") or {}).get("strategy") == strategy]


def fit_covariance(estimates: Mapping[str, Any], names: Sequence[str]) -> np.ndarray:
    """Covariance of the weights ``names`` from a fit's ``sd`` and ``correlation``.

    Held weights and undetermined ones (``sd`` null) count as exact (zero rows).
    """
    params = estimates.get("parameters") or {}
    sd = np.array([float((params.get(n) or {}).get("sd") or 0.0) for n in names])
    corr = estimates.get("correlation") or {}
    cn = list(corr.get("names") or [])
    cm = corr.get("matrix") or []
    idx = [cn.index(n) if n in cn else None for n in names]
    R = np.eye(len(names))
    for i, a in enumerate(idx):
        for j, b in enumerate(idx):
            if a is not None and b is not None and i != j:
                v = cm[a][b]
                R[i, j] = float(v) if v is not None else 0.0
    return R * np.outer(sd, sd)


def posterior_draws(ctx: ReportContext, folder: ResultFolder, group: str = "posterior") -> tuple[list[str], np.ndarray]:
    """``(parameter names, draws (n, p))`` of the aerodynamic weights in ``posterior.nc``."""
    def compute():
        tree = folder.datatree
        if tree is None or group not in tree.children:
            return None
        a = tree[group]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter")
        step = max(1, a.shape[0] // MAX_DRAWS)
        return [str(p) for p in a["parameter"].values], np.asarray(a.values[::step], float)
    return ctx.cached(("draws", folder.path, group), compute)


def _grid(ctx: ReportContext) -> dict[str, Any]:
    r = flight_range(ctx)
    lo, hi = r["mach_min"], r["mach_max"]
    pad = 0.03 * max(hi - lo, 0.1)
    amax = float(math.ceil(r["alpha_t_max_deg"]))
    levels = sorted({0.0, float(round(amax / 2)), amax})
    mid = 0.5 * (lo + hi)
    return {"mach": np.linspace(lo - pad, hi + pad, N_GRID), "alpha_t_deg": levels,
            "alpha_grid_deg": np.linspace(0.0, amax, N_GRID),
            "mach_levels": sorted({round(lo + 0.1 * (hi - lo), 2), round(mid, 2), round(hi - 0.1 * (hi - lo), 2)})}


def _designs(aero, c: str, g: Mapping[str, Any], names: Sequence[str]) -> dict[str, np.ndarray]:
    """Design matrices of ``c`` on the two panels: ``vs_mach`` (n_alpha * n_mach, p), ``vs_alpha``."""
    M, A = np.meshgrid(g["mach"], np.radians(g["alpha_t_deg"]))
    Ma, Aa = np.meshgrid(g["mach_levels"], np.radians(g["alpha_grid_deg"]), indexing="ij")
    return {"vs_mach": aero.design(c, M.ravel(), A.ravel(), names),
            "vs_alpha": aero.design(c, Ma.ravel(), Aa.ravel(), names)}


def _shape(g, panel: str) -> tuple[int, int]:
    return ((len(g["alpha_t_deg"]), len(g["mach"])) if panel == "vs_mach"
            else (len(g["mach_levels"]), len(g["alpha_grid_deg"])))


def _curve(aero, vector: np.ndarray, names, c, g) -> dict[str, np.ndarray]:
    return {p: (G @ vector).reshape(_shape(g, p)) for p, G in _designs(aero, c, g, names).items()}


def coefficient_data(ctx: ReportContext, coefficient: str) -> dict[str, Any]:
    """Everything the figure of one coefficient draws (see the module docstring).

    Returns
    -------
    dict
        ``mach`` (grid), ``alpha_t_deg`` (levels of the left panel), ``alpha_grid_deg``,
        ``mach_levels`` (of the right panel); ``sources``: label -> ``{"band", "center",
        "lower", "upper"}`` with per panel (``"vs_mach"``: (n_alpha, n_mach),
        ``"vs_alpha"``: (n_mach_levels, n_alpha_grid)) arrays; optional ``prior``
        (90 % band), ``nominal``, ``truth`` (curves per panel), ``cfd`` (prior curves),
        ``envelope`` and ``single`` (single-fit values).
    """
    c_ = ctx.campaign
    aero = c_.vehicle.aero
    names = list(aero.parameter_names)
    g = _grid(ctx)
    out: dict[str, Any] = {"coefficient": coefficient, **g, "sources": {}}
    for f in ctx.of_kind("sample"):
        d = posterior_draws(ctx, f)
        if d is None:
            continue
        pn, draws = d
        D = _designs(aero, coefficient, g, pn)
        src: dict[str, Any] = {"band": "90 % credible", "kind": "posterior"}
        for p, G in D.items():
            q = np.quantile(draws @ G.T, [0.05, 0.5, 0.95], axis=0)
            src["lower"], src["center"], src["upper"] = (src.get("lower", {}), src.get("center", {}),
                                                         src.get("upper", {}))
            for key, row in zip(("lower", "center", "upper"), q):
                src[key][p] = row.reshape(_shape(g, p))
        out["sources"][f"posterior ({f.path.name})"] = src
        pr = posterior_draws(ctx, f, "prior")
        if pr is not None and "prior" not in out:
            Dp = _designs(aero, coefficient, g, pr[0])
            qs = {p: np.quantile(pr[1] @ G.T, [0.05, 0.95], axis=0) for p, G in Dp.items()}
            out["prior"] = {"lower": {p: q[0].reshape(_shape(g, p)) for p, q in qs.items()},
                            "upper": {p: q[1].reshape(_shape(g, p)) for p, q in qs.items()}}
    for f in fit_folders(ctx):
        est = f.json("estimates.json")
        values = aero.with_values(estimate_values(est, aero)).vector
        cov = fit_covariance(est, names)
        src = {"band": "±1σ Cramér-Rao", "kind": "fit", "center": {}, "lower": {}, "upper": {}}
        for p, G in _designs(aero, coefficient, g, names).items():
            center = G @ values
            sd = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", G, cov, G), 0.0))
            src["center"][p] = center.reshape(_shape(g, p))
            src["lower"][p] = (center - sd).reshape(_shape(g, p))
            src["upper"][p] = (center + sd).reshape(_shape(g, p))
        out["sources"][f"multiple fit ({f.path.name})"] = src
    if coefficient in aero.tables:
        out["nominal"] = _curve(aero, aero.vector, names, coefficient, g)
    if c_.truth is not None and coefficient in c_.truth.tables:
        out["truth"] = _curve(c_.truth, c_.truth.vector, list(c_.truth.parameter_names), coefficient, g)
    cfd = _prior_curves(c_.vehicle).get(coefficient)
    if cfd:
        out["cfd"] = cfd
    env = (c_.vehicle.extra.get("envelope") or {}).get(coefficient)
    if env:
        m = np.asarray(env.get("mach", [g["mach"][0], g["mach"][-1]]), float)
        out["envelope"] = {"mach": m, "lower": np.broadcast_to(np.asarray(env["lower"], float), m.shape),
                           "upper": np.broadcast_to(np.asarray(env["upper"], float), m.shape)}
    single = {"mach": [], "estimate": [], "sd": [], "trials": []}
    for f in fit_folders(ctx, "single"):
        for tid, t in (f.json("estimates.json").get("trials") or {}).items():
            e = (t.get("coefficients") or {}).get(coefficient)
            if e and isinstance(e.get("estimate"), (int, float)):
                single["mach"].append(t["mach_mean"])
                single["estimate"].append(e["estimate"])
                single["sd"].append(e.get("sd"))
                single["trials"].append(tid)
    if single["mach"]:
        out["single"] = single
    return out


def _prior_curves(vehicle) -> dict[str, dict]:
    """The CFD/PRODAS ``[curves.<C>]`` of the vehicle's prior file ({} when it has none)."""
    from ...problem.priors import load_prior_tables, prior_file

    return load_prior_tables(prior_file(vehicle))


def _limits(data: Mapping[str, Any], panel: str) -> tuple[float, float] | None:
    """y range of what was estimated or is known on a panel (the prior band may be far wider)."""
    vals = []
    for s in data["sources"].values():
        vals += [np.ravel(s["lower"][panel]), np.ravel(s["upper"][panel])]
    for key in ("truth", "nominal"):
        if key in data:
            vals.append(np.ravel(data[key][panel]))
    if panel == "vs_mach" and "single" in data:
        vals.append(np.asarray(data["single"]["estimate"], float))
    if panel == "vs_mach" and "cfd" in data:  # the prior curve's points over the flown Mach range
        m = np.asarray(data["cfd"]["mach"], float)
        inside = (m >= np.min(data["mach"])) & (m <= np.max(data["mach"]))
        vals.append(np.asarray(data["cfd"]["value"], float)[inside])
    v = np.concatenate(vals) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    if not v.size:
        return None
    lo, hi = float(v.min()), float(v.max())
    pad = 0.15 * max(hi - lo, 1e-3 * max(abs(lo), abs(hi)), 1e-9)
    return lo - pad, hi + pad


def plot_coefficient(data: Mapping[str, Any]) -> Figure:
    """Two panels: the coefficient against Mach at the alpha_t levels, against alpha_t at the Mach levels.

    Colours are the levels (legend: the level values), line styles the sources (legend:
    posterior median solid with its 90 % band filled, multiple fit dashed with its ±1σ
    dotted, truth black dotted, vehicle file dash-dotted, prior 90 % grey). The y axis
    spans the estimates, truth and tables; a wider prior band is cut. Artists carry gids
    ``"<panel>:<kind>:<level index>"`` (kind ``posterior``, ``fit``, ``prior``,
    ``nominal``, ``truth``) and ``"cfd"``, ``"envelope"``, ``"single"``.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    c = data["coefficient"]
    fig = Figure(figsize=(13.0, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    panels = (("vs_mach", data["mach"], data["alpha_t_deg"], "Mach number", "αt = {:g}°"),
              ("vs_alpha", data["alpha_grid_deg"], data["mach_levels"], "total angle of attack αt (deg)", "M = {:g}"))
    kinds = {s["kind"] for s in data["sources"].values()}
    for k, (panel, x, levels, xlabel, fmt) in enumerate(panels):
        ax = fig.add_subplot(1, 2, k + 1)
        ax.set_label(panel)
        handles = []
        if "prior" in data:
            ax.fill_between(x, data["prior"]["lower"][panel][0], data["prior"]["upper"][panel][0], color="0.88",
                            lw=0, gid=f"{panel}:prior:0")
            handles.append(Patch(color="0.88", label=f"prior 90 % ({fmt.format(levels[0])})"))
        for i, level in enumerate(levels):
            col = _LEVEL_COLORS[i % len(_LEVEL_COLORS)]
            handles.append(Line2D([], [], color=col, lw=3, label=fmt.format(level)))
            for s in data["sources"].values():
                lo, ce, hi = s["lower"][panel][i], s["center"][panel][i], s["upper"][panel][i]
                if s["kind"] == "posterior":
                    ax.fill_between(x, lo, hi, color=col, alpha=0.25, lw=0, gid=f"{panel}:posterior:{i}")
                    ax.plot(x, ce, color=col, lw=1.6)
                else:
                    ax.plot(x, ce, color=col, lw=1.2, ls="--", gid=f"{panel}:fit:{i}")
                    ax.plot(x, lo, color=col, lw=0.7, ls=":")
                    ax.plot(x, hi, color=col, lw=0.7, ls=":")
            if "truth" in data:
                ax.plot(x, data["truth"][panel][i], color="k", lw=0.9, ls=(0, (1, 1)), gid=f"{panel}:truth:{i}")
            if "nominal" in data:
                ax.plot(x, data["nominal"][panel][i], color=col, lw=0.8, ls="-.", alpha=0.7,
                        gid=f"{panel}:nominal:{i}")
        if "posterior" in kinds:
            handles.append(Line2D([], [], color="0.3", lw=1.6, label="posterior median, 90 % band"))
        if "fit" in kinds:
            handles.append(Line2D([], [], color="0.3", lw=1.2, ls="--", label="multiple fit, ±1σ (dotted)"))
        if "truth" in data:
            handles.append(Line2D([], [], color="k", lw=0.9, ls=(0, (1, 1)), label="truth"))
        if "nominal" in data:
            handles.append(Line2D([], [], color="0.3", lw=0.8, ls="-.", label="vehicle file"))
        if panel == "vs_mach":
            if "cfd" in data:
                cv = data["cfd"]
                ax.errorbar(cv["mach"], cv["value"], yerr=np.broadcast_to(np.asarray(cv["width"], float),
                                                                          np.shape(cv["mach"])),
                            fmt="s", ms=4, color="0.3", mfc="none", capsize=2, gid="cfd",
                            label=f"prior curve, αt = {cv.get('alpha_t_deg', 0.0):g}° (±1σ)")
                handles.append(ax.containers[-1])
            if "envelope" in data:
                e = data["envelope"]
                ax.plot(e["mach"], e["lower"], color="tab:red", lw=1.2, gid="envelope", label="envelope")
                ax.plot(e["mach"], e["upper"], color="tab:red", lw=1.2, gid="envelope")
                handles.append(ax.get_lines()[-2])
            if "single" in data:
                sg = data["single"]
                sd = np.array([v if v is not None else np.nan for v in sg["sd"]], float)
                ax.errorbar(sg["mach"], sg["estimate"], yerr=np.nan_to_num(sd), fmt="o", ms=4, color="k", capsize=3,
                            gid="single", label="single fits (mean Mach, ±1σ)")
                handles.append(ax.containers[-1])
            xs = [float(np.min(data["mach"])), float(np.max(data["mach"]))] + list(data.get("single", {}).get("mach", []))
            ax.set_xlim(min(xs), max(xs))
        else:
            ax.set_xlim(float(np.min(x)), float(np.max(x)))
        lim = _limits(data, panel)
        if lim is not None:
            ax.set_ylim(*lim)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{c} (per rad)" if c != "CD" else "CD")
        ax.grid(True, alpha=0.3)
        ax.legend(handles=handles, fontsize=7, loc="best", ncols=2)
        ax.set_title(f"{c} against {'Mach' if panel == 'vs_mach' else 'αt'}")
    return fig


# ----------------------------------------------------------------------------- CNa


def cna_data(ctx: ReportContext) -> dict[str, Any]:
    """CNa = CD + CLa at alpha_t = 0 (per rad) over Mach: the fit's curve, the c.g. pairs of
    the single fits (eq. 4.3), the posterior's points and band, the truth."""
    aero = ctx.campaign.vehicle.aero
    g = _grid(ctx)
    m = g["mach"]
    out: dict[str, Any] = {"mach": m, "fit": {}, "pairs": [], "posterior": {}}
    for f in ctx.of_kind("fit"):
        der = ((f.json("estimates.json") or {}).get("derived") or {}).get("CNa") or {}
        if der.get("curve"):
            out["fit"][f.path.name] = {k: np.asarray(der["curve"][k], float) for k in ("mach", "estimate", "sd")}
        for p in der.get("pairs") or []:
            if p not in out["pairs"]:
                out["pairs"].append(p)
    for f in ctx.of_kind("sample"):
        d = posterior_draws(ctx, f)
        est = f.json("estimates.json") or {}
        entry: dict[str, Any] = {"points": list((est.get("CNa") or {}).values())}
        if d is not None:
            q = np.quantile(d[1] @ aero.normal_force_design(m, d[0]).T, [0.05, 0.5, 0.95], axis=0)
            entry.update(lower=q[0], median=q[1], upper=q[2])
        out["posterior"][f.path.name] = entry
    t = ctx.campaign.truth
    if t is not None:
        out["truth"] = t.normal_force_design(m) @ t.vector
    if not out["fit"] and not out["pairs"] and not out["posterior"]:
        raise ValueError("no CNa in the results (a multiple fit, single fits at two c.g. positions or a posterior)")
    return out


def plot_cna(data: Mapping[str, Any]) -> Figure:
    """CNa against Mach (thesis figure 4.33). Gids ``"fit"``, ``"pairs"``, ``"posterior"``, ``"truth"``."""
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for name, p in data["posterior"].items():
        if "median" in p:
            ax.fill_between(data["mach"], p["lower"], p["upper"], color="tab:blue", alpha=0.25, lw=0, gid="posterior")
            ax.plot(data["mach"], p["median"], color="tab:blue", lw=1.5, label=f"posterior median, 90 % ({name})")
        pts = p["points"]
        if pts:
            ax.errorbar([e["mach"] for e in pts], [e["mean"] for e in pts],
                        yerr=np.abs(np.array([[e["mean"] - e["hdi_90"][0], e["hdi_90"][1] - e["mean"]] for e in pts]).T),
                        fmt="D", color="tab:blue", ms=5, capsize=3, label="posterior at launch Mach (90 %)")
    for name, f in data["fit"].items():
        ax.plot(f["mach"], f["estimate"], "--", color="tab:red", gid="fit", label=f"multiple fit ±1σ ({name})")
        ax.fill_between(f["mach"], f["estimate"] - f["sd"], f["estimate"] + f["sd"], color="tab:red", alpha=0.15, lw=0)
    if data["pairs"]:
        pr = data["pairs"]
        ax.errorbar([p["mach"] for p in pr], [p["estimate"] for p in pr], yerr=[p["sd"] for p in pr], fmt="o",
                    color="k", capsize=3, gid="pairs", label="single fits at two c.g. (eq. 4.3)")
    if "truth" in data:
        ax.plot(data["mach"], data["truth"], color="k", ls=":", gid="truth", label="truth")
    ax.set_xlabel("Mach number")
    ax.set_ylabel("CNa = CD + CLa (per rad)")
    ax.set_title("Normal-force slope CNa (αt = 0)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig


@report_section("coefficients", title="Aerodynamic coefficients", order=30)
def coefficients_section(ctx: ReportContext) -> list[Block]:
    """One figure per coefficient of the vehicle, then CNa."""
    if ctx.campaign is None or not (ctx.of_kind("sample") or fit_folders(ctx) or fit_folders(ctx, "single")):
        return []
    blocks: list[Block] = [text(
        "Each coefficient against Mach at several total angles of attack (left) and against αt at several Mach "
        "numbers (right). Posterior: median and 90 % credible band from the draws; multiple fit: estimate (dashed) "
        "and ±1σ Cramér-Rao band (dotted); grey: the prior's 90 % band; dash-dotted: the vehicle file's tables; "
        "squares: CFD/PRODAS prior curves; red: the constraint envelope; dots: single fits at their mean Mach "
        "number (thesis figures 4.11, 4.12, 4.29–4.34).")]
    for c in ctx.campaign.vehicle.aero.tables:
        blocks.append(figure(f"coefficient-{c}", f"{c} against Mach and against total angle of attack.",
                             lambda c=c: coefficient_data(ctx, c), plot_coefficient))
    blocks.append(figure("coefficient-CNa", "Normal-force slope CNa = CD + CLa at αt = 0 against Mach (thesis "
                         "figure 4.33, from the c.g. pairs of the single fits, eq. 4.3).", lambda: cna_data(ctx), plot_cna))
    return blocks


# ----------------------------------------------------------------------------- table


def estimates_table(ctx: ReportContext) -> TableBlock:
    """The weights a customer copies: per estimate folder its value, sd and (posterior) 90 % interval.

    Columns: weight, coefficient, term, then per fit ``estimate``, ``sd``, per posterior
    ``mean``, ``sd``, ``90 % low``, ``90 % high``; the vehicle file's nominal value and,
    for a simulated campaign, the truth. Held weights show their value and sd 0.
    """
    folders = [f for f in ctx.of_kind("fit", "sample")
               if (f.json("estimates.json") or {}).get("strategy") in ("multiple", "bayes")]
    names: list[str] = []
    if ctx.campaign is not None:
        names = list(ctx.campaign.vehicle.aero.parameter_names)
    for f in folders:
        est = f.json("estimates.json")
        names += [n for n in list(est.get("parameters") or {}) + list(est.get("fixed") or {}) if n not in names]
    headers = ["weight", "coefficient", "term"]
    for f in folders:
        if f.kind == "sample":
            headers += [f"{f.path.name}: mean", f"{f.path.name}: sd", f"{f.path.name}: 90 % low",
                        f"{f.path.name}: 90 % high"]
        else:
            headers += [f"{f.path.name}: estimate", f"{f.path.name}: sd"]
    nominal = truth = None
    if ctx.campaign is not None:
        nominal = ctx.campaign.vehicle.aero.values
        headers.append("vehicle file")
        if ctx.campaign.truth is not None:
            truth = ctx.campaign.truth.values
            headers.append("truth")
    rows = []
    for n in names:
        split = split_parameter_name(n) or ("", "")
        row: list[Any] = [n, split[0], TERM_DESCRIPTIONS.get(split[1], split[1])]
        for f in folders:
            est = f.json("estimates.json")
            p = (est.get("parameters") or {}).get(n)
            fixed = (est.get("fixed") or {}).get(n)
            if f.kind == "sample":
                if p is None:
                    row += [None] * 4
                else:
                    lo, hi = p.get("hdi_90") or [None, None]
                    row += [p.get("mean", p.get("estimate")), p.get("sd"), lo, hi]
            elif p is not None:
                row += [p.get("estimate"), p.get("sd")]
            else:
                row += [fixed, 0.0 if fixed is not None else None]
        if nominal is not None:
            row.append(nominal.get(n))
        if truth is not None:
            row.append(truth.get(n))
        rows.append(row)
    return TableBlock(ESTIMATES_TABLE, headers, rows, "Estimated aerodynamic weights (per rad; terms of DATA_FORMAT.md: "
                      "C(M, αt) = Σ weight × term, M* = M − mach_ref)")


@report_section("estimates", title="Estimated coefficients (table)", order=40)
def estimates_section(ctx: ReportContext) -> list[Block]:
    """The table of weights (written beside the page as CSV) and CNa at the launch Mach numbers."""
    t = estimates_table(ctx)
    if len(t.headers) <= 4 and not any(f.kind in ("fit", "sample") for f in ctx.folders):
        return []
    blocks: list[Block] = [text("The coefficients are polynomials in Mach and αt whose weights are below; the same "
                                "table is written beside this page as CSV (…-coefficients.csv). sd of a held weight "
                                "is 0; an empty cell: not estimated there."), t]
    rows = []
    for f in ctx.of_kind("sample"):
        for e in ((f.json("estimates.json") or {}).get("CNa") or {}).values():
            rows.append([f"{f.path.name}", e["mach"], e["mean"], e["sd"], *e["hdi_90"]])
    for f in ctx.of_kind("fit"):
        der = ((f.json("estimates.json") or {}).get("derived") or {}).get("CNa") or {}
        for p in der.get("pairs") or []:
            rows.append([f"{f.path.name}: c.g. pair {'/'.join(p['trials'])}", p["mach"], p["estimate"], p["sd"],
                         None, None])
    if rows:
        blocks.append(TableBlock("cna-table", ["source", "Mach", "CNa", "sd", "90 % low", "90 % high"], rows,
                                 "Normal-force slope CNa = CD + CLa (per rad, αt = 0)"))
    return blocks


__all__ = ["cna_data", "coefficient_data", "coefficients_section", "estimates_section", "estimates_table",
           "fit_covariance", "fit_folders", "plot_cna", "plot_coefficient", "posterior_draws"]
