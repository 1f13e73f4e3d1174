"""Coefficient descriptions: which polynomial terms each aerodynamic coefficient has.

A coefficient ``C`` (one of :data:`COEFFICIENTS`) is a weighted sum of terms in Mach and
total angle of attack (MODEL.md, "Coefficient descriptions"; DATA_FORMAT.md, "Coefficient
tables")::

    C(M, alpha_t) = sum_k C<k> * phi_k(M - mach_ref, alpha_t)

    k:      0   1    2      3        4        5          Da
    phi_k:  1   M*   M*^2   s^2      s^4      M* s       (alpha_t - alpha_bar)_+^2

with ``s = sin(alpha_t)``. The parameters are the weights, named as in the thesis
(``CD0``, ``Cma2``, ``Cmq1``, ``Da``). The set of terms is data: a vehicle file names them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from .errors import Problem

#: Coefficients, in the order used by every array in bayesaero.
COEFFICIENTS: tuple[str, ...] = ("CD", "CLa", "Clp", "Cld", "Cma", "Cmq")
#: Term keys, in the order of the basis (``phi_k``).
TERMS: tuple[str, ...] = ("0", "1", "2", "3", "4", "5", "Da")
N_COEFFICIENTS = len(COEFFICIENTS)
#: alpha_bar of a coefficient without a spline term: beyond any alpha_t, so the term is 0.
NO_SPLINE = 4.0
N_TERMS = len(TERMS)

TERM_DESCRIPTIONS = {
    "0": "1",
    "1": "M*",
    "2": "M*^2",
    "3": "sin^2(alpha_t)",
    "4": "sin^4(alpha_t)",
    "5": "M* sin(alpha_t)",
    "Da": "(alpha_t - alpha_bar)_+^2",
}


def parameter_name(coefficient: str, term: str) -> str:
    """Thesis name of a weight: ``CD0``, ``Cmq3``; the Cmq spline weight is ``Da``."""
    if term == "Da":
        return "Da" if coefficient == "Cmq" else f"{coefficient}Da"
    return f"{coefficient}{term}"


def split_parameter_name(name: str) -> tuple[str, str] | None:
    """Inverse of :func:`parameter_name`, or None when the name is not in the vocabulary."""
    if name == "Da":
        return "Cmq", "Da"
    for coefficient in sorted(COEFFICIENTS, key=len, reverse=True):
        if name.startswith(coefficient):
            rest = name[len(coefficient):]
            if rest in TERMS:
                return coefficient, rest
    return None


def terms(mach_star: Any, s: Any, s2: Any, spline: Any) -> list[Any]:
    """The seven terms from M*, sin(alpha_t), sin^2(alpha_t) and (alpha_t - alpha_bar)_+,
    for any array library (numpy, sympy): the one statement of the term vocabulary."""
    return [mach_star * 0 + 1, mach_star, mach_star * mach_star, s2, s2 * s2, mach_star * s, spline * spline]


def basis(mach: Any, alpha_t: Any, mach_ref: float = 0.0, alpha_bar: float = math.radians(10.0)) -> np.ndarray:
    """Values of the seven terms, shape ``(..., 7)``.

    Parameters
    ----------
    mach : array_like
        Mach number.
    alpha_t : array_like
        Total angle of attack, rad.
    mach_ref : float
        ``M* = M - mach_ref``.
    alpha_bar : float
        Start of the spline term, rad.
    """
    m = np.asarray(mach, dtype=float) - mach_ref
    at = np.asarray(alpha_t, dtype=float)
    m, at = np.broadcast_arrays(m, at)
    s = np.sin(at)
    return np.stack(terms(m, s, s * s, np.maximum(at - alpha_bar, 0.0)), axis=-1)


@dataclass(frozen=True)
class CoefficientTable:
    """The terms of one coefficient and their weights.

    Parameters
    ----------
    coefficient : str
        One of :data:`COEFFICIENTS`.
    weights : mapping
        Term key (``"0"`` ... ``"5"``, ``"Da"``) to weight; absent terms are zero and not
        estimated.
    mach_ref : float
        Mach offset of the Mach terms.
    spline_from_deg : float
        ``alpha_bar`` of the ``Da`` term, deg.
    """

    coefficient: str
    weights: Mapping[str, float]
    mach_ref: float = 0.0
    spline_from_deg: float = 10.0

    @property
    def alpha_bar(self) -> float:
        """``alpha_bar`` in rad."""
        return math.radians(self.spline_from_deg)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(parameter_name(self.coefficient, t) for t in TERMS if t in self.weights)

    def evaluate(self, mach: Any, alpha_t: Any) -> np.ndarray:
        """Coefficient value at Mach ``mach`` and total angle of attack ``alpha_t`` (rad)."""
        w = np.array([self.weights.get(t, 0.0) for t in TERMS])
        return basis(mach, alpha_t, self.mach_ref, self.alpha_bar) @ w


@dataclass(frozen=True)
class AeroDescription:
    """All coefficient tables of a vehicle (coefficients not listed are zero).

    The parameter vector of the engine and of every fit is :attr:`parameter_names`, in the
    order of :data:`COEFFICIENTS` then :data:`TERMS`.
    """

    tables: Mapping[str, CoefficientTable] = field(default_factory=dict)

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(n for c in COEFFICIENTS if c in self.tables for n in self.tables[c].parameter_names)

    @cached_property
    def parameter_index(self) -> np.ndarray:
        """``(n, 2)`` integer array: (coefficient index, term index) of every parameter."""
        rows = [split_parameter_name(n) for n in self.parameter_names]
        return np.array([(COEFFICIENTS.index(c), TERMS.index(t)) for c, t in rows], dtype=np.int64).reshape(-1, 2)

    @property
    def values(self) -> dict[str, float]:
        """Parameter name -> weight."""
        out = {}
        for c in COEFFICIENTS:
            if c in self.tables:
                for t in TERMS:
                    if t in self.tables[c].weights:
                        out[parameter_name(c, t)] = float(self.tables[c].weights[t])
        return out

    @property
    def vector(self) -> np.ndarray:
        return np.array(list(self.values.values()), dtype=float)

    def evaluate_all(self, mach: float, alpha_t: float, W: np.ndarray | None = None) -> np.ndarray:
        """The six coefficient values (order :data:`COEFFICIENTS`) at one point, from the
        ``(6, 7)`` weights ``W`` (default the tables')."""
        W = self.weight_matrix() if W is None else W
        return np.einsum("jk,jk->j", W, basis(mach, alpha_t, self.mach_ref, self.alpha_bar))

    def weight_matrix(self, values: Mapping[str, float] | np.ndarray | None = None) -> np.ndarray:
        """``(6, 7)`` weights, zero where a term is absent; ``values`` overrides the table."""
        w = np.zeros((N_COEFFICIENTS, N_TERMS))
        names = self.parameter_names
        if values is None:
            vals = self.vector
        elif isinstance(values, Mapping):
            unknown = set(values) - set(names)
            if unknown:
                raise KeyError(f"parameters not in this vehicle description: {sorted(unknown)}")
            base = self.values
            base.update({k: float(v) for k, v in values.items()})
            vals = np.array([base[n] for n in names])
        else:
            vals = np.asarray(values, dtype=float)
            if vals.shape != (len(names),):
                raise ValueError(f"expected {len(names)} parameter values, got shape {vals.shape}")
        idx = self.parameter_index
        w[idx[:, 0], idx[:, 1]] = vals
        return w

    @cached_property
    def mach_ref(self) -> np.ndarray:
        return np.array([self.tables[c].mach_ref if c in self.tables else 0.0 for c in COEFFICIENTS])

    @cached_property
    def alpha_bar(self) -> np.ndarray:
        """Spline start per coefficient, rad; :data:`NO_SPLINE` where a table has no Da term."""
        return np.array([self.tables[c].alpha_bar if c in self.tables and "Da" in self.tables[c].weights else NO_SPLINE
                         for c in COEFFICIENTS])

    def evaluate(self, coefficient: str, mach: Any, alpha_t: Any, values: Mapping[str, float] | None = None) -> np.ndarray:
        """Value of one coefficient (zero if the vehicle has no table for it)."""
        if coefficient not in COEFFICIENTS:
            raise KeyError(f"unknown coefficient {coefficient!r}; known: {', '.join(COEFFICIENTS)}")
        if coefficient not in self.tables:
            return np.zeros(np.broadcast_shapes(np.shape(mach), np.shape(alpha_t)))
        return self.with_values(values).tables[coefficient].evaluate(mach, alpha_t) if values else self.tables[coefficient].evaluate(mach, alpha_t)

    def design(self, coefficient: str, mach: Any, alpha_t: Any, names: Sequence[str] | None = None) -> np.ndarray:
        """Linear map from weights to one coefficient on points, shape (n_points, len(names)).

        ``evaluate(coefficient, mach, alpha_t) = design(...) @ vector`` with ``names`` the
        description's ``parameter_names`` (default); other names (another coefficient's
        weights, initial states) get zero columns. Coefficients are linear in the weights,
        so this is also their gradient.
        """
        names = list(self.parameter_names if names is None else names)
        mach = np.atleast_1d(np.asarray(mach, float))
        alpha_t = np.atleast_1d(np.asarray(alpha_t, float))
        G = np.zeros((np.broadcast(mach, alpha_t).size, len(names)))
        if coefficient not in self.tables:
            return G
        t = self.tables[coefficient]
        B = basis(mach, alpha_t, t.mach_ref, t.alpha_bar).reshape(-1, len(TERMS))
        col = {n: i for i, n in enumerate(names)}
        for k, term in enumerate(TERMS):
            i = col.get(parameter_name(coefficient, term))
            if i is not None:
                G[:, i] = B[:, k]
        return G

    def normal_force_design(self, mach: Any, names: Sequence[str] | None = None) -> np.ndarray:
        """:meth:`design` of the normal-force slope CNa = CD + CLa at alpha_t = 0 (per rad).

        CNa is what moves Cma between c.g. positions (MODEL.md, eq. 4.3).
        """
        return self.design("CD", mach, 0.0, names) + self.design("CLa", mach, 0.0, names)

    def with_values(self, values: Mapping[str, float] | None) -> "AeroDescription":
        """The same terms with other weights (only names of this description allowed)."""
        if not values:
            return self
        w = self.weight_matrix(values)
        tables = {}
        for c, table in self.tables.items():
            ci = COEFFICIENTS.index(c)
            tables[c] = replace(table, weights={t: float(w[ci, TERMS.index(t)]) for t in table.weights})
        return AeroDescription(tables)

    def to_toml(self) -> dict[str, Any]:
        """``{"coefficients": {...}}`` in the layout of DATA_FORMAT.md."""
        out: dict[str, Any] = {}
        for c in COEFFICIENTS:
            if c not in self.tables:
                continue
            t = self.tables[c]
            table: dict[str, Any] = {}
            if t.mach_ref:
                table["mach_ref"] = t.mach_ref
            if "Da" in t.weights:
                table["spline_from_deg"] = t.spline_from_deg
            for term in TERMS:
                if term in t.weights:
                    table[parameter_name(c, term)] = float(t.weights[term])
            out[c] = table
        return {"coefficients": out}

    @classmethod
    def from_toml(cls, coefficients: Any, file: str, line_of=lambda key: None) -> tuple["AeroDescription", list[Problem]]:
        """Parse ``[coefficients.*]`` tables; returns the description and every problem."""
        problems: list[Problem] = []
        tables: dict[str, CoefficientTable] = {}
        if not isinstance(coefficients, Mapping):
            return cls({}), [Problem(file, "must be a table of coefficient tables", line_of("coefficients"), "coefficients")]
        for c, raw in coefficients.items():
            key = f"coefficients.{c}"
            if c not in COEFFICIENTS:
                problems.append(Problem(file, f"unknown coefficient; known: {', '.join(COEFFICIENTS)}", line_of(key), key))
                continue
            if not isinstance(raw, Mapping):
                problems.append(Problem(file, "must be a table", line_of(key), key))
                continue
            weights: dict[str, float] = {}
            mach_ref, spline = 0.0, 10.0
            for k, v in raw.items():
                kk = f"{key}.{k}"
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
                    problems.append(Problem(file, f"must be a finite number, got {v!r}", line_of(kk), kk))
                    continue
                if k == "mach_ref":
                    mach_ref = float(v)
                elif k == "spline_from_deg":
                    spline = float(v)
                    if not 0.0 <= spline < 90.0:
                        problems.append(Problem(file, "must be between 0 and 90 deg", line_of(kk), kk))
                else:
                    split = split_parameter_name(k)
                    if split is None or split[0] != c:
                        allowed = ", ".join(parameter_name(c, t) for t in TERMS)
                        problems.append(Problem(file, f"unknown term of {c}; allowed: mach_ref, spline_from_deg, {allowed}", line_of(kk), kk))
                        continue
                    weights[split[1]] = float(v)
            tables[c] = CoefficientTable(c, weights, mach_ref, spline)
        return cls(tables), problems


def _finite(v: float) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:  # a TOML integer beyond the float range
        return False
