"""Reading TOML with line numbers for error messages, and writing the plain TOML we emit.

``tomllib`` gives no positions, so :class:`TomlDocument` finds the line of a key by a
scan of the text that follows TOML's own table headers. The writer handles what bayesaero
writes (nested tables of scalars, strings, lists and 2-D lists); it never executes text.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .errors import InputError, Problem, ProblemCollector

_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r'^\s*("?)([A-Za-z0-9_\-]+)\1\s*=')


class TomlDocument:
    """A parsed TOML file that can say on which line a key stands.

    Parameters
    ----------
    path : path-like
        The file. Parsing errors become :class:`InputError` with the line of the error.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if self.path.is_dir():
            raise InputError(Problem(str(self.path), "must be a file, got a folder"))
        if not self.path.is_file():
            raise InputError(Problem(str(self.path), "file is missing"))
        try:
            raw = self.path.read_bytes()
            self.text = raw.decode("utf-8-sig")  # a byte-order mark (Windows editors) is not content
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(Problem(str(self.path), f"cannot be read as UTF-8 text ({exc})")) from None
        if not self.text.strip():
            raise InputError(Problem(str(self.path), "file is empty"))
        try:
            self.data: dict[str, Any] = tomllib.loads(self.text)
        except tomllib.TOMLDecodeError as exc:
            m = re.search(r"line (\d+)", str(exc))
            # "at end of document" (a file cut short): the last line.
            line = int(m.group(1)) if m else max(1, len(self.text.splitlines()))
            raise InputError(Problem(str(self.path), f"is not valid TOML: {exc}", line)) from None
        self._lines = self._index()

    def _index(self) -> dict[str, int]:
        where: dict[str, int] = {}
        table = ""
        counts: dict[str, int] = {}
        for number, line in enumerate(self.text.splitlines(), start=1):
            h = _HEADER.match(line)
            if h:
                name = ".".join(part.strip().strip('"') for part in h.group(1).split("."))
                if line.lstrip().startswith("[["):
                    i = counts.get(name, 0)
                    counts[name] = i + 1
                    name = f"{name}.{i}"
                table = name
                where.setdefault(table, number)
                continue
            k = _KEY.match(line)
            if k:
                full = f"{table}.{k.group(2)}" if table else k.group(2)
                where.setdefault(full, number)
        return where

    def line_of(self, key: str) -> int | None:
        """Line of a dotted key (``"mass.Ix"``, ``"trials.0.model"``), or of its table."""
        while key:
            if key in self._lines:
                return self._lines[key]
            key = key.rpartition(".")[0]
        return None

    def problem(self, key: str, rule: str) -> Problem:
        return Problem(str(self.path), rule, self.line_of(key), key)

    def check_keys(self, problems, table: Mapping[str, Any], known, prefix: str = "") -> None:
        """Add to ``problems`` every key of ``table`` (at dotted ``prefix``) that is not ``known``.

        Files are data: a fixed vocabulary of keys, and a misspelt one is named with its
        line and the keys that exist.
        """
        for key in table:
            if key not in known:
                dotted = f"{prefix}.{key}" if prefix else key
                problems.add(self.path, f"unknown key; known: {', '.join(known)}", self.line_of(dotted), dotted)


def get_number(
    doc: TomlDocument,
    table: Mapping[str, Any],
    key: str,
    prefix: str,
    problems: ProblemCollector,
    *,
    required: bool = True,
    positive: bool = False,
    default: float | None = None,
    low: float | None = None,
    high: float | None = None,
    unit_hint: str = "",
) -> float | None:
    """A finite number from a TOML table, or a recorded problem.

    ``low``/``high`` are plausibility limits; the rule names the unit so that a value in
    the wrong unit (a diameter in millimetres) is recognised as such.
    """
    full = f"{prefix}.{key}" if prefix else key
    if key not in table:
        if required:
            problems.add(doc.path, "required key is missing", doc.line_of(prefix) if prefix else None, full)
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        problems.add(doc.path, f"must be a number, got {value!r}", doc.line_of(full), full)
        return default
    try:
        value = float(value)
    except OverflowError:
        problems.add(doc.path, "number is too large", doc.line_of(full), full)
        return default
    if not math.isfinite(value):
        problems.add(doc.path, "must be finite", doc.line_of(full), full)
        return default
    if positive and value <= 0:
        problems.add(doc.path, f"must be positive, got {value:g}", doc.line_of(full), full)
        return default
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = f"between {low:g} and {high:g}" if low is not None and high is not None else (
            f"at least {low:g}" if low is not None else f"at most {high:g}")
        problems.add(
            doc.path,
            f"value {value:g} is implausible: expected {bounds}{unit_hint}",
            doc.line_of(full),
            full,
        )
        return default
    return value


# ---------------------------------------------------------------------------- writing
def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if hasattr(value, "tolist"):
        return _format_value(value.tolist())
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _is_array_of_tables(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, Mapping) for v in value)


def dumps(data: Mapping[str, Any]) -> str:
    """TOML text for nested mappings (tables) of scalars and lists; a non-empty list of
    mappings is an array of tables (``[[trials]]``)."""
    out: list[str] = []

    def emit(table: Mapping[str, Any], name: str, header: str | None = None) -> None:
        arrays = [(k, v) for k, v in table.items() if _is_array_of_tables(v)]
        scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not _is_array_of_tables(v)]
        tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
        if header is not None:
            out.append(header)
        elif name and (scalars or not (tables or arrays)):
            out.append(f"\n[{name}]")
        for k, v in scalars:
            out.append(f"{k} = {_format_value(v)}")
        for k, v in tables:
            emit(v, f"{name}.{k}" if name else k)
        for k, v in arrays:
            full = f"{name}.{k}" if name else k
            for item in v:
                emit(item, full, header=f"\n[[{full}]]")

    emit(data, "")
    return "\n".join(out).lstrip("\n") + "\n"


def write_atomic(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Write a file so that readers see the old or the new content, never half of it.

    ``write(tmp)`` writes the whole content to a temporary path beside ``path``, which is
    then synced and renamed over ``path``; on failure the temporary file is removed and
    ``path`` is untouched. Every file bayesaero writes goes through here.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write text (UTF-8, LF line ends) atomically; see :func:`write_atomic`."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)

    write_atomic(path, write)


def dump(path: str | os.PathLike, data: Mapping[str, Any]) -> None:
    """Write ``data`` as TOML, atomically."""
    write_text_atomic(path, dumps(data))
