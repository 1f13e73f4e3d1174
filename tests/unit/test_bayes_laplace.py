"""Laplace approximation (bayes/laplace.py) against a conjugate posterior known in closed form."""

import numpy as np
import pymc as pm
import pytest

from bayesaero.bayes.laplace import LaplaceError, laplace_pymc

#: Monte Carlo tolerance of 4000 draws: sd/sqrt(4000) ~ 1.6 % of the sd; 5 % leaves margin.
MC_REL = 0.05


def test_normal_normal_posterior_is_exact():
    """Normal mean with known noise and a normal prior: the posterior is Gaussian with
    precision 1/s0^2 + n/s^2, so the Laplace draws must have exactly that mean and sd
    (within Monte Carlo error), and a deterministic of the mean follows."""
    rng = np.random.default_rng(3)
    y = rng.normal(2.0, 0.5, 40)
    m0, s0, s = 0.0, 1.0, 0.5
    with pm.Model() as model:
        mu = pm.Normal("mu", m0, s0)
        pm.Deterministic("twice", 2 * mu)
        pm.Normal("y", mu, s, observed=y)
    tree = laplace_pymc(model, draws=4000, seed=1)
    prec = 1 / s0**2 + y.size / s**2
    mean = (m0 / s0**2 + y.sum() / s**2) / prec
    draws = tree["posterior"]["mu"].values.ravel()
    assert abs(draws.mean() - mean) < MC_REL * prec**-0.5
    assert draws.std() == pytest.approx(prec**-0.5, rel=MC_REL)
    np.testing.assert_allclose(tree["posterior"]["twice"].values, 2 * tree["posterior"]["mu"].values)
    assert tree.attrs["method"] == "laplace" and tree.attrs["n_gradient"] > 0


def test_positive_scale_goes_through_its_transform():
    """A HalfNormal scale is optimised on the log scale and reported back positive."""
    rng = np.random.default_rng(0)
    y = rng.normal(0.0, 2.0, 200)
    with pm.Model() as model:
        sigma = pm.HalfNormal("sigma", 5.0)
        pm.Normal("y", 0.0, sigma, observed=y)
    post = laplace_pymc(model, draws=2000, seed=0)["posterior"]["sigma"].values
    assert post.min() > 0
    assert post.mean() == pytest.approx(np.sqrt(np.mean(y**2)), rel=0.05)


def test_flat_direction_is_refused():
    """A parameter the density does not depend on has no curvature: refused, not reported."""
    with pm.Model() as model:
        a = pm.Flat("a")
        b = pm.Normal("b", 0.0, 1.0)
        pm.Normal("y", b, 1.0, observed=[0.1, -0.2])
        pm.Potential("a_flat", -1e-40 * a**2)  # in the graph, yet the density hardly depends on a
    with pytest.raises(LaplaceError, match="not negative definite"):
        laplace_pymc(model, draws=10)
