"""A priori identifiability against the thesis: appendix C's worked example and the
structural result of section 3.4.3 (space probe: no non-identifiable parameter), on the
full 6-DOF model with every non-rational term lifted; the Basic Finner too, and models
with deliberate symmetries."""

from __future__ import annotations

import pytest
import sympy as sp

from bayesaero.identifiability.models import THESIS_PARAMETERS, appendix_c_model, free_flight_model
from bayesaero.identifiability.structural import observability_test
from bayesaero.vehicle import load_vehicle

STATE_NAMES = ["V", "alpha", "beta", "p", "q", "r", "phi", "theta", "psi"]


def _names(symbols):
    return [str(s) for s in symbols]


def test_appendix_c():
    """Thesis appendix C (Sedoglavic's example): [1, [a, c], [b, x], 2], i.e. kernel
    dimension 1, a and c not observable, b and x observable, and the one-parameter group
    a -> a + lambda, c -> c + lambda."""
    F, X, G, theta, U = appendix_c_model()
    r = observability_test(F, X, G, theta, U, seed=2015)
    a, b, c = theta
    assert r.non_observable == [a, c]
    assert set(r.observable) == {b, X[0]}
    assert r.kernel_dimension == 1 and r.n_non_observable == 2
    assert r.symmetries == [{a: 1, c: 1}]
    assert "a -> a + lambda, c -> c + lambda" in r.summary()
    assert r.error_probability < 1e-12


def test_space_probe_thesis_parameters():
    """Thesis 3.4.3: states and outputs (V and the magnetometer T_BE H_E) of the model,
    parameters of eq. 3.21 (x0, CD0..CD5, Cmq0..Cmq4, Da; Cma known from CFD): the number of
    non-identifiable parameters is zero. Full rank is certain (no error probability)."""
    names = load_vehicle("space_probe").aero.parameter_names
    assert set(THESIS_PARAMETERS) <= set(names)
    F, X, G, theta, U = free_flight_model("space_probe", parameters=THESIS_PARAMETERS)
    r = observability_test(F, X, G, theta, U, seed=1)
    assert _names(r.observable) == STATE_NAMES + list(THESIS_PARAMETERS)
    assert r.non_observable == [] and r.rank == 21 and r.error_probability == 0.0
    # sin/cos of alpha, beta, phi, theta, psi; alpha_t = acos(cos a cos b) and its sine (a root)
    assert len(r.lifted) == 12


@pytest.mark.parametrize("constants", ["nominal", "generic"])
def test_space_probe_all_parameters(constants):
    """All 17 weights of the vehicle file (eq. 3.21 plus Cma0..Cma4), 26 unknowns: still
    no non-identifiable one, at the nominal constants of model A1 and at generic ones. The
    time, model building included (under the minute the issue allows), is measured by
    benchmarks/bench_timings.py."""
    v = load_vehicle("space_probe")
    assert v.aero.parameter_names == ("CD0", "CD1", "CD2", "CD3", "CD4", "CD5", "Cma0", "Cma1", "Cma2", "Cma3",
                                      "Cma4", "Cmq0", "Cmq1", "Cmq2", "Cmq3", "Cmq4", "Da")
    F, X, G, theta, U = free_flight_model("space_probe", constants=constants)
    r = observability_test(F, X, G, theta, U, seed=3)
    assert r.identifiable and r.rank == 26


@pytest.mark.parametrize("model", ["A2", "B2"])
def test_basic_finner_without_fin_cant(model):
    """Basic Finner models A2/B2 have no fin cant (delta = 0): the roll-moment weights Cld*
    multiply delta and cannot be identified; every other weight and initial state can.
    Each is its own symmetry (its column is zero)."""
    F, X, G, theta, U = free_flight_model("basic_finner", model=model)
    r = observability_test(F, X, G, theta, U, seed=4)
    cld = [t for t in theta if str(t).startswith("Cld")]
    assert _names(cld) == ["Cld0", "Cld1", "Cld3"]
    assert r.non_observable == cld
    assert r.symmetries == [{c: 1} for c in cld]
    assert r.rank == r.n_unknowns - 3 and r.error_probability < 1e-12


@pytest.mark.parametrize("model,constants", [("C2", "nominal"), ("D2", "nominal"), ("A2", "generic")])
def test_basic_finner_with_fin_cant(model, constants):
    """With fin cant (C2, D2: 2 deg) or generic constants, all 24 weights and the 9
    initial states are locally identifiable."""
    F, X, G, theta, U = free_flight_model("basic_finner", model=model, constants=constants)
    r = observability_test(F, X, G, theta, U, seed=5)
    assert len(theta) == 24 and r.identifiable and r.error_probability == 0.0


def test_duplicated_drag_term_is_caught():
    """A deliberate symmetry in the full model: a second constant drag weight next to CD0.
    Only CD0 + CD0dup enters, so both are non-identifiable, with the translation
    CD0 -> CD0 + lambda, CD0dup -> CD0dup - lambda; everything else stays identifiable."""
    F, X, G, theta, U = free_flight_model("space_probe")
    cd0 = theta[0]
    dup = sp.Symbol("CD0dup", real=True)
    r = observability_test([f.subs(cd0, cd0 + dup) for f in F], X, G, theta + [dup], U, seed=6)
    assert r.non_observable == [cd0, dup]
    assert r.symmetries == [{cd0: 1, dup: -1}]
    assert r.rank == 26 and r.error_probability < 1e-12


def test_inactive_spline_branch_loses_da():
    """Below alpha_bar the spline term is zero: on that branch Da is not identifiable (the
    structural counterpart of the thesis's finding that Da cannot be identified from trials
    whose alpha_t stays below 10 deg)."""
    F, X, G, theta, U = free_flight_model("space_probe", spline="inactive")
    r = observability_test(F, X, G, theta, U, seed=7)
    assert _names(r.non_observable) == ["Da"]


def test_radar_alone_loses_the_heading():
    """Without the magnetometer the heading psi never enters (flat Earth, gravity along
    z): psi is not observable; structurally, V(t) alone still determines the rest."""
    F, X, G, theta, U = free_flight_model("space_probe", outputs=("V",))
    r = observability_test(F, X, G, theta, U, seed=8)
    assert _names(r.non_observable) == ["psi"]
    assert r.symmetries == [{X[8]: 1}]
