"""The design's table and coverage figure: ``report.html`` and ``coverage.png`` of ``bayesaero design``.

Inputs are the ``design.json`` document only (no computation). :func:`design_section`
returns the HTML of the tables, for a larger report; :func:`plot_coverage` draws the
(Mach, alpha_t) paths of the existing trials and of the chosen shots (gids
``"existing-<trial>"`` and ``"chosen-<step>"`` for tests).
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any, Mapping

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .flight import save_figure_atomic
from .html import page, table
from ..tomlfile import write_text_atomic

FIGURE = "coverage.png"
REPORT = "report.html"


def plot_coverage(doc: Mapping[str, Any]) -> Figure:
    """(Mach, alpha_t) along the existing trials (grey) and the chosen shots (numbered)."""
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    paths = doc["paths"]
    for i, tid in enumerate(doc["existing"]["trials"]):
        p = paths.get(tid)
        if not p:
            continue
        (line,) = ax.plot(p["mach"], p["alpha_t_deg"], color="0.55", lw=1.2, label="existing trials" if i == 0 else None)
        line.set_gid(f"existing-{tid}")
        ax.annotate(tid, (p["mach"][0], p["alpha_t_deg"][0]), fontsize=7, color="0.35")
    for s in doc["selection"]:
        p = paths.get(s["id"])
        if not p:
            continue
        (line,) = ax.plot(p["mach"], p["alpha_t_deg"], lw=2.0, label=f"{s['step']}: {s['id']}")
        line.set_gid(f"chosen-{s['step']}")
        ax.annotate(str(s["step"]), (p["mach"][0], p["alpha_t_deg"][0]), fontsize=9, fontweight="bold",
                    color=line.get_color())
    env = doc.get("envelope") or {}
    for key in ("mach_min", "mach_max"):
        if key in env:
            ax.axvline(env[key], color="k", ls=":", lw=0.8)
    if "alpha_t_max_deg" in env:
        ax.axhline(env["alpha_t_max_deg"], color="k", ls=":", lw=0.8)
    ax.set_xlabel("Mach number")
    ax.set_ylabel("total angle of attack alpha_t (deg)")
    ax.set_title(f"Coverage of {doc['campaign']}: existing trials and the chosen shots")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def design_summary(doc: Mapping[str, Any]) -> str:
    """One paragraph: where the estimate comes from, the ranking criterion, the weights (plain text)."""
    crit = {"D": "information gain (D-optimal)", "A": "remaining summed variance (A-optimal)",
            "targets": "mean sd shrinkage of the targets"}[doc["criterion"]]
    return (f"Current estimate: {doc['estimate']}; {doc['n_draws']} draw(s). Ranked by {crit}. Estimated weights: "
            f"{', '.join(doc['weights'])}. Ratios are predicted sd (or summed variance) after the shot over before "
            f"it; tumbles / leaves envelope: fraction of the draws. Least costly existing trial to drop: "
            f"{doc['existing']['least_cost_drop']}.")


def design_tables(doc: Mapping[str, Any]) -> list[tuple[str, str, list[str], list[list[Any]]]]:
    """The design's tables as ``(id, title, headers, rows)``: chosen shots, ranking, failures, existing trials, targets.

    Shared by this page and the ``design`` section of ``bayesaero report``.
    """
    targets = [t["name"] for t in doc["targets"]]

    def row(r: Mapping[str, Any], first: str) -> list:
        cells = [r[first], r["id"], r["information_gain_nats"], r["a_ratio"]]
        cells += [r["targets"][t]["ratio"] for t in targets]
        return cells + [r.get("tumble_fraction"), r.get("envelope_fraction")]

    head = ["information gain (nats)", "A ratio", *[f"sd ratio {t}" for t in targets], "tumbles", "leaves envelope"]
    ex = doc["existing"]
    out = [("selection", "Chosen shots (greedy, each given the ones before)", ["step", "candidate", *head],
            [row(s, "step") for s in doc["selection"]]),
           ("ranking", "All candidates, added alone to the campaign", ["rank", "candidate", *head],
            [row(r, "rank") for r in doc["ranking"]])]
    if doc.get("failed"):
        out.append(("failed", "Candidates that could not be scored", ["candidate", "reason"],
                    [list(kv) for kv in doc["failed"].items()]))
    out.append(("existing", "Existing trials: what each adds to the others",
                ["trial", "cost rank", "information (nats)", *[f"sd ratio {t}" for t in targets]],
                [[tid, c["cost_rank"], c["information_gain_nats"], *[c["targets"][t]["ratio"] for t in targets]]
                 for tid, c in ex["contributions"].items()]))
    if targets:
        out.append(("targets", "Targets", ["target", "description", "sd now"],
                    [[t["name"], t["description"], ex["target_sd"][t["name"]]] for t in doc["targets"]]))
    return out


def design_section(doc: Mapping[str, Any]) -> str:
    """HTML of the design's tables: chosen shots, ranking, existing trials."""
    parts = [f"<p>{html.escape(design_summary(doc))}</p>"]
    for tid, title, headers, rows in design_tables(doc):
        parts += [f"<h2>{html.escape(title)}</h2>", table(headers, rows)]
        if tid == "selection":
            parts.append(f'<figure><img src="{FIGURE}" alt="Mach and alpha_t coverage"><figcaption>(Mach, alpha_t) '
                         "of the existing trials and of the chosen shots</figcaption></figure>")
    return "\n".join(parts)


def write_design_report(doc: Mapping[str, Any], out_dir: str | Path) -> Path:
    """``coverage.png`` and ``report.html`` in ``out_dir``; returns the page's path."""
    out = Path(out_dir)
    save_figure_atomic(plot_coverage(doc), out / FIGURE, dpi=110)
    path = out / REPORT
    write_text_atomic(path, page(f"Next shots for {doc['campaign']}", design_section(doc)))
    return path
