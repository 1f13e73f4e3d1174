"""Provenance of a result: what produced it, with which software, from which seed.

Every result bayesaero writes records its provenance (issue 6, item 4): the simulated
campaign (``provenance.json`` beside ``campaign.toml``), the predicted campaign of
``bayesaero predict`` (the same file), ``estimates.json`` and ``identifiability.json``
(a ``provenance`` entry), and the demo folder (``provenance.json``). The layout is one
flat JSON object::

    {"bayesaero": "0.1.0", "python": "3.12.3",
     "numpy": "2.1.0", "scipy": "1.14.1", "sympy": "1.13.2", "numba": "0.60.0",
     "xarray": "2024.9.0", "matplotlib": "3.9.2", "pymc": "5.17.0", "pytensor": "2.25.5",
     "arviz": "0.20.0", "nutpie": null,                   # null: not installed
     "platform": "Linux-6.8.0-x86_64-with-glibc2.39", "machine": "x86_64",
     "created": "2025-01-01T12:00:00+00:00",               # UTC, ISO 8601
     "command": "bayesaero simulate --builtin basic-finner --out camp --seed 0",
     "seed": 0,                                            # null: the result draws no random numbers
     ...}                                                  # further keys of the caller (plan, campaign)

Re-running the command with the same seed and the same package versions gives the same
numbers (only ``created`` differs).

Layering: this module imports only the standard library, so that every layer may use it.
Package versions, bayesaero's included, are read from the installed distributions'
metadata; nothing is imported to learn its version.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

#: Distributions whose versions every provenance records (``None`` when not installed).
PACKAGES = ("numpy", "scipy", "sympy", "numba", "xarray", "matplotlib", "pymc", "pytensor", "arviz", "nutpie")
#: Name of the provenance file of a result folder (campaign folders included).
FILE_NAME = "provenance.json"


def package_version(name: str) -> str | None:
    """The installed version of distribution ``name``, or None when it is not installed."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def command_line(argv: list[str] | tuple[str, ...] | None = None, program: str | None = None) -> str:
    """A shell-quoted command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments; default ``sys.argv`` (program included).
    program : str, optional
        Put in front of ``argv`` (``"bayesaero"`` when ``argv`` holds only the arguments).

    Returns
    -------
    str
        The words joined with :func:`shlex.join`, so that the line can be pasted into a shell.
    """
    words = list(sys.argv if argv is None else argv)
    if program is not None:
        words = [program, *words]
    return shlex.join(words)


def provenance(command: str | None = None, seed: int | None = None, **extra: Any) -> dict[str, Any]:
    """The provenance record of a result.

    Parameters
    ----------
    command : str, optional
        The command that produced the result; default :func:`command_line` of
        ``sys.argv``. Library callers pass a description of the call instead (e.g.
        ``"bayesaero demo"``).
    seed : int, optional
        The seed of the random numbers the result depends on; None when it draws none
        (the least-squares fits, the identifiability analysis).
    **extra
        Further JSON-ready entries (e.g. ``plan``, ``campaign``); they may not replace the
        standard keys.

    Returns
    -------
    dict
        ``bayesaero``, ``python``, the versions of :data:`PACKAGES` (None when not
        installed), ``platform``, ``machine``, ``created`` (UTC, ISO 8601, seconds),
        ``command``, ``seed`` and ``extra``; see the module docstring.

    Raises
    ------
    ValueError
        When ``extra`` names a standard key.
    """
    record: dict[str, Any] = {"bayesaero": package_version("bayesaero"), "python": platform.python_version()}
    record.update({name: package_version(name) for name in PACKAGES})
    record.update({
        "platform": platform.platform(), "machine": platform.machine(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command_line() if command is None else command,
        "seed": None if seed is None else int(seed),
    })
    clash = sorted(set(extra) & set(record))
    if clash:
        raise ValueError(f"provenance: extra keys {', '.join(clash)} would replace standard entries")
    record.update(extra)
    return record


def write_provenance(folder: str | os.PathLike, record: dict[str, Any] | None = None, **kwargs: Any) -> Path:
    """Write ``provenance.json`` into ``folder`` atomically; returns its path.

    Parameters
    ----------
    folder : path-like
        The result folder (created when missing).
    record : dict, optional
        A record of :func:`provenance`; default ``provenance(**kwargs)``.
    **kwargs
        Arguments of :func:`provenance` when ``record`` is None.

    Returns
    -------
    Path
        ``folder / "provenance.json"``.
    """
    if record is None:
        record = provenance(**kwargs)
    elif kwargs:
        raise TypeError("write_provenance: give either a record or the arguments of provenance(), not both")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / FILE_NAME
    text = json.dumps(record, indent=1, allow_nan=False, ensure_ascii=False) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{FILE_NAME}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_provenance(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The ``provenance.json`` of a result folder, or None when it has none."""
    path = Path(folder) / FILE_NAME
    if not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


__all__ = ["FILE_NAME", "PACKAGES", "command_line", "package_version", "provenance", "read_provenance",
           "write_provenance"]
