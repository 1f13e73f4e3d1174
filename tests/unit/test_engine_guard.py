"""The accuracy guard and the domain checks of the fixed-step engine, and named results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayesaero.engine import RK4, solve
from bayesaero.errors import IntegrationError
from tests.conftest import plan_case


def test_coarse_step_is_refused_with_trial_time_and_reason(basic_finner_plan):
    tp = basic_finner_plan.trials[3]  # spinning at ~500 rad/s
    case = plan_case(basic_finner_plan, tp, duration_s=0.1, mag_hz=2000.0)
    with pytest.raises(IntegrationError) as exc:
        solve(case, basic_finner_plan.truth, solver=RK4(step_s=2e-3), accuracy="check", noise={tp.id: (0.3, 1e-7)})
    err = exc.value
    assert err.trial == tp.id and case.t0 <= err.time_s <= case.t_end
    assert "step-halving error estimate" in err.reason and "1% of the noise" in err.reason


def test_adapt_halves_the_step_until_accurate(basic_finner_plan):
    tp = basic_finner_plan.trials[3]
    case = plan_case(basic_finner_plan, tp, duration_s=0.1, mag_hz=2000.0)
    s = solve(case, basic_finner_plan.truth, solver=RK4(step_s=1e-3), accuracy="adapt", noise={tp.id: (0.3, 1e-7)})[tp.id]
    assert s.step_s < 1e-3
    assert s.error_estimate["magnetometer"] <= 0.01 * 1e-7
    assert s.error_estimate["radar_m_s"] <= 0.01 * 0.3


def test_default_step_meets_the_guard_on_builtin_cases(basic_finner_plan, space_probe_plan):
    for plan in (basic_finner_plan, space_probe_plan):
        for tp in plan.trials:
            case = plan_case(plan, tp, mag_hz=2000.0)
            s = solve(case, plan.truth, accuracy="check", noise={tp.id: (0.3, 1e-7)})[tp.id]
            assert s.error_estimate["magnetometer"] <= 1e-9


def test_tumbling_flight_stops_with_a_reason(basic_finner_plan):
    tp = basic_finner_plan.trials[0]
    case = plan_case(basic_finner_plan, tp, duration_s=0.2, mag_hz=2000.0)
    unstable = basic_finner_plan.truth.with_values({"Cma0": 40.0, "Cma1": 0.0, "Cma2": 0.0})  # statically unstable
    with pytest.raises(IntegrationError) as exc:
        solve(case, unstable)
    assert exc.value.trial == tp.id
    assert any(w in exc.value.reason for w in ("tumbles", "85 deg", "non-finite"))


def test_theta_singularity_is_reported(basic_finner_plan):
    tp = basic_finner_plan.trials[0]
    case = plan_case(basic_finner_plan, tp, duration_s=0.05, mag_hz=1000.0)
    x0 = tp.x0.copy()
    x0[7] = math.radians(86.0)
    with pytest.raises(IntegrationError, match="theta"):
        solve(case, basic_finner_plan.truth, x0=x0)


def test_named_results(basic_finner_plan):
    tp = basic_finner_plan.trials[1]
    case = plan_case(basic_finner_plan, tp, duration_s=0.05, radar_hz=200.0, mag_hz=1000.0)
    t = np.linspace(case.t0, case.t_end, 11)
    sol = solve(case, basic_finner_plan.truth, sensitivities=True, state_time={tp.id: t})
    ds = sol[tp.id].to_dataset()
    assert ds["d_magnetometer"].dims == ("magnetometer_time", "channel", "parameter")
    assert list(ds["channel"].values) == ["hx", "hy", "hz"]
    assert "Cmq0" in ds["parameter"].values and "V0" in ds["parameter"].values
    np.testing.assert_allclose(ds["d_velocity"].sel(parameter="V0").values[0], 1.0)  # dV/dV0 at t0
    np.testing.assert_allclose(ds["states"].sel(state="V").values[0], tp.x0[0])
    tree = sol.to_datatree()
    assert tp.id in tree.children


def test_calibrated_step_meets_the_guard_with_fewer_steps(basic_finner_plan):
    tp = basic_finner_plan.trials[1]
    case = plan_case(basic_finner_plan, tp, duration_s=0.15, mag_hz=2000.0)
    noise = {tp.id: (0.3, 1e-7)}
    default = solve(case, basic_finner_plan.truth, accuracy="check", noise=noise)[tp.id]
    cal = solve(case, basic_finner_plan.truth, accuracy="calibrate", noise=noise)[tp.id]
    assert cal.step_s > default.step_s
    assert cal.error_estimate["magnetometer"] <= 0.01 * 1e-7 and cal.error_estimate["radar_m_s"] <= 0.01 * 0.3
    # the prediction is the same within the guard
    assert np.max(np.abs(cal.magnetometer - default.magnetometer)) < 2e-9


def test_sensitivities_of_a_subset_of_weights_are_the_matching_columns(basic_finner_plan):
    """The engine's ``active`` rows (used by benchmarks/bench_step_cost.py to time the
    sensitivity columns) select columns; they change neither the states nor the other columns."""
    from bayesaero.engine import solver as engine_solver

    tp = basic_finner_plan.trials[0]
    case = plan_case(basic_finner_plan, tp, duration_s=0.03, mag_hz=2000.0)
    aero = basic_finner_plan.truth
    values, h = aero.vector, 2.5e-4
    limits = RK4().limits(tp.x0)
    full = engine_solver._run(case, aero, tp.x0, values, h, limits, sens=True)
    pick = np.array([3, 7, 11])
    part = engine_solver._run(case, aero, tp.x0, values, h, limits, sens=True, active=aero.parameter_index[pick])
    n_x = 9
    cols = np.r_[np.arange(n_x), n_x + pick]
    np.testing.assert_array_equal(part[2], full[2])  # radar velocity
    np.testing.assert_array_equal(part[4], full[4])  # magnetometer
    assert part[3].shape == (case.radar_time.size, n_x + pick.size)
    np.testing.assert_allclose(part[3], full[3][:, cols], rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(part[5], full[5][:, :, cols], rtol=1e-12, atol=1e-30)
