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


def test_mode_is_found_from_a_far_start(monkeypatch):
    """From a start 1000 sd away (a fit that did not converge) L-BFGS-B's relative-reduction
    test stops early, relative to the distance already gone: without the restarts the
    approximation's mean stays 2.8 sd off the mode at 0 (measured); restarted from where it
    stopped it is found. Tolerance: 0.15 sd, the largest of 20 means of 2000 draws
    (Monte Carlo sd 0.022 each)."""
    import sys

    laplace_module = sys.modules[laplace_pymc.__module__]  # the package re-exports a function of that name
    sd = np.logspace(-0.5, 0.0, 20)
    with pm.Model() as model:
        x = pm.Normal("x", 0.0, sd, shape=20, initval=np.full(20, 1e3))
        pm.Potential("quartic", -0.25e-4 * ((x / sd) ** 4).sum())
    tree = laplace_pymc(model, draws=2000, mode="FAST_COMPILE")
    assert tree.attrs["restarts"] >= 1
    assert np.max(np.abs(tree["posterior"]["x"].mean("draw").values / sd)) < 0.15
    monkeypatch.setattr(laplace_module, "MAX_RESTARTS", 0)
    far = laplace_pymc(model, draws=2000, mode="FAST_COMPILE")
    assert np.max(np.abs(far["posterior"]["x"].mean("draw").values / sd)) > 1.0


def _skewed_scale_model():
    """The scale of 10 N(0, s^2) observations under a HalfNormal(5) prior and its exact
    posterior mean and sd of s (grid quadrature)."""
    from scipy import stats

    y = np.random.default_rng(1).normal(0.0, 1.0, 10)
    with pm.Model() as model:
        s = pm.HalfNormal("s", 5.0)
        pm.Normal("y", 0.0, s, observed=y)
    grid = np.linspace(1e-3, 6.0, 200_001)
    lp = stats.halfnorm(scale=5.0).logpdf(grid) + stats.norm(0.0, grid[:, None]).logpdf(y).sum(axis=1)
    w = np.exp(lp - lp.max())
    w /= w.sum()
    mean = float((grid * w).sum())
    return model, mean, float(np.sqrt((w * (grid - mean) ** 2).sum()))


def test_importance_ratios_diagnose_and_resampling_corrects_a_skewed_posterior():
    """The scale of 10 N(0, s^2) observations under a HalfNormal(5) prior: the posterior of
    log s is skewed, so the Gaussian's mean of s is 0.721 against the exact 0.769 (grid
    quadrature). PSIS k-hat 0.41 (below 0.7: a usable proposal, measured) and the resampled
    draws' mean within 0.02 of the exact one (Monte Carlo sd about 0.005 at 4000 draws of
    ESS 3500). For an exact Gaussian posterior the log ratios vanish."""
    model, exact, _ = _skewed_scale_model()
    y = np.random.default_rng(1).normal(0.0, 1.0, 10)
    gauss = laplace_pymc(model, draws=4000, seed=2, mode="FAST_COMPILE", importance="diagnose")
    resampled = laplace_pymc(model, draws=4000, seed=2, mode="FAST_COMPILE", importance="resample")
    assert gauss.attrs["pareto_k"] < 0.7 and gauss.attrs["importance_ess"] > 2000
    assert abs(float(gauss["posterior"]["s"].mean()) - exact) > 0.04
    assert abs(float(resampled["posterior"]["s"].mean()) - exact) < 0.02

    with pm.Model() as conjugate:
        mu = pm.Normal("mu", 0.0, 10.0)
        pm.Normal("y", mu, 2.0, observed=y)
    exact_gauss = laplace_pymc(conjugate, draws=500, mode="FAST_COMPILE", importance="diagnose")
    assert abs(exact_gauss.attrs["mean_log_ratio"]) < 1e-6 and exact_gauss.attrs["importance_ess"] > 499


#: After 20 moves the tails of the skewed posterior are still filling: its sd was 1.9 % short
#: at 2000 draws and 4.9 % at 4000 (other draws; measured), 0.6 % after 50 moves.
MOVED_SD_REL = 0.10


def test_moves_carry_the_gaussian_draws_to_a_skewed_posterior():
    """The skewed posterior of the test above (exact mean of s 0.769 and sd 0.208; the
    Gaussian's 0.721 and 0.173 at 4000 draws). The moves leave the posterior invariant and start from the
    Gaussian, so the draws approach it step by step: after 5 steps the mean's error is under
    half the Gaussian's (measured 0.754), after 20 the mean is within 0.02 (measured 0.768,
    sd 0.204; Monte Carlo sd of the mean about 0.006 at 2000 draws) and the sd within
    :data:`MOVED_SD_REL`. The mean log ratio of the density to the Gaussian's rises as the
    draws move."""
    model, exact_mean, exact_sd = _skewed_scale_model()
    gauss = laplace_pymc(model, draws=2000, seed=2, mode="FAST_COMPILE")
    few = laplace_pymc(model, draws=2000, seed=2, mode="FAST_COMPILE", moves=5)
    more = laplace_pymc(model, draws=2000, seed=2, mode="FAST_COMPILE", moves=20)
    gauss_error = abs(float(gauss["posterior"]["s"].mean()) - exact_mean)
    assert gauss_error > 0.04
    assert abs(float(few["posterior"]["s"].mean()) - exact_mean) < 0.5 * gauss_error
    s = more["posterior"]["s"].values.ravel()
    assert abs(s.mean() - exact_mean) < 0.02
    assert s.std() == pytest.approx(exact_sd, rel=MOVED_SD_REL)
    assert s.std() > float(gauss["posterior"]["s"].std())
    for t in (few, more):
        assert t.attrs["mean_log_ratio_after"] > t.attrs["mean_log_ratio_before"]
        assert 0.2 < t.attrs["move_acceptance"] < 1.0 and t.attrs["outside_domain_after"] == 0
    assert more.attrs["moves"] == 20


def test_moves_keep_an_exact_gaussian_posterior_and_check_their_options():
    """For a Gaussian posterior the density ratio to the Laplace Gaussian is constant, so
    every proposal is accepted and the draws stay draws of the same posterior (mean and sd
    within the Monte Carlo tolerance of 4000 draws)."""
    y = np.random.default_rng(4).normal(1.0, 2.0, 25)
    with pm.Model() as model:
        mu = pm.Normal("mu", 0.0, 10.0)
        pm.Normal("y", mu, 2.0, observed=y)
    tree = laplace_pymc(model, draws=4000, seed=3, mode="FAST_COMPILE", moves=2)
    prec = 1 / 10.0**2 + y.size / 2.0**2
    mean = (y.sum() / 2.0**2) / prec
    draws = tree["posterior"]["mu"].values.ravel()
    assert tree.attrs["move_acceptance"] == 1.0
    assert abs(draws.mean() - mean) < MC_REL * prec**-0.5
    assert draws.std() == pytest.approx(prec**-0.5, rel=MC_REL)
    with pytest.raises(ValueError, match="moves"):
        laplace_pymc(model, draws=10, moves=-1)
    with pytest.raises(ValueError, match="persistence"):
        laplace_pymc(model, draws=10, moves=1, persistence=1.0)
