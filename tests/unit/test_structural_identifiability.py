"""A priori identifiability (bayesaero.identifiability.structural): textbook models with
known answers, the exact series engine against symbolic Lie derivatives, the lifting of
non-rational terms, and the modular linear algebra."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesaero import dynamics
from bayesaero.engine.flight import FlightCase
from bayesaero.identifiability import structural as S
from bayesaero.identifiability.models import free_flight_model
from bayesaero.identifiability.structural import input_rate, observability_test, rationalize
from bayesaero.vehicle import load_vehicle


# ------------------------------------------------------------------- textbook models


def decay_sum():
    """``x' = -(a + b) x, y = x``: only ``a + b`` enters, the classic non-identifiable
    example (Walter & Pronzato 1997, "Identification of parametric models", sect. 2.6):
    x observable, a and b not, symmetry ``a -> a + lambda, b -> b - lambda``."""
    x, a, b = sp.symbols("x a b")
    return ([-(a + b) * x], [x], [x], [a, b], []), {x}, {a, b}, [{a: 1, b: -1}]


def product():
    """``x' = -k1 k2 x, y = x``: a deliberate symmetry, k1 and k2 only as their product:
    ``k1 -> k1 e^lambda, k2 -> k2 e^-lambda``."""
    x, k1, k2 = sp.symbols("x k1 k2")
    return ([-k1 * k2 * x], [x], [x], [k1, k2], []), {x}, {k1, k2}, [{k1: k1, k2: -k2}]


def michaelis_menten():
    """``x' = -Vm x / (Km + x), y = x``: Vm and Km are identifiable (the curve y' (y) =
    -Vm y / (Km + y) fixes both; e.g. Godfrey & DiStefano 1987 in "Identifiability of
    parametric models", Walter ed.)."""
    x, vm, km = sp.symbols("x Vm Km")
    return ([-vm * x / (km + x)], [x], [x], [vm, km], []), {x, vm, km}, set(), []


def michaelis_menten_scaled():
    """Michaelis-Menten observed through an unknown gain, ``y = c x``: z = c x obeys the
    same law with ``c Vm, c Km``, so x, Vm, Km scale by lambda and c by 1/lambda: nothing is
    identifiable."""
    x, vm, km, c = sp.symbols("x Vm Km c")
    return (([-vm * x / (km + x)], [x], [c * x], [vm, km, c], []), set(), {x, vm, km, c},
            [{x: x, vm: vm, km: km, c: -c}])


def michaelis_menten_input():
    """With a known input, ``x' = u - Vm x/(Km + x), y = c x``: the input fixes the gain
    (``y' = c u - ...``), so everything is identifiable."""
    x, vm, km, c, u = sp.symbols("x Vm Km c u")
    return ([u - vm * x / (km + x)], [x], [c * x], [vm, km, c], [u]), {x, vm, km, c}, set(), []


def two_compartment_both_eliminations():
    """Bellman & Astrom (1970, Math. Biosci. 7:329, "On structural identifiability"),
    two compartments with input and output in compartment 1 and elimination from both:
    the transfer function gives only ``k01 + k21, k02 + k12, k12 k21``, so the four rate
    constants are not identifiable, nor is x2 (the similarity diag(1, lambda))."""
    x1, x2, k01, k21, k12, k02, u = sp.symbols("x1 x2 k01 k21 k12 k02 u")
    F = [-(k01 + k21) * x1 + k12 * x2 + u, k21 * x1 - (k02 + k12) * x2]
    sym = {x2: x2, k01: -k21, k21: k21, k12: -k12, k02: k12}
    return (F, [x1, x2], [x1], [k01, k21, k12, k02], [u]), {x1}, {x2, k01, k21, k12, k02}, [sym]


def two_compartment_volume():
    """The same with elimination from compartment 1 only and a concentration output
    ``y = x1 / V`` (the pharmacokinetic model with volume V; Bellman & Astrom 1970, Walter
    & Pronzato 1997 example 2.8): globally identifiable, so locally too."""
    x1, x2, k01, k21, k12, v, u = sp.symbols("x1 x2 k01 k21 k12 V u")
    F = [-(k01 + k21) * x1 + k12 * x2 + u, k21 * x1 - k12 * x2]
    return (F, [x1, x2], [x1 / v], [k01, k21, k12, v], [u]), {x1, x2, k01, k21, k12, v}, set(), []


def lotka_volterra_prey():
    """Lotka-Volterra with the prey observed, ``x' = a x - b x y, y' = -c y + d x y,
    output x``: the predator's scale is free (``y -> lambda y, b -> b / lambda``), the rest
    is identifiable (e.g. Bellu et al. 2007, DAISY, Comput. Methods Programs Biomed. 88:52)."""
    x, y, a, b, c, d = sp.symbols("x y a b c d")
    return (([a * x - b * x * y, -c * y + d * x * y], [x, y], [x], [a, b, c, d], []), {x, a, c, d}, {y, b},
            [{y: y, b: -b}])


def pendulum():
    """``theta'' = -(g/L) sin(theta)`` observed through theta: only ``g/L`` enters (lifted
    sin/cos); ``g -> g e^lambda, L -> L e^lambda``."""
    th, w, g, ell = sp.symbols("th w g L")
    return ([w, -(g / ell) * sp.sin(th)], [th, w], [th], [g, ell], []), {th, w}, {g, ell}, [{g: g, ell: ell}]


TEXTBOOK = [decay_sum, product, michaelis_menten, michaelis_menten_scaled, michaelis_menten_input,
            two_compartment_both_eliminations, two_compartment_volume, lotka_volterra_prey, pendulum]


@pytest.mark.parametrize("case", TEXTBOOK, ids=lambda f: f.__name__)
def test_textbook_models(case):
    model, observable, non_observable, symmetries = case()
    result = observability_test(*model, seed=11)
    assert set(result.observable) == observable
    assert set(result.non_observable) == non_observable
    assert result.n_non_observable == len(non_observable)
    assert result.rank + result.kernel_dimension == result.n_unknowns
    assert result.symmetries == symmetries
    if non_observable:
        assert 0 < result.error_probability < 1e-12
    else:
        assert result.error_probability == 0.0 and result.identifiable


@pytest.mark.parametrize("seed", range(5))
def test_answer_does_not_depend_on_the_seed(seed):
    model, observable, non_observable, _ = two_compartment_both_eliminations()
    result = observability_test(*model, seed=seed)
    assert set(result.non_observable) == non_observable


def test_seed_reproduces_prime_and_answer():
    model = decay_sum()[0]
    a, b = observability_test(*model, seed=3), observability_test(*model, seed=3)
    assert (a.prime, a.rank, a.symmetries) == (b.prime, b.rank, b.symmetries)
    assert observability_test(*model).seed != observability_test(*model).seed  # drawn when not given


def test_given_prime_and_error_bound():
    model = decay_sum()[0]
    r = observability_test(*model, prime=2**61 - 1, seed=0)
    assert r.prime == 2**61 - 1 and set(r.non_observable) == set(model[3])
    tight = observability_test(*model, seed=0, error_bound=1e-30)
    assert tight.error_probability < 1e-30 and tight.prime.bit_length() > 100
    with pytest.raises(ValueError, match="prime"):
        observability_test(*model, prime=2**61)


def test_known_constants_take_random_values():
    """A symbol that is neither state, parameter nor input is a known constant."""
    x, k, m = sp.symbols("x k m")
    r = observability_test([-k * m * x], [x], [x], [k], seed=0)
    assert r.constants == (m,) and r.identifiable
    assert "m" in r.summary()


def test_floats_are_exact_rationals():
    x, a = sp.symbols("x a")
    r = observability_test([-0.1 * a * x + 2.5], [x], [x], [a], seed=0)
    assert r.identifiable


def test_summary_lists_everything():
    model, *_ = decay_sum()
    r = observability_test(*model, seed=0)
    text = str(r)
    assert "not observable / not identifiable: a, b" in text
    assert "a -> a + lambda, b -> b - lambda" in text
    assert "probability of a wrong answer" in text and str(r.prime) in text


def test_input_checks():
    x, a = sp.symbols("x a")
    with pytest.raises(ValueError, match="distinct"):
        observability_test([-a * x], [x], [x], [x])
    with pytest.raises(ValueError, match="right-hand sides"):
        observability_test([-a * x, x], [x], [x], [a])
    with pytest.raises(TypeError, match="symbols"):
        observability_test([-a * x], [x + 1], [x], [a])
    with pytest.raises(ValueError, match="output"):
        observability_test([-a * x], [x], [], [a])


# ----------------------------------------- the series engine against Lie derivatives


def _lie_rows(rs, X, theta, U, point, order, p):
    """Independent reference: the gradients of the outputs' Taylor coefficients of the
    lifted system from symbolic Lie derivatives and the chain rule through the lifted
    initial values, evaluated exactly over Q and reduced mod p."""
    n_in = order + 2
    useries = {u: sp.symbols(f"{u}_0:{n_in}") for u in U}
    to_series = {u: useries[u][0] for u in U} | {input_rate(u): useries[u][1] for u in U}
    F = [f.xreplace(to_series) for f in rs.F]
    G = [g.xreplace(to_series) for g in rs.G]

    def lie(e):
        out = sum(sp.diff(e, x) * f for x, f in zip(rs.X, F))
        for u in U:
            out += sum(sp.diff(e, useries[u][j]) * useries[u][j + 1] for j in range(n_in - 1))
        return out

    unknowns = list(X) + list(theta)
    # d(lift)/d(unknown) = f'(u) du/d(unknown), recursively through earlier lifts.
    dz = {}
    for lf in rs.lifts:
        arg = lf.argument.xreplace(to_series)
        dz[lf.symbol] = [lf.derivative.xreplace(to_series) * (sp.diff(arg, xi) + sum(
            sp.diff(arg, z) * dz[z][j] for z in dz)) for j, xi in enumerate(unknowns)]
    values = {}
    for s, (v, _) in point.items():
        if isinstance(v, list):
            if s in U:
                for j, c in enumerate(v):
                    values[useries[s][j]] = c * math.factorial(j)
        else:
            values[s] = v
    for u in U:  # the last input coefficient is not in the point: its rows do not need it
        values.setdefault(useries[u][n_in - 1], 0)

    def mod(e):
        q = sp.Rational(e.xreplace({k: sp.Integer(v) for k, v in values.items()}))
        return int(q.p) * pow(int(q.q), -1, p) % p

    rows = []
    ys = list(G)
    for k in range(order + 1):
        row_k = []
        for y in ys:
            grads = [sp.diff(y, xi) + sum(sp.diff(y, z) * dz[z][j] for z in dz) for j, xi in enumerate(unknowns)]
            row_k.append([mod(g) * pow(math.factorial(k), -1, p) % p for g in grads])
        rows.append(row_k)
        ys = [lie(y) for y in ys]
    return rows


def _with_lifts():
    """A small model with every kind of lift and an input inside a sine."""
    x, y, a, b, u = sp.symbols("x y a b u")
    F = [a * sp.sqrt(x) - sp.sin(y + u), sp.acos(x / 3) * b - sp.exp(a * y)]
    G = [sp.atan(x) + y, sp.log(x) * sp.cos(y)]
    return F, [x, y], G, [a, b], [u]


@pytest.mark.parametrize("model", [decay_sum()[0], michaelis_menten_input()[0], two_compartment_volume()[0],
                                   pendulum()[0], _with_lifts()], ids=["decay", "mm_input", "two_comp", "pendulum", "lifts"])
def test_taylor_rows_match_lie_derivatives(model):
    F, X, G, theta, U = model
    X, theta, U = tuple(X), tuple(theta), tuple(U)
    rs = rationalize(F, X, G, U)
    free = set().union(*[e.free_symbols for e in rs.F + rs.G])
    constants = tuple(sorted(free - set(rs.X) - set(theta) - set(U) - {input_rate(u) for u in U}, key=str))
    n, order, p = len(X) + len(theta), 3, 2**61 - 1
    compiled = S._compile(rs, len(X), theta, U, constants)
    rng = random.Random(5)
    for _ in range(20):
        try:
            point = S._sample_point(rs, compiled, len(X), theta, U, constants, n, order, p, rng)
            rows = [[None if r is None else [int(v) for v in r] for r in rk]
                    for rk in S._taylor_rows(compiled, point, n, order, p)]
            break
        except S._Singular:
            continue
    # The lifted initial values satisfy their algebraic relations mod p.
    values = {s: v for s, (v, _) in point.items() if not isinstance(v, list)}
    for lf in rs.lifts:
        if lf.relation is not None:
            assert S._rational_mod(sp.Rational(lf.relation.xreplace({k: sp.Integer(v) for k, v in values.items()}
                                                                      | {u: sp.Integer(point[u][0][0]) for u in U})), p) == 0
    expected = _lie_rows(rs, X, theta, U, point, order, p)
    for k in range(order + 1):
        for j in range(len(G)):
            assert (rows[k][j] or [0] * n) == expected[k][j], (k, j)


# ---------------------------------------------------------------------------- lifting


def _back(rs):
    """Lifted symbols -> the functions they stand for, in the original variables."""
    back = {}
    for lf in rs.lifts:
        u = lf.argument.xreplace(back)
        back[lf.symbol] = {"sin": sp.sin(u), "cos": sp.cos(u), "root": u ** sp.Rational(1, lf.index or 1),
                           "exp": sp.exp(u), "log": sp.log(u), "atan": sp.atan(u), "acos": sp.acos(u),
                           "asin": sp.asin(u)}[lf.function]
    return back


@pytest.mark.parametrize("expr", [
    lambda x, y: sp.tan(x) * sp.sec(y) + sp.cot(x) / sp.csc(y),
    lambda x, y: sp.sqrt(1 - sp.cos(x) ** 2 * sp.cos(y) ** 2) + sp.acos(sp.cos(x) * sp.cos(y)),
    lambda x, y: (x**2 + 1) ** sp.Rational(3, 2) + sp.asin(y / 2) + sp.atan(x * y),
    lambda x, y: sp.exp(x) * sp.log(y + 2) + sp.sinh(x) + sp.pi * x + y**x,
])
def test_rationalize_reproduces_the_model_and_its_rates(expr):
    x, y = sp.symbols("x y")
    F = [expr(x, y), -x + sp.sin(y)]
    rs = rationalize(F, [x, y], [expr(y, x)])
    back = _back(rs)
    for e in rs.F + rs.G:
        assert all(not isinstance(a, (sp.sin, sp.cos, sp.exp, sp.log, sp.acos, sp.atan, sp.asin))
                   for a in sp.preorder_traversal(e))
    point = {x: sp.Rational(3, 10), y: sp.Rational(-7, 10)}
    lifted_point = {k: v.xreplace(point) for k, v in back.items()}

    def num(e):
        return complex(e.xreplace(lifted_point).xreplace(point).evalf(30))

    pi_symbol = [s for s in set().union(*[e.free_symbols for e in rs.F]) if s.name == "pi"]
    lifted_point.update({s: sp.pi for s in pi_symbol})
    # Original states: the lifted right-hand sides are the original ones.
    for f, f_lift in zip(F, rs.F[:2]):
        assert abs(num(f_lift) - complex(f.xreplace(point).evalf(30))) < 1e-20
    assert abs(num(rs.G[0]) - complex(expr(y, x).xreplace(point).evalf(30))) < 1e-20
    # Lifted states: z' = d/dt f(u(x(t))) along the original vector field.
    for lf, rate in zip(rs.lifts, rs.F[2:]):
        true_rate = sum(sp.diff(back[lf.symbol], s) * f for s, f in zip((x, y), F))
        assert abs(num(rate) - complex(true_rate.xreplace(point).evalf(30))) < 1e-18


def test_rationalize_shares_sin_alpha_t_with_the_root_of_acos():
    """sympy writes sin(acos(u)) as sqrt(1 - u^2): one root state for the CD5 term and for
    the rate of alpha_t."""
    a, b = sp.symbols("alpha beta")
    at = sp.acos(sp.cos(a) * sp.cos(b))
    rs = rationalize([sp.sin(at) * (at - sp.Rational(1, 5)) ** 2, a], [a, b], [a])
    assert sorted(lf.function for lf in rs.lifts) == ["acos", "cos", "cos", "root", "sin", "sin"]


@pytest.mark.parametrize("bad", [sp.Max(0, sp.Symbol("x")) ** 2, sp.Abs(sp.Symbol("x")),
                                 sp.Heaviside(sp.Symbol("x"))])
def test_rationalize_rejects_non_analytic_terms(bad):
    x = sp.Symbol("x")
    with pytest.raises(ValueError, match="not analytic"):
        rationalize([bad], [x], [x])


def test_rationalize_rejects_unknown_functions():
    x = sp.Symbol("x")
    with pytest.raises(ValueError, match="cannot lift"):
        rationalize([sp.gamma(x)], [x], [x])


# ---------------------------------------------------------- the free-flight model


@pytest.mark.parametrize("vehicle,model", [("space_probe", "B1"), ("basic_finner", "D2")])
def test_free_flight_model_is_the_engine_model(vehicle, model):
    """The sympy model equals the engine's reference right-hand side (numpy) at a point
    with alpha_t above alpha_bar (the active spline branch)."""
    F, X, G, theta, _ = free_flight_model(vehicle, model=model)
    v = load_vehicle(vehicle)
    x = np.array([650.0, 0.15, -0.12, 20.0, 3.0, -2.0, 0.3, 0.05, 0.2, 0.0, 0.0, 0.0])
    case = FlightCase.from_parts("t", v, v.model(model), density_kg_m3=1.225, speed_of_sound_m_s=340.3,
                                 earth_field=(2.10e-5, 0.05e-5, 4.30e-5), t0=0.0, radar_time=[], magnetometer_time=[])
    aero = v.aero
    f = dynamics.numpy_rhs(aero.weight_matrix(), aero.mach_ref, aero.alpha_bar, case.constants.vector())
    expected = f(0.0, x)[:9]
    subs = dict(zip(X, [sp.Float(xi, 30) for xi in x[:9]]))
    subs.update({t: sp.Float(aero.values[t.name], 30) for t in theta})
    got = np.array([float(fi.xreplace(subs).evalf(30)) for fi in F])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    hb = dynamics.magnetometer_body(*x[6:9], (2.10e-5, 0.05e-5, 4.30e-5))
    np.testing.assert_allclose([float(g.xreplace(subs)) for g in G], [x[0], *hb], rtol=1e-12)


def test_free_flight_model_checks_names():
    with pytest.raises(ValueError, match="parameters not in"):
        free_flight_model("space_probe", parameters=["CLa0"])
    with pytest.raises(ValueError, match="unknown outputs"):
        free_flight_model("space_probe", outputs=["radar"])
    with pytest.raises(ValueError, match="constants"):
        free_flight_model("space_probe", constants="typical")


# ------------------------------------------------------------ linear algebra mod p


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.integers(-4, 4), min_size=4, max_size=4), min_size=1, max_size=6))
def test_echelon_rank_and_kernel(rows):
    """Rank mod a 61-bit prime equals the rank over Q (the minors of these matrices are far
    below p), and the kernel basis spans the null space."""
    p = 2**61 - 1
    ech = S._Echelon(4, p)
    for r in rows:
        ech.add(r)
    m = sp.Matrix(rows)
    assert ech.rank == m.rank()
    kernel = ech.kernel()
    assert len(kernel) == 4 - ech.rank
    for v in kernel:
        assert all(sum(a * b for a, b in zip(r, v)) % p == 0 for r in rows)


@given(st.integers(-5000, 5000), st.integers(1, 5000))
def test_small_rational_reconstruction(a, b):
    p = 2**61 - 1
    q = sp.Rational(a, b)
    x = int(q.p) * pow(int(q.q), -1, p) % p
    assert S._small_rational(x, p, 2**16) == q


def test_lifted_free_flight_model_reproduces_the_model():
    """The 21-state rational space-probe model, with its lifts put back, is the 9-state
    model, and the lifted rates are the chain rule along it (alpha_t above alpha_bar)."""
    F, X, G, theta, _ = free_flight_model("space_probe")
    rs = rationalize(F, X, G)
    back = _back(rs)
    point = dict(zip(X, sp.Rational(1, 1000) * sp.Matrix([650000, 150, -120, 20000, 3000, -2000, 300, 50, 200])))
    point.update({t: sp.Rational(1, 7) for t in theta})
    lifted_point = {k: v.xreplace(point) for k, v in back.items()}

    def num(e):
        return float(e.xreplace(lifted_point).xreplace(point).evalf(30))

    for f, f_lift in zip(F, rs.F[:9]):
        assert num(f_lift) == pytest.approx(float(f.xreplace(point).evalf(30)), rel=1e-12, abs=1e-12)
    for g, g_lift in zip(G, rs.G):
        assert num(g_lift) == pytest.approx(float(g.xreplace(point).evalf(30)), rel=1e-12, abs=1e-15)
    rates = {x: f.xreplace(point) for x, f in zip(X, F)}
    for lf, rate in zip(rs.lifts, rs.F[9:]):
        true_rate = sum(sp.diff(back[lf.symbol], x).xreplace(point) * rates[x] for x in X)
        assert num(rate) == pytest.approx(float(true_rate.evalf(30)), rel=1e-10, abs=1e-10), lf.function
