"""Plain HTML pages for report folders: one self-contained file, no external assets.

Images are referenced by relative file name (they sit next to ``index.html``); styles are
inline. Everything shown is escaped.
"""

from __future__ import annotations

import html
import math
from typing import Any, Iterable, Mapping, Sequence

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; }
td.key { text-align: left; font-weight: bold; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
"""


def format_value(value: Any) -> str:
    """A table cell: floats to 4 significant digits, None/nan as an em dash."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """An HTML table; the first cell of each row is the row key."""
    out = ["<table>", "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in headers) + "</tr>"]
    for row in rows:
        cells = [f'<td class="key">{html.escape(format_value(row[0]))}</td>']
        cells += [f"<td>{html.escape(format_value(v))}</td>" for v in row[1:]]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def page(title: str, body: str) -> str:
    """A complete HTML document."""
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        f"<h1>{html.escape(title)}</h1>\n{body}\n</body>\n</html>\n"
    )


def flight_index(title: str, summary: Mapping[str, Any], links: Sequence[tuple[str, str]] = ()) -> str:
    """``index.html`` of a flight report: the summary table, then one figure per trial.

    ``summary`` is the content of ``summary.json`` (:func:`bayesaero.report.flight.write_flight_report`);
    ``links``: (label, relative path) of further results, listed first (the demo's fit and posterior).
    """
    columns: Mapping[str, str] = summary["columns"]
    trials: Mapping[str, Mapping[str, Any]] = summary["trials"]
    parts = [f"<p>Campaign <b>{html.escape(str(summary.get('campaign', '')))}</b>: measured vs simulated "
             "radar velocity and magnetometer, residuals (measured − simulated), total angle of attack, "
             "Mach number and polar diagram of the yaw motion in the non-rolling frame.</p>",
             *(["<h2>Results</h2>", "<ul>" + "".join(
                 f'<li><a href="{html.escape(href, quote=True)}">{html.escape(label)}</a></li>' for label, href in links)
                 + "</ul>"] if links else []),
             "<h2>Summary</h2>",
             table(["trial", *columns.values()], ([tid, *(s.get(k) for k in columns)] for tid, s in trials.items()))]
    missing = summary.get("without_solution") or []
    if missing:
        parts.append("<p>Trials without a solution: " + html.escape(", ".join(missing)) + "</p>")
    parts.append("<h2>Trials</h2>")
    for tid, s in trials.items():
        src = html.escape(str(s["image"]), quote=True)
        parts.append(f'<figure id="{html.escape(tid, quote=True)}"><figcaption><h3>{html.escape(tid)}</h3>'
                     f'</figcaption><img src="{src}" alt="flight figure of trial {html.escape(tid, quote=True)}">'
                     "</figure>")
    return page(title, "\n".join(parts))


def _interval(e: Mapping[str, Any]) -> str:
    lo, hi = e["hdi_90"]
    return f"[{format_value(float(lo))}, {format_value(float(hi))}]"


def posterior_index(title: str, estimates: Mapping[str, Any], diagnostics: Mapping[str, Any],
                    identifiability: Mapping[str, Any], figures: Sequence[str] = ()) -> str:
    """``report.html`` of a posterior (``bayesaero sample``): what a customer is handed.

    The convergence verdict first (a posterior that has not converged says so at the top),
    then the estimated weights with their 90 % intervals, posterior contraction and
    power-scaling verdict, CNa, the hierarchy, the data notes and the figures
    (file names relative to the page). Inputs are the job's JSON documents.
    """
    ok = bool(diagnostics.get("converged"))
    verdict = ("converged" if ok else "NOT converged: " + "; ".join(diagnostics.get("problems", [])))
    s = diagnostics.get("settings", {})
    parts = [f"<p><b>Posterior {html.escape(verdict)}</b>. "
             f"{html.escape(str(s.get('chains', '')))} chains x {html.escape(str(s.get('draws', '')))} draws after "
             f"{html.escape(str(s.get('tune', '')))} tuning steps ({html.escape(str(s.get('sampler', '')))}); "
             f"worst R-hat {format_value(diagnostics.get('max_rhat'))}, smallest ESS bulk "
             f"{format_value(diagnostics.get('min_ess_bulk'))}, tail {format_value(diagnostics.get('min_ess_tail'))}, "
             f"divergent transitions {format_value(100.0 * float(diagnostics.get('divergence_fraction', 0.0)))} %. "
             f"Started from: {html.escape(str(estimates.get('start', '')))}.</p>"]
    for w in diagnostics.get("warnings", []):
        parts.append(f"<p>Warning: {html.escape(str(w))}</p>")
    con = identifiability.get("contraction", {})
    ps = identifiability.get("power_scaling") or {}
    params = estimates["parameters"]
    rows = [(n, e["mean"], e["sd"], _interval(e), con.get(n), (ps.get("diagnosis") or {}).get(n))
            for n, e in params.items() if not e.get("fixed")]
    parts += ["<h2>Estimated weights</h2>",
              "<p>Posterior mean, sd and 90 % highest-density interval; contraction = 1 − posterior "
              "variance / prior variance (below 0.1: the prior decides); power-scaling verdict (ArviZ).</p>",
              table(["weight", "mean", "sd", "90 % interval", "contraction", "power scaling"], rows)]
    held = [(n, e["estimate"]) for n, e in params.items() if e.get("fixed")]
    if held:
        parts += ["<p>Held at their nominal values:</p>", table(["weight", "value"], held)]
    if estimates.get("CNa"):
        parts += ["<h2>Normal-force slope CNa = CD + CLa (per rad, alpha_t = 0)</h2>",
                  table(["Mach", "mean", "sd", "90 % interval"],
                        ((e["mach"], e["mean"], e["sd"], _interval(e)) for e in estimates["CNa"].values()))]
    for n, h in (estimates.get("hierarchy") or {}).items():
        parts += [f"<h2>Per-model {html.escape(n)} (partial pooling)</h2>",
                  f"<p>Pooling scale tau: {format_value(h['tau']['mean'])} ± {format_value(h['tau']['sd'])}.</p>",
                  table(["model", "trials", "mean", "sd", "deviation"],
                        ((m, h["trials_per_model"].get(m), e["mean"], e["sd"], h["deviation"][m]["mean"])
                         for m, e in h["per_model"].items()))]
    notes = estimates.get("notes") or []
    if notes:
        parts += ["<h2>Data</h2>", "<ul>" + "".join(f"<li>{html.escape(str(x))}</li>" for x in notes) + "</ul>"]
    if figures:
        parts.append("<h2>Figures</h2>")
        for f in figures:
            src = html.escape(str(f), quote=True)
            parts.append(f'<figure><img src="{src}" alt="{src}"><figcaption>{html.escape(str(f))}</figcaption></figure>')
    prov = estimates.get("provenance") or {}
    if prov:
        parts.append("<p><small>" + html.escape(", ".join(f"{k}: {v}" for k, v in prov.items()
                                                          if not isinstance(v, (dict, list)))) + "</small></p>")
    return page(title, "\n".join(parts))
