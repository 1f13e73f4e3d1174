"""``bayesaero predict --coefficients`` evaluates a table on its own ``mach_ref`` and spline start.

The flight cases carry no copy of the vehicle's coefficient description: a table whose
``mach_ref`` and ``spline_from_deg`` differ from the vehicle's must be evaluated on its
own values. Reference: scipy's DOP853 on the uncompiled numpy right-hand side of
:mod:`bayesaero.dynamics` with that table's ``mach_ref``/``alpha_bar``
(tests/reference/test_engine_vs_dop853.py); and the same prediction with the vehicle's
table must differ by far more than that tolerance, so that the test sees the change.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.integrate import solve_ivp

from bayesaero import dynamics
from bayesaero.aero import AeroDescription
from bayesaero.campaign import load_campaign, write_campaign
from bayesaero.cli import main
from bayesaero.engine import FlightCase
from bayesaero.simulate import simulate
from bayesaero.tomlfile import dump


def reference_velocity(case: FlightCase, aero: AeroDescription, x0: np.ndarray) -> np.ndarray:
    f = dynamics.numpy_rhs(aero.weight_matrix(), aero.mach_ref, aero.alpha_bar, case.constants.vector())
    sol = solve_ivp(f, (case.t0, case.t_end), np.r_[x0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-11,
                    dense_output=True)
    assert sol.success
    return sol.sol(case.radar_time)[0]


def test_predict_honours_the_tables_own_mach_ref_and_spline_start(tmp_path, space_probe_plan):
    tp = dataclasses.replace(space_probe_plan.trials[1], duration_s=0.1, magnetometer_rate_hz=2000.0)
    campaign = simulate(dataclasses.replace(space_probe_plan, trials=(tp,)), seed=0)
    write_campaign(campaign, tmp_path / "camp")
    vehicle = campaign.vehicle.aero
    # The vehicle's tables with CD and Cmq on another Mach offset and the Cmq spline from 1 deg.
    tables = dict(vehicle.tables)
    tables["CD"] = dataclasses.replace(tables["CD"], mach_ref=tables["CD"].mach_ref + 1.0)
    tables["Cmq"] = dataclasses.replace(tables["Cmq"], mach_ref=tables["Cmq"].mach_ref - 1.0, spline_from_deg=1.0)
    other = AeroDescription(tables)
    assert not np.array_equal(other.mach_ref, vehicle.mach_ref) and not np.array_equal(other.alpha_bar, vehicle.alpha_bar)

    v = {}
    for name, aero in (("other", other), ("vehicle", vehicle)):
        dump(tmp_path / f"{name}.toml", aero.to_toml())
        assert main(["predict", str(tmp_path / "camp"), "--coefficients", str(tmp_path / f"{name}.toml"),
                     "--out", str(tmp_path / name)]) == 0
        predicted = load_campaign(tmp_path / name).trials[tp.id]
        v[name] = predicted.radar.velocity_m_s[predicted.radar.time_s >= predicted.launch.free_flight_from_s]

    trial = campaign.trials[tp.id]
    case = FlightCase.from_trial(trial, campaign.vehicle)
    t0 = trial.launch.free_flight_from_s
    case = case.with_times(trial.radar.time_s[trial.radar.time_s >= t0], case.magnetometer_time)
    v_ref = reference_velocity(case, other, trial.truth_x0)
    assert v["other"].shape == v_ref.shape
    err = np.max(np.abs(v["other"] - v_ref) / v_ref)
    assert err <= 1e-5                                      # the table's own mach_ref and alpha_bar
    assert np.max(np.abs(v["vehicle"] - v_ref) / v_ref) > 100 * max(err, 1e-7)  # the vehicle's would differ
