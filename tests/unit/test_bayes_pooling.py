"""The hierarchy's pooling scale, integrated out of the sampled density and drawn afterwards.

Reference values are analytic: ``c | tau ~ N(0, tau^2 I_k)`` with ``tau^2 ~
InverseGamma(nu/2, nu s^2/2)``; the marginal of c and the conditional of tau follow by
conjugacy (Gelman et al., Bayesian Data Analysis, 3rd ed., sections 3.3 and 14.8). The
marginal is checked against a numerical integral over tau, the conditional against its
closed-form moments and a quadrature of the joint density.
"""

import math

import numpy as np
import pytensor.tensor as pt
import pytest
from scipy import integrate, stats

from bayesaero.bayes.model import POOLING_NU, pooling_logp, pooling_scale_draws

#: Quadrature of smooth one-dimensional integrands: far below any use of the density.
QUAD_RTOL = 1e-7
#: Monte Carlo tolerance, 200 000 draws: the sd of a mean of tau^2-like draws is ~0.5 %.
MC_RTOL = 0.03


def _joint(tau, c, s):
    """N(c; 0, tau^2 I) x p(tau) with tau^2 ~ InverseGamma(nu/2, nu s^2/2), density in tau."""
    c = np.atleast_1d(c)
    a, b = POOLING_NU / 2.0, POOLING_NU * s**2 / 2.0
    p_tau = stats.invgamma.pdf(tau**2, a, scale=b) * 2.0 * tau
    return np.prod(stats.norm.pdf(c, 0.0, tau)) * p_tau


@pytest.mark.parametrize("c", [[0.0], [3.0], [-40.0], [1.0, -2.5], [0.5, 7.0, -3.0]])
def test_marginal_equals_the_integral_over_tau(c):
    s = 23.7
    ref, _ = integrate.quad(_joint, 0.0, np.inf, args=(c, s), epsabs=0.0, epsrel=1e-10, limit=400)
    got = pooling_logp(np.array(c), s, len(c))
    assert got == pytest.approx(math.log(ref), rel=QUAD_RTOL, abs=1e-9)


def test_pytensor_and_numpy_agree():
    c = np.array([[1.0, -2.0], [30.0, 4.0]])
    x = pt.dmatrix("c")
    f = pooling_logp(x, 5.0, 2, pt).eval({x: c})
    np.testing.assert_allclose(f, pooling_logp(c, 5.0, 2), rtol=1e-12)


def test_one_coordinate_marginal_is_student_t():
    c = np.linspace(-100.0, 100.0, 11)
    np.testing.assert_allclose(pooling_logp(c[:, None], 12.0, 1), stats.t.logpdf(c, POOLING_NU, scale=12.0),
                               rtol=1e-12)


def test_scale_draws_follow_the_conditional():
    rng = np.random.default_rng(3)
    s, c = 10.0, np.array([4.0, -13.0])
    tau = pooling_scale_draws(np.tile(c, (200_000, 1)), s, rng)
    a = 0.5 * (POOLING_NU + c.size)
    b = 0.5 * (POOLING_NU * s**2 + c @ c)
    # tau^2 | c ~ InverseGamma(a, b): mean b / (a - 1).
    assert np.mean(tau**2) == pytest.approx(b / (a - 1.0), rel=MC_RTOL)
    # The median against a quadrature of the joint density in tau.
    norm, _ = integrate.quad(_joint, 0.0, np.inf, args=(c, s), epsrel=1e-10, limit=400)
    below, _ = integrate.quad(_joint, 0.0, float(np.median(tau)), args=(c, s), epsrel=1e-10, limit=400)
    assert below / norm == pytest.approx(0.5, abs=0.005)


def test_prior_draws_without_deviations():
    rng = np.random.default_rng(4)
    tau = pooling_scale_draws(np.zeros((100_000, 0)), 2.0, rng)
    # tau^2 ~ InverseGamma(nu/2, nu s^2/2): median from the inverse-gamma quantile.
    med = math.sqrt(stats.invgamma.ppf(0.5, POOLING_NU / 2.0, scale=POOLING_NU * 4.0 / 2.0))
    assert np.median(tau) == pytest.approx(med, rel=MC_RTOL)
    assert tau.min() > 0.0
