"""Results derived from fits: CNa from two c.g. positions, stability along each trial, costs.

* **CNa, thesis eq. 4.3.** Two trials of the same shape with the c.g. at ``Xcg1`` and
  ``Xcg2`` give ``Cma`` about their own c.g.; the static-moment transfer (MODEL.md)
  ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1) / d`` gives
  ``CNa = (Cma(cg2) - Cma(cg1)) d / (Xcg2 - Xcg1)`` (the thesis writes it as
  ``(L/d) CNa = (Cma1 - Cma2) / (Xcg1/L - Xcg2/L)``, the same relation). Pairs are taken
  from single fits at about the same mean Mach number; the two fits are independent, so
  ``sd = d / |Xcg2 - Xcg1| sqrt(sd1^2 + sd2^2)``. From a multiple fit the model's own
  ``CNa(M) = CD + CLa`` follows with its sd from the covariance.
* **Stability along a trial.** At every state of the fitted flight: static stability
  ``Cma < 0`` about the model's c.g. (:func:`~bayesaero.stability.cma_at_cg`), dynamic
  stability from the exact epicyclic roots (:func:`~bayesaero.stability.epicyclic_modes`,
  both damping rates negative).
* **Costs per sample** (:func:`trial_costs`), including the radar ``J_i / N_i`` of
  thesis tables 4.1/4.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..aero import AeroDescription
from ..problem import x0_parameter
from ..stability import cma_at_cg, epicyclic_modes
from .uncertainty import coefficient_sd, term_gradient


def trial_costs(data, rv: np.ndarray, rm: np.ndarray) -> dict[str, float]:
    """Per-sample costs of one trial from its residuals in sigma units.

    ``radar_per_sample`` is the thesis's ``J_i / N_i`` on the radar (eq. 3.1,
    ``J_i = sum_k e(t_k)^2`` with ``e`` the velocity output error, divided by the number
    of samples ``N_i``, eq. 4.1, tables 4.1-4.2): the mean squared velocity error in
    (m/s)^2, unweighted. ``magnetometer_per_sample`` is the same on the magnetometer,
    ``sum_j e_j^2`` over the three channels per time instant, in (magnetometer unit)^2.
    The ``*_chi2_per_sample`` values are in sigma units (about 1 when the residuals are
    white noise at the stated level).

    Parameters
    ----------
    data : TrialData
    rv : ndarray (n_r,)
        Radar residuals, sigma units.
    rm : ndarray (n_m, 3)
        Magnetometer residuals, sigma units (``nan`` where missing).
    """
    ev = rv * data.sigma_radar
    em = rm * data.sigma_magnetometer
    n_m = max(int(np.isfinite(rm).any(axis=1).sum()), 1)
    return {
        "radar_per_sample": float(np.mean(ev * ev)) if ev.size else float("nan"),
        "magnetometer_per_sample": float(np.nansum(em * em) / n_m),
        "radar_chi2_per_sample": float(np.mean(rv * rv)) if rv.size else float("nan"),
        "magnetometer_chi2_per_sample": float(np.nanmean(rm * rm)),
        "n_radar": int(rv.size),
        "n_magnetometer": int(n_m),
    }


def residuals_of(data, solution) -> tuple[np.ndarray, np.ndarray]:
    """Radar and magnetometer residuals of a solution in sigma units (measured - predicted)."""
    rv = (data.radar - solution.velocity) / data.sigma_radar
    rm = (data.magnetometer - solution.magnetometer) / data.sigma_magnetometer
    return rv, rm


def chi2_per_value(rv: np.ndarray, rm: np.ndarray) -> float:
    """Mean squared residual in sigma units over a trial's radar and magnetometer values.

    About 1 when the residuals are noise at the stated level; missing values (``nan``)
    are left out. ``nan`` for a trial without values.
    """
    rv, rm = np.asarray(rv, float).ravel(), np.asarray(rm, float).ravel()
    n = int(np.isfinite(rv).sum() + np.isfinite(rm).sum())
    return float((np.nansum(rv * rv) + np.nansum(rm * rm)) / n) if n else float("nan")


# --------------------------------------------------------------------------- CNa


@dataclass(frozen=True)
class CNaPair:
    """CNa from two trials at two c.g. positions (thesis eq. 4.3, table 4.4).

    Attributes
    ----------
    trials : tuple of str
        ``(cg1 trial, cg2 trial)``, ``Xcg1 < Xcg2``.
    mach : float
        Mean of the two trials' mean Mach numbers.
    mach_difference : float
        ``|M2 - M1|``: the pair mixes this much Mach dependence into CNa.
    xcg_m : tuple of float
        c.g. positions from the nose, m.
    cma_cg : tuple of float
        ``Cma`` about each model's c.g., per rad.
    value, sd : float
        CNa, per rad, at ``mach``.
    mach_correction : tuple of float
        What was added to each ``Cma_cg`` to move it from its trial's mean Mach number to
        ``mach`` (zero when no description was given for the shape).
    """

    trials: tuple[str, str]
    mach: float
    mach_difference: float
    xcg_m: tuple[float, float]
    cma_cg: tuple[float, float]
    value: float
    sd: float
    mach_correction: tuple[float, float] = (0.0, 0.0)

    def as_dict(self) -> dict:
        return {"trials": list(self.trials), "mach": self.mach, "mach_difference": self.mach_difference,
                "xcg_from_nose_m": list(self.xcg_m), "Cma_cg": list(self.cma_cg),
                "mach_correction": list(self.mach_correction), "estimate": self.value, "sd": self.sd}


def cna_from_cg_pairs(single, diameter_m: float, *, shape: AeroDescription | None = None, xcg_ref_m: float = 0.0,
                      max_mach_difference: float = 0.1, min_xcg_difference_m: float = 1e-3) -> list[CNaPair]:
    """CNa (eq. 4.3) from every pair of single-fit trials at two c.g. positions and about the same Mach number.

    The two trials of a pair never fly at exactly the same Mach number, and ``Cma``
    changes quickly with Mach (Basic Finner: about 20 per unit Mach near Mach 1.7, so a
    difference of 0.02 moves CNa by about 0.8). With ``shape`` each ``Cma_cg`` is first
    moved to the pair's mean Mach number along that description's ``Cma`` about the
    model's c.g.; without it the pair is used as it is (the thesis's eq. 4.3).

    Parameters
    ----------
    single : SingleFit
        Fitted (``results_``); ``Cma_cg`` of both trials must be determined.
    diameter_m : float
        Reference diameter ``d``, m.
    shape : AeroDescription, optional
        Description whose Mach dependence moves the pairs to a common Mach number (the
        multiple fit, or the vehicle's nominal tables).
    xcg_ref_m : float
        c.g. of ``shape``'s moment tables, m from the nose.
    max_mach_difference : float
        Largest difference of the trials' mean Mach numbers in a pair.
    min_xcg_difference_m : float
        Smallest c.g. difference that counts as two positions, m.
    """
    rows = []
    for tid, r in single.results_.items():
        e = r.coefficients.get("Cma_cg")
        if e and e.get("sd") is not None:
            rows.append((tid, r.mach_mean, e["xcg_from_nose_m"], e["estimate"], e["sd"]))

    def cma_cg(mach: float, xcg: float) -> float:
        C = {c: float(shape.evaluate(c, mach, 0.0)) for c in ("CD", "CLa", "Cma")}
        return float(cma_at_cg(C["Cma"], C["CD"], C["CLa"], (xcg - xcg_ref_m) / diameter_m))

    out = []
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            a, b = sorted((rows[i], rows[j]), key=lambda row: row[2])
            dx = b[2] - a[2]
            dm = abs(b[1] - a[1])
            if dx < min_xcg_difference_m or dm > max_mach_difference:
                continue
            mach = 0.5 * (a[1] + b[1])
            corr = (0.0, 0.0)
            if shape is not None and "Cma" in shape.tables:
                corr = (cma_cg(mach, a[2]) - cma_cg(a[1], a[2]), cma_cg(mach, b[2]) - cma_cg(b[1], b[2]))
            value = (b[3] + corr[1] - a[3] - corr[0]) * diameter_m / dx
            sd = diameter_m / dx * math.hypot(a[4], b[4])
            out.append(CNaPair((a[0], b[0]), mach, dm, (a[2], b[2]), (a[3], b[3]), value, sd, corr))
    return sorted(out, key=lambda p: p.mach)


def cna_curve(aero: AeroDescription, names: Sequence[str], covariance: np.ndarray, mach: Sequence[float]) -> dict:
    """The model's ``CNa(M) = CD(M, 0) + CLa(M, 0)`` and its sd (delta method) from a multiple fit.

    Parameters
    ----------
    aero : AeroDescription
        Fitted description.
    names : sequence of str
        Names of the covariance's rows (weights; other names are ignored).
    covariance : ndarray
        Covariance over ``names`` (``nan`` rows of held parameters count as exact).
    mach : sequence of float
    """
    cov = np.nan_to_num(np.asarray(covariance, float), nan=0.0)
    values, sds = [], []
    for m in mach:
        values.append(float(aero.normal_force_design(m)[0] @ aero.vector))
        sds.append(coefficient_sd(aero.normal_force_design(m, names)[0], cov))
    return {"mach": [float(m) for m in mach], "estimate": values, "sd": sds}


# --------------------------------------------------------------------------- stability


@dataclass(frozen=True, eq=False)
class TrialStability:
    """Static and dynamic stability along one fitted flight.

    Attributes
    ----------
    time_s, mach, alpha_t_deg : ndarray
    cma_cg : ndarray
        Pitch moment slope about the model's c.g., per rad.
    lambda_fast, lambda_slow : ndarray
        Damping rates of the epicyclic modes, 1/s (negative = damped).
    static, dynamic : ndarray of bool
    """

    time_s: np.ndarray
    mach: np.ndarray
    alpha_t_deg: np.ndarray
    cma_cg: np.ndarray
    lambda_fast: np.ndarray
    lambda_slow: np.ndarray
    static: np.ndarray
    dynamic: np.ndarray

    def summary(self) -> dict:
        """JSON-ready summary: stable all along, fractions, extreme values."""
        return {
            "statically_stable": bool(self.static.all()), "dynamically_stable": bool(self.dynamic.all()),
            "fraction_statically_stable": float(self.static.mean()),
            "fraction_dynamically_stable": float(self.dynamic.mean()),
            "Cma_cg_range": [float(self.cma_cg.min()), float(self.cma_cg.max())],
            "lambda_fast_max_1_s": float(self.lambda_fast.max()), "lambda_slow_max_1_s": float(self.lambda_slow.max()),
        }


def stability_along(solution, aero: AeroDescription, model, density_kg_m3: float) -> TrialStability:
    """Stability at every state of a fitted solution (which must carry states).

    Parameters
    ----------
    solution : TrialSolution
    aero : AeroDescription
        Fitted coefficients.
    model : MassProperties
    density_kg_m3 : float
    """
    x = solution.states
    k = solution.case.constants
    V, p = x[:, 0], x[:, 3]
    mach = V / k.a
    at = np.arccos(np.clip(np.cos(x[:, 1]) * np.cos(x[:, 2]), -1.0, 1.0))
    C = {c: aero.evaluate(c, mach, at) for c in ("CD", "CLa", "Cma", "Cmq")}
    cma = cma_at_cg(C["Cma"], C["CD"], C["CLa"], k.dx_over_d)
    modes = epicyclic_modes(V, p, density_kg_m3, k.d, k.mass, k.Ix, 0.5 * (k.Iy + k.Iz), C["CD"], C["CLa"], cma, C["Cmq"])
    return TrialStability(np.asarray(solution.state_time, float), mach, np.degrees(at), cma, modes.lambda_fast,
                          modes.lambda_slow, cma < 0, modes.stable)


# --------------------------------------------------------------------------- curves


def coefficient_curves(aero: AeroDescription, names: Sequence[str], covariance: np.ndarray,
                       mach: Sequence[float], alpha_t_deg: Sequence[float] = (0.0,)) -> dict[str, dict]:
    """Fitted coefficients against Mach (at fixed alpha_t) with 1-sigma bands, for figures.

    Returns
    -------
    dict
        ``{coefficient: {"mach", "alpha_t_deg", "estimate" (n_alpha, n_mach), "sd"}}``.
    """
    cov = np.nan_to_num(np.asarray(covariance, float), nan=0.0)
    out = {}
    for c in aero.tables:
        est = np.zeros((len(alpha_t_deg), len(mach)))
        sd = np.zeros_like(est)
        for i, a in enumerate(alpha_t_deg):
            for j, m in enumerate(mach):
                est[i, j] = float(aero.evaluate(c, m, math.radians(a)))
                sd[i, j] = coefficient_sd(term_gradient(aero, names, c, m, math.radians(a)), cov)
        out[c] = {"mach": np.asarray(mach, float), "alpha_t_deg": np.asarray(alpha_t_deg, float), "estimate": est, "sd": sd}
    return out


def tabular_points(single) -> dict[str, dict]:
    """Single-fit values per coefficient for figures: ``{c: {"mach", "estimate", "sd", "trials"}}``."""
    out: dict[str, dict] = {}
    for tid, r in single.results_.items():
        for c, e in r.coefficients.items():
            row = out.setdefault(c, {"mach": [], "estimate": [], "sd": [], "trials": []})
            row["mach"].append(r.mach_mean)
            row["estimate"].append(e["estimate"])
            row["sd"].append(e["sd"] if e.get("sd") is not None else float("nan"))
            row["trials"].append(tid)
    return out


@dataclass(frozen=True, eq=False)
class FitFigureData:
    """What the fit figures draw (:mod:`bayesaero.report.fit`).

    Attributes
    ----------
    title : str
    curves : dict or None
        :func:`coefficient_curves` of a multiple fit.
    points : dict
        :func:`tabular_points` of the single fits.
    correlation_names : list of str
    correlation : ndarray
    """

    title: str
    curves: dict | None
    points: dict
    correlation_names: list
    correlation: np.ndarray


def figure_data(fit, title: str, n_mach: int = 40) -> FitFigureData:
    """Figure data of a fitted :class:`SingleFit` or :class:`MultipleFit`."""
    single = getattr(fit, "single_", fit)
    points = tabular_points(single)
    if hasattr(fit, "aero_"):
        machs = [m for row in points.values() for m in row["mach"]]
        ranges = [s.states[:, 0] / s.case.constants.a for s in fit.solutions_.values()]
        lo = min(float(np.min(r)) for r in ranges)
        hi = max(float(np.max(r)) for r in ranges)
        lo, hi = min([lo] + machs), max([hi] + machs)
        grid = np.linspace(lo, hi, n_mach)
        names = list(fit.uncertainty_.names)
        curves = coefficient_curves(fit.aero_, names, fit.covariance_, grid, (0.0, 5.0))
        aero_names = list(fit.parameters_)
        sub = fit.uncertainty_.subset(aero_names)
        return FitFigureData(title, curves, points, aero_names, sub.correlation)
    names = []
    blocks = []
    for tid, r in fit.results_.items():
        keep = [n for n in r.uncertainty.names if "." not in n]
        names += [x0_parameter(tid, n) for n in keep]
        blocks.append(r.uncertainty.subset(keep).correlation)
    corr = np.zeros((len(names), len(names)))
    i = 0
    for b in blocks:
        corr[i:i + b.shape[0], i:i + b.shape[0]] = b
        i += b.shape[0]
    return FitFigureData(title, None, points, names, corr)


def stability_summaries(solutions: Mapping[str, object], aero_of, campaign) -> dict[str, dict]:
    """:meth:`TrialStability.summary` of every trial (``aero_of(tid)`` gives its description)."""
    return {tid: stability_along(s, aero_of(tid), campaign.trials[tid].model,
                                 campaign.trials[tid].atmosphere.density_kg_m3).summary()
            for tid, s in solutions.items()}
