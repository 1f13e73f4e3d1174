"""sympy models for the a priori identifiability test (:mod:`.structural`).

:func:`free_flight_model` writes the 6-DOF free-flight model of a vehicle description with
the same lines as the engine (:func:`bayesaero.dynamics.state_derivative` and
:func:`bayesaero.dynamics.magnetometer_body` on the sympy namespace), the coefficient
weights as parameter symbols named as in the thesis (``CD0``, ``Cmq1``, ``Da``).
:func:`appendix_c_model` is the worked example of thesis appendix C.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import sympy as sp

from .. import dynamics
from ..aero import COEFFICIENTS, TERMS, parameter_name
from ..aero import terms as aero_terms
from ..engine.flight import FlightCase
from ..vehicle import Vehicle, load_vehicle

__all__ = ["THESIS_PARAMETERS", "appendix_c_model", "free_flight_model"]

#: The aerodynamic parameters of thesis eq. 3.21 (space probe; Cma is known from CFD there).
THESIS_PARAMETERS: tuple[str, ...] = ("CD0", "CD1", "CD2", "CD3", "CD4", "CD5",
                                      "Cmq0", "Cmq1", "Cmq2", "Cmq3", "Cmq4", "Da")

#: Outputs: ``V`` (Doppler radar) and ``hx, hy, hz`` (magnetometer, body axes, T_BE H_E);
#: any dynamic state name is an output too.
OUTPUTS: tuple[str, ...] = ("V", "hx", "hy", "hz")

#: Nominal known constants of the built-in plans (models/*/plans/thesis.toml).
NOMINAL_DENSITY = 1.225
NOMINAL_SPEED_OF_SOUND = 340.3
NOMINAL_EARTH_FIELD = (2.10e-5, 0.05e-5, 4.30e-5)

Model = tuple[list[sp.Expr], list[sp.Symbol], list[sp.Expr], list[sp.Symbol], list[sp.Symbol]]


def _exact(x: float) -> sp.Rational:
    """A float as the exact rational of its decimal form: no floating point in the test."""
    return sp.Rational(repr(float(x)))


def _basis(mach_star: Any, alpha_t: Any, alpha_bar: Any, spline: str) -> list[Any]:
    """The seven terms of :data:`bayesaero.aero.TERMS` in sympy (cf. :func:`bayesaero.aero.basis`).

    ``sin(alpha_t)`` with ``alpha_t = acos(u)`` is ``sqrt(1 - u^2)`` (sympy simplifies
    it), so ``s^2`` and ``s^4`` are polynomial. The spline term is analytic only on each
    side of its kink: ``"active"`` takes ``alpha_t > alpha_bar`` (the branch where ``Da``
    acts at all), ``"inactive"`` takes ``alpha_t < alpha_bar`` (the term is zero).
    """
    s = sp.sin(alpha_t)
    plus = {"active": alpha_t - alpha_bar, "inactive": sp.Integer(0)}[spline]
    return aero_terms(mach_star, s, s**2, plus)


def free_flight_model(
    vehicle_name: str, outputs: Sequence[str] = OUTPUTS, parameters: Sequence[str] | None = None, *,
    model: str | None = None, constants: str = "nominal", spline: str = "active",
    density: float = NOMINAL_DENSITY, speed_of_sound: float = NOMINAL_SPEED_OF_SOUND,
    earth_field: Sequence[float] = NOMINAL_EARTH_FIELD,
) -> Model:
    """The 6-DOF free-flight model of a vehicle description, in sympy.

    Parameters
    ----------
    vehicle_name : str
        Vehicle name or path (:func:`bayesaero.vehicle.load_vehicle`).
    outputs : sequence of str
        From ``V``, ``hx``, ``hy``, ``hz`` (``T_BE(phi, theta, psi) H_E``) and the
        dynamic state names.
    parameters : sequence of str, optional
        Unknown weights (default all of the vehicle's, in its order); the others are known
        at their table values.
    model : str, optional
        Mass-property set for ``constants="nominal"`` (default the first of the file).
    constants : {"nominal", "generic"}
        ``"nominal"``: mass, inertia, diameter, fin cant, c.g. offset of ``model``, the
        density, speed of sound and Earth field given, and the tables' ``mach_ref`` and
        ``alpha_bar``, all as exact rationals. ``"generic"``: all of them as symbols, which
        :func:`~.structural.observability_test` takes as known constants at random values
        (the answer for almost every value of the constants).
    spline : {"active", "inactive"}
        Branch of ``(alpha_t - alpha_bar)_+^2`` (see :func:`_basis`).
    density, speed_of_sound, earth_field : float
        Known constants of the nominal mode (SI; Earth field north, east, down).

    Returns
    -------
    F, X, G, theta, U
        Right-hand sides of the 9 dynamic states ``X`` (V, alpha, beta, p, q, r, phi,
        theta, psi: the positions do not affect the outputs), the outputs, the parameter
        symbols and the inputs (none: free flight).
    """
    vehicle = load_vehicle(vehicle_name)
    aero = vehicle.aero
    names = aero.parameter_names if parameters is None else tuple(parameters)
    unknown = set(names) - set(aero.parameter_names)
    if unknown:
        raise ValueError(f"parameters not in {vehicle.name}: {sorted(unknown)}; "
                         f"known: {', '.join(aero.parameter_names)}")
    bad = [o for o in outputs if o not in OUTPUTS and o not in dynamics.DYNAMIC_STATES]
    if bad:
        raise ValueError(f"unknown outputs {bad}; known: {', '.join(OUTPUTS + dynamics.DYNAMIC_STATES)}")
    X = list(sp.symbols(" ".join(dynamics.DYNAMIC_STATES), real=True))
    # Positions do not feed back; pad them so the engine's state vector is used as is.
    x = X + [sp.Integer(0)] * (len(dynamics.STATES) - len(X))
    k, H, mach_ref, alpha_bar = _constants(vehicle, model, constants, density, speed_of_sound, earth_field)
    alpha_t = dynamics.total_angle_of_attack(X[1], X[2], dynamics.sympy_namespace())
    mach = X[0] / k[dynamics.CONSTANT_NAMES.index("a")]
    theta = [sp.Symbol(n, real=True) for n in names]
    by_name = dict(zip(names, theta))
    C = []
    for c in COEFFICIENTS:
        table = aero.tables.get(c)
        if table is None:
            C.append(sp.Integer(0))
            continue
        terms = _basis(mach - mach_ref[c], alpha_t, alpha_bar[c], spline)
        C.append(sp.Add(*[
            by_name.get(parameter_name(c, t), _exact(table.weights[t])) * term
            for t, term in zip(TERMS, terms) if t in table.weights
        ]))
    F = dynamics.state_derivative(x, C, k, dynamics.sympy_namespace())[:len(X)]
    hb = dynamics.magnetometer_body(X[6], X[7], X[8], H, dynamics.sympy_namespace())
    out = {"V": X[0], "hx": hb[0], "hy": hb[1], "hz": hb[2], **dict(zip(dynamics.DYNAMIC_STATES, X))}
    return list(F), X, [out[o] for o in outputs], theta, []


def _constants(vehicle: Vehicle, model: str | None, mode: str, density: float, speed_of_sound: float,
               earth_field: Sequence[float]) -> tuple[list, list, dict, dict]:
    """Flight constants ``k`` (order :data:`bayesaero.dynamics.CONSTANT_NAMES`), Earth field,
    and per coefficient ``mach_ref`` and ``alpha_bar``, as rationals or symbols."""
    tables = vehicle.aero.tables
    if mode == "generic":
        k = list(sp.symbols(" ".join(dynamics.CONSTANT_NAMES), real=True))
        H = list(sp.symbols("H_north H_east H_down", real=True))
        mach_ref = {c: sp.Symbol(f"mach_ref_{c}", real=True) if t.mach_ref else sp.Integer(0)
                    for c, t in tables.items()}
        alpha_bar = {c: sp.Symbol(f"alpha_bar_{c}", real=True) for c in tables}
        return k, H, mach_ref, alpha_bar
    if mode != "nominal":
        raise ValueError(f"constants must be 'nominal' or 'generic', got {mode!r}")
    mp = vehicle.model(model) if model is not None else next(iter(vehicle.models.values()))
    # The engine's own constants of a flight of this model (c.g. offset, cant, S = pi d^2/4).
    case = FlightCase.from_parts("identifiability", vehicle, mp, density_kg_m3=density,
                                 speed_of_sound_m_s=speed_of_sound, earth_field=earth_field, t0=0.0,
                                 radar_time=[], magnetometer_time=[])
    k = [_exact(v) for v in case.constants.vector()]
    mach_ref = {c: _exact(t.mach_ref) for c, t in tables.items()}
    alpha_bar = {c: _exact(t.alpha_bar) for c, t in tables.items()}
    return k, [_exact(h) for h in earth_field], mach_ref, alpha_bar


def appendix_c_model() -> Model:
    """Thesis appendix C: ``x' = x (a - b x) - c x``, ``y = x``.

    Sedoglavic's answer: ``[a, c]`` not observable, ``[b, x]`` observable; the symmetry is
    the translation ``a -> a + lambda, c -> c + lambda`` (only ``a - c`` enters).
    """
    x, a, b, c = sp.symbols("x a b c")
    return [x * (a - b * x) - c * x], [x], [x], [a, b, c], []
