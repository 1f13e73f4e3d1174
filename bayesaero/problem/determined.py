"""Which weights the data of a campaign determine: the free set of the fit (issue 12).

The thesis's order is identifiability first, then estimation. Here "the data determine a
weight" is measured against what is known before the flight, its prior
(:mod:`.priors`): with the Fisher information of every weight of the vehicle's tables
and every trial's initial state (the noise-weighted radar and magnetometer samples and
the line of fire, at a start point), a weight is **determined** when its Cramer-Rao sd,
all the other parameters free, is at most :data:`DETERMINED_SD_RATIO` times its prior
sd: the data then hold at least four times the prior's information about it. The
weights that fail are held one at a time, the worst first (a weight without any
sensitivity first of all), and the information of the rest is recomputed, so that of
two collinear weights only the weaker one is held.

Why this rule, and what holding costs. A held weight keeps its nominal value and its
prior sd, which the multiple fit propagates into the sds of the fitted parameters (a
consider covariance, :mod:`bayesaero.fit.uncertainty`). For one held weight ``h`` whose
data-alone sd is above ``r`` times its prior sd, the variance this adds to any fitted
parameter is below ``r^2`` times the variance that fitting ``h`` as well would add (the
Schur complement of the information matrix): with ``r = 0.5`` holding costs at most a
quarter of what freeing costs, while the fit stays well posed. The built-in Basic Finner
campaign (default priors) determines 22 of its 24 weights this way; the two held,
``Cmq4`` and ``CLa4`` (the ``sin^4`` terms), have data-alone sds 9 and 1.8 times their
prior sds.

The start point: the nominal weights of the vehicle and the initial states of the single
fits (or any x0), with the noise of the single fits where the trial files give none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..aero import AeroDescription
from ..engine import RK4, solve
from .data import TrialData
from .launch import LaunchDirection
from .layout import ParameterLayout
from .priors import AeroPrior

#: A weight is determined when its Cramer-Rao sd (all else free) is at most this share of its prior sd.
DETERMINED_SD_RATIO = 0.5


@dataclass(frozen=True)
class DeterminedWeights:
    """Outcome of :func:`determined_weights`.

    Attributes
    ----------
    free : tuple of str
        The determined weights, in the order of ``aero.parameter_names``.
    held : dict
        Held weight -> why (``"no sensitivity"`` or its sd ratio).
    ratio : dict
        Weight -> Cramer-Rao sd / prior sd: of the final free set for the free weights, at
        the moment it was held for the others.
    threshold : float
    """

    free: tuple[str, ...]
    held: dict[str, str] = field(default_factory=dict)
    ratio: dict[str, float] = field(default_factory=dict)
    threshold: float = DETERMINED_SD_RATIO

    def to_dict(self) -> dict[str, Any]:
        return {"free": list(self.free), "held": dict(self.held), "sd_over_prior_sd": dict(self.ratio),
                "threshold": self.threshold,
                "rule": "a weight is estimated when its Cramer-Rao sd, all other parameters free, is at most "
                        f"{self.threshold:g} times its prior sd; the others are held at their values (the worst first)"}


def information_jacobian(trials: Sequence[TrialData], aero: AeroDescription, names: Sequence[str],
                         x0: Mapping[str, np.ndarray], *, launch: Mapping[str, LaunchDirection] | None = None,
                         solver: RK4 = RK4()) -> tuple[np.ndarray, list[str]]:
    """Noise-weighted Jacobian of the weights ``names`` and every trial's initial state.

    Rows: every trial's radar and magnetometer samples (:meth:`TrialData.weighted_jacobian`),
    then the launch rows of the trials in ``launch``. Columns: ``names``, then
    ``<trial>.<state>`` (:class:`ParameterLayout`). Evaluated at ``aero``'s weights and
    ``x0``; the step of each trial is its own (``step_s``) or the solver's choice there.
    """
    trial_ids = [d.trial_id for d in trials]
    layout = ParameterLayout(aero, list(names), trial_ids, x0)
    values = aero.vector
    blocks = []
    for d in trials:
        tid = d.trial_id
        step = d.step_s if d.step_s is not None else solver.step_for(d.case, layout.base_x0[tid], aero, values)
        s = solve(d.case, aero, values, x0={tid: layout.base_x0[tid]}, solver=replace(solver, step_s=step),
                  sensitivities=True)[tid]
        block = np.zeros((d.n_rows, layout.n_parameters))
        J = d.weighted_jacobian(s, layout.A, layout.x0_index[tid])
        block[:, : layout.n_aero] = J[:, : layout.n_aero]
        o = layout.offsets[tid]
        block[:, o: o + len(layout.x0_index[tid])] = J[:, layout.n_aero:]
        blocks.append(block)
    for tid, direction in (launch or {}).items():
        if tid not in layout.offsets:
            continue
        _, J_l = direction.residual_and_jacobian(layout.base_x0[tid])
        block = np.zeros((J_l.shape[0], layout.n_parameters))
        o = layout.offsets[tid]
        block[:, o: o + len(layout.x0_index[tid])] = J_l[:, layout.x0_index[tid]]
        blocks.append(block)
    return np.vstack(blocks), layout.names


def _cramer_rao_sd(J: np.ndarray) -> np.ndarray:
    """Marginal sds of ``(J^T J)^-1`` (column-scaled, pseudo-inverse: a null direction gives inf)."""
    norms = np.sqrt(np.sum(J * J, axis=0))
    ok = norms > 0
    sd = np.full(J.shape[1], np.inf)
    Js = J[:, ok] / norms[ok]
    _, s, Vt = np.linalg.svd(Js, full_matrices=False)
    tiny = s < 1e-12 * s[0]
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, s) ** 2)
    var = np.sum(Vt.T**2 * inv, axis=1)
    null = np.any(np.abs(Vt[tiny]) > 1e-6, axis=0) if tiny.any() else np.zeros(Js.shape[1], bool)
    sd[ok] = np.where(null, np.inf, np.sqrt(var) / norms[ok])
    return sd


def determined_weights(trials: Sequence[TrialData], aero: AeroDescription, x0: Mapping[str, np.ndarray],
                       prior: AeroPrior, *, launch: Mapping[str, LaunchDirection] | None = None,
                       candidates: Sequence[str] | None = None, threshold: float = DETERMINED_SD_RATIO,
                       solver: RK4 = RK4()) -> DeterminedWeights:
    """The weights the data determine (module docstring).

    Parameters
    ----------
    trials : sequence of TrialData
        Samples and noise (the single fits' data, with their noise estimates).
    aero : AeroDescription
        Start weights (the vehicle's nominal ones).
    x0 : mapping trial id -> (9,)
        Start initial states (the single fits').
    prior : AeroPrior
        Prior of the weights (:func:`bayesaero.problem.priors.aero_prior`).
    launch : mapping trial id -> LaunchDirection, optional
        The line-of-fire rows (as in the fit).
    candidates : sequence of str, optional
        Weights considered (default every weight of the tables).
    threshold : float
        :data:`DETERMINED_SD_RATIO`.
    """
    names = list(aero.parameter_names if candidates is None else candidates)
    J, columns = information_jacobian(trials, aero, names, x0, launch=launch, solver=solver)
    prior_sd = dict(zip(prior.names, prior.sd))
    free = list(names)
    held: dict[str, str] = {}
    ratio: dict[str, float] = {}
    for name, norm in zip(names, np.sqrt(np.sum(J[:, : len(names)] ** 2, axis=0))):
        if norm == 0.0:
            held[name] = "no sensitivity: the data do not depend on it"
            ratio[name] = float("inf")
            free.remove(name)
    while free:
        cols = [columns.index(n) for n in free] + list(range(len(names), len(columns)))
        sd = _cramer_rao_sd(J[:, cols])[: len(free)]
        r = sd / np.array([prior_sd[n] for n in free])
        ratio.update(zip(free, map(float, r)))
        worst = int(np.argmax(r))
        if r[worst] <= threshold:
            break
        name = free.pop(worst)
        held[name] = (f"Cramer-Rao sd {sd[worst]:.3g} is {r[worst]:.3g} times its prior sd {prior_sd[name]:.3g} "
                      f"(estimated only at <= {threshold:g})" if np.isfinite(r[worst]) else
                      "not determined: in a null direction of the information")
    order = [n for n in aero.parameter_names if n in free]
    return DeterminedWeights(tuple(order), held, ratio, float(threshold))


__all__ = ["DETERMINED_SD_RATIO", "DeterminedWeights", "determined_weights", "information_jacobian"]
