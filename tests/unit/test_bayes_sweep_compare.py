"""sweep.compare: shifts in baseline sds and sd ratios, for weights and the hierarchy."""

import pytest

from bayesaero.bayes.sweep import SD_RATIO_LIMIT, SHIFT_LIMIT, compare


def _e(mean, sd):
    return {"mean": mean, "sd": sd}


def _est(cd0, cmq0, tau, dev_b2):
    return {"parameters": {"CD0": _e(*cd0), "Cmq0": _e(*cmq0), "CLa4": {"mean": 0.0, "sd": 0.0, "fixed": True}},
            "hierarchy": {"Cmq0": {"tau": _e(*tau), "per_model": {"B2": _e(cmq0[0] + dev_b2, cmq0[1]),
                                                                    "C2": _e(cmq0[0] - dev_b2, cmq0[1])}}}}


def test_shifts_ratios_and_the_prior_sensitive_hierarchy():
    base = _est((1.3, 0.01), (-474.0, 5.0), (25.0, 11.0), 0.5)
    # Another pooling prior: the weights stay, the pooling scale (one contrast, prior-
    # dominated) moves by 2 baseline sds and its sd doubles.
    other = _est((1.3 + 0.1 * 0.01, 0.01), (-474.0 + 0.2 * 5.0, 5.0), (47.0, 22.0), 0.5)
    out = compare({"baseline": base, "tau-prior": other}, "baseline")
    assert out["parameters"] == ["CD0", "Cmq0", "tau_Cmq0", "Cmq0[B2]", "Cmq0[C2]"]
    assert out["shift_sd"]["baseline"] == {n: 0.0 for n in out["parameters"]}
    assert out["shift_sd"]["tau-prior"]["CD0"] == pytest.approx(0.1)
    assert out["shift_sd"]["tau-prior"]["tau_Cmq0"] == pytest.approx(2.0)
    assert out["sd_ratio"]["tau-prior"]["tau_Cmq0"] == pytest.approx(2.0)
    assert out["prior_sensitive"] == ["tau_Cmq0"]
    assert out["limits"] == {"shift_sd": SHIFT_LIMIT, "sd_ratio": SD_RATIO_LIMIT}


def test_variant_without_hierarchy_compares_only_what_it_has():
    base = _est((1.3, 0.01), (-474.0, 5.0), (25.0, 11.0), 0.5)
    flat = {"parameters": {"CD0": _e(1.3, 0.01), "Cmq0": _e(-480.0, 5.0)}}
    out = compare({"baseline": base, "no-hierarchy": flat}, "baseline")
    assert set(out["shift_sd"]["no-hierarchy"]) == {"CD0", "Cmq0"}
    assert out["prior_sensitive"] == ["Cmq0"]  # moved 1.2 sd
