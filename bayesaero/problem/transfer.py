"""The physics applied to a user's trials before any estimation, stated per trial.

A trial flies a model whose c.g. (and possibly calibre) differs from the vehicle's
reference. The coefficient tables hold at the reference c.g.; the engine moves the static
moment about the model's own c.g. with the model's normal-force slope (MODEL.md,
``Cma(cg) = Cma(ref) + CNa (Xcg - Xref)/d``, :func:`bayesaero.stability.cma_at_cg`) and
makes every coefficient dimensionless with the model's own diameter. Nothing of this may
happen silently: ``bayesaero check`` prints it and every ``estimates.json`` carries it
under ``"cg_transfer"``.
"""

from __future__ import annotations

from typing import Any

from ..stability import cma_at_cg

#: Offsets (calibres) and relative calibre differences below this are "at the reference".
SAME = 1e-9


def cg_transfer(campaign: Any) -> dict[str, dict[str, Any]]:
    """Per trial: c.g. and calibre against the vehicle's reference and the Cma shift at launch Mach.

    Parameters
    ----------
    campaign : Campaign

    Returns
    -------
    dict
        ``{trial: {model, xcg_m, xcg_ref_m, dx_over_d, diameter_m, diameter_ref_m,
        mach0, CNa, Cma_shift, applied}}``: ``dx_over_d`` calibres aft of the reference
        c.g. (positive aft), ``CNa`` the vehicle's nominal normal-force slope at the launch
        Mach number and alpha_t = 0 (per rad), ``Cma_shift = CNa dx/d`` (per rad) the
        change of Cma the engine applies at launch, ``applied`` whether any transfer or
        calibre change applies to this trial.
    """
    vehicle = campaign.vehicle
    aero = vehicle.aero
    out: dict[str, dict[str, Any]] = {}
    for tid, trial in campaign.trials.items():
        model = trial.model
        mach0 = float(trial.launch.mach0)
        dx = float(vehicle.cg_offset(model))
        cna = float(aero.normal_force_design(mach0)[0] @ aero.vector)
        shift = float(cma_at_cg(0.0, cna, 0.0, dx))
        calibre_changed = abs(model.diameter_m / vehicle.diameter_m - 1.0) > SAME
        out[tid] = {"model": model.name, "xcg_m": float(model.xcg_from_nose_m),
                    "xcg_ref_m": float(vehicle.xcg_ref_from_nose_m), "dx_over_d": dx,
                    "diameter_m": float(model.diameter_m), "diameter_ref_m": float(vehicle.diameter_m),
                    "mach0": mach0, "CNa": cna, "Cma_shift": shift,
                    "applied": bool(abs(dx) > SAME or calibre_changed)}
    return out


def cg_transfer_notes(transfer: dict[str, dict[str, Any]]) -> list[str]:
    """One line per trial to which a c.g. transfer or another calibre applies (for ``check`` and ``notes``)."""
    lines = []
    for tid, t in transfer.items():
        if not t["applied"]:
            continue
        parts = [f"{tid} (model {t['model']}): c.g. {t['xcg_m']:.5g} m from the nose against the reference "
                 f"{t['xcg_ref_m']:.5g} m ({t['dx_over_d']:+.3f} calibres), so Cma is moved by CNa dx/d = "
                 f"{t['CNa']:.3g} x {t['dx_over_d']:+.3f} = {t['Cma_shift']:+.3g} /rad at its launch Mach "
                 f"{t['mach0']:.3g}"]
        if abs(t["diameter_m"] / t["diameter_ref_m"] - 1.0) > SAME:
            parts.append(f"calibre {t['diameter_m'] * 1e3:.4g} mm against the reference "
                         f"{t['diameter_ref_m'] * 1e3:.4g} mm: coefficients are made dimensionless with the trial's")
        lines.append("; ".join(parts))
    return lines
