"""First guesses from the raw signals (bayesaero.fit.first_guess).

Synthetic signals with known answers (exact drag law, exact damped modes in arc length,
linear-theory roots from bayesaero.stability), then the built-in Basic Finner and
space-probe trials (0.15 s flights, magnetometer 2 kHz for speed) against their truth.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bayesaero.fit.first_guess import (drag_from_radar, first_guess, moments_from_yaw, unwrap_with_gaps,
                                       yaw_from_axial)
from bayesaero.problem import difference_noise
from bayesaero.simulate import simulate
from bayesaero.stability import epicyclic_modes


def short(plan, **changes):
    return dataclasses.replace(plan, trials=tuple(
        dataclasses.replace(t, duration_s=0.15, magnetometer_rate_hz=2000.0, **changes) for t in plan.trials))


def test_drag_law_recovers_V0_and_CD():
    # dV/dt = -k V^2 exactly: V = V0 / (1 + k V0 tau).
    mass, S, rho = 0.35, math.pi * 0.028**2 / 4, 1.225
    CD = 0.7
    k = rho * S * CD / (2 * mass)
    t = 0.03 + np.arange(150) / 500.0
    v = 880.0 / (1 + k * 880.0 * (t - 0.03))
    v[10] = np.nan                                  # a missing sample is skipped
    est = drag_from_radar(t, v, 0.03, mass, S, rho, 340.3)
    assert est.V0 == pytest.approx(880.0, rel=1e-9)
    assert est.CD == pytest.approx(CD, rel=1e-7)
    assert est.arc_length(t[-1]) == pytest.approx(np.trapezoid(est.speed(np.linspace(0.03, t[-1], 20001)),
                                                               np.linspace(0.03, t[-1], 20001)), rel=1e-7)


def test_unwrap_bridges_a_gap():
    t = np.arange(0.0, 0.1, 1e-4)
    phase = 600.0 * t + 0.3
    keep = (t < 0.04) | (t > 0.0445)                # a 4.5 ms gap: 2.7 rad unseen
    out = unwrap_with_gaps(t[keep], np.angle(np.exp(1j * phase[keep])))
    np.testing.assert_allclose(out, phase[keep], atol=1e-9)


@pytest.mark.parametrize("order", [3, 4])
def test_difference_noise_of_white_noise_on_a_smooth_signal(order):
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 5000)
    y = np.sin(2 * np.pi * 3 * t) + rng.normal(0, 0.01, t.size)
    assert difference_noise(y, order) == pytest.approx(0.01, rel=0.05)


@pytest.mark.parametrize("p, rel_omega, rel_cmq", [
    (1500.0, 1e-4, 1e-3),   # the modes beat more than once over the record: both fitted
    (510.0, 1e-2, 0.1),     # less than one beat: one blended mode, the split from the spin
])
def test_yaw_modes_in_arc_length_give_the_linear_theory_moments(p, rel_omega, rel_cmq):
    """Roots from stability.epicyclic_modes -> synthetic hx -> fitted modes -> Cma, Cmq back."""
    rho, d, mass, Ix, Iy = 1.225, 0.028, 0.3452, 4.167e-5, 1.7565e-3
    S = math.pi * d * d / 4
    V, CD, CLa, Cma, Cmq = 612.5, 0.77, 13.5, -26.0, -410.0
    modes = epicyclic_modes(V, p, rho, d, mass, Ix, Iy, CD, CLa, Cma, Cmq)
    sf, ss = complex(modes.root_fast) / V, complex(modes.root_slow) / V      # per metre
    s = np.linspace(0.0, 170.0, 3000)
    hx = 2e-5 + 1e-8 * s + 3e-6 * np.exp(sf.real * s) * np.cos(sf.imag * s + 0.4) \
        + 2e-6 * np.exp(ss.real * s) * np.cos(ss.imag * s - 1.0)
    spin_per_m = Ix * p / (Iy * V)
    yaw = yaw_from_axial(s, hx, spin_per_m, 1e-7)
    assert yaw.omega_fast == pytest.approx(abs(sf.imag), rel=rel_omega)
    assert yaw.omega_slow == pytest.approx(abs(ss.imag), rel=rel_omega)
    cma, cmq = moments_from_yaw(yaw, density_kg_m3=rho, area_m2=S, d=d, mass_kg=mass, Iy=Iy, CD=CD, CLa=CLa,
                                spin_per_m=spin_per_m)
    assert cma == pytest.approx(Cma, rel=2 * rel_omega)
    assert cmq == pytest.approx(Cmq, rel=rel_cmq)


@pytest.fixture(scope="module")
def campaigns(basic_finner_plan, space_probe_plan):
    return {"bf": simulate(short(basic_finner_plan), seed=3), "sp": simulate(short(space_probe_plan), seed=3)}


@pytest.mark.parametrize("which", ["bf", "sp"])
def test_first_guess_of_the_builtin_trials(campaigns, which):
    c = campaigns[which]
    for tid, trial in c.trials.items():
        fg = first_guess(trial, c.vehicle, trial.noise.magnetometer)
        x = trial.truth_x0
        assert fg.x0[0] == pytest.approx(x[0], abs=3.0)                   # V0 from the radar
        assert fg.x0[3] == pytest.approx(x[3], rel=0.05, abs=3.0)         # spin from the radial phase
        assert abs(math.remainder(fg.x0[6] - x[6], 2 * math.pi)) < 0.1     # roll angle
        truth = {k: float(c.truth.evaluate(k, fg.mach_mean, 0.0)) for k in c.truth.tables}
        assert fg.coefficients["CD"] == pytest.approx(truth["CD"], rel=0.03)
        if fg.sources["Cma"].startswith("axial"):
            # Rough (a few yaw cycles, weak yaw): the single fit's first stage starts here.
            assert fg.coefficients["Cma"] == pytest.approx(truth["Cma"], rel=0.35), tid
        for c_ in ("Clp", "Cld"):
            if fg.sources.get(c_, "").startswith("radial"):
                assert fg.coefficients[c_] == pytest.approx(truth[c_], rel=0.15), (tid, c_)
        assert set(fg.as_dict()) == {"x0", "coefficients", "mach_mean", "sources", "notes", "slope_corrections"}


def test_spin_of_a_roll_damping_whose_mach_slope_is_not_nominal():
    """Calibration replicate 4 (prior scale 0.4, seed 0) of the Basic Finner: Clp1 10.4
    against the vehicle's 7.2, Cld 15.5 - 2.2 M. The spin doubles in the first 0.05 s and
    then falls; the nominal Mach shape of Clp cannot follow that, and the roll fit ended at
    p0 = 1553 rad/s for 868 (1.5 rad rms phase misfit). With Clp's Mach slope fitted as
    well, the spin is found again (tolerance as for the built-in trials: 5 %)."""
    from bayesaero.simulate import builtin_plan_path, load_plan

    plan = load_plan(builtin_plan_path("basic-finner"))
    truth = plan.truth.with_values({"Clp0": -36.84, "Clp1": 10.43, "Cld0": 15.52, "Cld1": -2.18})
    tp = next(t for t in plan.trials if t.id == "case2")
    x0 = tp.x0.copy()
    x0[3] = 868.4
    tp = dataclasses.replace(tp, x0=x0, duration_s=0.3, magnetometer_rate_hz=2000.0)
    c = simulate(dataclasses.replace(plan, truth=truth, trials=(tp,)), seed=3)
    trial = c.trials["case2"]
    fg = first_guess(trial, c.vehicle, trial.noise.magnetometer)
    assert fg.x0[3] == pytest.approx(868.4, rel=0.05)
    assert fg.sources["Clp"].startswith("radial")
    assert fg.coefficients["Clp"] == pytest.approx(float(truth.evaluate("Clp", fg.mach_mean, 0.0)), rel=0.15)


#: Largest error of the first guess's p0 that the single fit recovers from: the phase drift
#: dp * T over a 0.3 s flight must stay well below pi, or the magnetometer's periodic misfit
#: has a local minimum there (replicate 15: p0 23 rad/s low, reduced chi-square 4e4).
P0_REL = 0.01


def test_spin_of_a_fin_cant_moment_whose_mach_slope_is_not_nominal(replicate_15_case2):
    """Calibration replicate 15 (prior scale 0.4, seed 0), trial case2: Cld = 16.6 - 4.8 M
    and Clp = -29.2 + 11.8 M, where the vehicle's slopes are far smaller. With Clp's slope
    alone fitted the roll fit found p0 = 962 rad/s for 985 (0.063 rad rms), and the single
    fit stayed at reduced chi-square 4e4; with Cld's slope as well, p0 is within P0_REL."""
    c, trial = replicate_15_case2
    fg = first_guess(trial, c.vehicle, trial.noise.magnetometer)
    assert fg.x0[3] == pytest.approx(985.17, rel=P0_REL)
    assert fg.roll.Cld_slope != 0.0 and "Cld" in fg.slope_corrections


def test_roll_fit_does_not_trade_the_spin_for_its_fin_cant_equilibrium(replicate_trial):
    """Calibration replicate 24 (prior scale 0.4, seed 0), trial case3. Unbounded, the roll
    fit matched the phase with a spin that relaxes within samples to its fin-cant
    equilibrium (Clp -8e5, Cld 3e5), where p0 is free: it found 7601 rad/s for 897 and the
    single fit's start tumbled. Bounded (ROLL_P0_RANGE, ROLL_COEFFICIENT_RANGE), p0 is
    within P0_REL and Clp within its range of the nominal."""
    from bayesaero.fit.first_guess import ROLL_COEFFICIENT_RANGE

    weights = {"CD0": 1.105, "CD1": -0.28, "CD2": 0.042, "CLa0": 30.669, "CLa1": -8.08, "Clp0": -33.774,
               "Clp1": 8.382, "Cld0": 14.271, "Cld1": -3.713, "Cma0": -75.033, "Cma1": 43.057, "Cma2": -7.878,
               "Cmq0": -470.527, "Cmq1": 57.764}
    x0 = [882.14, 0.0258, 0.0572, 896.67, 0.3407, 9.8677, -0.085, 0.0251, 0.1442]
    c, trial = replicate_trial(weights, "case3", x0)
    fg = first_guess(trial, c.vehicle, trial.noise.magnetometer)
    assert fg.x0[3] == pytest.approx(896.67, rel=P0_REL)
    nominal = float(c.vehicle.aero.evaluate("Clp", fg.mach_mean, 0.0))
    assert abs(fg.coefficients["Clp"] - nominal) <= ROLL_COEFFICIENT_RANGE * max(abs(nominal), 1.0)


def test_a_refused_clp_takes_its_cld_with_it(replicate_trial):
    """Calibration replicate 52 (prior scale 0.25, seed 0), trial case4 cut to 0.3 s: 10.6 deg
    of incidence at launch. The roll fit ends at Clp = 1.09 (refused: roll damping must damp)
    with Cld = -0.53 for a true 9.2; that Cld came from the same fit of the spin and must be
    refused with it (the nominal value, as for Clp)."""
    from bayesaero.fit.first_guess import nominal_constants
    from bayesaero.fit.single import _sigma_body
    from bayesaero.problem import trial_data

    weights = {"CD0": 1.497, "CD1": -0.4108, "CD2": 0.06926, "CLa0": 25.55, "CLa1": -6.367, "Clp0": -36.63,
               "Clp1": 7.096, "Cld0": 15.56, "Cld1": -3.651, "Cma0": -77.92, "Cma1": 44.6, "Cma2": -7.794,
               "Cmq0": -452.3, "Cmq1": 72.18}
    x0 = [608.8957, 0.1195, 0.1412, 594.3107, 3.0799, 4.041, 0.0662, 0.1467, 0.0832]
    c, trial = replicate_trial(weights, "case4", x0)
    data = trial_data(trial, c.vehicle)
    fg = first_guess(trial, c.vehicle, _sigma_body(trial, data.sigma_magnetometer), "nominal", dict(c.vehicle.envelopes))
    assert any("Clp" in n and "nominal Cld" in n for n in fg.notes), fg.notes
    nominal = nominal_constants(c.vehicle, fg.mach_mean)
    assert fg.coefficients["Clp"] == pytest.approx(nominal["Clp"])
    assert fg.coefficients["Cld"] == pytest.approx(nominal["Cld"])
