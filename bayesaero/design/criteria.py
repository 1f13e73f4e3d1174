"""Design criteria on summed Fisher information: D, A, predicted sd of targets, greedy picks.

Pure numpy on stacks of information matrices ``F[d]`` (one per posterior draw ``d``,
scaled weights ``theta_j = p_j / scale_j``, see :mod:`bayesaero.design.information`).
The existing campaign's information ``F_0 = P + sum_i S_i`` includes a prior ``P`` so
that every criterion is finite even for a weight the campaign does not inform.

For a candidate with information ``F_c`` (zero for a draw where its flight tumbles):

D-optimal
    ``gain = 1/2 [log det(F_0 + F_c) - log det F_0]``, nats: the information a Gaussian
    linearized experiment adds (the log of the factor by which the confidence ellipsoid's
    volume shrinks). Invariant to the parameter scales.
A-optimal
    ``a_ratio = tr (F_0 + F_c)^-1 / tr F_0^-1``: the fraction of the summed (scaled)
    variance that remains; smaller is better.
targets
    A target is a linear function of the weights, ``t = g^T p`` (a weight; a coefficient
    at (Mach, alpha_t), from :meth:`AeroDescription.design`; or a coefficient over a Mach
    range, whose sd is the rms over 11 points). ``sd = sqrt(g_s^T F^-1 g_s)`` with
    ``g_s = g * scale``; ``ratio = sd_after / sd_before``.

Bayesian averaging: every score is the mean over draws of its per-draw value (an
expected utility under the posterior, robust to what is not yet known).

Ranking (``criterion``): ``"D"`` by mean gain (largest first), ``"A"`` by mean a_ratio
(smallest first), ``"targets"`` by the mean over targets of the mean log sd ratio
(largest shrinkage first; the geometric mean of the ratios).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..aero import COEFFICIENTS, AeroDescription
from ..errors import InputError, Problem

CRITERIA = ("D", "A", "targets")
#: Points of a Mach-range target.
RANGE_POINTS = 11
_TARGET = re.compile(r"^(?P<c>[A-Za-z]+)@(?P<m1>[0-9.]+)(?:-(?P<m2>[0-9.]+))?(?:/(?P<a>[0-9.]+))?$")


@dataclass(frozen=True)
class Target:
    """A linear function of the weights whose predicted sd is scored.

    Attributes
    ----------
    name : str
        As given (``Cmq1``, ``Cma@1.3/5``, ``Cmq@1.2-2.6``).
    rows : ndarray (k, p)
        ``d t / d p`` at each of its k points (weight units).
    description : str
    """

    name: str
    rows: np.ndarray
    description: str


def parse_targets(specs: Sequence[str] | str | None, aero: AeroDescription, weights: Sequence[str],
                  origin: str = "--targets") -> list[Target]:
    """Targets from their names.

    ``NAME`` is an estimated weight (``Cmq1``, ``Da``); ``C@M`` or ``C@M/ALPHA`` a
    coefficient at Mach ``M`` and total angle of attack ``ALPHA`` deg (default 0);
    ``C@M1-M2[/ALPHA]`` the coefficient over a Mach range (rms sd over 11 points).
    Several may be given in one comma-separated string.
    """
    if specs is None:
        return []
    if isinstance(specs, str):
        specs = [specs]
    names = [s.strip() for spec in specs for s in spec.split(",") if s.strip()]
    out: list[Target] = []
    problems = []
    weights = list(weights)
    for name in names:
        if name in weights:
            row = np.zeros((1, len(weights)))
            row[0, weights.index(name)] = 1.0
            out.append(Target(name, row, f"weight {name}"))
            continue
        m = _TARGET.match(name)
        if m is None:
            problems.append(Problem(origin, f"{name!r} is neither an estimated weight ({', '.join(weights)}) nor "
                                            "C@MACH, C@MACH/ALPHA_DEG or C@M1-M2 with C a coefficient"))
            continue
        c = m["c"]
        if c not in COEFFICIENTS or c not in aero.tables:
            problems.append(Problem(origin, f"{name}: {c} is not a coefficient of this vehicle "
                                            f"({', '.join(t for t in COEFFICIENTS if t in aero.tables)})"))
            continue
        try:
            m1 = float(m["m1"])
            m2 = float(m["m2"]) if m["m2"] else None
            alpha = float(m["a"]) if m["a"] else 0.0
        except ValueError:
            problems.append(Problem(origin, f"{name}: Mach and alpha_t must be numbers"))
            continue
        if m2 is not None and not m2 > m1:
            problems.append(Problem(origin, f"{name}: a Mach range needs M1 < M2"))
            continue
        machs = np.array([m1]) if m2 is None else np.linspace(m1, m2, RANGE_POINTS)
        rows = aero.design(c, machs, np.full(machs.shape, math.radians(alpha)), weights)
        if not np.any(rows):
            problems.append(Problem(origin, f"{name}: none of the estimated weights acts on {c} there"))
            continue
        where = f"Mach {m1:g}" if m2 is None else f"Mach {m1:g}-{m2:g} (rms of {RANGE_POINTS} points)"
        out.append(Target(name, rows, f"{c} at {where}, alpha_t {alpha:g} deg"))
    if problems:
        raise InputError(problems)
    return out


def _inv(F: np.ndarray) -> np.ndarray:
    return np.linalg.inv(F)


def _logdet(F: np.ndarray) -> np.ndarray:
    sign, logdet = np.linalg.slogdet(F)
    return np.where(sign > 0, logdet, -np.inf)


def target_sd(cov: np.ndarray, targets: Sequence[Target], scales: np.ndarray) -> dict[str, np.ndarray]:
    """Per target, the sd for every draw (weight units of the target)."""
    out = {}
    for t in targets:
        g = t.rows * scales  # (k, p)
        var = np.einsum("kp,dpq,kq->dk", g, cov, g)
        out[t.name] = np.sqrt(np.maximum(var, 0.0).mean(axis=1))
    return out


def weight_sd(cov: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(d, p) sd of every weight for every draw, weight units."""
    return np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0)) * scales


@dataclass
class Scores:
    """Scores of adding information ``F_c`` to a base ``F_0`` (draw-averaged values)."""

    gain_nats: float
    a_ratio: float
    targets: dict[str, dict[str, float]]
    weight_sd: dict[str, float]
    key: float

    def to_dict(self) -> dict:
        return {"information_gain_nats": self.gain_nats, "a_ratio": self.a_ratio, "targets": self.targets,
                "weight_sd_after": self.weight_sd}


def score(F0: np.ndarray, Fc: np.ndarray, targets: Sequence[Target], scales: np.ndarray, weights: Sequence[str],
          criterion: str) -> Scores:
    """Scores of one candidate; ``F0``, ``Fc`` stacks (d, p, p)."""
    F1 = F0 + Fc
    gain = 0.5 * (_logdet(F1) - _logdet(F0))
    c0, c1 = _inv(F0), _inv(F1)
    a_ratio = np.trace(c1, axis1=1, axis2=2) / np.trace(c0, axis1=1, axis2=2)
    s0, s1 = target_sd(c0, targets, scales), target_sd(c1, targets, scales)
    tdoc = {n: {"sd_before": float(s0[n].mean()), "sd_after": float(s1[n].mean()),
                "ratio": float(np.mean(s1[n] / s0[n]))} for n in s0}
    wsd = weight_sd(c1, scales).mean(axis=0)
    if criterion == "D":
        key = -float(gain.mean())
    elif criterion == "A":
        key = float(a_ratio.mean())
    else:
        key = float(np.mean([np.mean(np.log(s1[n] / s0[n])) for n in s0])) if s0 else -float(gain.mean())
    return Scores(float(gain.mean()), float(a_ratio.mean()), tdoc, dict(zip(weights, map(float, wsd))), key)


def greedy(F0: np.ndarray, candidates: Mapping[str, np.ndarray], n: int, targets: Sequence[Target],
           scales: np.ndarray, weights: Sequence[str], criterion: str) -> list[tuple[str, Scores]]:
    """The best ``n`` candidates one by one, each scored given the campaign and the picks before it."""
    base = F0.copy()
    left = dict(candidates)
    picks = []
    for _ in range(min(n, len(left))):
        scored = {cid: score(base, Fc, targets, scales, weights, criterion) for cid, Fc in left.items()}
        best = min(scored, key=lambda c: (scored[c].key, c))
        picks.append((best, scored[best]))
        base = base + left.pop(best)
    return picks


def contributions(prior: np.ndarray, trials: Mapping[str, np.ndarray], targets: Sequence[Target], scales: np.ndarray,
                  weights: Sequence[str], criterion: str) -> dict[str, Scores]:
    """What each existing trial adds to the others (= what dropping it would cost)."""
    total = prior + sum(trials.values())
    return {tid: score(total - S, S, targets, scales, weights, criterion) for tid, S in trials.items()}
