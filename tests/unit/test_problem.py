"""The shared estimation problem: trial data, launch direction, parameter layout, estimates.json.

Trials: ``short_finner_campaign`` (conftest: two Basic Finner trials, 0.08 s, 2 kHz
magnetometer with a dropout).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytensor
import pytensor.tensor as pt
import pytest

from bayesaero.campaign import MagnetometerSeries, Noise, RadarSeries
from bayesaero.engine import FlightCase, free_flight_samples
from bayesaero.errors import InputError
from bayesaero.problem import (LAUNCH_DIRECTION_SD, LAUNCH_DIRECTION_SD_DEG, LaunchDirection, ParameterLayout, TrialData,
                               flight_path_angles, launch_direction_logp, read_init, trial_data, write_estimates)

@pytest.fixture(scope="module")
def campaign(short_finner_campaign):
    return short_finner_campaign


# --------------------------------------------------------------------------- trial data


def test_one_selection_for_the_case_and_the_data(campaign):
    """Radar gaps are dropped, magnetometer rows kept while any channel is present."""
    trial = campaign.trials["case1"]
    rv = trial.radar.velocity_m_s.copy()
    rv[trial.radar.time_s.size // 2] = np.nan
    mv = trial.magnetometer.values.copy()
    row = int(np.searchsorted(trial.magnetometer.time_s, 0.03))
    mv[row, 1] = np.nan                                                     # one channel of one row
    trial = dataclasses.replace(trial, radar=RadarSeries(trial.radar.time_s, rv),
                                magnetometer=MagnetometerSeries(trial.magnetometer.time_s, mv))
    r, m = free_flight_samples(trial)
    t0 = trial.launch.free_flight_from_s
    assert r.sum() == int(((trial.radar.time_s >= t0) & np.isfinite(rv)).sum())
    d = trial_data(trial, campaign.vehicle)
    np.testing.assert_array_equal(d.case.radar_time, trial.radar.time_s[r])
    np.testing.assert_array_equal(d.case.magnetometer_time, trial.magnetometer.time_s[m])
    np.testing.assert_array_equal(d.case.radar_time, FlightCase.from_trial(trial, campaign.vehicle).radar_time)
    assert np.isfinite(d.radar).all() and d.radar.size == d.n_radar
    assert d.magnetometer_mask.sum() == d.n_rows - d.n_radar
    assert np.isnan(d.magnetometer).any(axis=1).sum() == 1                 # the partial row stays, masked


def test_trial_without_magnetometer_after_free_flight_is_refused(campaign):
    trial = campaign.trials["case1"]
    m = trial.magnetometer
    early = MagnetometerSeries(m.time_s, np.where((m.time_s >= trial.launch.free_flight_from_s)[:, None], np.nan, m.values))
    with pytest.raises(InputError, match="magnetometer samples after free flight") as err:
        trial_data(dataclasses.replace(trial, magnetometer=early), campaign.vehicle)
    assert err.value.problems[0].key == "magnetometer"


def test_unknown_noise_is_estimated(campaign):
    trial = dataclasses.replace(campaign.trials["case5"], noise=Noise(None, None))
    d = trial_data(trial, campaign.vehicle)
    assert d.radar_noise_estimated and d.magnetometer_noise_estimated
    # From 41 radar samples (0.08 s) the high-pass estimate is rough; the fit refines it.
    assert d.sigma_radar == pytest.approx(0.3, rel=0.5)
    assert d.sigma_magnetometer == pytest.approx(1e-7, rel=0.5)


def test_calibrated_step_meets_the_guard(campaign):
    trial = campaign.trials["case5"]
    d = TrialData.of_trial(trial, campaign.vehicle, sigma_radar=trial.noise.radar_m_s,
                           sigma_magnetometer=trial.noise.magnetometer)
    assert d.step_s is None and not d.radar_noise_estimated
    fixed = d.with_calibrated_step(campaign.truth, trial.truth_x0, campaign.truth.vector)
    assert 0 < fixed.step_s <= 1e-3 and fixed.radar is d.radar
    assert d.with_calibrated_step(campaign.truth, trial.truth_x0, campaign.truth.vector, step_s=1e-4).step_s == 1e-4


# --------------------------------------------------------------------------- launch direction


def test_launch_direction_of_a_planned_state(campaign):
    trial = campaign.trials["case5"]
    g, c = flight_path_angles(trial.truth_x0)
    assert g == pytest.approx(math.radians(trial.launch.elevation_deg), abs=0.01)
    assert c == pytest.approx(math.radians(trial.launch.azimuth_deg), abs=0.01)


def test_fit_rows_and_posterior_term_are_one_term(campaign):
    """-0.5 |r|^2 of the fit's rows is the posterior's log density up to its constant, in
    numpy and in pytensor, with one sd; the azimuth difference wraps at +-180 deg."""
    x0 = campaign.trials["case5"].truth_x0
    gamma, chi = flight_path_angles(x0)
    # The gun 0.2 and 0.3 deg off the flight path, its azimuth stated one turn further.
    ld = LaunchDirection(gamma + math.radians(0.2), chi + 2 * math.pi - math.radians(0.3))
    assert ld.sd == LAUNCH_DIRECTION_SD == pytest.approx(math.radians(LAUNCH_DIRECTION_SD_DEG))
    r = ld.residual(x0)
    np.testing.assert_allclose(r, [-0.2 / LAUNCH_DIRECTION_SD_DEG, 0.3 / LAUNCH_DIRECTION_SD_DEG], rtol=1e-9)
    const = -2.0 * math.log(ld.sd) - math.log(2 * math.pi)
    lp = launch_direction_logp(list(x0), ld.elevation, ld.azimuth)
    assert lp == pytest.approx(-0.5 * float(r @ r) + const, rel=1e-12)
    cols = pt.dvector("x0")
    f = pytensor.function([cols], launch_direction_logp([cols[j] for j in range(9)], ld.elevation, ld.azimuth, pt))
    assert float(f(x0)) == pytest.approx(lp, rel=1e-12)


def test_precision_is_the_gauss_newton_of_the_rows(campaign):
    x0 = campaign.trials["case1"].truth_x0
    ld = LaunchDirection.of_trial(campaign.trials["case1"])
    _, J = ld.residual_and_jacobian(x0)
    P = ld.precision(x0)
    np.testing.assert_allclose(P, J.T @ J)
    assert np.all(P[[0, 3, 4, 5]] == 0) and np.linalg.matrix_rank(P) == 2  # V0, p0, q0, r0 do not move it


# --------------------------------------------------------------------------- layout


def test_layout_packs_and_unpacks(campaign):
    aero = campaign.truth
    x0 = {t: tr.truth_x0 for t, tr in campaign.trials.items()}
    lay = ParameterLayout(aero, {"Cma": {"Cma0": 1.0}, "dCma/dM": {"Cma1": 1.0, "Cma0": -0.5}}, list(x0), x0,
                          {"case1": ("V0", "theta0"), "case5": ("psi0",)})
    assert lay.names == ["Cma", "dCma/dM", "case1.V0", "case1.theta0", "case5.psi0"]
    th = lay.pack()
    np.testing.assert_array_equal(th, [0.0, 0.0, x0["case1"][0], x0["case1"][7], x0["case5"][8]])
    values, back = lay.unpack(th + np.array([0.1, 0.2, 1.0, 0.0, 0.0]))
    names = aero.parameter_names
    assert values[names.index("Cma0")] == pytest.approx(aero.values["Cma0"] + 0.1 - 0.5 * 0.2)
    assert values[names.index("Cma1")] == pytest.approx(aero.values["Cma1"] + 0.2)
    assert back["case1"][0] == x0["case1"][0] + 1.0 and np.array_equal(back["case5"], x0["case5"])


# --------------------------------------------------------------------------- estimates.json


def test_init_reads_what_the_writer_writes(tmp_path):
    doc = {"strategy": "multiple", "parameters": {"CD0": {"estimate": np.float64(0.55), "sd": float("nan")}},
           "trials": {"case1": {"V0": {"estimate": 880.0, "sd": 0.1}}}}
    path = write_estimates(tmp_path / "estimates.json", doc)
    assert json.loads(path.read_text())["schema"] == "bayesaero-estimates/1"
    got = read_init(tmp_path)                                               # a folder holding one
    assert got["parameters"]["CD0"] == {"estimate": 0.55, "sd": None}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"parameters": {"CD0": {"estimate": True}}, "trials": []}))
    with pytest.raises(InputError) as err:
        read_init(bad)
    keys = {p.key for p in err.value.problems}
    assert keys == {"parameters.CD0.estimate", "trials"}
    assert all(p.rule.startswith("--init:") for p in err.value.problems)
