"""Held weights are not certain (issue 12, item 2): the consider covariance of the fit, the
data-determined free set (bayesaero.problem.determined) and the listing of held weights."""

from __future__ import annotations

import numpy as np
import pytest

from bayesaero.fit import MultipleFit
from bayesaero.fit.uncertainty import cramer_rao, with_consider
from bayesaero.problem.determined import DETERMINED_SD_RATIO, _cramer_rao_sd

#: Monte Carlo tolerance on covariance entries from 40000 draws, in units of
#: sqrt(C_ii C_jj): the sd of a sample covariance is at most sqrt(2/n) = 0.7 % of it, so
#: 3 % is over four sds.
MC_TOL = 0.03


def test_consider_covariance_is_the_spread_of_a_fit_with_wrong_held_values():
    """Linear model y = Xe te + Xh th + e: the estimate of te with th held at its prior
    mean has error covariance C + S P S^T, S = C Xe^T Xh (exact for a linear model);
    checked against the spread of 40000 fits whose held values are off by prior draws."""
    rng = np.random.default_rng(4)
    n = 60
    Xe = rng.normal(size=(n, 2))
    Xh = 0.6 * Xe[:, :1] + rng.normal(size=(n, 2)) * 0.5  # held columns correlated with the fitted
    P = np.array([[0.5, 0.1], [0.1, 0.3]])
    te, th_mean = np.array([1.0, -2.0]), np.array([0.3, 0.7])
    unc = cramer_rao(Xe, ["a", "b"], te, np.array([10.0, 10.0]))
    wide, sd_noise = with_consider(unc, Xe, Xh, P, ["h1", "h2"])
    np.testing.assert_allclose(sd_noise, unc.sd)
    C = np.linalg.inv(Xe.T @ Xe)
    S = C @ Xe.T @ Xh
    np.testing.assert_allclose(wide.covariance, C + S @ P @ S.T, rtol=1e-10)
    assert "h1, h2" in wide.note and np.all(wide.sd > unc.sd)

    m = 40000
    th_true = rng.multivariate_normal(th_mean, P, size=m)
    noise = rng.normal(size=(m, n))
    y = te @ Xe.T + th_true @ Xh.T + noise
    est = np.linalg.solve(Xe.T @ Xe, Xe.T @ (y - th_mean @ Xh.T).T).T
    scale = np.sqrt(np.outer(np.diag(wide.covariance), np.diag(wide.covariance)))
    assert np.all(np.abs(np.cov((est - te).T) - wide.covariance) <= MC_TOL * scale)


def test_consider_leaves_not_determined_parameters_without_bound():
    J = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    unc = cramer_rao(J, ["a", "b"], np.zeros(2), np.ones(2))
    wide, _ = with_consider(unc, J, np.array([[1.0], [0.0], [0.5]]), np.array([[4.0]]), ["h"])
    assert np.isnan(wide.sd[1]) and wide.sd[0] > unc.sd[0]


def test_cramer_rao_sd_of_a_null_direction_is_infinite():
    J = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    sd = _cramer_rao_sd(J)
    assert np.isinf(sd[0]) and np.isinf(sd[1]) and sd[2] == pytest.approx(1.0 / 3.0)


@pytest.fixture(scope="module")
def determined_fit(short_finner_campaign_module):
    return MultipleFit(parameters="determined").fit(short_finner_campaign_module)


@pytest.fixture(scope="module")
def short_finner_campaign_module(basic_finner_plan):
    import dataclasses

    from bayesaero.simulate import simulate

    trials = tuple(dataclasses.replace(t, duration_s=0.1, magnetometer_rate_hz=2000.0)
                   for t in basic_finner_plan.trials[:2])
    return simulate(dataclasses.replace(basic_finner_plan, trials=trials), seed=3)


def test_determined_set_and_held_weights_are_stated(determined_fit, short_finner_campaign_module):
    fit = determined_fit
    vehicle = short_finner_campaign_module.vehicle
    det = fit.determined_
    assert set(det.free) | set(det.held) == set(vehicle.aero.parameter_names)
    assert all(det.ratio[n] <= DETERMINED_SD_RATIO for n in det.free)
    assert all(det.ratio[n] > DETERMINED_SD_RATIO for n in det.held)
    assert det.held, "a 0.1 s flight determines every sin^4 term? (then this test checks nothing)"
    # Every weight that is not estimated is listed, at its nominal value, with its prior sd.
    not_fitted = [n for n in vehicle.aero.parameter_names if n not in fit.parameters_ or n in fit.held_]
    assert set(fit.held_) == set(not_fitted)
    for n, e in fit.held_.items():
        if n in det.held:
            assert e["value"] == vehicle.aero.values[n]
            assert "nominal value" in e["source"] and str(vehicle.path or vehicle.name) in e["source"]
            assert "not determined by the data" in e["reason"]
        assert e["prior_sd"] > 0
    # The stated sds carry the held weights' prior: never below the noise-only sd.
    for n in fit.parameters_:
        e = fit.entry(n)
        if e["sd"] is not None:
            assert e["sd"] >= e["sd_noise"] * (1 - 1e-9)
    assert "consider covariance" in fit.uncertainty_.note


def test_default_fit_lists_its_held_weights_with_their_source(short_finner_campaign_module):
    fit = MultipleFit(parameters=["CD0", "Cma0", "Cmq0"]).fit(short_finner_campaign_module)
    assert fit.determined_ is None and fit.sd_noise_ == {}
    held = fit.held_
    assert "CD1" in held and held["CD1"]["reason"] == "not in --parameters"
    assert held["CD1"]["prior_sd"] is None  # no consider covariance asked for


def test_bad_parameters_word_is_refused(short_finner_campaign_module):
    from bayesaero.errors import InputError

    with pytest.raises(InputError, match="determined"):
        MultipleFit(parameters="everything").fit(short_finner_campaign_module)


def test_the_default_is_the_determined_set_unless_the_vehicle_states_one(determined_fit, short_finner_campaign_module):
    """Issue 12, item 1: by default the free set follows the campaign; a vehicle file's
    ``[fit] parameters`` list is a stated choice and is honoured."""
    import dataclasses

    campaign = short_finner_campaign_module
    fit = MultipleFit().fit(campaign)
    assert fit.determined_ is not None and fit.parameters_ == determined_fit.parameters_
    stated = ["CD0", "CD1", "Cma0", "Cmq0"]
    vehicle = dataclasses.replace(campaign.vehicle, extra={**campaign.vehicle.extra, "fit": {"parameters": stated}})
    fit = MultipleFit().fit(dataclasses.replace(campaign, vehicle=vehicle))
    assert fit.determined_ is None and fit.parameters_ == stated
    assert fit.held_["CLa0"]["reason"] == "not in the vehicle's [fit] parameters"


def test_estimates_made_at_the_optimum_use_the_noise_only_covariance(determined_fit):
    """The radar clock offsets are linearised at the optimum with (J^T J)^-1: the bounds
    widened by the held weights' prior would be another matrix (a -5 ms offset came out
    -38 ms with them)."""
    fit = determined_fit
    noise = fit.noise_uncertainty_
    for n, sd in fit.sd_noise_.items():
        if sd is not None:
            assert noise.entry(n)["sd"] == pytest.approx(sd, rel=1e-12)
    assert any(fit.entry(n)["sd"] > 1.01 * fit.sd_noise_[n] for n in fit.sd_noise_ if fit.sd_noise_[n])


def test_the_block_sparse_fit_considers_its_held_weights_as_the_dense_one(determined_fit, short_finner_campaign_module):
    """``sparse=True`` (CSR Jacobian, LSMR) with held weights: the consider covariance
    needs the dense rows (it raised on the CSR matrix)."""
    fit = MultipleFit(parameters="determined", sparse=True).fit(short_finner_campaign_module)
    assert fit.parameters_ == determined_fit.parameters_
    for n in fit.parameters_:
        if determined_fit.sd_[n] is not None:
            assert fit.sd_[n] == pytest.approx(determined_fit.sd_[n], rel=0.05), n
