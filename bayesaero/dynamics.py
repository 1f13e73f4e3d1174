"""The free-flight model, written once (MODEL.md): state equations and outputs.

Every function takes an array namespace ``xp`` so that the same lines serve numpy (the
reference solution, plots, scipy baselines) and sympy (the engine derives its compiled
right-hand side and Jacobians from them). Angles in rad, SI units, Earth frame NED
(flat, non-rotating), body frame x forward, y right, z down, Euler sequence 3-2-1.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .names import DYNAMIC_STATES, INITIAL_STATE_NAMES, STATE_UNITS, STATES  # noqa: F401 (the model's names)

#: Standard gravity, m/s^2 (MODEL.md).
GRAVITY = 9.8066

#: Names of the flight constants vector, in order (see :func:`constants_vector`).
CONSTANT_NAMES: tuple[str, ...] = ("mass", "Ix", "Iy", "Iz", "d", "S", "rho", "a", "g", "delta", "dx_over_d")

SYMPY_NAMESPACE = None  # filled lazily by :func:`sympy_namespace`


def sympy_namespace() -> types.SimpleNamespace:
    """sympy functions under numpy's names, for the ``xp`` argument."""
    global SYMPY_NAMESPACE
    if SYMPY_NAMESPACE is None:
        import sympy as sp

        SYMPY_NAMESPACE = types.SimpleNamespace(
            sin=sp.sin, cos=sp.cos, tan=sp.tan, sqrt=sp.sqrt, arccos=sp.acos, pi=sp.pi
        )
    return SYMPY_NAMESPACE


@dataclass(frozen=True)
class FlightConstants:
    """What is constant along one flight.

    Parameters
    ----------
    mass : float
        kg.
    Ix, Iy, Iz : float
        Principal moments of inertia, kg m^2.
    d : float
        Reference diameter, m.
    rho : float
        Air density, kg/m^3.
    a : float
        Speed of sound, m/s.
    delta : float
        Fin cant, rad.
    dx_over_d : float
        ``(xcg_model - xcg_ref) / d``: how far aft of the coefficients' reference c.g. the
        model's c.g. lies, in calibres.
    g : float
        Gravity, m/s^2.
    """

    mass: float
    Ix: float
    Iy: float
    Iz: float
    d: float
    rho: float
    a: float
    delta: float = 0.0
    dx_over_d: float = 0.0
    g: float = GRAVITY

    @property
    def S(self) -> float:
        return float(np.pi * self.d**2 / 4.0)

    def vector(self) -> np.ndarray:
        """Values in the order of :data:`CONSTANT_NAMES`."""
        return np.array([getattr(self, n) for n in CONSTANT_NAMES], dtype=float)


def euler_to_dcm_EB(phi: Any, theta: Any, psi: Any, xp: Any = np) -> list[list[Any]]:
    """Body-to-Earth direction cosine matrix T_EB (MODEL.md, thesis 2.23 / A.7)."""
    cph, sph = xp.cos(phi), xp.sin(phi)
    cth, sth = xp.cos(theta), xp.sin(theta)
    cps, sps = xp.cos(psi), xp.sin(psi)
    return [
        [cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
        [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
        [-sth, sph * cth, cph * cth],
    ]


def euler_to_dcm_BE(phi: Any, theta: Any, psi: Any, xp: Any = np) -> list[list[Any]]:
    """Earth-to-body direction cosine matrix T_BE = T_EB^T."""
    t = euler_to_dcm_EB(phi, theta, psi, xp)
    return [[t[j][i] for j in range(3)] for i in range(3)]


def total_angle_of_attack(alpha: Any, beta: Any, xp: Any = np) -> Any:
    """``alpha_t = arccos(cos(alpha) cos(beta))``, rad (thesis 2.25)."""
    return xp.arccos(xp.cos(alpha) * xp.cos(beta))


def magnetometer_body(phi: Any, theta: Any, psi: Any, earth_field: Sequence[Any], xp: Any = np) -> list[Any]:
    """Earth field seen in body axes, ``T_BE . H_E`` (thesis 2.54), in the unit of H_E."""
    t = euler_to_dcm_BE(phi, theta, psi, xp)
    return [t[i][0] * earth_field[0] + t[i][1] * earth_field[1] + t[i][2] * earth_field[2] for i in range(3)]


def body_velocity(V: Any, alpha: Any, beta: Any, xp: Any = np) -> list[Any]:
    """Velocity in body axes ``[u, v, w]`` from V, alpha, beta."""
    return [V * xp.cos(alpha) * xp.cos(beta), V * xp.sin(beta), V * xp.sin(alpha) * xp.cos(beta)]


def moment_coefficients(
    x: Sequence[Any], C: Sequence[Any], k: Sequence[Any], xp: Any = np
) -> tuple[Any, Any, Any]:
    """Roll, pitch and yaw moment coefficients about the model's c.g. (thesis 2.29).

    The static moment is moved from the reference c.g. to the model's c.g. with the
    model's own normal and side force: ``Cm += CN dx/d``, ``Cn += CY dx/d``, which is
    ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d`` of MODEL.md.
    """
    V, alpha, beta, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    CD, CLa, Clp, Cld, Cma, Cmq = C
    d, delta, dx = k[4], k[9], k[10]
    ca, sa, cb, sb = xp.cos(alpha), xp.sin(alpha), xp.cos(beta), xp.sin(beta)
    rate = d / (2 * V)
    cma_cg = Cma + (CD + CLa * ca * cb) * dx
    Cl = rate * Clp * p + Cld * delta
    Cm = cma_cg * sa * cb + rate * Cmq * q
    Cn = -cma_cg * sb + rate * Cmq * r
    return Cl, Cm, Cn


def state_derivative(x: Sequence[Any], C: Sequence[Any], k: Sequence[Any], xp: Any = np) -> list[Any]:
    """Right-hand side of the 12 state equations (MODEL.md, thesis 2.49-2.52).

    Parameters
    ----------
    x : sequence of 12
        State, order :data:`STATES` (SI, rad).
    C : sequence of 6
        Coefficient values ``CD, CLa, Clp, Cld, Cma, Cmq`` at this state.
    k : sequence
        Flight constants, order :data:`CONSTANT_NAMES`.
    xp : namespace
        ``numpy`` or :func:`sympy_namespace`.
    """
    V, alpha, beta, p, q, r, phi, theta, psi = x[:9]
    CD, CLa = C[0], C[1]
    mass, Ix, Iy, Iz, d, S, rho, a, g = k[:9]
    ca, sa, cb, sb = xp.cos(alpha), xp.sin(alpha), xp.cos(beta), xp.sin(beta)
    cph, sph, cth, sth = xp.cos(phi), xp.sin(phi), xp.cos(theta), xp.sin(theta)
    qS = rho * V * V / 2 * S
    CL = CLa * sa
    CYw = -CLa * ca * sb
    Cl, Cm, Cn = moment_coefficients(x, C, k, xp)
    Vdot = -qS / mass * CD + g * (cth * cph * sa * cb + cth * sph * sb - sth * ca * cb)
    alphadot = (-qS / (mass * V * cb) * CL + q - sb / cb * (p * ca + r * sa)
                + g / (V * cb) * (cth * cph * ca + sth * sa))
    betadot = (qS / (mass * V) * CYw + p * sa - r * ca
               + g / V * (cth * sph * cb + sth * ca * sb - cph * cth * sa * sb))
    pdot = (qS * d * Cl - q * r * (Iz - Iy)) / Ix
    qdot = (qS * d * Cm - p * r * (Ix - Iz)) / Iy
    rdot = (qS * d * Cn - p * q * (Iy - Ix)) / Iz
    phidot = p + sth / cth * (q * sph + r * cph)
    thetadot = q * cph - r * sph
    psidot = (q * sph + r * cph) / cth
    t = euler_to_dcm_EB(phi, theta, psi, xp)
    vb = body_velocity(V, alpha, beta, xp)
    pos = [t[i][0] * vb[0] + t[i][1] * vb[1] + t[i][2] * vb[2] for i in range(3)]
    return [Vdot, alphadot, betadot, pdot, qdot, rdot, phidot, thetadot, psidot, *pos]


def coefficient_values(x: np.ndarray, W: np.ndarray, mach_ref: np.ndarray, alpha_bar: np.ndarray, a: float) -> np.ndarray:
    """The six coefficient values at state ``x`` (numpy), from the ``(6, 7)`` weights."""
    from .aero import basis

    mach = x[0] / a
    at = float(total_angle_of_attack(x[1], x[2]))
    return np.array([basis(mach, at, mach_ref[j], alpha_bar[j]) @ W[j] for j in range(W.shape[0])])


def numpy_rhs(W: np.ndarray, mach_ref: np.ndarray, alpha_bar: np.ndarray, k: np.ndarray):
    """``f(t, x)`` for scipy's integrators: the reference (uncompiled) right-hand side."""
    a = k[CONSTANT_NAMES.index("a")]

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array(state_derivative(x, coefficient_values(x, W, mach_ref, alpha_bar, a), k))

    return f
