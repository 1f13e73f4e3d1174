"""TOML mutations for the property-based reader tests (hypothesis strategies and checks).

A mutation is damage a file meets in practice — a key line lost in an edit, a value of
the wrong type (string, array, table, boolean, date), a physical quantity set to 0,
negative, nan, inf or scaled by 1000 (millimetres for metres), an unknown key, term or
table, the file cut short or emptied — or noise: random bytes, a BOM, CRLF line ends.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

from bayesaero.errors import InputError

_ASSIGN = re.compile(r'^(\s*"?[A-Za-z0-9_\-]+"?\s*=\s*)(.+?)(\s*#.*)?$')

#: Values of the wrong type or of an impossible size; the strings are code that must
#: never be evaluated (a file is data).
WRONG_VALUES = (
    '"x"', '""', "[1.0, 2.0]", "[]", "[[1.0], [2.0]]", "{ a = 1.0 }", "true", "1979-05-27", "0", "0.0", "-1",
    "-0.5", "nan", "-nan", "inf", "-inf", "1e400", "9" * 30, "9" * 400, "1e-300", '"1 + 1"',
    "\"__import__('os').getcwd()\"", '"sin(x)"', "[nan, 1.0, 2.0]", "[0.0, 0.0, 0.0]", "[[1, 0, 0], [1, 0, 0], [0, 0, 1]]",
)

#: Lines that are valid TOML on their own; wherever hypothesis inserts them they add an
#: unknown key, a duplicate key or table, an unknown coefficient or term.
GENERIC_INSERTS = (
    "unknown_key = 1.0", "[unknown_table]", "[coefficients.CX]\nCX0 = 1.0", "[coefficients.CD]\nCD9 = 1.0",
    "CD9 = 1.0", "Cmq7 = 2.0", "[coefficients]", "name = 5", 'vehicle = "no_such_vehicle"', "[[trials]]",
)


def _assignments(lines: list[str]) -> list[int]:
    return [i for i, line in enumerate(lines) if _ASSIGN.match(line) and not line.lstrip().startswith("#")]


@st.composite
def toml_mutation(draw: st.DrawFn, text: str, inserts: tuple[str, ...] = ()) -> bytes:
    """One realistic or random damage to a TOML text (see the module docstring)."""
    data = text.encode()
    lines = text.split("\n")
    kinds = ["truncate", "empty", "random_file", "insert_bytes", "bom", "crlf", "delete_line", "duplicate_line",
             "wrong_value", "wrong_value", "scale", "scale", "insert_line", "insert_line"]
    kind = draw(st.sampled_from(kinds))
    if kind == "truncate":
        return data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    if kind == "empty":
        return draw(st.sampled_from([b"", b"\n", b"  \n\t\n", b"# only a comment\n"]))
    if kind == "random_file":
        return draw(st.binary(max_size=200))
    if kind == "insert_bytes":
        at = draw(st.integers(0, len(data)))
        return data[:at] + draw(st.binary(min_size=1, max_size=12)) + data[at + draw(st.integers(0, 4)):]
    if kind == "bom":
        return b"\xef\xbb\xbf" + data
    if kind == "crlf":
        return data.replace(b"\n", b"\r\n")
    if kind in ("delete_line", "duplicate_line"):
        i = draw(st.integers(0, len(lines) - 1))
        lines[i:i + 1] = [] if kind == "delete_line" else [lines[i], lines[i]]
        return "\n".join(lines).encode()
    if kind == "insert_line":
        i = draw(st.integers(0, len(lines)))
        lines.insert(i, draw(st.sampled_from(GENERIC_INSERTS + inserts)))
        return "\n".join(lines).encode()
    candidates = _assignments(lines)
    i = draw(st.sampled_from(candidates))
    m = _ASSIGN.match(lines[i])
    assert m is not None
    head, value, tail = m.group(1), m.group(2), m.group(3) or ""
    if kind == "scale":
        try:
            number = float(value)
        except ValueError:  # not a plain number: scale every number of an array
            numbers = re.findall(r"-?\d+\.?\d*(?:e-?\d+)?", value)
            number = None
        factor = draw(st.sampled_from([1e3, 1e-3, -1.0, 0.0, 1e6]))
        if number is not None:
            new = repr(number * factor)
        elif numbers:
            new = re.sub(r"-?\d+\.?\d*(?:e-?\d+)?", lambda g: repr(float(g.group(0)) * factor), value)
        else:
            new = "0.0"
    else:
        new = draw(st.sampled_from(WRONG_VALUES))
    lines[i] = head + new + tail
    return "\n".join(lines).encode()


def toml_state(data: bytes) -> str:
    """``"valid"`` TOML, ``"invalid"`` TOML text, or ``"unreadable"`` (empty, not UTF-8)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return "unreadable"
    if not text.strip():
        return "unreadable"
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return "invalid"
    return "valid"


def assert_names_place(exc: InputError, path: Path, data: bytes, others: tuple[Path, ...] = ()) -> None:
    """Every problem names the file (or another file it refers to), a rule, and — when
    the text was TOML at all — the line or key it concerns."""
    assert exc.problems, "an InputError without problems"
    state = toml_state(data)
    n_lines = data.count(b"\n") + 1
    files = {str(path)} | {str(o) for o in others}
    for p in exc.problems:
        assert p.file in files, (p, files)
        assert isinstance(p.rule, str) and p.rule.strip(), p
        assert p.line is None or 1 <= p.line <= n_lines, (p, n_lines)
        if p.file != str(path):
            continue
        if state == "valid":
            assert p.line is not None or p.key, p
        elif state == "invalid":
            assert p.line is not None, p
        str(p)
    assert "Traceback" not in str(exc)


def load_or_refuse(load: Callable[[Path], Any], path: Path, data: bytes, others: tuple[Path, ...] = ()) -> Any:
    """``load(path)``; an InputError is checked and gives None; anything else propagates."""
    path.write_bytes(data)
    try:
        return load(path)
    except InputError as exc:
        assert_names_place(exc, path, data, others)
        return None
