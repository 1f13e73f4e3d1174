"""Linear theory of a symmetric projectile: static, dynamic and gyroscopic stability,
the epicyclic (tricyclic) modes, and the rates that set an integration step.

Everything here is derived from the state equations of :mod:`bayesaero.dynamics`
(MODEL.md) by linearising them about straight flight (small ``alpha``, ``beta``, ``q``,
``r``), with gravity neglected and the speed ``V``, spin ``p`` and coefficient values
frozen at the current state. Units are SI throughout: m, kg, kg m^2, s, rad, rad/s;
coefficients are per rad, the damping coefficients per unit of ``q d / (2V)``.

Derivation (this model's sign conventions)
------------------------------------------
With ``qS = rho V^2 S / 2`` and, all in time units,

* ``a   = qS CLa / (m V)``                 lift, 1/s
* ``Ma  = qS d Cma / Iy``                  static moment, 1/s^2
* ``Mq  = qS d^2 Cmq / (2 V Iy)``          pitch damping, 1/s
* ``Dv  = rho S V CD / (2 m)``              drag deceleration ``-Vdot / V``, 1/s
* ``nu  = Ix / Iy - 1``

the linear part of ``alphadot, betadot, qdot, rdot`` (``Iy = Iz``) is::

    alphadot = -a alpha - p beta + q
    betadot  = -a beta  + p alpha - r
    qdot     =  Ma alpha + Mq q - p nu r
    rdot     = -Ma beta  + Mq r + p nu q

The combinations ``xi = beta + i alpha`` (complex yaw, McCoy's ``(v + i w)/V``) and
``mu = -r + i q`` decouple it into one complex 2x2 system::

    xi' = -(a + i p) xi + mu
    mu' =  Ma xi + (Mq + i p nu) mu

so for ``p = 0`` ``xi`` obeys ``xi'' + (a - Mq) xi' - (Ma + a Mq) xi = 0``. Seen in the
non-rolling frame (``xi_nr = xi exp(i int p dt)``) this is exactly McCoy's epicyclic
equation in time form::

    xi'' + (H - i P) xi' - (M + T (T - H) + i P T) xi = 0
    H = a - Mq (drag: below),  P = Ix p / Iy,  M = Ma,  T = a

McCoy's equation (Modern Exterior Ballistics, 1999, ch. 10) lacks the product term
``T (T - H)`` (he drops products of two ``rho S d / m`` quantities); it is kept here, so
that the closed form is the exact linearisation of this model for ``Iy = Iz``.

Drag. With drag, ``V`` decays, and the linear system has constant coefficients in the
arc length ``s`` (``ds = V dt``) rather than in time: ``a/V``, ``Ma/V^2``, ``Mq/V`` and,
at the equilibrium spin, ``p/V`` are constant. Writing the rate equations for ``q/V``,
``r/V`` adds ``+Dv`` to the rate damping, which gives McCoy's ``H`` with its ``-CD``::

    H = a - Mq - Dv = rho S V / (2 m) [CLa - CD - (m d^2 / Iy) Cmq / 2]

(McCoy's pitch damping is per ``q d / V``, i.e. ``CMq(McCoy) = Cmq / 2``.) The roots
here are the *local* time rates ``V * sigma`` of that arc-length system at the current
speed; for ``CD = 0`` they are the plain eigenvalues of the frozen time-domain Jacobian.

Conventions
-----------
* Roots ``s = lambda + i omega`` are for ``xi_nr ~ exp(s t)`` in the non-rolling frame
  unless a function says "body". Body-frame roots are ``s - i p``.
* ``omega`` is signed: positive means ``xi`` turns from ``+beta`` towards ``+alpha``,
  i.e. in the same sense as a positive roll rate ``p`` (right-handed about body x).
* The *fast* (nutation) mode is the root with the larger ``omega * sign(P)`` (``sign(0)
  = +1``; between real roots, the larger ``lambda``). For a statically stable finned
  projectile it turns with the spin, the slow (precession) mode against it.
* ``lambda < 0`` means damped.

Sources: Albisser (2015), appendix B (eqs. B.1-B.8, static/dynamic stability, the
planar characteristic equation ``s^2 - Mq s - Ma = 0``); McCoy (1999), ch. 9
(gyroscopic stability factor) and ch. 10 (epicyclic equation, ``H, P, M, T``, the
first-order frequencies and damping rates, the dynamic stability factor and the
tricyclic stability condition ``1/Sg < Sd (2 - Sd)``). McCoy's equation numbers are not
quoted because they could not be checked against the book here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Literal, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # pragma: no cover
    from .aero import AeroDescription
    from .vehicle import MassProperties

__all__ = [
    "EpicyclicModes",
    "LinearCoefficients",
    "static_stability",
    "cma_at_cg",
    "equilibrium_spin",
    "fin_cant_spin",
    "gyroscopic_stability_factor",
    "dynamic_stability_factor",
    "tricyclic_stable",
    "linear_coefficients",
    "planar_poles",
    "dynamic_stability",
    "epicyclic_modes",
    "linear_system_matrix",
    "linearized_eigenvalues",
    "linearized_modes",
    "modes_along_trajectory",
]

Approximation = Literal["exact", "mccoy"]


def _f(x: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(x, dtype=float)


def _sign_or_one(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.where(x < 0.0, -1.0, 1.0)


# ----------------------------------------------------------------------------------------
# Static stability, spin, c.g. transfer
# ----------------------------------------------------------------------------------------


def static_stability(Cma: ArrayLike) -> NDArray[np.bool_]:
    """Whether the vehicle is statically stable: ``Cma < 0``.

    Parameters
    ----------
    Cma : array_like
        Pitch moment slope about the c.g., per rad.

    Returns
    -------
    ndarray of bool
        ``Cma < 0`` (Albisser 2015, appendix B: a restoring moment).
    """
    return np.asarray(_f(Cma) < 0.0)


def cma_at_cg(Cma: ArrayLike, CD: ArrayLike, CLa: ArrayLike, dx_over_d: ArrayLike) -> NDArray[np.float64]:
    """Pitch moment slope about a c.g. ``dx_over_d`` calibres aft of the reference c.g.

    The linear part of :func:`bayesaero.dynamics.moment_coefficients`:
    ``Cma + (CD + CLa) dx/d`` (MODEL.md, ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d`` with
    the model's normal force slope ``CNa = CD + CLa``).

    Parameters
    ----------
    Cma, CD, CLa : array_like
        Coefficients at the reference c.g., per rad (CD dimensionless).
    dx_over_d : array_like
        ``(xcg_model - xcg_ref) / d``, positive aft.

    Returns
    -------
    ndarray
        Pitch moment slope about the model's c.g., per rad.
    """
    return _f(Cma) + (_f(CD) + _f(CLa)) * _f(dx_over_d)


def equilibrium_spin(V: ArrayLike, d: ArrayLike, Clp: ArrayLike, Cld: ArrayLike, delta: ArrayLike) -> NDArray[np.float64]:
    """Steady roll rate of a canted-fin projectile, rad/s.

    ``pdot = 0`` in MODEL.md's ``Cl = (d/2V) Clp p + Cld delta`` (with ``q r (Iz - Iy)``
    neglected): ``p = -2 V Cld delta / (d Clp)``. It is proportional to ``V``, so that
    ``p d / V`` is constant along a decelerating flight.

    Parameters
    ----------
    V : array_like
        Speed, m/s.
    d : array_like
        Reference diameter, m.
    Clp : array_like
        Roll damping, per unit of ``p d / (2V)`` (negative).
    Cld : array_like
        Roll moment due to fin cant, per rad.
    delta : array_like
        Fin cant, rad.
    """
    return -2.0 * _f(V) * _f(Cld) * _f(delta) / (_f(d) * _f(Clp))


def fin_cant_spin(aero: AeroDescription, model: MassProperties, V: float, speed_of_sound_m_s: float) -> float:
    """:func:`equilibrium_spin` of one model at speed ``V`` (coefficients at alpha_t = 0), rad/s.

    0 for a model without fin cant or a vehicle without roll damping (no steady spin).
    """
    mach = V / speed_of_sound_m_s
    clp = float(aero.evaluate("Clp", mach, 0.0))
    delta = math.radians(model.cant_deg)
    if delta == 0.0 or clp == 0.0:
        return 0.0
    return float(equilibrium_spin(V, model.diameter_m, clp, float(aero.evaluate("Cld", mach, 0.0)), delta))


def gyroscopic_stability_factor(
    p: ArrayLike, V: ArrayLike, rho: ArrayLike, d: ArrayLike, Ix: ArrayLike, Iy: ArrayLike, Cma: ArrayLike
) -> NDArray[np.float64]:
    """Gyroscopic stability factor ``Sg = P^2 / (4 M)`` (McCoy 1999, ch. 9-10).

    ``Sg = Ix^2 p^2 / (2 rho S d Iy V^2 Cma) = 2 Ix^2 p^2 / (pi rho Iy d^3 V^2 Cma)``, with
    ``P = Ix p / Iy`` and ``M = qS d Cma / Iy`` in time units (the ratio is the same in arc
    length). A spinning projectile with an overturning moment (``Cma > 0``) is
    gyroscopically stable when ``Sg > 1``; a statically stable one (``Cma < 0``) has
    ``Sg < 0`` and is stable at any spin. ``Cma = 0`` gives ``+-inf`` (``nan`` at
    ``p = 0``).

    Parameters
    ----------
    p : array_like
        Roll rate, rad/s.
    V : array_like
        Speed, m/s.
    rho : array_like
        Air density, kg/m^3.
    d : array_like
        Reference diameter, m.
    Ix, Iy : array_like
        Axial and transverse moments of inertia, kg m^2.
    Cma : array_like
        Pitch moment slope about the c.g., per rad.

    Returns
    -------
    ndarray
        ``Sg``, dimensionless.
    """
    p, V, rho, d, Ix, Iy, Cma = map(_f, (p, V, rho, d, Ix, Iy, Cma))
    S = np.pi * d * d / 4.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return Ix**2 * p**2 / (2.0 * rho * S * d * Iy * V**2 * Cma)


def dynamic_stability_factor(
    CLa: ArrayLike, CD: ArrayLike, Cmq: ArrayLike, mass: ArrayLike, d: ArrayLike, Iy: ArrayLike
) -> NDArray[np.float64]:
    """Dynamic stability factor ``Sd = 2 T / H`` (McCoy 1999, ch. 10).

    ``Sd = 2 CLa / (CLa - CD - (m d^2 / Iy) Cmq / 2)`` for this model (no Magnus moment;
    ``Cmq`` per ``q d / (2V)``, hence the ``/2`` against McCoy's ``CMq + CMalphadot``).

    Parameters
    ----------
    CLa, CD, Cmq : array_like
        Lift slope (per rad), drag, pitch damping sum.
    mass : array_like
        kg.
    d : array_like
        m.
    Iy : array_like
        Transverse moment of inertia, kg m^2.
    """
    CLa, CD, Cmq, mass, d, Iy = map(_f, (CLa, CD, Cmq, mass, d, Iy))
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * CLa / (CLa - CD - mass * d * d / Iy * Cmq / 2.0)


def tricyclic_stable(Sg: ArrayLike, Sd: ArrayLike) -> NDArray[np.bool_]:
    """McCoy's stability condition ``1/Sg < Sd (2 - Sd)`` (McCoy 1999, ch. 10).

    It follows from the first-order damping rates (``approximation="mccoy"`` of
    :func:`epicyclic_modes`) and assumes ``H > 0``; :func:`dynamic_stability` checks the
    exact roots instead.

    Parameters
    ----------
    Sg, Sd : array_like
        Gyroscopic and dynamic stability factors.
    """
    Sg, Sd = _f(Sg), _f(Sd)
    with np.errstate(divide="ignore"):
        inv = np.where(np.isinf(Sg), 0.0, 1.0 / Sg)
    return np.asarray(inv < Sd * (2.0 - Sd))


# ----------------------------------------------------------------------------------------
# Linear coefficients and the characteristic equations
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearCoefficients:
    """Dimensional derivatives of the linearised yaw equations, time units.

    Attributes
    ----------
    a : ndarray
        Lift damping ``qS CLa / (m V)``, 1/s (``T`` of McCoy, time form).
    Ma : ndarray
        ``qS d Cma / Iy``, 1/s^2 (``M``).
    Mq : ndarray
        ``qS d^2 Cmq / (2 V Iy)``, 1/s.
    Dv : ndarray
        ``rho S V CD / (2 m) = -Vdot / V``, 1/s.
    P : ndarray
        ``Ix p / Iy``, rad/s.
    """

    a: NDArray[np.float64]
    Ma: NDArray[np.float64]
    Mq: NDArray[np.float64]
    Dv: NDArray[np.float64]
    P: NDArray[np.float64]

    @property
    def H(self) -> NDArray[np.float64]:
        """McCoy's ``H = a - Mq - Dv``, 1/s."""
        return self.a - self.Mq - self.Dv


def linear_coefficients(
    V: ArrayLike, p: ArrayLike, rho: ArrayLike, d: ArrayLike, mass: ArrayLike, Ix: ArrayLike, Iy: ArrayLike,
    CD: ArrayLike, CLa: ArrayLike, Cma: ArrayLike, Cmq: ArrayLike,
) -> LinearCoefficients:
    """The dimensional derivatives ``a, Ma, Mq, Dv, P`` (module docstring), broadcast.

    Parameters are as in :func:`epicyclic_modes`.
    """
    V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq = map(_f, (V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq))
    S = np.pi * d * d / 4.0
    qS = 0.5 * rho * V * V * S
    a = qS * CLa / (mass * V)
    Ma = qS * d * Cma / Iy
    Mq = qS * d * d * Cmq / (2.0 * V * Iy)
    Dv = rho * S * V * CD / (2.0 * mass)
    P = Ix * p / Iy
    a, Ma, Mq, Dv, P = np.broadcast_arrays(a, Ma, Mq, Dv, P)
    return LinearCoefficients(a=a, Ma=Ma, Mq=Mq, Dv=Dv, P=P)


def _quadratic_roots(b: NDArray[np.complex128], c: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Both roots of ``s^2 + b s + c = 0``, without cancellation."""
    w = np.sqrt(b * b - 4.0 * c)
    plus, minus = b + w, b - w
    big = np.where(np.abs(plus) >= np.abs(minus), plus, minus)
    r1 = -big / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(big == 0.0, 0.0, c / np.where(big == 0.0, 1.0, r1))
    return r1, r2


def planar_poles(
    Cma: ArrayLike, Cmq: ArrayLike, CLa: ArrayLike, CD: ArrayLike, V: ArrayLike, rho: ArrayLike,
    d: ArrayLike, mass: ArrayLike, Iy: ArrayLike,
) -> NDArray[np.complex128]:
    """Poles of the non-spinning (planar) pitch motion, 1/s.

    Roots of ``det(s I - A) = 0`` with ``A = [[-a, 1], [Ma, Mq + Dv]]`` (the ``alpha, q``
    subsystem), i.e. ``(s + a)(s - Mq - Dv) - Ma = 0`` — Albisser (2015) eq. B.2,
    ``s^2 - Mq s - Ma = 0``, extended with the lift term ``F_alpha = a`` of eq. B.1 and
    the arc-length drag term ``Dv`` (module docstring). ``CLa = CD = 0`` gives eq. B.2.

    Parameters
    ----------
    Cma : array_like
        Pitch moment slope about the c.g., per rad.
    Cmq : array_like
        Pitch damping sum, per ``q d / (2V)``.
    CLa : array_like
        Lift slope, per rad.
    CD : array_like
        Drag coefficient (0 for the frozen-speed Jacobian).
    V : array_like
        Speed, m/s.
    rho : array_like
        Air density, kg/m^3.
    d : array_like
        Reference diameter, m.
    mass : array_like
        kg.
    Iy : array_like
        Transverse moment of inertia, kg m^2.

    Returns
    -------
    ndarray of complex, shape ``(..., 2)``
        The two poles ``s = -zeta omega_n +- i omega_n sqrt(1 - zeta^2)`` (eq. B.7), the one
        with the larger imaginary part (then real part) first.
    """
    lc = linear_coefficients(V, 0.0, rho, d, mass, 0.0, Iy, CD, CLa, Cma, Cmq)
    mq = lc.Mq + lc.Dv
    b = (lc.a - mq).astype(complex)
    c = (-(lc.Ma + lc.a * mq)).astype(complex)
    r1, r2 = _quadratic_roots(b, c)
    first = (r1.imag > r2.imag) | ((r1.imag == r2.imag) & (r1.real >= r2.real))
    return np.stack([np.where(first, r1, r2), np.where(first, r2, r1)], axis=-1)


# ----------------------------------------------------------------------------------------
# Epicyclic modes
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpicyclicModes:
    """The two modes of the complex yaw ``xi = beta + i alpha``, non-rolling frame.

    ``xi_nr(t) ~ K_fast exp(root_fast t) + K_slow exp(root_slow t)`` locally, with
    ``root = lambda + i omega``. Arrays broadcast over the inputs.

    Attributes
    ----------
    omega_fast, omega_slow : ndarray
        Signed angular frequencies, rad/s (positive: turning like a positive roll rate).
        The fast mode has the larger ``omega * sign(P)``.
    lambda_fast, lambda_slow : ndarray
        Damping rates, 1/s (negative = damped).
    root_fast, root_slow : ndarray of complex
        ``lambda + i omega``, 1/s.
    H, P, M, T : ndarray
        McCoy's coefficients in time form (1/s, rad/s, 1/s^2, 1/s); ``M = Ma`` without
        the product term (module docstring).
    """

    omega_fast: NDArray[np.float64]
    omega_slow: NDArray[np.float64]
    lambda_fast: NDArray[np.float64]
    lambda_slow: NDArray[np.float64]
    root_fast: NDArray[np.complex128]
    root_slow: NDArray[np.complex128]
    H: NDArray[np.float64]
    P: NDArray[np.float64]
    M: NDArray[np.float64]
    T: NDArray[np.float64]

    @property
    def roots(self) -> NDArray[np.complex128]:
        """``(..., 2)``: fast, slow."""
        return np.stack([self.root_fast, self.root_slow], axis=-1)

    def body_frame_roots(self, p: ArrayLike) -> NDArray[np.complex128]:
        """``(..., 2)`` roots of ``xi`` in the rolling body frame, ``root - i p``, 1/s."""
        return self.roots - 1j * np.asarray(p, dtype=float)[..., None]

    @property
    def gyroscopic_stability_factor(self) -> NDArray[np.float64]:
        """``Sg = P^2 / (4 M)``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.P**2 / (4.0 * self.M)

    @property
    def dynamic_stability_factor(self) -> NDArray[np.float64]:
        """``Sd = 2 T / H``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 2.0 * self.T / self.H

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Both modes damped (``lambda_fast < 0`` and ``lambda_slow < 0``)."""
        return np.asarray((self.lambda_fast < 0.0) & (self.lambda_slow < 0.0))


def _modes_from_roots(r1: NDArray[np.complex128], r2: NDArray[np.complex128], lc: LinearCoefficients) -> EpicyclicModes:
    sgn = _sign_or_one(lc.P)
    k1, k2 = r1.imag * sgn, r2.imag * sgn
    tie = np.abs(k1 - k2) <= 1e-12 * (np.abs(r1) + np.abs(r2))  # real roots: larger real part first
    first_fast = np.where(tie, r1.real >= r2.real, k1 > k2)
    fast = np.where(first_fast, r1, r2)
    slow = np.where(first_fast, r2, r1)
    return EpicyclicModes(
        omega_fast=fast.imag, omega_slow=slow.imag, lambda_fast=fast.real, lambda_slow=slow.real,
        root_fast=fast, root_slow=slow, H=lc.H, P=lc.P, M=lc.Ma, T=lc.a,
    )


def epicyclic_modes(
    V: ArrayLike, p: ArrayLike, rho: ArrayLike, d: ArrayLike, mass: ArrayLike, Ix: ArrayLike, Iy: ArrayLike,
    CD: ArrayLike, CLa: ArrayLike, Cma: ArrayLike, Cmq: ArrayLike, *, approximation: Approximation = "exact",
) -> EpicyclicModes:
    """Frequencies and damping rates of the epicyclic (tricyclic) yaw motion.

    ``approximation="exact"``: the roots of this model's characteristic equation
    (module docstring), exact linearisation for ``Iy = Iz``::

        s^2 + (H - i P) s - (M + T (T - H) + i P T) = 0

    ``approximation="mccoy"``: McCoy's first-order closed form (McCoy 1999, ch. 10;
    ``T (T - H)`` dropped, first order in ``H`` and ``T``)::

        omega_{f,s}  = (P +- sqrt(P^2 - 4 M)) / 2
        lambda_{f,s} = -(H -+ P (2 T - H) / sqrt(P^2 - 4 M)) / 2

    (upper signs fast, for ``P >= 0``; complex arithmetic beyond gyroscopic instability).

    Parameters
    ----------
    V : array_like
        Speed, m/s.
    p : array_like
        Roll rate, rad/s (body x; positive right wing down).
    rho : array_like
        Air density, kg/m^3.
    d : array_like
        Reference diameter, m.
    mass : array_like
        kg.
    Ix, Iy : array_like
        Axial and transverse moments of inertia, kg m^2 (axisymmetric: pass the mean of
        ``Iy`` and ``Iz`` when they differ slightly).
    CD : array_like
        Drag coefficient; it enters only through the deceleration (``H``). Pass 0 for the
        frozen-speed eigenvalues.
    CLa : array_like
        Lift slope, per rad.
    Cma : array_like
        Pitch moment slope about the c.g., per rad (see :func:`cma_at_cg`).
    Cmq : array_like
        Pitch damping sum, per ``q d / (2V)``.
    approximation : {"exact", "mccoy"}

    Returns
    -------
    EpicyclicModes
        Non-rolling frame, time units (``root / V`` gives McCoy's per-metre values).
    """
    lc = linear_coefficients(V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq)
    H, P, M, T = lc.H, lc.P, lc.Ma, lc.a
    if approximation == "exact":
        b = H - 1j * P
        c = -(M + T * (T - H) + 1j * P * T)
        r1, r2 = _quadratic_roots(b, c)
    elif approximation == "mccoy":
        R = np.sqrt((P * P - 4.0 * M).astype(complex))
        sgn = _sign_or_one(P)
        R = R * sgn  # fast first for either sign of P
        w1, w2 = (P + R) / 2.0, (P - R) / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = -(H - P * (2.0 * T - H) / R) / 2.0
            l2 = -(H + P * (2.0 * T - H) / R) / 2.0
        r1 = 1j * w1 + l1
        r2 = 1j * w2 + l2
    else:
        raise ValueError(f"approximation must be 'exact' or 'mccoy', got {approximation!r}")
    return _modes_from_roots(np.asarray(r1, complex), np.asarray(r2, complex), lc)


def linear_system_matrix(
    V: ArrayLike, p: ArrayLike, rho: ArrayLike, d: ArrayLike, mass: ArrayLike, Ix: ArrayLike, Iy: ArrayLike,
    Iz: ArrayLike, CD: ArrayLike, CLa: ArrayLike, Cma: ArrayLike, Cmq: ArrayLike,
) -> NDArray[np.float64]:
    """State matrix ``A`` of the ``(alpha, beta, q, r)`` subsystem, body axes, 1/s units.

    For ``CD = 0`` it is the Jacobian of :func:`bayesaero.dynamics.state_derivative` at
    ``alpha = beta = q = r = 0`` with ``g = 0``, for constant ``V`` and ``p``::

        [[-a,    -p,     1,               0             ],
         [ p,    -a,     0,              -1             ],
         [ Ma_y,  0,     Mq_y + Dv,      -p (Ix - Iz)/Iy],
         [ 0,    -Ma_z, -p (Iy - Ix)/Iz,  Mq_z + Dv     ]]

    (``Ma_y, Mq_y`` with ``Iy``; ``Ma_z, Mq_z`` with ``Iz``). ``Dv`` is the drag term of the
    arc-length form (module docstring): with it the rate states are read as
    ``q V0 / V, r V0 / V``.

    Parameters
    ----------
    Iz : array_like
        Second transverse moment of inertia, kg m^2. Others as :func:`epicyclic_modes`.

    Returns
    -------
    ndarray, shape ``(..., 4, 4)``
    """
    ly = linear_coefficients(V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq)
    lz = linear_coefficients(V, p, rho, d, mass, Ix, Iz, CD, CLa, Cma, Cmq)
    p, Ix, Iy, Iz = map(_f, (p, Ix, Iy, Iz))
    shape = np.broadcast_shapes(ly.a.shape, p.shape, Ix.shape, Iy.shape, Iz.shape)
    A = np.zeros(shape + (4, 4))
    A[..., 0, 0] = -ly.a
    A[..., 0, 1] = -p
    A[..., 0, 2] = 1.0
    A[..., 1, 0] = p
    A[..., 1, 1] = -ly.a
    A[..., 1, 3] = -1.0
    A[..., 2, 0] = ly.Ma
    A[..., 2, 2] = ly.Mq + ly.Dv
    A[..., 2, 3] = -p * (Ix - Iz) / Iy
    A[..., 3, 1] = -lz.Ma
    A[..., 3, 2] = -p * (Iy - Ix) / Iz
    A[..., 3, 3] = lz.Mq + lz.Dv
    return A


def linearized_eigenvalues(
    V: ArrayLike, p: ArrayLike, rho: ArrayLike, d: ArrayLike, mass: ArrayLike, Ix: ArrayLike, Iy: ArrayLike,
    Iz: ArrayLike, CD: ArrayLike, CLa: ArrayLike, Cma: ArrayLike, Cmq: ArrayLike,
) -> NDArray[np.complex128]:
    """The four eigenvalues of :func:`linear_system_matrix`, body frame, 1/s.

    They are the two ``xi = beta + i alpha`` roots and their complex conjugates (the
    ``xi`` bar roots). Sorted by imaginary part, descending.

    Returns
    -------
    ndarray of complex, shape ``(..., 4)``
    """
    A = linear_system_matrix(V, p, rho, d, mass, Ix, Iy, Iz, CD, CLa, Cma, Cmq)
    w = np.linalg.eigvals(A)
    order = np.argsort(-w.imag, axis=-1, kind="stable")
    return np.take_along_axis(w, order, axis=-1)


def linearized_modes(
    V: ArrayLike, p: ArrayLike, rho: ArrayLike, d: ArrayLike, mass: ArrayLike, Ix: ArrayLike, Iy: ArrayLike,
    Iz: ArrayLike, CD: ArrayLike, CLa: ArrayLike, Cma: ArrayLike, Cmq: ArrayLike,
) -> EpicyclicModes:
    """:class:`EpicyclicModes` from the exact 4x4 linearisation (works for ``Iy != Iz``).

    Of the four body-frame eigenvalues, the pair that belongs to ``xi`` is the one, one
    from each conjugate pair, whose sum has the imaginary part ``-p (2 - Ix / I)``
    (the trace of the complex ``xi, mu`` block, ``I = (Iy + Iz)/2``); ``+ i p`` moves it to
    the non-rolling frame. ``H, P, M, T`` are reported with ``I``.
    """
    w = linearized_eigenvalues(V, p, rho, d, mass, Ix, Iy, Iz, CD, CLa, Cma, Cmq)
    p_, Ix_, Iy_, Iz_ = map(_f, (p, Ix, Iy, Iz))
    Im = (Iy_ + Iz_) / 2.0
    target = np.broadcast_to(-p_ * (2.0 - Ix_ / Im), w.shape[:-1])
    best_score = np.full(w.shape[:-1], np.inf)
    r1 = np.zeros(w.shape[:-1], complex)
    r2 = np.zeros(w.shape[:-1], complex)
    for i, j in combinations(range(4), 2):
        k, l = [m for m in range(4) if m not in (i, j)]
        x, y, z, u = w[..., i], w[..., j], w[..., k], w[..., l]
        conj_mismatch = np.minimum(np.abs(np.conj(x) - z) + np.abs(np.conj(y) - u),
                                   np.abs(np.conj(x) - u) + np.abs(np.conj(y) - z))
        score = conj_mismatch + np.abs((x + y).imag - target)
        better = score < best_score
        best_score = np.where(better, score, best_score)
        r1 = np.where(better, x, r1)
        r2 = np.where(better, y, r2)
    lc = linear_coefficients(V, p, rho, d, mass, Ix, Im, CD, CLa, Cma, Cmq)
    shift = 1j * np.broadcast_to(p_, r1.shape)
    return _modes_from_roots(r1 + shift, r2 + shift, lc)


def dynamic_stability(
    Cma: ArrayLike, Cmq: ArrayLike, CLa: ArrayLike, CD: ArrayLike, V: ArrayLike, rho: ArrayLike,
    d: ArrayLike, mass: ArrayLike, Iy: ArrayLike, p: ArrayLike = 0.0, Ix: ArrayLike = 0.0,
) -> NDArray[np.bool_]:
    """Whether both yaw modes are damped (all roots have negative real parts).

    For ``p = 0`` these are the planar poles (Albisser 2015, appendix B: static and
    dynamic stability both needed); with spin, the exact epicyclic roots. Arguments as
    :func:`planar_poles` plus the roll rate ``p`` (rad/s) and ``Ix`` (kg m^2).

    Returns
    -------
    ndarray of bool
    """
    return epicyclic_modes(V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq).stable


# ----------------------------------------------------------------------------------------
# Along a trajectory; integration step
# ----------------------------------------------------------------------------------------


def modes_along_trajectory(
    V: ArrayLike, p: ArrayLike | None, aero: "AeroDescription", mass_props: "MassProperties", rho: ArrayLike,
    a: ArrayLike, *, alpha_t: ArrayLike = 0.0, dx_over_d: float = 0.0, values: Mapping[str, float] | None = None,
    approximation: Approximation = "exact",
) -> EpicyclicModes:
    """Epicyclic modes at every point of a (speed, spin) history, coefficients from tables.

    Parameters
    ----------
    V : array_like
        Speeds, m/s.
    p : array_like or None
        Roll rates, rad/s; None: :func:`equilibrium_spin` with the model's fin cant.
    aero : AeroDescription
        Coefficient tables (``Vehicle.aero``).
    mass_props : MassProperties
        Mass, inertia, diameter and cant of the model (``Vehicle.models[...]``); the
        transverse inertia used is ``(Iy + Iz) / 2``.
    rho : array_like
        Air density, kg/m^3.
    a : array_like
        Speed of sound, m/s (Mach = V / a).
    alpha_t : array_like
        Total angle of attack at which to evaluate the coefficients, rad (0: linear).
    dx_over_d : float
        ``(xcg_model - xcg_ref) / d``: moves ``Cma`` with :func:`cma_at_cg`.
    values : mapping, optional
        Parameter overrides for ``aero`` (names as ``aero.parameter_names``).
    approximation : {"exact", "mccoy"}

    Returns
    -------
    EpicyclicModes
        Arrays of the broadcast shape of ``V, p, rho, a, alpha_t``.
    """
    V = _f(V)
    mach = V / _f(a)
    C = {c: aero.evaluate(c, mach, alpha_t, values) for c in ("CD", "CLa", "Clp", "Cld", "Cma", "Cmq")}
    d = mass_props.diameter_m
    if p is None:
        p = equilibrium_spin(V, d, C["Clp"], C["Cld"], math.radians(mass_props.cant_deg))
    cma = cma_at_cg(C["Cma"], C["CD"], C["CLa"], dx_over_d)
    Iy = 0.5 * (mass_props.Iy + mass_props.Iz)
    return epicyclic_modes(V, p, rho, d, mass_props.mass_kg, mass_props.Ix, Iy, C["CD"], C["CLa"], cma, C["Cmq"],
                           approximation=approximation)
