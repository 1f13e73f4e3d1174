"""Radar clock offsets estimated from a fitted multiple fit (issue 6, item 1).

:mod:`bayesaero.campaign.faults` finds a clock offset from the data alone when the first
time stamps disagree; this module estimates each trial's radar offset relative to its
magnetometer jointly with every fitted parameter, at the least-squares optimum. It
needs the engine and a fit, so it lives here, after both; the data layer only shifts
time stamps (:func:`~bayesaero.campaign.faults.shift_radar_clock`).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..campaign.faults import DEFAULT_THRESHOLDS, Thresholds
from ..engine import solve


def _offset_information(items: Sequence[tuple], solver: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Schur complement of the radar clock offsets at a least-squares optimum.

    ``items``: per trial ``(tid, data, solution, aero, x0, uncertainty)``. A radar clock
    offset tau_i of trial i enters its radar residuals (sigma units) as the column
    ``g_i = dV/dt / sigma`` (the data stamped t are the model at t - tau). At the optimum
    (``J^T r = 0``) the linearised joint least squares over (parameters, offsets) gives
    the offsets' information ``S = G^T G - (J^T G)^T C (J^T G)`` with ``C`` the fit's
    covariance ``(J^T J)^-1`` and the gradient ``b = G^T r``: ``tau = -S^-1 b``.

    Returns ``S (k, k)``, ``b (k,)`` and the mean ``|dV/dt|`` per trial (m/s^2).
    """
    k = len(items)
    gg, b, vdot_mean = np.zeros(k), np.zeros(k), np.zeros(k)
    cols: list[np.ndarray] = []
    uncs = []
    for j, (tid, data, sol, aero, x0, unc) in enumerate(items):
        t, sig = data.case.radar_time, float(data.sigma_radar)
        st, V = np.asarray(sol.state_time, float), np.asarray(sol.states[:, 0], float)
        vdot = np.interp(t, st, np.gradient(V, st))
        g = vdot / sig
        r = (np.asarray(data.radar, float) - np.asarray(sol.velocity, float)) / sig
        gg[j], b[j], vdot_mean[j] = g @ g, g @ r, float(np.mean(np.abs(vdot))) if vdot.size else np.nan
        sens = solve(data.case, aero, None, np.asarray(x0, float), solver=solver, sensitivities=True)[data.case.id]
        index = {p: i for i, p in enumerate(sens.parameter_names)}
        ok = np.isfinite(np.diag(unc.covariance))
        m = np.zeros(len(unc.names))
        for i, name in enumerate(unc.names):
            bare = name[len(tid) + 1:] if name.startswith(tid + ".") else name
            if ok[i] and "." not in bare and bare in index:
                m[i] = -(np.asarray(sens.d_velocity[:, index[bare]]) / sig) @ g
        cols.append(m)
        uncs.append(unc)
    S = np.diag(gg)
    for a in range(k):
        for c in range(a, k):
            if uncs[a] is not uncs[c]:
                continue  # independent fits: no shared parameters
            unc = uncs[a]
            ok = np.isfinite(np.diag(unc.covariance))
            C = np.where(np.outer(ok, ok), unc.covariance, 0.0)
            v = cols[a] @ C @ cols[c]
            S[a, c] -= v
            if c != a:
                S[c, a] -= v
    return S, b, vdot_mean


def _joint(S: np.ndarray, b: np.ndarray, free: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Joint offsets of the trials ``free`` (others held at 0): estimates and covariance."""
    idx = list(free)
    if not idx:
        return np.zeros(0), np.zeros((0, 0))
    Sf = S[np.ix_(idx, idx)]
    try:
        cov = np.linalg.inv(Sf)
    except np.linalg.LinAlgError:
        cov = np.full(Sf.shape, np.nan)
    if not (np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)):
        cov = np.full(Sf.shape, np.nan)
    return -cov @ b[idx], cov


def fitted_clock_offsets(fit: Any, thresholds: Thresholds = DEFAULT_THRESHOLDS,
                         seed: Sequence[str] = ()) -> dict[str, dict]:
    """Radar clock offset of each trial relative to its magnetometer, from a fitted multiple fit.

    Why not simply :func:`estimate_clock_offset` of the radar against the fitted
    prediction: the flight equations are autonomous, so the fit absorbs an offset into
    the initial state (V0 moves by ``|dV/dt| tau``). What it cannot absorb is the
    disagreement with the magnetometer of this trial and the other trials, through the
    coefficients they share. The offset is therefore estimated jointly with all fitted
    parameters, linearised at the optimum (:func:`_offset_information`); the residual
    misfit alone would give about half the offset and blame trials at the same Mach
    number as well.

    Which trials get a free offset: ``seed`` (e.g. the trials flagged by the start-time
    check), then, one at a time, the trial whose offset lowers the chi-square most
    (forward selection), while that offset exceeds ``fit_clock_offset_warn_s`` and
    ``fit_clock_offset_z`` of its sd. Offsets of all trials at once are not determined
    (a common radar-magnetometer offset is nearly absorbed); trials at the same Mach
    number trade offsets, so each selected trial names the runner-up and the chi-square
    difference.

    A single fit fits each trial's own coefficients and absorbs the offset entirely:
    every trial is reported "not determined".

    Returns
    -------
    dict trial id -> dict
        ``radar_offset_s`` (positive: the radar stamps are late), ``sd_s``, ``z``,
        ``flagged``, ``freed`` (offset free in the joint estimate; the others are
        conditional on it), ``velocity_shift_m_s`` (mean ``|dV/dt| x offset``),
        ``alternative`` (for selected trials), ``status`` ("not determined" when the sd
        exceeds ``fit_clock_offset_warn_s``), ``reason``.
    """
    th = thresholds
    if not hasattr(fit, "solutions_"):  # a SingleFit
        reason = ("a single fit fits each trial's own coefficients and V0, which absorb a radar-magnetometer offset "
                  "completely; use the multiple fit")
        trials = getattr(fit, "results_", {})
        return {t: {"radar_offset_s": None, "sd_s": None, "flagged": False, "status": "not determined",
                    "reason": reason} for t in trials}
    ids = list(fit.solutions_)
    if not getattr(fit, "converged_", False):
        return {t: {"radar_offset_s": None, "sd_s": None, "flagged": False, "status": "not determined",
                    "reason": "the fit did not converge"} for t in ids}
    # The Schur complement needs the fit's (J^T J)^-1, not bounds widened by held weights.
    unc = fit.noise_uncertainty_
    items = [(t, fit.data_[t], fit.solutions_[t], fit.aero_, fit.x0_[t], unc) for t in ids]
    S, b, vdot = _offset_information(items, fit.solver)
    free = [ids.index(t) for t in seed if t in ids]
    chosen: dict[int, dict] = {}

    def candidates() -> list[tuple[float, int, float, float]]:
        out = []
        for j in range(len(ids)):
            if j in free:
                continue
            est, cov = _joint(S, b, free + [j])
            e, var = est[-1], cov[-1, -1]
            if np.isfinite(var) and var > 0:
                out.append((e * e / var, j, e, float(np.sqrt(var))))
        return sorted(out, reverse=True)

    while True:
        cand = candidates()
        eligible = [c for c in cand if abs(c[2]) > th.fit_clock_offset_warn_s and c[0] > th.fit_clock_offset_z ** 2]
        if not eligible:
            break
        best = eligible[0]
        rest = [c for c in cand if c[1] != best[1]]
        chosen[best[1]] = ({"trial": ids[rest[0][1]], "radar_offset_s": rest[0][2], "delta_chi2": best[0] - rest[0][0]}
                           if rest else None)
        free.append(best[1])
    est_f, cov_f = _joint(S, b, free)
    out: dict[str, dict] = {}
    for j, tid in enumerate(ids):
        if j in free:
            k = free.index(j)
            e, var = float(est_f[k]), float(cov_f[k, k])
        else:
            est, cov = _joint(S, b, free + [j])
            e, var = float(est[-1]), float(cov[-1, -1])
        others = [ids[i] for i in free if i != j]
        if not (np.isfinite(var) and var > 0):
            out[tid] = {"radar_offset_s": None, "sd_s": None, "flagged": False, "freed": j in free,
                        "status": "not determined", "reason": "no information on the offset at this optimum"}
            continue
        sd = float(np.sqrt(var))
        flagged = abs(e) > th.fit_clock_offset_warn_s and abs(e) > th.fit_clock_offset_z * sd
        entry = {"radar_offset_s": e, "sd_s": sd, "z": e / sd, "flagged": bool(flagged and j in free),
                 "freed": j in free, "conditional_on": others, "velocity_shift_m_s": float(vdot[j] * abs(e)),
                 "status": "determined" if sd <= th.fit_clock_offset_warn_s else "not determined"}
        if sd > th.fit_clock_offset_warn_s:
            entry["reason"] = (f"sd {sd * 1e3:.2f} ms: this trial's magnetometer and the shared coefficients do not "
                               f"resolve an offset of {th.fit_clock_offset_warn_s * 1e3:g} ms")
        if j in chosen and chosen[j] is not None:
            entry["alternative"] = chosen[j]
        out[tid] = entry
    return out


__all__ = ["fitted_clock_offsets"]
