"""Cramer-Rao bounds, correlations and the "not determined" flag (issue 4, item 5).

With the residuals in sigma units (:mod:`bayesaero.fit.residuals`) the Fisher information
of the output-error criterion is the Gauss-Newton Hessian ``J^T J`` and the Cramer-Rao
bound on the covariance is its inverse. When a noise level was estimated from the same
residuals, the weights already carry the reduced chi-square of that channel (``sigma^2 =
RSS / (N - p)``), which is the usual scaling of the covariance by ``chi^2 / dof``.

A parameter is **not determined** by the data (and gets no sd) when

* its column of ``J`` is zero (no sensitivity: ``Cld`` of a model without fin cant), or
* it lies in a numerical null space of the column-normalised Jacobian (singular value
  below ``rcond`` times the largest: a rank deficiency, e.g. a rotation about the Earth
  field that a magnetometer cannot see), or
* its sd exceeds its expected magnitude (:func:`aero_magnitudes`,
  :func:`x0_magnitudes`): the data cannot even fix its order of magnitude.

Parameters of the first two kinds are held at their values when the others' bounds are
computed (a conditional bound, said so in :attr:`Uncertainty.note`); a parameter of the
third kind stays in the covariance, so that the others' bounds remain marginal. The singular values
of the column-normalised Jacobian also give the collinearity index of the thesis (its
``gamma_K``, section 3.4: ``1 / s_min``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..aero import TERMS, AeroDescription, basis, split_parameter_name
from ..dynamics import INITIAL_STATE_NAMES

DETERMINED = "determined"
#: A fit that stopped before convergence: its estimates carry no Cramer-Rao bound.
NOT_CONVERGED = "not converged"
NOT_DETERMINED = "not determined"


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Cramer-Rao bounds of a least-squares estimate.

    Attributes
    ----------
    names : tuple of str
    estimate : ndarray (n,)
    sd : ndarray (n,)
        1-sigma bound; ``nan`` for parameters that are not determined.
    covariance : ndarray (n, n)
        ``nan`` in the rows and columns of parameters without sensitivity or in a rank
        deficiency (held); parameters flagged for a huge sd keep their (huge) entries so
        that the others' bounds stay marginal.
    correlation : ndarray (n, n)
    status : tuple of str
        :data:`DETERMINED` or :data:`NOT_DETERMINED` per parameter.
    reasons : dict
        Name -> why it is not determined.
    singular_values : ndarray
        Of the column-normalised weighted Jacobian of the determined parameters.
    collinearity_index : float
        ``1 / min(singular_values)`` (thesis ``gamma_K``).
    chi2 : float
        Sum of squared residuals (sigma units).
    dof : int
        Residuals minus determined parameters.
    note : str
        Says when the bounds are conditional on undetermined parameters.
    """

    names: tuple[str, ...]
    estimate: np.ndarray
    sd: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    status: tuple[str, ...]
    reasons: dict[str, str] = field(default_factory=dict)
    singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    collinearity_index: float = float("nan")
    chi2: float = float("nan")
    dof: int = 0
    note: str = ""

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    @property
    def determined(self) -> np.ndarray:
        """Mask of the determined parameters."""
        return np.array([s == DETERMINED for s in self.status], bool)

    def entry(self, name: str) -> dict:
        """``{"estimate", "sd", "status"}`` of one parameter (sd None when not determined)."""
        i = self.names.index(name)
        out = {"estimate": float(self.estimate[i]), "sd": None if not math.isfinite(self.sd[i]) else float(self.sd[i]),
               "status": self.status[i]}
        if name in self.reasons:
            out["reason"] = self.reasons[name]
        return out

    def subset(self, names: Sequence[str]) -> "Uncertainty":
        """The same bounds restricted to ``names`` (in that order)."""
        idx = [self.names.index(n) for n in names]
        ix = np.ix_(idx, idx)
        return Uncertainty(tuple(names), self.estimate[idx], self.sd[idx], self.covariance[ix], self.correlation[ix],
                           tuple(self.status[i] for i in idx), {n: r for n, r in self.reasons.items() if n in names},
                           self.singular_values, self.collinearity_index, self.chi2, self.dof, self.note)


def cramer_rao(J: np.ndarray, names: Sequence[str], estimate: np.ndarray, magnitude: np.ndarray, *,
               residual: np.ndarray | None = None, rcond: float = 1e-9, max_relative_sd: float = 1.0,
               holdable: Sequence[str] | None = None, undetermined: Mapping[str, str] | None = None) -> Uncertainty:
    """Bounds from the weighted Jacobian ``J`` (residuals in sigma units) at the estimate.

    Parameters
    ----------
    J : ndarray (m, n)
        Information rows only (data and launch rows, no penalty rows).
    names : sequence of str
    estimate : ndarray (n,)
    magnitude : ndarray (n,)
        Expected magnitude of every parameter (same unit); an sd above
        ``max_relative_sd * magnitude`` flags the parameter as not determined.
    residual : ndarray (m,), optional
        For ``chi2`` and ``dof``.
    rcond : float
        Relative singular-value threshold of a rank deficiency.
    max_relative_sd : float
    holdable : sequence of str, optional
        Parameters that a fit will hold when they are flagged for a huge sd (default
        all). They are flagged one at a time, the worst first, and the others' bounds are
        then recomputed with them held: of two nearly collinear parameters (``Cma`` about
        the reference c.g. and ``CLa`` of a model with another c.g.) only the worse one is
        flagged. Flagged parameters that are not holdable stay in the covariance (the
        others' bounds stay marginal).
    undetermined : mapping, optional
        Parameters already known to be undetermined (name -> reason).

    Returns
    -------
    Uncertainty
    """
    J = _dense(J)
    names = tuple(names)
    n = len(names)
    mag = np.asarray(magnitude, float)
    holdable = set(names if holdable is None else holdable)
    reasons: dict[str, str] = dict(undetermined or {})
    norms = np.sqrt(np.sum(J * J, axis=0))
    for i, name in enumerate(names):
        if norms[i] == 0.0 and name not in reasons:
            reasons[name] = "no sensitivity: the data do not depend on it"
    cov = np.full((n, n), np.nan)
    svals = np.zeros(0)
    for _ in range(n + 1):
        keep = [i for i in range(n) if names[i] not in reasons]
        cov[:] = np.nan
        if not keep:
            break
        Js = J[:, keep] / norms[keep]
        _, s, Vt = np.linalg.svd(Js, full_matrices=False)
        svals = s
        if s[-1] < rcond * s[0]:
            # Exact (numerical) rank deficiency: hold the dominant parameter of the weakest direction.
            v = Vt[-1]
            worst = int(np.argmax(np.abs(v)))
            partners = [names[keep[j]] for j in np.argsort(-np.abs(v))[:4] if j != worst and abs(v[j]) > 0.1]
            reasons[names[keep[worst]]] = ("rank deficiency: collinear with " + ", ".join(partners)) if partners else "rank deficiency"
            continue
        c = (Vt.T / s**2) @ Vt
        cov[np.ix_(keep, keep)] = c / np.outer(norms[keep], norms[keep])
        rel = np.sqrt(np.diag(cov))[keep] / mag[keep]
        worst = [(r, i) for r, i in zip(rel, keep) if names[i] in holdable and r > max_relative_sd]
        if worst:
            r, i = max(worst)
            reasons[names[i]] = f"sd {r * mag[i]:.3g} exceeds its expected magnitude {mag[i]:.3g}"
            continue
        break
    conditional = sorted(reasons)
    sd_free = np.sqrt(np.diag(cov))
    for i, name in enumerate(names):
        if name not in reasons and np.isfinite(sd_free[i]) and sd_free[i] > max_relative_sd * mag[i]:
            reasons[name] = f"sd {sd_free[i]:.3g} exceeds its expected magnitude {mag[i]:.3g}"
    sd_all = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd_all, sd_all)
    status = tuple(NOT_DETERMINED if name in reasons else DETERMINED for name in names)
    sd_all = np.where([st == DETERMINED for st in status], sd_all, np.nan)
    note = ""
    if conditional:
        note = f"bounds of the other parameters are conditional on {', '.join(conditional)} held at their values"
    chi2 = float(residual @ residual) if residual is not None else float("nan")
    n_det = sum(s == DETERMINED for s in status)
    dof = (int(np.asarray(residual).size) - n_det) if residual is not None else 0
    gamma = float(1.0 / svals[-1]) if svals.size and svals[-1] > 0 else float("inf")
    return Uncertainty(names, np.asarray(estimate, float).copy(), sd_all, cov, corr, status, reasons, svals, gamma,
                       chi2, dof, note)


# --------------------------------------------------------------------------- magnitudes


def aero_magnitudes(aero: AeroDescription, names: Sequence[str], mach_range: tuple[float, float],
                    alpha_t_max: float) -> np.ndarray:
    """Expected magnitude of aerodynamic weights over a flight envelope.

    The magnitude of weight ``C<k>`` is the value that would make its term alone as large
    as the whole coefficient: ``max(|w_k|, max|C| / max|phi_k|)`` over a grid of the
    envelope (Mach ``mach_range``, alpha_t ``[0, alpha_t_max]`` rad), with ``C`` from the
    description's (nominal) weights. Parameters span six orders of magnitude (``Cmq0``
    ~ -470, ``Cmq3`` ~ 1e4 per ``sin^2``, ``CD2`` ~ 0.05), so fits and flags use these
    scales rather than absolute numbers.
    """
    m, at = np.meshgrid(np.linspace(mach_range[0], mach_range[1], 9), np.linspace(0.0, max(alpha_t_max, 0.02), 7))
    values = aero.values
    out = []
    for name in names:
        coef, term = split_parameter_name(name)
        table = aero.tables[coef]
        B = basis(m, at, table.mach_ref, table.alpha_bar)
        w = np.array([table.weights.get(t, 0.0) for t in TERMS])
        c_max = float(np.max(np.abs(B @ w)))
        # A coefficient that is nominally zero everywhere still has a scale of 1.
        c_max = c_max if c_max > 0 else 1.0
        phi = float(np.max(np.abs(B[..., TERMS.index(term)])))
        out.append(max(abs(values[name]), c_max / max(phi, 1e-12)))
    return np.array(out)


#: Plausible ranges of the initial states: an sd beyond them means "not determined".
X0_MAGNITUDES = {"alpha0": 0.2, "beta0": 0.2, "q0": 50.0, "r0": 50.0, "phi0": math.pi, "theta0": 0.2, "psi0": 0.2}


def x0_magnitudes(x0: np.ndarray, names: Sequence[str] = INITIAL_STATE_NAMES) -> np.ndarray:
    """Expected magnitudes of initial states (``V0``: 10 %; ``p0``: ``max(|p0|, 50 rad/s)``)."""
    x = dict(zip(INITIAL_STATE_NAMES, np.asarray(x0, float)))
    out = []
    for n in names:
        if n == "V0":
            out.append(0.1 * abs(x["V0"]))
        elif n == "p0":
            out.append(max(abs(x["p0"]), 50.0))
        else:
            out.append(X0_MAGNITUDES[n])
    return np.array(out)


def with_held(unc: Uncertainty, held: Mapping[str, str], names: Sequence[str], held_values: Mapping[str, float]) -> Uncertainty:
    """``unc`` extended to ``names``: parameters held during the fit appear as not determined at their values.

    Parameters
    ----------
    unc : Uncertainty
        Over the fitted parameters (a subset of ``names``).
    held : mapping
        Held parameter -> reason.
    names : sequence of str
        All parameter names, in the order wanted.
    held_values : mapping
        Values of the held parameters.
    """
    names = list(names)
    n = len(names)
    est = np.array([unc.estimate[unc.names.index(k)] if k in unc.names else held_values[k] for k in names])
    idx = [names.index(k) for k in unc.names]
    cov = np.full((n, n), np.nan)
    cov[np.ix_(idx, idx)] = unc.covariance
    corr = np.full((n, n), np.nan)
    corr[np.ix_(idx, idx)] = unc.correlation
    sd = np.full(n, np.nan)
    sd[idx] = unc.sd
    reasons = {**{k: f"held at its start: {r}" for k, r in held.items()}, **unc.reasons}
    status = tuple(NOT_DETERMINED if k in reasons else DETERMINED for k in names)
    conditional = sorted(k for k in reasons if k in held or not np.isfinite(cov[names.index(k), names.index(k)]))
    note = (f"bounds of the other parameters are conditional on {', '.join(conditional)} held at their values"
            if conditional else unc.note)
    return Uncertainty(tuple(names), est, sd, cov, corr, status, reasons, unc.singular_values, unc.collinearity_index,
                       unc.chi2, unc.dof, note)


def _dense(J: Any) -> np.ndarray:
    """A Jacobian as a dense array (``scipy.sparse`` from a block-sparse problem)."""
    return J.toarray() if hasattr(J, "toarray") else np.asarray(J, float)


def with_consider(unc: Uncertainty, J_fitted: np.ndarray, J_held: np.ndarray, held_cov: np.ndarray,
                  held_names: Sequence[str]) -> tuple[Uncertainty, np.ndarray]:
    """The bounds ``unc`` widened by the uncertainty of weights held at assumed values (a consider covariance).

    A least-squares estimate with held weights ``h`` moves with them: linearised at the
    optimum, ``d theta / d h = -(J^T J)^-1 J^T J_h``, so an error of the held values with
    covariance ``P_h`` (their prior) adds ``S P_h S^T`` with ``S = C J^T J_h`` to the
    covariance ``C`` of the fitted parameters (Tapley, Schutz & Born, *Statistical Orbit
    Determination*, 2004, sec. 6.2). Only the determined parameters (finite rows of
    ``unc.covariance``) are widened; the not-determined stay without a bound.

    Parameters
    ----------
    unc : Uncertainty
        Cramer-Rao bounds over ``unc.names`` (fitted weights and initial states).
    J_fitted : ndarray or scipy.sparse matrix (m, n)
        Weighted Jacobian of the information rows in the columns ``unc.names``.
    J_held : ndarray (m, h)
        The same rows against the held weights.
    held_cov : ndarray (h, h)
        Covariance of the held values (their prior).
    held_names : sequence of str

    Returns
    -------
    (Uncertainty, ndarray)
        The widened bounds (``note`` says which held weights they consider) and the
        noise-only sds (``unc.sd``) for the report.
    """
    cov = unc.covariance.copy()
    keep = np.where(np.isfinite(np.diag(cov)))[0]
    if keep.size and len(held_names):
        C = cov[np.ix_(keep, keep)]
        S = C @ (_dense(J_fitted)[:, keep].T @ _dense(J_held))
        cov[np.ix_(keep, keep)] = C + S @ np.asarray(held_cov, float) @ S.T
    sd = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    sd = np.where(unc.determined, sd, np.nan)
    note = (f"bounds include the prior uncertainty of the held weights {', '.join(held_names)} (consider covariance)"
            if len(held_names) else unc.note)
    if unc.note and len(held_names):
        note = unc.note + "; " + note
    return (Uncertainty(unc.names, unc.estimate, sd, cov, corr, unc.status, unc.reasons, unc.singular_values,
                        unc.collinearity_index, unc.chi2, unc.dof, note), unc.sd.copy())


def coefficient_sd(gradient: np.ndarray, covariance: np.ndarray) -> float:
    """sd of a linear function of the parameters, ``sqrt(g^T C g)`` (delta method)."""
    g = np.asarray(gradient, float)
    used = g != 0
    if not used.any():
        return 0.0
    c = covariance[np.ix_(used, used)]
    if not np.all(np.isfinite(c)):
        return float("nan")
    return float(math.sqrt(max(float(g[used] @ c @ g[used]), 0.0)))


def term_gradient(aero: AeroDescription, names: Sequence[str], coefficient: str, mach: float, alpha_t: float) -> np.ndarray:
    """d C(mach, alpha_t) / d(weights ``names``) (zero for weights of other coefficients)."""
    return aero.design(coefficient, mach, alpha_t, names)[0]


__all__ = ["DETERMINED", "NOT_DETERMINED", "Uncertainty", "aero_magnitudes", "coefficient_sd", "cramer_rao",
           "term_gradient", "with_consider", "with_held", "x0_magnitudes"]
