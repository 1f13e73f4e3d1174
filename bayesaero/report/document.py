"""``bayesaero report``: one self-contained page (and PDF) over any results folders of a campaign.

The page is built from the FILES the jobs write (``estimates.json``, ``diagnostics.json``,
``posterior.nc``, ``identifiability.json``, ``sensitivity.json``, ``run.json``,
``provenance.json``), never from the fit or sampler objects, so that it reads results of
any run, old or new, and survives refactors of the analyses.

Section registry
----------------
A report is a list of sections. Two kinds are registered (:mod:`bayesaero.report.sections`):

* a **folder section** (:func:`folder_section`) belongs to a kind of results folder,
  recognised by the files it contains (``files``, and optionally ``accepts``): it is
  called once per folder of its kind. A new kind of results (a calibration, a design) is
  one new decorated function::

      @folder_section("calibration", title="Calibration", files=("calibration.json",), order=60)
      def calibration(folder: ResultFolder, ctx: ReportContext) -> list[Block]:
          ...

* a **report section** (:func:`report_section`) combines whatever folders are present
  (the campaign, the per-trial flights, the coefficient curves, the table of estimates,
  the provenance); it returns no blocks when its inputs are absent.

Figures
-------
Every figure is a :class:`FigureBlock` made by :func:`figure` from two functions: one
that computes the data it draws (kept in ``FigureBlock.data`` and tested) and one that
draws it. A figure that fails is reported in the page (and in :attr:`Report.problems`)
and skipped: a report is never lost to one figure. Images are embedded as base64 PNG, so
the page has no reference outside itself and reads offline.

PDF
---
:func:`print_pdf` prints the page with headless Chromium (Debian package ``chromium``).
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..errors import BayesaeroError, InputError, Problem
from ..tomlfile import write_atomic, write_text_atomic
from .html import format_value
from .blocks import (Block, ESTIMATES_TABLE, FigureBlock, FolderKind, ReportContext, ResultFolder, Section,
                     TableBlock, TextBlock, bullets, figure, figure_png, folder_section, read_json, report_section,
                     text, _error_text, _slug)
from . import blocks as _registry  # the registry's dicts, looked up at call time (tests swap them)


def folder_kinds() -> dict[str, FolderKind]:
    """The registered kinds of results folders (after importing the sections)."""
    _load_sections()
    return dict(_registry._KINDS)


def _load_sections() -> None:
    from . import sections  # noqa: F401  (registers every section)


CAMPAIGN_FILE = "campaign.toml"


def detect(path: str | os.PathLike) -> tuple[list[ResultFolder], list[Path]]:
    """Results folders and campaign folders in ``path``: itself, or else its sub-folders.

    A folder is of the first registered kind whose files it contains; a folder with
    ``campaign.toml`` is a campaign. A folder that is neither (the demo's folder) is
    searched one level down.

    Returns
    -------
    (results, campaigns)
    """
    _load_sections()
    path = Path(path)
    if not path.is_dir():
        raise InputError(Problem(str(path), "is not a folder (give results folders: fit, identifiability, sample, "
                                            "sensitivity, or a folder holding them)"))

    def classify(p: Path) -> tuple[list[ResultFolder], list[Path]]:
        if (p / CAMPAIGN_FILE).is_file():
            return [], [p]
        for k in sorted(_registry._KINDS.values(), key=lambda k: k.order):
            if k.matches(p):
                return [ResultFolder(k.name, p)], []
        return [], []

    found = classify(path)
    if found[0] or found[1]:
        return found
    results, campaigns = [], []
    for sub in sorted(p for p in path.iterdir() if p.is_dir()):
        r, c = classify(sub)
        results += r
        campaigns += c
    if not results and not campaigns:
        kinds = "; ".join(f"{k.name}: {' + '.join(k.files)}" for k in sorted(_registry._KINDS.values(), key=lambda k: k.order))
        raise InputError(Problem(str(path), f"holds no results (looked for {kinds}; a campaign: {CAMPAIGN_FILE}), "
                                            "neither in it nor in its sub-folders"))
    return results, campaigns


# ----------------------------------------------------------------------------- context


def _campaign_hints(folder: ResultFolder) -> list[Path]:
    """Campaign folders a results folder names: ``run.json`` settings, then provenance."""
    hints = []
    run = folder.json("run.json")
    if isinstance(run, Mapping):
        c = (run.get("settings") or {}).get("campaign")
        if isinstance(c, str):
            hints.append(Path(c))
    c = folder.provenance.get("campaign")
    if isinstance(c, str):
        p = Path(c)
        hints.append(p if p.is_absolute() else folder.path / p)
    return hints


def _campaign_name(folder: ResultFolder) -> str | None:
    for name in _registry._KINDS[folder.kind].files:
        doc = folder.json(name) if name.endswith(".json") else None
        if isinstance(doc, Mapping) and isinstance(doc.get("campaign"), str):
            return doc["campaign"]
    return None


def build_context(paths: Sequence[str | os.PathLike]) -> ReportContext:
    """Detect the folders of ``paths`` and load their campaign.

    Raises
    ------
    InputError
        A path holds no results, or the folders belong to different campaigns.
    """
    from ..campaign import load_campaign

    if not paths:
        raise InputError(Problem("command line", "give at least one results folder"))
    folders: list[ResultFolder] = []
    campaigns: list[Path] = []
    for p in paths:
        r, c = detect(p)
        folders += [f for f in r if all(f.path.resolve() != g.path.resolve() for g in folders)]
        campaigns += c
    names = {}
    for f in folders:
        n = _campaign_name(f)
        if n is not None:
            names.setdefault(n.removesuffix(" (predicted)"), []).append(str(f.path))
    if len(names) > 1:
        raise InputError(Problem("command line", "the results belong to different campaigns ("
                                 + "; ".join(f"{n}: {', '.join(ps)}" for n, ps in names.items())
                                 + "): one report covers one campaign"))
    # Campaign folders given come first, then the ones the results name.
    candidates = campaigns + [h for f in folders for h in _campaign_hints(f)]
    ctx = ReportContext(folders)
    seen, rejected = set(), []
    for cand in candidates:
        key = cand.resolve() if cand.exists() else cand
        if key in seen:
            continue
        seen.add(key)
        if not (cand / CAMPAIGN_FILE).is_file():
            rejected.append(f"campaign folder {cand} named by the results is not there")
            continue
        campaign = load_campaign(cand)
        if names and campaign.name not in names:  # e.g. the demo's prediction/, a campaign of predicted signals
            rejected.append(f"campaign {cand} ({campaign.name}) is not the one of the results ({', '.join(names)})")
            continue
        ctx.campaign, ctx.campaign_path = campaign, cand
        break
    if ctx.campaign is None:
        ctx.notes += rejected
        ctx.notes.append("no campaign folder found: give it as one of the folders (it holds campaign.toml) to see "
                         "the campaign, the flights and the coefficient curves")
    return ctx


# ----------------------------------------------------------------------------- report


@dataclass(eq=False)
class Report:
    """A built report: sections in page order, and the context they were built from."""

    title: str
    sections: list[Section]
    context: ReportContext
    problems: list[str] = field(default_factory=list)

    def blocks(self) -> Iterable[Block]:
        for s in self.sections:
            yield from s.walk()

    @property
    def figures(self) -> dict[str, FigureBlock]:
        return {b.id: b for b in self.blocks() if isinstance(b, FigureBlock)}

    @property
    def tables(self) -> dict[str, TableBlock]:
        return {b.id: b for b in self.blocks() if isinstance(b, TableBlock)}

    def section(self, id: str) -> Section:
        for s in self.sections:
            if s.id == id:
                return s
            for sub in s.subsections:
                if sub.id == id:
                    return sub
        raise KeyError(id)




def build_report(paths: Sequence[str | os.PathLike], *, title: str | None = None) -> Report:
    """The report of the results folders ``paths`` (see the module docstring)."""
    ctx = build_context(paths)
    entries: list[tuple[int, int, Callable[[], Section | None]]] = []
    for i, k in enumerate(_registry._REPORT_SECTIONS.values()):
        entries.append((k.order, i, lambda k=k: _run(k.name, k.title, lambda: k.build(ctx))))
    for i, f in enumerate(ctx.folders):
        k = _registry._KINDS[f.kind]
        entries.append((k.order, 1000 + i, lambda f=f, k=k: _run(f.id, f"{k.title}: {f.path.name}",
                                                                 lambda: k.build(f, ctx))))
    sections = [s for _, _, make in sorted(entries, key=lambda e: e[:2]) if (s := make()) is not None]
    name = ctx.campaign.name if ctx.campaign is not None else next(
        (n for f in ctx.folders if (n := _campaign_name(f))), "")
    report = Report(title or f"Aerodynamic coefficients{f' of campaign {name}' if name else ''}", sections, ctx)
    for b in report.blocks():
        if isinstance(b, FigureBlock) and b.error:
            report.problems.append(f"figure {b.id} ({b.caption}) could not be drawn: {b.error}")
    report.problems += [f"section {s.title} could not be built: {s.failed}" for s in sections if s.failed]
    return report


def _run(id: str, title: str, build: Callable[[], Any]) -> Section | None:
    """A section from a builder returning blocks, or a list of (sub)sections; a crash is shown."""
    try:
        out = build()
    except Exception as exc:  # a section that fails is reported in the page, the others remain
        why = _error_text(exc)
        return Section(_slug(id), title, [TextBlock(f'<p class="failed">This section could not be built: '
                                                    f'{html.escape(why)}</p>')], failed=why)
    if not out:
        return None
    if all(isinstance(x, Section) for x in out):
        return Section(_slug(id), title, [], list(out))
    return Section(_slug(id), title, list(out))


# ----------------------------------------------------------------------------- HTML

_STYLE = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; margin: 1.5em auto; max-width: 72em;
       color: #222; line-height: 1.35; padding: 0 1em; }
h1 { font-size: 1.6em; border-bottom: 2px solid #444; }
h2 { font-size: 1.3em; border-bottom: 1px solid #aaa; margin-top: 2em; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
nav ol { columns: 2; font-size: 0.9em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; vertical-align: top; }
th { background: #eee; }
td.key { text-align: left; font-weight: bold; }
td.text { text-align: left; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: 0.3em; }
figure { margin: 1.2em 0; page-break-inside: avoid; break-inside: avoid; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
.failed { color: #a00; border: 1px solid #a00; padding: 0.5em; background: #fee; }
.problems { border: 1px solid #c60; background: #fff4e5; padding: 0.5em 1em; }
.small { font-size: 0.8em; color: #555; }
@media print { body { max-width: none; margin: 0; } h2, h3 { page-break-after: avoid; break-after: avoid; }
               nav { display: none; }
               table, figure { page-break-inside: avoid; } }
"""


def _cell(v: Any) -> str:
    return html.escape(format_value(v))


def table_html(t: TableBlock) -> str:
    head = "<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in t.headers) + "</tr>"
    rows = []
    for row in t.rows:
        cells = [f'<td class="key">{_cell(row[0])}</td>'] if row else []
        cells += [f'<td class="text">{_cell(v)}</td>' if isinstance(v, str) else f"<td>{_cell(v)}</td>"
                  for v in row[1:]]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    cap = f"<caption>{html.escape(t.caption)}</caption>" if t.caption else ""
    return f'<table id="{html.escape(t.id, quote=True)}">{cap}{head}{"".join(rows)}</table>'


def figure_html(f: FigureBlock) -> str:
    fid = html.escape(f.id, quote=True)
    cap = html.escape(f.caption)
    if f.png is None:
        return (f'<figure id="{fid}" class="figure-failed"><p class="failed">Figure not drawn: '
                f'{html.escape(f.error or "no image")}</p><figcaption>{cap}</figcaption></figure>')
    src = "data:image/png;base64," + base64.b64encode(f.png).decode("ascii")
    return (f'<figure id="{fid}"><img src="{src}" alt="{html.escape(f.caption, quote=True)}">'
            f"<figcaption>{cap}</figcaption></figure>")


def _blocks_html(blocks: Iterable[Block]) -> str:
    out = []
    for b in blocks:
        if isinstance(b, FigureBlock):
            out.append(figure_html(b))
        elif isinstance(b, TableBlock):
            out.append(table_html(b))
        else:
            out.append(b.html)
    return "\n".join(out)


def render_html(report: Report) -> str:
    """The page: title, what it was made from, problems, contents, then every section."""
    ctx = report.context
    parts = ["<p>Made from " + ", ".join(f"<b>{html.escape(str(f.path))}</b> ({html.escape(f.kind)})"
                                          for f in ctx.folders)
             + (f"; campaign <b>{html.escape(str(ctx.campaign_path))}</b>" if ctx.campaign_path else "") + ".</p>"]
    if report.problems or ctx.notes:
        parts.append('<div class="problems"><b>Notes on this report</b><ul>'
                     + "".join(f"<li>{html.escape(p)}</li>" for p in ctx.notes + report.problems) + "</ul></div>")
    parts.append("<nav><h2>Contents</h2><ol>" + "".join(
        f'<li><a href="#{html.escape(s.id, quote=True)}">{html.escape(s.title)}</a></li>' for s in report.sections)
        + "</ol></nav>")
    for s in report.sections:
        parts.append(f'<section id="{html.escape(s.id, quote=True)}"><h2>{html.escape(s.title)}</h2>')
        parts.append(_blocks_html(s.blocks))
        for sub in s.subsections:
            parts.append(f'<section id="{html.escape(sub.id, quote=True)}"><h3>{html.escape(sub.title)}</h3>'
                         f"{_blocks_html(sub.blocks)}</section>")
        parts.append("</section>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(report.title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
            f"<h1>{html.escape(report.title)}</h1>\n" + "\n".join(parts) + "\n</body>\n</html>\n")


def table_csv(t: TableBlock) -> str:
    """The table as CSV (numbers at full precision, None as empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(t.headers)
    for row in t.rows:
        w.writerow(["" if v is None or (isinstance(v, float) and not math.isfinite(v)) else
                    (repr(v) if isinstance(v, float) else v) for v in row])
    return buf.getvalue()


# ----------------------------------------------------------------------------- files


def csv_path(html_path: Path) -> Path:
    """The CSV of the estimates beside a page: ``<stem>-coefficients.csv``."""
    return html_path.with_name(f"{html_path.stem}-coefficients.csv")


def write_report(paths: Sequence[str | os.PathLike], out: str | os.PathLike, *, pdf: bool = False,
                 title: str | None = None) -> dict[str, Any]:
    """Build the report of ``paths`` and write the page, its CSV and optionally the PDF.

    Returns
    -------
    dict
        ``{"html": Path, "csv": Path or None, "pdf": Path or None, "report": Report}``.
    """
    out = Path(out)
    if out.exists() and out.is_dir():
        raise InputError(Problem(str(out), "--out must name a file (report.html), got a folder", key="--out"))
    if pdf:
        find_chromium()  # before the work: a missing browser is said at once
    report = build_report(paths, title=title)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, render_html(report))
    result: dict[str, Any] = {"html": out, "csv": None, "pdf": None, "report": report}
    table = report.tables.get(ESTIMATES_TABLE)
    if table is not None:
        result["csv"] = csv_path(out)
        write_text_atomic(result["csv"], table_csv(table))
    if pdf:
        result["pdf"] = print_pdf(out, out.with_suffix(".pdf"))
    return result


# ----------------------------------------------------------------------------- Chromium

#: Debian packages the browser check and the PDF need.
BROWSER_PACKAGES = ("chromium", "poppler-utils")


class BrowserMissing(BayesaeroError):
    """Headless Chromium is not installed."""


def find_chromium() -> str:
    """Path of ``chromium`` on PATH.

    Raises
    ------
    BrowserMissing
        Naming the Debian package to install.
    """
    exe = shutil.which("chromium")
    if exe is None:
        raise BrowserMissing("chromium not found on PATH: a PDF is printed by headless Chromium; install the Debian "
                             "package: apt-get install chromium (the browser tests also use poppler-utils)")
    return exe


def chromium_command(user_data_dir: str | os.PathLike, *args: str) -> list[str]:
    """A headless Chromium command line that touches nothing but ``user_data_dir`` (no
    network services, no sandbox: CI runs it as root)."""
    return [find_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-dev-shm-usage", f"--user-data-dir={user_data_dir}", *args]


def run_chromium(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """Run headless Chromium with ``args`` in a fresh profile (removed afterwards)."""
    with tempfile.TemporaryDirectory(prefix="bayesaero-chromium-") as profile:
        cmd = chromium_command(profile, *args)
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            raise BayesaeroError(f"chromium did not finish within {timeout:g} s: {' '.join(cmd)}") from None


def print_pdf(html_path: str | os.PathLike, pdf_path: str | os.PathLike, *, timeout: float = 180.0) -> Path:
    """Print a page to PDF with headless Chromium (A4, backgrounds, no header/footer)."""
    html_path, pdf_path = Path(html_path).resolve(), Path(pdf_path)

    def write(tmp: Path) -> None:
        proc = run_chromium("--no-pdf-header-footer", "--print-background", f"--print-to-pdf={tmp.resolve()}",
                            html_path.as_uri(), timeout=timeout)
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise BayesaeroError(f"chromium wrote no PDF of {html_path} (exit {proc.returncode}): "
                                 f"{proc.stderr.strip()[-500:]}")

    write_atomic(pdf_path, write)
    return pdf_path


__all__ = ["BROWSER_PACKAGES", "ESTIMATES_TABLE", "Block", "BrowserMissing", "FigureBlock", "FolderKind", "Report",
           "ReportContext", "ResultFolder", "Section", "TableBlock", "TextBlock", "build_context", "build_report",
           "bullets", "chromium_command", "csv_path", "detect", "figure", "figure_png", "find_chromium",
           "folder_kinds", "folder_section", "print_pdf", "read_json", "render_html", "report_section",
           "run_chromium", "table_csv", "text", "write_report"]
