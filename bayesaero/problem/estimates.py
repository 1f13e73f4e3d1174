"""``estimates.json``: the one reader and writer of the results schema.

The least-squares fit (``bayesaero fit``) and the sampler (``bayesaero sample``) write
it; the sampler's ``--init`` and ``bayesaero predict --states`` read it. Layout (readers
ignore keys they do not know)::

    {"schema": "bayesaero-estimates/1",
     "strategy": "multiple",                       # "single", "multiple" or "bayes"
     "parameters": {"CD0": {"estimate": 0.55, "sd": 0.002, "status": "determined"}},
     "trials": {"case1": {"mach_mean": 2.55, "V0": {"estimate": 885.1, "sd": 0.05}, ...}},
     "correlation": {"names": ["CD0", ...], "matrix": [[1.0, ...]]},
     "noise": {"case1": {"radar_m_s": 0.3, "magnetometer": 1e-7}},
     "cost": {"case1": {"radar_per_sample": 0.01, "magnetometer_per_sample": 9e-15}},
     "converged": true}

Units: SI and radians (initial states as :data:`~bayesaero.names.INITIAL_STATE_NAMES`),
coefficients per radian. Non-finite numbers are written as ``null`` (strict JSON); what
each analysis adds is described by its writer (:mod:`bayesaero.fit.results`,
:func:`bayesaero.bayes.sample.estimates`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, Problem
from ..names import INITIAL_STATE_NAMES
from ..tomlfile import write_text_atomic

SCHEMA = "bayesaero-estimates/1"
ESTIMATES_FILE = "estimates.json"
#: Values of ``strategy``: the two least-squares fits and the posterior.
KNOWN_STRATEGIES: tuple[str, ...] = ("single", "multiple", "bayes")


def clean_json(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean_json(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    return value


def write_estimates(path: str | os.PathLike, document: Mapping[str, Any]) -> Path:
    """Write ``estimates.json`` atomically (strict JSON: no NaN), stamped with :data:`SCHEMA`."""
    path = Path(path)
    write_text_atomic(path, json.dumps(clean_json({"schema": SCHEMA, **document}), indent=1, allow_nan=False) + "\n")
    return path


def _finite(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and abs(v) <= 1e300 and math.isfinite(v)


def check_estimates(doc: Any, where: str, *, complete: bool = True, prefix: str = "") -> dict:
    """Check a parsed ``estimates.json`` and return it.

    Always: a JSON object whose ``parameters`` and ``trials`` (when present) are objects,
    with finite numbers wherever an ``estimate`` is given for a weight or an initial
    state. ``complete``: also a known ``strategy``, the groups ``parameters``, ``trials``,
    ``correlation``, ``noise``, ``cost``, and every initial state of every trial (what a
    results file must hold); without it, a partial file (a start point) passes.

    Raises
    ------
    InputError
        Naming ``where``, the key and the rule (messages start with ``prefix``).
    """
    if not isinstance(doc, dict):
        raise InputError(Problem(where, f"{prefix}must be a JSON object" + ("" if complete else " (an estimates.json of a fit)")))
    problems = []
    if complete and doc.get("strategy") not in KNOWN_STRATEGIES:
        problems.append(Problem(where, f"{prefix}strategy must be one of {', '.join(KNOWN_STRATEGIES)}", key="strategy"))
    groups = ("parameters", "trials", "correlation", "noise", "cost") if complete else ("parameters", "trials")
    for group in groups:
        if not isinstance(doc.get(group, None if complete else {}), Mapping):
            problems.append(Problem(where, f"{prefix}" + ("missing or not an object" if complete else "must be an object"),
                                    key=group))

    def check(entry: Any, key: str) -> None:
        if not _finite(entry.get("estimate") if isinstance(entry, Mapping) else None):
            problems.append(Problem(where, f"{prefix}needs a finite number 'estimate'", key=f"{key}.estimate"))

    params = doc.get("parameters")
    for n, e in (params if isinstance(params, Mapping) else {}).items():
        check(e, f"parameters.{n}")
    trials = doc.get("trials")
    for tid, t in (trials if isinstance(trials, Mapping) else {}).items():
        if not isinstance(t, Mapping):
            problems.append(Problem(where, f"{prefix}must be an object of initial states", key=f"trials.{tid}"))
            continue
        missing = [n for n in INITIAL_STATE_NAMES if not (isinstance(t.get(n), Mapping) and _finite(t[n].get("estimate")))]
        if complete and missing:
            problems.append(Problem(where, f"{prefix}needs {{estimate, sd}} of every initial state",
                                    key=f"trials.{tid}.{missing[0]}"))
            continue
        for s in INITIAL_STATE_NAMES:
            if s in t:
                check(t[s], f"trials.{tid}.{s}")
    if problems:
        raise InputError(problems)
    return doc


def load_json(path: str | os.PathLike, prefix: str = "", hint: str = "") -> Any:
    """Parse a JSON file (UTF-8, a byte-order mark allowed).

    Raises
    ------
    InputError
        Naming the file (and the line of a syntax error); messages start with ``prefix``,
        ``hint`` follows "not valid JSON".
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(Problem(str(path), f"{prefix}must be a file, got a folder"))
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise InputError(Problem(str(path), f"{prefix}cannot read: {exc.strerror or exc}")) from None
    except UnicodeDecodeError as exc:
        raise InputError(Problem(str(path), f"{prefix}cannot be read as UTF-8 text ({exc})")) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(Problem(str(path), f"{prefix}not valid JSON{hint}: {exc.msg}", exc.lineno)) from None
    except RecursionError:
        raise InputError(Problem(str(path), f"{prefix}not valid JSON{hint}: nested too deeply")) from None


def read_estimates(path: str | os.PathLike) -> dict:
    """Read and check a complete ``estimates.json`` (:func:`check_estimates`).

    Raises
    ------
    InputError
        Naming the file and the broken rule.
    """
    path = Path(path)
    return check_estimates(load_json(path), str(path))


def read_init(init: str | os.PathLike | Mapping[str, Any] | None) -> dict | None:
    """A start point for the sampler (``--init``): an ``estimates.json`` path, a folder
    holding one, or a dict; None passes. Only the estimates it gives are checked.

    Raises
    ------
    InputError
        Naming the file, the key and the rule (messages start with ``--init:``).
    """
    if init is None:
        return None
    if isinstance(init, Mapping):
        return dict(init)
    p = Path(init)
    if p.is_dir():
        p = p / ESTIMATES_FILE
    doc = load_json(p, "--init: ", " (an estimates.json of a fit is expected)")
    return check_estimates(doc, str(p), complete=False, prefix="--init: ")


def parameter_estimates(doc: Mapping[str, Any]) -> dict[str, float]:
    """Weight name -> ``estimate`` of a checked document."""
    return {n: float(e["estimate"]) for n, e in doc.get("parameters", {}).items()}


def weight_values(doc: Mapping[str, Any]) -> dict[str, float]:
    """Every weight an ``estimates.json`` states: its estimated ones and the ``fixed`` (held) ones.

    Entries that are not finite numbers are left out, so that a report can read an
    unchecked file.
    """
    out = {n: float(e["estimate"]) for n, e in (doc.get("parameters") or {}).items()
           if isinstance(e, Mapping) and _finite(e.get("estimate"))}
    out.update({n: float(v) for n, v in (doc.get("fixed") or {}).items() if _finite(v)})
    return out


def parameter_sds(doc: Mapping[str, Any]) -> dict[str, float]:
    """Weight name -> ``sd`` where the document gives a finite positive one."""
    out = {}
    for n, e in doc.get("parameters", {}).items():
        sd = e.get("sd")
        if _finite(sd) and sd > 0:
            out[n] = float(sd)
    return out


def initial_state_estimates(doc: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Trial id -> {state name -> ``estimate`` (None where absent or not a finite number)}.

    Every trial object of the document, so that a reader can say which state is missing.
    """
    out = {}
    for tid, t in (doc.get("trials") or {}).items():
        if not isinstance(t, Mapping):
            out[tid] = t
            continue
        out[tid] = {n: (v.get("estimate") if isinstance(v, Mapping) else v) for n, v in t.items()
                    if n in INITIAL_STATE_NAMES}
    return out


__all__ = ["ESTIMATES_FILE", "KNOWN_STRATEGIES", "SCHEMA", "check_estimates", "clean_json", "initial_state_estimates", "load_json",
           "parameter_estimates", "parameter_sds", "weight_values", "read_estimates", "read_init", "write_estimates"]
