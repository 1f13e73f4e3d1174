"""Weighted residuals, the assembled Jacobian, rejected proposals, penalties and input checks.

Trials: ``short_finner_campaign`` (conftest: two Basic Finner trials, 0.08 s, 2 kHz
magnetometer with a dropout).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayesaero.errors import InputError, IntegrationError
from bayesaero.fit.residuals import EnvelopePenalty, Failure, OutputError, check_bounds, minimize
from bayesaero.problem import LaunchDirection, trial_data
from bayesaero.vehicle import Envelope


@pytest.fixture(scope="module")
def campaign(short_finner_campaign):
    return short_finner_campaign


def problem(campaign, free=("CD0", "Cma0", "Cmq0"), **kw):
    data = [trial_data(t, campaign.vehicle) for t in campaign.trials.values()]
    x0 = {t: tr.truth_x0 for t, tr in campaign.trials.items()}
    launch = {t: LaunchDirection.of_trial(tr, 1.0) for t, tr in campaign.trials.items()}
    return OutputError(data, campaign.truth, free if isinstance(free, dict) else list(free), x0, launch=launch, **kw)


def test_residuals_are_noise_in_sigma_units_at_the_truth(campaign):
    p = problem(campaign)
    ev = p.evaluate(p.pack())
    r = ev.residual[: p.n_data_rows]
    assert r.size == p.n_data_rows
    assert np.mean(r * r) == pytest.approx(1.0, abs=0.1)
    # The telemetry dropout (all channels nan) leaves its rows out.
    trial = campaign.trials["case1"]
    after = int((trial.magnetometer.time_s >= trial.launch.free_flight_from_s).sum())
    rv, rm = p.split(ev.residual)["case1"]
    assert rm.shape[0] == p.data[0].n_magnetometer == after - 4 and rv.size == p.data[0].n_radar


def test_analytic_jacobian_matches_finite_differences(campaign):
    p = problem(campaign)
    th = p.pack()
    ev = p.evaluate(th)
    scale = np.abs(th) * 1e-6 + 1e-7
    for j in range(th.size):
        dp = th.copy()
        dm = th.copy()
        dp[j] += scale[j]
        dm[j] -= scale[j]
        fd = (p.evaluate(dp, sensitivities=False).residual - p.evaluate(dm, sensitivities=False).residual) / (2 * scale[j])
        col = ev.jacobian[:, j]
        assert np.linalg.norm(fd - col) <= 1e-4 * np.linalg.norm(col) + 1e-6, p.parameter_names[j]


def test_block_sparse_jacobian_equals_dense(campaign):
    dense, sparse = problem(campaign), problem(campaign, sparse=True)
    Jd = dense.evaluate(dense.pack()).jacobian
    Js = sparse.evaluate(sparse.pack()).jacobian
    np.testing.assert_allclose(Js.toarray(), Jd, rtol=0, atol=1e-12 * np.abs(Jd).max())
    # Each trial's rows touch the shared columns and its own x0 block only.
    n_a, n_r = 3, dense.data[0].n_rows
    assert not Jd[:n_r, n_a + 9:].any() and Jd[:n_r, n_a:n_a + 9].any()


def test_linear_combinations_of_weights(campaign):
    """A parameter may be a combination of weights (the single fit's value and slope at a Mach number)."""
    combo = {"Cma": {"Cma0": 1.0}, "dCma/dM": {"Cma1": 1.0, "Cma0": -1.7}}
    p = problem(campaign, free=combo)
    th = p.pack()
    assert np.all(th[:2] == 0.0)
    th[1] = 2.0
    values, _ = p.unpack(th)
    names = campaign.truth.parameter_names
    base = campaign.truth.values
    assert values[names.index("Cma1")] == pytest.approx(base["Cma1"] + 2.0)
    assert values[names.index("Cma0")] == pytest.approx(base["Cma0"] - 3.4)
    raw = problem(campaign, free=("Cma0", "Cma1"))
    J = raw.evaluate(raw.pack()).jacobian[:, :2]
    Jc = p.evaluate(p.pack()).jacobian[:, :2]
    np.testing.assert_allclose(Jc[:, 1], J[:, 1] - 1.7 * J[:, 0], rtol=1e-10, atol=1e-12 * np.abs(J).max())


def test_a_tumbling_proposal_gets_a_large_finite_residual(campaign):
    p = problem(campaign)
    th = p.pack()
    good = p.evaluate(th)
    bad = th.copy()
    bad[1] = 300.0                                   # Cma0 >> 0: statically unstable, tumbles
    ev = p.evaluate(bad)
    assert ev.failure is not None and "tumbles" in ev.failure.reason
    assert np.all(np.isfinite(ev.residual)) and ev.residual @ ev.residual > 10 * (good.residual @ good.residual)
    assert p.failures and p.failures[-1].trial in campaign.trials
    with pytest.raises(IntegrationError):
        p.evaluate(bad, raise_on_failure=True)
    # The start itself must integrate: minimize says so instead of optimising from garbage.
    n = th.size
    with pytest.raises(IntegrationError):
        minimize(p, bad, np.full(n, -np.inf), np.full(n, np.inf), "jac")


def test_minimize_survives_rejected_proposals(campaign):
    """Proposals that do not integrate are rejected and the fit goes on (issue 6, item 3)."""

    class Flaky(OutputError):
        calls = 0

        def evaluate(self, theta, **kw):
            Flaky.calls += 1
            if Flaky.calls in (2, 3):                # the first two proposals "tumble"
                failure = Failure("case1", 0.05, "injected")
                self.failures.append(failure)
                return self._failed(failure, kw.get("sensitivities", True))
            return super().evaluate(theta, **kw)

    p0 = problem(campaign)
    p = Flaky(p0.data, campaign.truth, ["CD0", "Cma0", "Cmq0"], {t: tr.truth_x0 for t, tr in campaign.trials.items()},
              launch=p0.launch)
    th = p.pack()
    th[1] *= 1.05
    n = th.size
    m = minimize(p, th, np.full(n, -np.inf), np.full(n, np.inf), "jac", max_nfev=60)
    assert m.failures == 2 and m.converged
    assert m.theta[1] == pytest.approx(campaign.truth.values["Cma0"], rel=0.01)


def test_envelope_penalty_is_zero_inside_and_steep_outside(space_probe_plan):
    aero = space_probe_plan.vehicle.aero
    pen = EnvelopePenalty.on_grid(space_probe_plan.vehicle.envelopes["Cmq"], (1.0, 3.0), math.radians(20))
    r, J = pen.residual_and_jacobian(aero, aero.vector)
    assert not r.any() and not J.any()
    values = aero.vector.copy()
    values[aero.parameter_names.index("Cmq0")] += 3.0
    r, J = pen.residual_and_jacobian(aero, values)
    assert r.max() > 100 and J[:, aero.parameter_names.index("Cmq0")].max() == pytest.approx(1 / pen.tolerance)
    rep = pen.report(aero, values)
    assert rep["active"] and rep["max_violation"] > 0


def test_envelope_penalty_follows_per_mach_bounds(space_probe_plan):
    """Bounds given over Mach are interpolated on the grid; the wall sits where the bound is."""
    aero = space_probe_plan.vehicle.aero
    env = Envelope("Cmq", (-2.0, -1.0), (0.8, 2.0), (1.0, 3.0))
    pen = EnvelopePenalty.on_grid(env, (1.0, 3.0), math.radians(20))
    lo, hi = env.bounds(pen.mach)
    np.testing.assert_allclose(pen.lower, lo)
    np.testing.assert_allclose(pen.upper, 0.8 + 0.6 * (pen.mach - 1.0))
    assert pen.tolerance == pytest.approx(1e-3 * 2.8)                     # of the narrowest width (Mach 1)
    c = pen.values(aero, aero.vector)
    r, _ = pen.residual_and_jacobian(aero, aero.vector)
    outside = (c > pen.upper) | (c < pen.lower)
    # The nominal Cmq (0.93 at Mach 1) leaves the envelope near Mach 1 only.
    assert outside.any() and pen.mach[outside].max() < 1.5
    np.testing.assert_array_equal(r > 0, outside)
    rep = pen.report(aero, aero.vector)
    assert rep["lower"] == [-2.0, -1.0] and rep["mach"] == [1.0, 3.0] and rep["active"]


def test_bounds_that_exclude_the_start_are_refused():
    with pytest.raises(InputError, match="exclude the start value") as err:
        check_bounds(["Cmq0"], np.array([-400.0]), np.array([-300.0]), np.array([0.0]))
    assert err.value.problems[0].key == "Cmq0"
    with pytest.raises(InputError, match="below the upper"):
        check_bounds(["V0"], np.array([1.0]), np.array([2.0]), np.array([2.0]))
