"""Unit tests of bayesaero.stability: analytic cases of the linear theory.

Provenance: Albisser (2015) appendix B (eq. B.2 planar characteristic equation, B.7 the
underdamped poles, static stability ``Cma < 0``); McCoy (1999) ch. 9-10 (``Sg``, ``Sd``,
epicyclic equation ``xi'' + (H - iP) xi' - (M + iPT) xi = 0``, first-order frequencies
and damping rates, ``1/Sg < Sd (2 - Sd)``); McCoy's equation numbers are not quoted (not
checked against the book here). The linearisation itself is checked against
:func:`bayesaero.dynamics.state_derivative`, the model these formulas must agree with.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayesaero import dynamics, stability as st
from bayesaero.engine import characteristic_rate
from bayesaero.vehicle import load_vehicle
from tests.conftest import plan_case

#: Roundoff level for two computations of the same exact roots (quadratic vs 4x4 eig).
ROUNDOFF = 1e-9

# A Basic-Finner-like state (model C2 at Mach 1.8, sea level).
BF = dict(V=612.5, p=729.0, rho=1.225, d=0.028, mass=0.3452, Ix=4.167e-5, Iy=1.7565e-3,
          CD=0.742, CLa=12.668, Cma=-24.19, Cmq=-404.55)


def modes(approximation="exact", **over):
    a = {**BF, **over}
    return st.epicyclic_modes(a["V"], a["p"], a["rho"], a["d"], a["mass"], a["Ix"], a["Iy"],
                              a["CD"], a["CLa"], a["Cma"], a["Cmq"], approximation=approximation)


def lin_coeffs(**over):
    a = {**BF, **over}
    return st.linear_coefficients(a["V"], a["p"], a["rho"], a["d"], a["mass"], a["Ix"], a["Iy"],
                                  a["CD"], a["CLa"], a["Cma"], a["Cmq"])


def test_static_stability_is_sign_of_cma() -> None:
    """Albisser (2015) app. B: statically stable iff Cma < 0."""
    np.testing.assert_array_equal(st.static_stability([-24.0, 0.0, 3.0]), [True, False, False])


def test_cma_at_cg_is_the_slope_of_the_model_moment() -> None:
    """cma_at_cg is d Cm / d alpha of dynamics.moment_coefficients at alpha = 0."""
    dx, C = 0.48, [0.7, 12.0, -20.0, 10.0, -24.0, -400.0]
    k = dynamics.FlightConstants(0.4, 4e-5, 2e-3, 2e-3, 0.028, 1.225, 340.3, dx_over_d=dx).vector()
    h = 1e-6
    cm = [dynamics.moment_coefficients([600.0, s * h, 0.0, 0.0, 0.0, 0.0], C, k)[1] for s in (1, -1)]
    slope = (cm[0] - cm[1]) / (2 * h)
    assert slope == pytest.approx(float(st.cma_at_cg(C[4], C[0], C[1], dx)), rel=1e-8)


def test_equilibrium_spin_zeroes_pdot() -> None:
    V, d, Clp, Cld, delta = 612.5, 0.028, -21.39, 10.21, math.radians(2.0)
    p = float(st.equilibrium_spin(V, d, Clp, Cld, delta))
    k = dynamics.FlightConstants(0.3452, 4.167e-5, 1.756e-3, 1.756e-3, d, 1.225, 340.3, delta=delta, g=0.0).vector()
    x = [V, 0.0, 0.0, p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    pdot = dynamics.state_derivative(x, [0.7, 12.0, Clp, Cld, -24.0, -400.0], k)[3]
    assert abs(pdot) < 1e-9 * p
    assert p > 0  # positive cant with Cld > 0 rolls positively


def test_gyroscopic_stability_factor_hand_computation() -> None:
    """McCoy (1999) ch. 10: Sg = 2 Ix^2 p^2 / (pi rho Iy d^3 V^2 Cma).

    By hand, for p = 1500 rad/s, V = 800 m/s, rho = 1.2, d = 0.155 m, Ix = 0.15,
    Iy = 1.5 kg m^2, Cma = 3.0: numerator 2 * 0.0225 * 2.25e6 = 101250; denominator
    pi * 1.2 * 1.5 * 0.003723875 * 640000 * 3 = 40431.39; Sg = 2.50424.
    """
    sg = st.gyroscopic_stability_factor(1500.0, 800.0, 1.2, 0.155, 0.15, 1.5, 3.0)
    assert float(sg) == pytest.approx(2.50424, rel=2e-6)
    # The same as P^2 / (4 M) of the epicyclic coefficients.
    m = st.epicyclic_modes(800.0, 1500.0, 1.2, 0.155, 45.0, 0.15, 1.5, 0.3, 2.0, 3.0, -10.0)
    assert float(m.gyroscopic_stability_factor) == pytest.approx(float(sg), rel=1e-12)
    # Statically stable: negative, stable at any spin.
    assert st.gyroscopic_stability_factor(700.0, 600.0, 1.225, 0.028, 4e-5, 1.7e-3, -24.0) < 0


def test_dynamic_stability_factor_is_2T_over_H() -> None:
    sd = st.dynamic_stability_factor(BF["CLa"], BF["CD"], BF["Cmq"], BF["mass"], BF["d"], BF["Iy"])
    m = modes()
    assert float(sd) == pytest.approx(float(m.dynamic_stability_factor), rel=1e-12)


def test_no_spin_undamped_frequency_is_sqrt_minus_Ma() -> None:
    """p = 0, no lift, no damping: s = +- i sqrt(-Ma) (Albisser 2015 app. B, zeta = 0)."""
    m = modes(p=0.0, CLa=0.0, Cmq=0.0, CD=0.0)
    Ma = 0.5 * BF["rho"] * BF["V"] ** 2 * math.pi * BF["d"] ** 2 / 4 * BF["d"] * BF["Cma"] / BF["Iy"]
    assert float(m.omega_fast) == pytest.approx(math.sqrt(-Ma), rel=1e-12)
    assert float(m.omega_slow) == pytest.approx(-math.sqrt(-Ma), rel=1e-12)
    assert float(m.lambda_fast) == 0.0 and float(m.lambda_slow) == 0.0
    assert not st.dynamic_stability(BF["Cma"], 0.0, 0.0, 0.0, BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])


def test_no_spin_two_modes_equal_frequency_and_damping() -> None:
    """p = 0: roots -H/2 +- i sqrt(-M - T(T-H) - H^2/4), i.e. eq. B.7 with lift and drag."""
    m = modes(p=0.0)
    lc = lin_coeffs(p=0.0)
    H, M, T = lc.H, lc.Ma, lc.a
    w = math.sqrt(-(M + T * (T - H)) - H * H / 4)
    assert float(m.omega_fast) == pytest.approx(w, rel=1e-12)
    assert float(m.omega_slow) == pytest.approx(-w, rel=1e-12)
    assert float(m.lambda_fast) == pytest.approx(-H / 2, rel=1e-12)
    assert float(m.lambda_slow) == pytest.approx(-H / 2, rel=1e-12)
    # The same as the planar poles of (alpha, q).
    poles = st.planar_poles(BF["Cma"], BF["Cmq"], BF["CLa"], BF["CD"], BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])
    np.testing.assert_allclose(poles, m.roots, rtol=1e-12)


def test_planar_poles_thesis_B2() -> None:
    """CLa = CD = 0: roots of s^2 - Mq s - Ma = 0 (Albisser 2015 eq. B.2)."""
    lc = lin_coeffs(p=0.0, CLa=0.0, CD=0.0)
    Ma, Mq = float(lc.Ma), float(lc.Mq)
    poles = st.planar_poles(BF["Cma"], BF["Cmq"], 0.0, 0.0, BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])
    expected = (Mq + np.array([1, -1]) * np.sqrt(complex(Mq * Mq + 4 * Ma))) / 2
    np.testing.assert_allclose(poles, expected, rtol=1e-12)
    assert np.all(poles.real < 0)  # Cmq < 0 damps both (eq. B.7: -zeta omega_n < 0)


def test_pitch_damping_sign_decides_dynamic_stability() -> None:
    args = (BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])
    assert st.dynamic_stability(BF["Cma"], -400.0, 0.0, 0.0, *args)
    assert not st.dynamic_stability(BF["Cma"], +400.0, 0.0, 0.0, *args)
    # With spin as well.
    assert st.dynamic_stability(BF["Cma"], -400.0, BF["CLa"], BF["CD"], *args, p=BF["p"], Ix=BF["Ix"])
    assert not st.dynamic_stability(BF["Cma"], +800.0, BF["CLa"], BF["CD"], *args, p=BF["p"], Ix=BF["Ix"])


def test_statically_unstable_has_a_growing_real_pole() -> None:
    """Cma > 0, p = 0: poles +- sqrt(Ma) (no damping): one real and positive."""
    poles = st.planar_poles(+5.0, -400.0, 12.0, 0.7, BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])
    assert np.all(np.abs(poles.imag) < 1e-9 * np.abs(poles).max())
    assert poles.real.max() > 0 > poles.real.min()
    assert not st.static_stability(5.0)
    assert not st.dynamic_stability(5.0, -400.0, 12.0, 0.7, BF["V"], BF["rho"], BF["d"], BF["mass"], BF["Iy"])


def test_gyroscopic_stabilisation_of_an_overturning_moment() -> None:
    """Cma > 0 with spin: stable for Sg > 1 (with damping), unstable for Sg < 1 (McCoy)."""
    shell = dict(V=800.0, rho=1.2, d=0.155, mass=45.0, Ix=0.15, Iy=1.5, CD=0.3, CLa=2.0, Cma=3.0, Cmq=-10.0)
    for p, stable in ((1500.0, True), (700.0, False)):
        m = modes(p=p, **shell)
        sg = float(m.gyroscopic_stability_factor)
        assert (sg > 1) == stable
        assert bool(m.stable) == stable
        assert bool(st.tricyclic_stable(sg, m.dynamic_stability_factor)) == stable
        if stable:  # both modes turn with the spin, fast faster (nutation / precession)
            assert m.omega_fast > m.omega_slow > 0


def test_spin_direction_sets_fast_mode_sign() -> None:
    up, down = modes(p=BF["p"]), modes(p=-BF["p"])
    assert up.omega_fast > 0 > up.omega_slow
    assert down.omega_fast < 0 < down.omega_slow
    # Mirror symmetry: reversing the spin mirrors the motion.
    np.testing.assert_allclose(down.roots, np.conj(up.roots), rtol=1e-13)


def test_mccoy_first_order_form_agrees_to_small_order() -> None:
    """McCoy's omega = (P +- sqrt(P^2-4M))/2, lambda = -(H -+ P(2T-H)/sqrt(P^2-4M))/2.

    Its error against the exact roots is of the order of the terms it drops relative to
    ``M``: ``(H^2/4 + |T (T - H)|) / |M|`` (here 7e-3; measured: 3e-4 in omega, 5e-6 in
    lambda).
    """
    exact, approx = modes(), modes("mccoy")
    lc = lin_coeffs()
    small = float((lc.H**2 / 4 + abs(lc.a * (lc.a - lc.H))) / abs(lc.Ma))
    assert small < 1e-2
    for e, a in ((exact.root_fast, approx.root_fast), (exact.root_slow, approx.root_slow)):
        assert a.imag == pytest.approx(float(e.imag), rel=small)
        assert a.real == pytest.approx(float(e.real), rel=small)


def test_linear_system_matrix_is_the_model_jacobian() -> None:
    """For CD = 0 and g = 0 the 4x4 is d(alphadot, betadot, qdot, rdot)/d(alpha, beta, q, r)."""
    b = {**BF, "CD": 0.0}
    Iz = 1.757e-3
    k = dynamics.FlightConstants(b["mass"], b["Ix"], b["Iy"], Iz, b["d"], b["rho"], 340.3, g=0.0).vector()
    C = [0.0, b["CLa"], -21.0, 10.0, b["Cma"], b["Cmq"]]
    x0 = np.array([b["V"], 0.0, 0.0, b["p"], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    idx = [1, 2, 4, 5]
    h = 1e-6
    J = np.empty((4, 4))
    for j, i in enumerate(idx):
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        fp = np.array(dynamics.state_derivative(xp, C, k))[idx]
        fm = np.array(dynamics.state_derivative(xm, C, k))[idx]
        J[:, j] = (fp - fm) / (2 * h)
    A = st.linear_system_matrix(b["V"], b["p"], b["rho"], b["d"], b["mass"], b["Ix"], b["Iy"], Iz,
                                0.0, b["CLa"], b["Cma"], b["Cmq"])
    np.testing.assert_allclose(A, J, rtol=1e-6, atol=1e-6 * np.abs(J).max())


def test_closed_form_equals_4x4_for_Iy_equal_Iz() -> None:
    """xi = beta + i alpha decouples exactly: the quadratic roots are the 4x4 ones."""
    V = np.linspace(300.0, 900.0, 5)[:, None]
    p = np.array([-900.0, 0.0, 350.0, 1200.0])[None, :]
    b = BF
    m = st.epicyclic_modes(V, p, b["rho"], b["d"], b["mass"], b["Ix"], b["Iy"], b["CD"], b["CLa"], b["Cma"], b["Cmq"])
    lm = st.linearized_modes(V, p, b["rho"], b["d"], b["mass"], b["Ix"], b["Iy"], b["Iy"], b["CD"], b["CLa"], b["Cma"], b["Cmq"])
    assert m.roots.shape == (5, 4, 2)
    np.testing.assert_allclose(lm.roots, m.roots, rtol=ROUNDOFF)
    # The 4x4 eigenvalues are the body-frame xi roots and their conjugates.
    ev = st.linearized_eigenvalues(V, p, b["rho"], b["d"], b["mass"], b["Ix"], b["Iy"], b["Iy"], b["CD"], b["CLa"], b["Cma"], b["Cmq"])
    body = m.body_frame_roots(np.broadcast_to(p, m.omega_fast.shape))
    expected = np.concatenate([body, np.conj(body)], axis=-1)
    expected = np.take_along_axis(expected, np.argsort(-expected.imag, axis=-1, kind="stable"), axis=-1)
    np.testing.assert_allclose(ev, expected, rtol=ROUNDOFF)


def test_closed_form_vs_4x4_for_slightly_unequal_inertia() -> None:
    """Model C2 (Iy = 1.756e-3, Iz = 1.757e-3): agreement to O(|Iy - Iz| / Iy) = 6e-4."""
    mp = load_vehicle("basic_finner").models["C2"]
    b = BF
    I = 0.5 * (mp.Iy + mp.Iz)
    m = st.epicyclic_modes(b["V"], b["p"], b["rho"], mp.diameter_m, mp.mass_kg, mp.Ix, I, b["CD"], b["CLa"], b["Cma"], b["Cmq"])
    lm = st.linearized_modes(b["V"], b["p"], b["rho"], mp.diameter_m, mp.mass_kg, mp.Ix, mp.Iy, mp.Iz,
                             b["CD"], b["CLa"], b["Cma"], b["Cmq"])
    small = abs(mp.Iy - mp.Iz) / I
    for e, a in ((m.root_fast, lm.root_fast), (m.root_slow, lm.root_slow)):
        assert a.imag == pytest.approx(float(e.imag), rel=small)
        assert a.real == pytest.approx(float(e.real), rel=small)


def test_arc_length_form_is_speed_invariant() -> None:
    """At fixed p/V the per-metre roots root/V do not depend on V (constant-coefficient
    system in arc length; the drag term makes this exact, module docstring)."""
    m1, m2 = modes(V=600.0, p=700.0), modes(V=300.0, p=350.0)
    np.testing.assert_allclose(m1.roots / 600.0, m2.roots / 300.0, rtol=1e-12)


def test_drag_adds_half_its_deceleration_to_the_damping_without_spin() -> None:
    lc = lin_coeffs(p=0.0)
    d = modes(p=0.0).lambda_fast - modes(p=0.0, CD=0.0).lambda_fast
    assert float(d) == pytest.approx(float(lc.Dv) / 2, rel=1e-10)


def test_modes_along_trajectory_vectorised() -> None:
    veh = load_vehicle("basic_finner")
    mp = veh.models["C2"]
    V = np.array([900.0, 750.0, 612.5, 450.0])
    m = st.modes_along_trajectory(V, None, veh.aero, mp, 1.225, 340.3)
    assert m.omega_fast.shape == V.shape
    for i, v in enumerate(V):
        mach = v / 340.3
        C = {c: float(veh.aero.evaluate(c, mach, 0.0)) for c in ("CD", "CLa", "Clp", "Cld", "Cma", "Cmq")}
        p = float(st.equilibrium_spin(v, mp.diameter_m, C["Clp"], C["Cld"], math.radians(mp.cant_deg)))
        ref = st.epicyclic_modes(v, p, 1.225, mp.diameter_m, mp.mass_kg, mp.Ix, 0.5 * (mp.Iy + mp.Iz),
                                 C["CD"], C["CLa"], C["Cma"], C["Cmq"])
        assert m.root_fast[i] == pytest.approx(complex(ref.root_fast), rel=1e-12)
        assert m.root_slow[i] == pytest.approx(complex(ref.root_slow), rel=1e-12)
    assert np.all(m.stable)
    # Broadcasting V against p.
    m2 = st.modes_along_trajectory(V[:, None], np.array([0.0, 500.0]), veh.aero, mp, 1.225, 340.3)
    assert m2.root_fast.shape == (4, 2)


def test_engine_step_rate_bounds_the_epicyclic_rates(basic_finner_plan, space_probe_plan) -> None:
    """The engine's step rule resolves the fastest body-axis rate of the linear theory.

    ``engine.characteristic_rate`` (``|p| + omega_yaw + |(q, r)|``, the rate behind the RK4
    step) must be at least the fastest of ``|p|``, ``|omega|`` and ``|omega - p|`` from the
    exact epicyclic roots at launch (c.g.-transferred Cma), so that a step of 0.15 rad at
    that rate never under-resolves the motion; and close to it, so that the step is not
    needlessly small. Every built-in trial (spinning finners; the space probe, Ix > Iy).
    """
    for plan in (basic_finner_plan, space_probe_plan):
        for tp in plan.trials:
            case = plan_case(plan, tp, duration_s=0.01)
            x0, k, aero = case.x0, case.constants, plan.truth
            V, p = float(x0[0]), float(x0[3])
            at = math.acos(min(1.0, math.cos(x0[1]) * math.cos(x0[2])))
            CD, CLa, _, _, Cma, Cmq = aero.evaluate_all(V / k.a, at, aero.weight_matrix(None))
            m = st.epicyclic_modes(V, p, k.rho, k.d, k.mass, k.Ix, k.Iy, CD, CLa,
                                   st.cma_at_cg(Cma, CD, CLa, k.dx_over_d), Cmq)
            omega = np.array([float(m.omega_fast), float(m.omega_slow)])
            fastest = max(abs(p), *np.abs(omega), *np.abs(omega - p))
            rate = characteristic_rate(case, x0, aero)
            assert fastest <= rate <= 1.1 * fastest, (plan.vehicle.name, tp.id, rate, fastest)


def test_bad_approximation_name() -> None:
    with pytest.raises(ValueError, match="approximation"):
        modes("first-order")


def test_real_roots_have_a_deterministic_order() -> None:
    """Statically unstable, no spin: both sources put the growing root first."""
    b = BF
    args = (b["V"], 0.0, b["rho"], b["d"], b["mass"], b["Ix"], b["Iy"])
    m = st.epicyclic_modes(*args, b["CD"], b["CLa"], 5.0, b["Cmq"])
    lm = st.linearized_modes(*args, b["Iy"], b["CD"], b["CLa"], 5.0, b["Cmq"])
    assert m.lambda_fast > 0 > m.lambda_slow
    np.testing.assert_allclose(lm.roots, m.roots, rtol=ROUNDOFF)
