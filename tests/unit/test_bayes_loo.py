"""Leave-one-trial-out scoring (bayesaero.bayes.loo) on synthetic predictions, the rule,
and the report section of a ``loo.json``: no engine, no sampler."""

import json

import numpy as np
import pytest

from bayesaero.bayes.loo import COVERAGE_LIMIT, LPD_GAP, _channel_score, _pooled, name_disagreeing


def _predictions(rng, n_draws=200, n=2000, spread=0.5, sigma=0.3):
    """Noise-free predictions f_s (S, n): a smooth signal plus a per-draw offset of sd ``spread``."""
    t = np.linspace(0.0, 1.0, n)
    truth = 3.0 * np.sin(12 * t)
    offsets = spread * rng.standard_normal((n_draws, 1))
    return truth, truth[None, :] + offsets, np.full(n_draws, sigma)


def test_data_drawn_from_the_prediction_score_zero_surprise_and_ninety_percent_coverage():
    """Observed = one more draw of the predictive (its own offset and noise): surprise ~ 0
    and coverage ~ 0.9, although the predictive is much wider than the noise (excess < 0)."""
    rng = np.random.default_rng(1)
    truth, f, sigma = _predictions(rng)
    got = []
    for _ in range(20):
        y = truth + 0.5 * rng.standard_normal() + 0.3 * rng.standard_normal(truth.size)
        got.append(_channel_score(y, f, sigma, 0.9, rng))
    surprise = np.array([g["surprise_per_sample"] for g in got])
    coverage = np.array([g["coverage_90"] for g in got])
    # Per realisation the offset is shared by all samples, so single values scatter; their mean does not.
    assert abs(surprise.mean()) < 0.15 and abs(coverage.mean() - 0.9) < 0.05
    assert np.mean([g["excess_per_sample"] for g in got]) < -0.3  # a wide prediction costs against the noise alone
    assert got[0]["n"] == truth.size and got[0]["predictive_sd_over_noise"] > 1.5


def test_a_signal_one_noise_sd_off_a_sharp_prediction_is_surprising_and_poorly_covered():
    """Sharp predictive (no spread): data offset by one sigma give surprise ~ -0.5 nats per
    sample (-e^2/(2 sigma^2)) and coverage ~ P(|z + 1| < 1.645) = 0.74; missing samples are left out."""
    rng = np.random.default_rng(2)
    truth, f, sigma = _predictions(rng, spread=0.0)
    y = truth + 0.3 + 0.3 * rng.standard_normal(truth.size)
    y[::10] = np.nan
    s = _channel_score(y, f, sigma, 0.9, rng)
    assert s["n"] == int(np.isfinite(y).sum())
    assert s["surprise_per_sample"] == pytest.approx(-0.5, abs=0.06)
    assert s["excess_per_sample"] == pytest.approx(-0.5, abs=0.06)
    assert s["coverage_90"] == pytest.approx(0.74, abs=0.03)
    both = _pooled({"a": s, "b": _channel_score(truth + 0.3 * rng.standard_normal(truth.size), f, sigma, 0.9, rng)})
    assert both["n"] == s["n"] + truth.size
    assert -0.5 < both["surprise_per_sample"] < 0.0


def _scores(surprise, coverage):
    return {t: {"pooled": {"surprise_per_sample": s, "coverage_90": c}} for t, s, c in zip("abcd", surprise, coverage)}


def test_the_rule_is_relative_for_the_density_and_absolute_for_the_coverage():
    """A trial LPD_GAP below the others' median is named; all trials equally poor are not
    (relative); a coverage below COVERAGE_LIMIT is named on its own; the worst gap comes first."""
    r = name_disagreeing(_scores([0.0, 0.01, -0.02, -LPD_GAP - 0.05], [0.9] * 4))
    assert r["disagreeing"] == ["d"] and r["worst"] == "d"
    assert r["per_trial"]["d"]["gap"] == pytest.approx(-LPD_GAP - 0.05)
    assert name_disagreeing(_scores([-1.0, -1.02, -0.98, -1.01], [0.9] * 4))["disagreeing"] == []
    r = name_disagreeing(_scores([0.0, 0.0, 0.0, 0.0], [0.9, COVERAGE_LIMIT - 0.01, 0.9, 0.9]))
    assert r["disagreeing"] == ["b"] and r["per_trial"]["b"]["low_coverage"] and not r["per_trial"]["b"]["low_lpd"]
    r = name_disagreeing(_scores([-0.6, 0.3, -0.9, 0.35], [0.8] * 4))
    assert r["disagreeing"] == ["c", "a"]
    one = name_disagreeing({"a": {"pooled": {"surprise_per_sample": -3.0, "coverage_90": 0.9}}})
    assert one["disagreeing"] == [] and "nothing to compare" in one["note"]
    assert str(LPD_GAP) in r["rule"] and str(COVERAGE_LIMIT) in r["rule"]


def test_a_leave_one_out_folder_alone_makes_its_report_section(tmp_path):
    """A loo.json (the layout of pipeline.run_leave_one_out) gives the section: verdict text,
    the figure, the scores table (a failed fold says so) and the influence table."""
    from bayesaero.report import document as doc

    ch = {c: {"n": 10, "coverage_90": cov, "surprise_per_sample": s} for c, cov, s in
          (("V", 0.9, 0.0), ("hx", 0.5, -1.0), ("hy", 0.8, -0.3), ("hz", 0.85, -0.2))}
    scores = {t: {"channels": ch, "pooled": {"lpd": -12.5, "surprise_per_sample": -0.4, "coverage_90": 0.7}}
              for t in ("t1", "t2")}
    verdict = name_disagreeing({"t1": scores["t1"], "t2": {"pooled": {"surprise_per_sample": 0.0,
                                                                      "coverage_90": 0.9}}})
    loo = {"schema": "bayesaero-loo/1", "campaign": "c", "trials": ["t1", "t2", "t3"], "method": "laplace",
           "predictive_draws": 100, "condition_fraction": 1.0, **verdict, "scores": scores,
           "influence": {"t1": {"Cma0": -5.0, "CD0": 0.1}, "t2": {"Cma0": 0.2, "CD0": 0.0}},
           "failed": {"without-t3": "LaplaceError: no mode"},
           "provenance": {"command": "bayesaero sensitivity c --leave-one-out --out loo", "seed": 0}}
    (tmp_path / "loo.json").write_text(json.dumps(loo))
    report = doc.build_report([tmp_path])
    page = doc.render_html(report)
    assert "Leave-one-trial-out" in page and "Disagreeing: t1 (worst t1)" in page
    fig = next(f for k, f in report.figures.items() if k.endswith("-scores"))
    assert fig.png is not None
    table = next(t for t in report.tables.values() if t.id.endswith("-table"))
    assert table.rows[0][:2] == ["t1", "disagrees"] and table.rows[2][1:3] == ["failed", "LaplaceError: no mode"]
    infl = next(t for t in report.tables.values() if t.id.endswith("-influence"))
    assert infl.headers == ["left out", "CD0", "Cma0"] and infl.rows[0] == ["t1", 0.1, -5.0]


def test_held_out_noise_is_averaged_in_field_units_across_frames():
    """A held-out trial with no [noise] takes the other trials' mean noise per draw. One of
    them reads raw volts (gain 2e4): its 2e-3 V is 1e-7 field units, like the body trial's,
    so a body trial gets 1e-7 and a raw trial of gain 2.1e4 gets 2.1e-3 V (a plain mean of
    the two, 1e-3, is what the function gave before)."""
    from types import SimpleNamespace

    import xarray as xr

    from bayesaero.bayes.loo import held_out_noise
    from bayesaero.campaign.model import MagnetometerCalibration, Noise

    draws = (1, 4, 2)
    post = xr.Dataset({"sigma_radar": (("chain", "draw", "trial"), np.full(draws, 0.3)),
                       "sigma_magnetometer": (("chain", "draw", "trial"), np.broadcast_to([1e-7, 2e-3], draws).copy())})
    cm = SimpleNamespace(sigma=None, trial_ids=("body", "raw"),
                         trials=(SimpleNamespace(case=SimpleNamespace(noise_gain=1.0)),
                                 SimpleNamespace(case=SimpleNamespace(noise_gain=2e4))))
    idx = np.arange(4)
    body = SimpleNamespace(noise=Noise(None, None), magnetometer_calibration=MagnetometerCalibration())
    raw = SimpleNamespace(noise=Noise(None, None),
                          magnetometer_calibration=MagnetometerCalibration("raw", np.array([2.1e4, 2e4, 1.9e4])))
    sr, sm, how = held_out_noise(cm, post, body, idx)
    np.testing.assert_allclose(sr, 0.3)
    np.testing.assert_allclose(sm, 1e-7, rtol=1e-12)
    assert how == "the other trials' noise in each draw"
    _, sm, _ = held_out_noise(cm, post, raw, idx)
    np.testing.assert_allclose(sm, 2.1e-3, rtol=1e-12)
