"""Figures and page of ``bayesaero calibrate``: rank-ECDF differences with their bands, rank histograms, ``report.html``.

Inputs are the ``calibration.json`` document only (it holds every PIT value and the
simultaneous bands computed by :func:`bayesaero.bayes.sbc.uniformity`): this module draws,
it does not estimate. Figures, one panel per quantity:

- ``ecdf_<group>.png``: ECDF(u) - u of the quantity's PIT values over replicates with the
  simultaneous 99 % band (grey) of Säilynoja et al. (2022); a panel whose curve leaves the
  band is titled in red. A calibrated method stays inside; an S shape means intervals too
  narrow (truths in the tails), an inverted S too wide, a one-sided bump a bias;
- ``ranks_<group>.png``: the histograms of the normalized ranks with the 99 % range of a
  bin's count under uniformity.

Groups: ``weights`` (every shared free weight), ``derived`` (CNa, Cma, Cmq at the
(Mach, alpha_t) points and the log-likelihood).
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..tomlfile import write_text_atomic
from .flight import save_figure_atomic
from .html import page, table

REPORT = "report.html"
GROUPS = {"weights": ("weight",), "derived": ("derived", "data")}


def _names(doc: Mapping[str, Any], group: str) -> list[str]:
    return [n for n, q in doc["quantities"].items() if q.get("group") in GROUPS[group] and q.get("n", 0) > 0]


def _grid(n: int) -> tuple[Figure, list]:
    cols = min(4, max(1, n))
    rows = max(1, math.ceil(n / cols))
    fig = Figure(figsize=(3.2 * cols, 2.4 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n)]
    return fig, axes


def plot_ecdf_differences(doc: Mapping[str, Any], group: str) -> Figure | None:
    """ECDF difference of each quantity of ``group`` with its simultaneous band (gids ``ecdf-<name>``)."""
    names = _names(doc, group)
    if not names:
        return None
    fig, axes = _grid(len(names))
    for ax, n in zip(axes, names):
        u = doc["quantities"][n]["uniformity"]
        x = np.asarray(u["eval_points"], float)
        if x.size:
            ax.fill_between(x, np.asarray(u["lower"]) - x, np.asarray(u["upper"]) - x, step="post", color="0.85",
                            label=f"{u['band_prob']:.0%} simultaneous band")
            (line,) = ax.step(x, np.asarray(u["ecdf"]) - x, where="post", color="C0", lw=1.3)
            line.set_gid(f"ecdf-{n}")
        ax.axhline(0.0, color="k", lw=0.6)
        bad = bool(u.get("outside_band"))
        p = u.get("p_value")
        ax.set_title(f"{n}" + (f"  (p {p:.2g})" if isinstance(p, (int, float)) else ""), fontsize=8,
                     color="C3" if bad else "k")
        ax.tick_params(labelsize=7)
        ax.set_xlim(0, 1)
    axes[0].set_ylabel("ECDF(u) - u", fontsize=8)
    fig.suptitle(f"Rank ECDF differences ({group}), {doc['n_done']} replicates", fontsize=10)
    return fig


def plot_rank_histograms(doc: Mapping[str, Any], group: str, bins: int = 10) -> Figure | None:
    """Histograms of the PIT values (normalized ranks) of ``group`` with the 99 % range of a bin under uniformity."""
    from scipy import stats

    names = _names(doc, group)
    if not names:
        return None
    fig, axes = _grid(len(names))
    for ax, n in zip(axes, names):
        pit = np.asarray(doc["quantities"][n]["pit"], float)
        m = pit.size
        counts, edges, patches = ax.hist(pit, bins=bins, range=(0, 1), color="C0", alpha=0.8)
        lo, hi = stats.binom.interval(0.99, m, 1.0 / bins)
        ax.axhspan(lo, hi, color="0.85", zorder=0)
        ax.axhline(m / bins, color="k", lw=0.6)
        ax.set_title(n, fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"Rank histograms ({group}), {doc['n_done']} replicates; grey: 99 % range of a bin", fontsize=10)
    return fig


def _cov(c: Mapping[str, Any] | None) -> str:
    if not c or c.get("rate") is None:
        return "—"
    return f"{c['rate']:.3f} [{c['interval'][0]:.3f}, {c['interval'][1]:.3f}]"


def calibration_page(doc: Mapping[str, Any], figures: list[str]) -> str:
    """``report.html``: the verdict, pooled coverage, per-quantity table, failures, figures."""
    s = doc["settings"]
    parts = [f"<p><b>Verdict: {html.escape(doc['verdict'])}</b>"
             + ("".join(f"<br>{html.escape(r)}" for r in doc.get("reasons", [])) + "</p>")]
    parts.append(f"<p>{doc['n_done']} of {doc['n_replicates']} replicates finished, {doc['n_failed']} failed; "
                 f"method {html.escape(str(s.get('method')))}, {s.get('draws')} draws"
                 + (f" x {s.get('chains')} chains after {s.get('tune')}" if s.get("method") == "nuts" else "")
                 + (", noise only (the plan's truth)" if s.get("noise_only") else ", truths from the prior")
                 + (f", prior sds x {s.get('prior_scale')}" if s.get("prior_scale") not in (None, 1, 1.0) else "")
                 + (f"; DELIBERATELY WRONG MODEL: noise told x {s.get('noise_scale')}" if s.get("noise_scale") != 1.0 else "")
                 + (f"; DELIBERATELY WRONG PRIOR: its means {s.get('prior_shift_sd')} sd below the truths' prior" if s.get("prior_shift_sd") else "")
                 + ".</p>")
    hdi_pooled = doc.get("pooled_hdi", {})
    rows = [(k.replace("_", " "), _cov(c), f"[{c['band'][0]:.3f}, {c['band'][1]:.3f}]" if c.get("band") else "—",
             c.get("inside_band"), _cov(hdi_pooled.get(k))) for k, c in doc["pooled"].items()]
    parts.append("<h2>Pooled 90 % coverage</h2>" + table(["quantities", "rate [95 % CI]", "binomial 95 % band",
                                                            "inside", "HDI of the draws [95 % CI]"], rows)
                 + "<p>Counted with the central interval of the draws' ranks (the truth's PIT between 0.05 and "
                   "0.95), exact for any number of draws. The last column counts the highest-density intervals "
                   "of the draws, as estimates.json reports them: the shortest interval of a few hundred draws "
                   "is too short on average (an exact Gaussian posterior: 0.872 at 200 draws, 0.887 at 1000).</p>")
    rows = []
    for n, q in doc["quantities"].items():
        u = q["uniformity"]
        rows.append((n, q["n"], _cov(q.get("coverage_50")), _cov(q.get("coverage_90")), u.get("p_value"),
                     "OUTSIDE" if u.get("outside_band") else ("inside" if u.get("outside_band") is False else "—")))
    parts.append("<h2>Per quantity</h2>" + table(["quantity", "n", "50 % coverage [95 % CI]", "90 % coverage [95 % CI]",
                                                 "pot_c p-value", f"ECDF vs {doc.get('band_prob', 0.99):.0%} band"],
                                                rows))
    if doc.get("failures"):
        parts.append("<h2>Failed replicates (counted, not dropped)</h2>"
                     + table(["replicate", "reason"], [(k, v.get("reason")) for k, v in doc["failures"].items()]))
    w = doc.get("replicate_wall_s") or {}
    parts.append(f"<p>Wall time per replicate: mean {w.get('mean') or float('nan'):.1f} s; truths drawn again "
                 f"(flight not integrable): {doc.get('truths_redrawn', {}).get('count', 0)}; least-squares starts not "
                 f"converged: {doc.get('fit_not_converged', 0)}.</p>")
    for f in figures:
        parts.append(f'<figure><img src="{html.escape(f)}" alt="{html.escape(f)}"></figure>')
    return page(f"Simulation-based calibration: {doc.get('plan', {}).get('name', '')}", "\n".join(parts))


def write_calibration_report(doc: Mapping[str, Any], out_dir: Path, *, dpi: float = 100.0) -> list[Path]:
    """Write the figures and ``report.html`` into ``out_dir``; returns the paths (page last)."""
    out = Path(out_dir)
    written = []
    for group in GROUPS:
        for stem, draw in (("ecdf", plot_ecdf_differences), ("ranks", plot_rank_histograms)):
            fig = draw(doc, group)
            if fig is None:
                continue
            path = out / f"{stem}_{group}.png"
            save_figure_atomic(fig, path, dpi)
            written.append(path)
    write_text_atomic(out / REPORT, calibration_page(doc, [p.name for p in written]))
    return written + [out / REPORT]


__all__ = ["REPORT", "calibration_page", "plot_ecdf_differences", "plot_rank_histograms", "write_calibration_report"]
