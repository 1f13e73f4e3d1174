"""Priors: curve projection, range knowledge of x0, envelopes."""

import math

import numpy as np
import pytest

from bayesaero.bayes.priors import (FlightEnvelope, coefficient_design, curve_prior, default_aero_prior,
                                    envelope_pressure, envelopes, x0_prior)
from bayesaero.vehicle import load_vehicle


def test_default_widths_follow_the_envelope_and_the_sin4_term_gets_a_quarter():
    """sd_k = relative_width * max|C| / max|phi_k| over the envelope grid; the sin^4 term a quarter of it."""
    v = load_vehicle("basic_finner")
    env = FlightEnvelope(1.5, 2.7)
    prior = default_aero_prior(v.aero, env)
    m, a = env.grid()
    for c in ("CD", "Cma", "Cmq"):
        G = coefficient_design(v.aero, c, m, a)
        scale = np.abs(G @ v.aero.vector).max()
        for term, factor in (("3", 1.0), ("4", 0.25)):
            j = prior.names.index(f"{c}{term}")
            assert prior.sd[j] == pytest.approx(0.5 * factor * scale / np.abs(G[:, j]).max(), rel=1e-12)
    assert prior.sources["Cmq4"] == "nominal, 12.5% of max|C| over the envelope"
    assert prior.sources["Cmq3"] == "nominal, 50% of max|C| over the envelope"
    even = default_aero_prior(v.aero, env, term_width_factor={})
    j3, j4 = prior.names.index("CD3"), prior.names.index("CD4")
    assert even.sd[j4] == pytest.approx(4.0 * prior.sd[j4]) and even.sd[j3] == prior.sd[j3]


def test_curve_prior_recovers_a_polynomial_curve_and_narrows():
    v = load_vehicle("basic_finner")
    env = FlightEnvelope(1.5, 2.7)
    base = default_aero_prior(v.aero, env)
    mach = np.linspace(1.0, 3.0, 9)
    true = -500.0 + 40.0 * mach
    table = {"mach": mach.tolist(), "value": true.tolist(), "width": 5.0, "min_relative_width": 0.0}
    post = curve_prior(base, v.aero, v, "Cmq", table, env)
    i0, i1 = post.names.index("Cmq0"), post.names.index("Cmq1")
    assert post.mean[i0] == pytest.approx(-500.0, abs=5.0)
    assert post.mean[i1] == pytest.approx(40.0, abs=3.0)
    assert post.sd[i0] < 0.2 * base.sd[i0]
    # Weights of other coefficients are untouched.
    j = post.names.index("CD0")
    assert post.mean[j] == base.mean[j] and post.sd[j] == base.sd[j]


def test_curve_prior_is_never_narrower_than_the_curve_and_widens_on_misfit():
    v = load_vehicle("basic_finner")
    env = FlightEnvelope(1.5, 2.7)
    base = default_aero_prior(v.aero, env)
    mach = np.linspace(1.5, 2.7, 7)
    G = coefficient_design(v.aero, "Cmq", mach, 0.0 * mach)
    # A linear curve with 1 % widths: the 20 % floor sets the prior width.
    table = {"mach": mach.tolist(), "value": (-500.0 + 40.0 * mach).tolist(), "width": 4.0}
    post = curve_prior(base, v.aero, v, "Cmq", table, env)
    sd_c = np.sqrt(np.diag(G @ post.cov @ G.T))
    assert np.all(sd_c > 0.05 * 400.0)
    # A curve the Mach polynomial cannot follow within its widths is widened (Birge ratio).
    bent = {"mach": mach.tolist(), "value": (-500.0 + 400.0 * (mach - 2.1) ** 2).tolist(), "width": 5.0,
            "min_relative_width": 0.0}
    straight = dict(bent, value=(-500.0 + 0.0 * mach).tolist())
    sd_b = np.sqrt(np.diag(G @ curve_prior(base, v.aero, v, "Cmq", bent, env).cov @ G.T))
    sd_s = np.sqrt(np.diag(G @ curve_prior(base, v.aero, v, "Cmq", straight, env).cov @ G.T))
    assert np.all(sd_b > 2.0 * sd_s)


def test_coefficient_design_reproduces_evaluate():
    v = load_vehicle("space_probe")
    m, a = np.array([1.2, 2.5]), np.radians([3.0, 15.0])
    G = coefficient_design(v.aero, "Cmq", m, a)
    np.testing.assert_allclose(G @ v.aero.vector, v.aero.evaluate("Cmq", m, a))


def test_x0_prior_holds_the_truth(basic_finner_campaign):
    camp = basic_finner_campaign
    for t in camp.trials.values():
        p = x0_prior(t, camp.vehicle, camp.vehicle.aero)
        z = (t.truth_x0 - p.mean) / p.sd
        assert np.all(np.abs(z) < 3.0), (t.id, z)


def test_space_probe_envelope_and_pressure():
    v = load_vehicle("space_probe")
    (e,) = envelopes(v, FlightEnvelope(1.0, 3.0, math.radians(20.0)))
    assert e.coefficient == "Cmq"
    inside = envelope_pressure(e, v.aero.vector[None, :])
    assert inside["outside"] == 0.0
    far = v.aero.vector.copy()
    far[v.aero.parameter_names.index("Cmq0")] = 5.0
    assert envelope_pressure(e, far[None, :])["outside"] == 1.0


def test_a_scaled_or_moved_prior_changes_only_what_it_says_and_names_it():
    """``AeroPrior.scaled`` (calibrate --prior-scale) multiplies every sd, ``moved``
    (calibrate --wrong-prior-shift) moves the named means by their own sds; both keep the
    correlations and add the reason to the sources they change."""
    from bayesaero.problem.priors import AeroPrior

    cov = np.array([[4.0, 1.0], [1.0, 9.0]])
    p = AeroPrior(("CD0", "Cmq0"), np.array([0.3, -200.0]), cov, {"CD0": "file", "Cmq0": "envelope"})
    s = p.scaled(0.25, "sd x 0.25")
    np.testing.assert_allclose(s.sd, 0.25 * p.sd)
    np.testing.assert_array_equal(s.mean, p.mean)
    assert s.sources == {"CD0": "file; sd x 0.25", "Cmq0": "envelope; sd x 0.25"}
    m = p.moved(["Cmq0"], -2.0, "moved")
    np.testing.assert_allclose(m.mean, [0.3, -206.0])
    np.testing.assert_array_equal(m.cov, cov)
    assert m.sources == {"CD0": "file", "Cmq0": "envelope; moved"}
    np.testing.assert_array_equal(p.mean, [0.3, -200.0])  # the original is left as it was
