"""The building blocks of a report and the section registry (:mod:`bayesaero.report.document`).

Sections (:mod:`bayesaero.report.sections`) import only this module; the document
imports the sections to register them, so the registry sits below both and there is no
cycle between them.
"""

from __future__ import annotations

import html
import io
import json
import traceback
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..errors import InputError, Problem

# ----------------------------------------------------------------------------- blocks


@dataclass
class FigureBlock:
    """One figure of the page.

    Attributes
    ----------
    id : str
        Unique in the report (HTML id; tests find figures by it).
    caption : str
    data : Any
        What the figure draws (None when computing it failed).
    png : bytes or None
        The image (None when the figure failed).
    error : str or None
        Why the figure could not be made (shown in the page instead of the image).
    """

    id: str
    caption: str
    data: Any = None
    png: bytes | None = None
    error: str | None = None


@dataclass
class TableBlock:
    """A table; the first cell of a row is its key. ``id`` is unique in the report."""

    id: str
    headers: Sequence[str]
    rows: list[Sequence[Any]]
    caption: str = ""


@dataclass
class TextBlock:
    """Trusted HTML made by a section (every user-provided string already escaped)."""

    html: str


Block = FigureBlock | TableBlock | TextBlock


def text(*paragraphs: str, tag: str = "p") -> TextBlock:
    """Paragraphs of plain text (escaped)."""
    return TextBlock("".join(f"<{tag}>{html.escape(str(p))}</{tag}>" for p in paragraphs))


def bullets(items: Iterable[Any]) -> TextBlock:
    """A list of plain-text items (escaped)."""
    return TextBlock("<ul>" + "".join(f"<li>{html.escape(str(x))}</li>" for x in items) + "</ul>")


@dataclass
class Section:
    """A heading and its blocks; ``subsections`` nest one level."""

    id: str
    title: str
    blocks: list[Block] = field(default_factory=list)
    subsections: list["Section"] = field(default_factory=list)
    failed: str | None = None  # why the section could not be built

    def walk(self) -> Iterable[Block]:
        yield from self.blocks
        for s in self.subsections:
            yield from s.walk()


# ----------------------------------------------------------------------------- figures

#: Resolution of the embedded figures (the page scales them to its width).
DPI = 100.0


def figure_png(fig: Any, dpi: float = DPI) -> bytes:
    """PNG bytes of a matplotlib Figure (closed afterwards when it belongs to pyplot)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    if getattr(fig, "number", None) is not None:  # made by pyplot (arviz-plots): release it
        import matplotlib.pyplot as plt

        plt.close(fig)
    return buf.getvalue()


def _error_text(exc: BaseException) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
    return f"{type(exc).__name__}: {exc}{where}"


def figure(id: str, caption: str, compute: Callable[[], Any], draw: Callable[[Any], Any]) -> FigureBlock:
    """A figure from ``compute()`` (the data) and ``draw(data)`` (a matplotlib Figure).

    Any exception is caught: the block then carries the error instead of an image (the
    page says which figure failed and why).
    """
    block = FigureBlock(id, caption)
    try:
        block.data = compute()
        block.png = figure_png(draw(block.data))
    except Exception as exc:  # a failing figure is reported, never a crash
        block.png = None
        block.error = _error_text(exc)
    return block


# ----------------------------------------------------------------------------- folders


def read_json(path: Path) -> Any:
    """A JSON file of a results folder; a broken one is an :class:`InputError` naming it."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(Problem(str(path), f"cannot be read: {exc.strerror or exc}")) from None
    except ValueError as exc:
        raise InputError(Problem(str(path), f"is not valid JSON: {exc}")) from None


@dataclass(eq=False)
class ResultFolder:
    """A results folder of one kind (``"fit"``, ``"sample"``, ...), its JSON files read once."""

    kind: str
    path: Path
    _json: dict = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        """Short name in headings: the folder's name and kind."""
        return f"{self.path.name} ({self.kind})"

    @property
    def id(self) -> str:
        return _slug(f"{self.kind}-{self.path.name}")

    def has(self, name: str) -> bool:
        return (self.path / name).is_file()

    def json(self, name: str) -> Any:
        """Content of ``name`` in this folder (None when absent)."""
        if name not in self._json:
            self._json[name] = read_json(self.path / name) if self.has(name) else None
        return self._json[name]

    @cached_property
    def datatree(self) -> Any:
        """``posterior.nc`` opened lazily with xarray (None when absent)."""
        if not self.has("posterior.nc"):
            return None
        import xarray as xr

        tree = xr.open_datatree(self.path / "posterior.nc")
        try:  # read once into memory: no file left open behind the report
            return tree.load()
        finally:
            tree.close()

    @property
    def provenance(self) -> dict:
        """The provenance of this folder's results: its main JSON's, else ``run.json``'s."""
        kind = _KINDS.get(self.kind)
        for name in (kind.files if kind else ()) + ("run.json", "provenance.json"):
            doc = self.json(name) if name.endswith(".json") else None
            if isinstance(doc, Mapping):
                prov = doc.get("provenance") if name != "provenance.json" else doc
                if isinstance(prov, Mapping) and prov:
                    return dict(prov)
        return {}


def _slug(s: str) -> str:
    out = "".join(c if c.isalnum() else "-" for c in s).strip("-").lower()
    return out or "x"


@dataclass(frozen=True)
class FolderKind:
    """A kind of results folder and its section (see the module docstring)."""

    name: str
    title: str
    files: tuple[str, ...]
    build: Callable[[ResultFolder, "ReportContext"], list[Block]]
    order: int
    accepts: Callable[[Path], bool] | None = None

    def matches(self, path: Path) -> bool:
        return all((path / f).is_file() for f in self.files) and (self.accepts is None or self.accepts(path))


@dataclass(frozen=True)
class ReportSectionKind:
    name: str
    title: str
    build: Callable[["ReportContext"], list[Block]]
    order: int


_KINDS: dict[str, FolderKind] = {}
_REPORT_SECTIONS: dict[str, ReportSectionKind] = {}


def folder_section(name: str, *, title: str, files: Sequence[str], order: int,
                   accepts: Callable[[Path], bool] | None = None):
    """Register the section of a kind of results folder (decorator).

    Parameters
    ----------
    name : str
        Kind of folder (``"fit"``); also the folder's ``kind``.
    title : str
        Heading of the section (followed by the folder's name).
    files : sequence of str
        Files the folder must contain to be of this kind.
    order : int
        Position of the section in the page (report sections interleave by order).
    accepts : callable, optional
        Further test on the folder (e.g. the ``strategy`` in ``estimates.json``).
    """
    def register(fn):
        _KINDS[name] = FolderKind(name, title, tuple(files), fn, order, accepts)
        return fn
    return register


def report_section(name: str, *, title: str, order: int):
    """Register a section over all folders of a report (decorator); ``fn(ctx) -> blocks``."""
    def register(fn):
        _REPORT_SECTIONS[name] = ReportSectionKind(name, title, fn, order)
        return fn
    return register


@dataclass(eq=False)
class ReportContext:
    """Everything a section may use: the folders, the campaign, a cache shared by sections.

    Attributes
    ----------
    folders : list of ResultFolder
        In the order given on the command line.
    campaign : Campaign or None
        Loaded from a campaign folder given or named by the results (``run.json``,
        provenance); None when none was found (sections that need it say so).
    campaign_path : Path or None
    cache : dict
        Results computed once and shared (predicted flights, draws).
    """

    folders: list[ResultFolder]
    campaign: Any = None
    campaign_path: Path | None = None
    cache: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def of_kind(self, *kinds: str) -> list[ResultFolder]:
        return [f for f in self.folders if f.kind in kinds]

    def first(self, *kinds: str) -> ResultFolder | None:
        found = self.of_kind(*kinds)
        return found[0] if found else None

    def cached(self, key: Any, compute: Callable[[], Any]) -> Any:
        if key not in self.cache:
            self.cache[key] = compute()
        return self.cache[key]


#: ``id`` of the table of estimated coefficients (also written as CSV beside the page).
ESTIMATES_TABLE = "estimates-table"
