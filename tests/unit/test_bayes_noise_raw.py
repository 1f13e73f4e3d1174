"""The unknown noise of a raw-frame magnetometer, in the file's unit (volts).

A raw trial's magnetometer reads ``S D H + offset`` volts; its noise scale is estimated in
volts. A prior placed in field units (5 % of |H_E|, some 2.4e-6) held the sampled noise of
such a trial at 0.0009-0.0012 V where the simulated one was 0.002-0.003 V (benchmark
campaigns capsule80 and finner40, 2026-12-20), which weighted that trial's magnetometer
five to seven times too much and narrowed every interval.
"""

import dataclasses

import numpy as np
import pytest

from bayesaero.bayes import build_model
from bayesaero.bayes.laplace import laplace
from bayesaero.campaign.model import MagnetometerCalibration, Noise
from bayesaero.simulate import simulate

#: The Laplace mode of a noise scale from n residuals has a relative sd of about 1/sqrt(2n)
#: (n = 3 x 101 readings here: 4 %); 15 % leaves room for the mode's bias and the fit.
NOISE_REL = 0.15

GAIN = (2.0e4, 2.1e4, 1.9e4)


@pytest.fixture(scope="module")
def raw_campaign(basic_finner_plan):
    """Basic Finner case1 cut to 0.05 s, 2 kHz raw-volts magnetometer, no [noise] given; and
    the simulated noise, in the file's unit (the plan's 1e-7 field units times the gain)."""
    misalignment = np.array([[1.0, 0.01, 0.0], [-0.01, 1.0, 0.005], [0.0, -0.005, 1.0]])
    cal = MagnetometerCalibration("raw", np.array(GAIN), misalignment, np.array([0.1, -0.05, 0.02]))
    trials = tuple(dataclasses.replace(t, duration_s=0.05, magnetometer_rate_hz=2000.0, calibration=cal)
                   for t in basic_finner_plan.trials if t.id == "case1")
    camp = simulate(dataclasses.replace(basic_finner_plan, trials=trials), seed=3)
    simulated = camp.trials["case1"].noise
    camp = dataclasses.replace(camp, trials={k: dataclasses.replace(t, noise=Noise(None, None)) for k, t in camp.trials.items()})
    return camp, simulated


@pytest.fixture(scope="module")
def raw_model(raw_campaign):
    """The campaign model of ``raw_campaign`` (CD0 and Cma0 free), built once for both tests."""
    return build_model(raw_campaign[0], free=["CD0", "Cma0"])


def test_raw_trial_noise_prior_is_in_volts(raw_campaign, raw_model):
    camp, simulated = raw_campaign
    trial = camp.trials["case1"]
    cm = raw_model
    gain = trial.magnetometer_calibration.noise_gain
    assert gain == pytest.approx(max(GAIN))
    assert cm.sigma is None
    assert cm.nominal_sigma[0, 1:] == pytest.approx(0.05 * np.linalg.norm(trial.earth_field) * gain, rel=1e-12)
    # The simulated noise (volts) lies inside the prior's bulk, not hundreds of prior sds out.
    assert simulated.magnetometer == pytest.approx(1e-7 * gain)
    assert simulated.magnetometer < 2.0 * cm.nominal_sigma[0, 1]


@pytest.mark.slow
def test_raw_trial_noise_is_recovered(raw_campaign, raw_model):
    _, simulated = raw_campaign
    post = laplace(raw_model, draws=200, seed=0)["posterior"]
    assert float(post["sigma_magnetometer"].median()) == pytest.approx(simulated.magnetometer, rel=NOISE_REL)
    assert float(post["sigma_radar"].median()) == pytest.approx(simulated.radar_m_s, rel=0.5)
