"""The SBC statistics (bayes/sbc.py) and the calibration page (report/calibration.py) on
synthetic ranks: uniform ranks pass, ranks of intervals too narrow fail, the page and
figures name which."""

from __future__ import annotations

import numpy as np

from bayesaero.bayes.sbc import coverage, summarize_quantity, truth_rank
from bayesaero.report.calibration import plot_ecdf_differences, write_calibration_report


def _rows(rng, n, scale):
    """Replicates whose posterior is N(0, 1) draws but whose truth is N(0, scale^2)."""
    return [truth_rank(rng.standard_normal(200), float(scale * rng.standard_normal()), rng) for _ in range(n)]


def test_uniform_ranks_pass_and_too_narrow_intervals_fail():
    rng = np.random.default_rng(4)
    good = summarize_quantity(_rows(rng, 150, 1.0))
    bad = summarize_quantity(_rows(rng, 150, 2.0))  # intervals half as wide as the truth's spread
    assert good["uniformity"]["outside_band"] is False and good["coverage_90"]["inside_band"]
    assert bad["uniformity"]["outside_band"] is True and bad["coverage_90"]["inside_band"] is False
    assert bad["uniformity"]["p_value"] < 1e-3 < good["uniformity"]["p_value"]
    lo, hi = bad["coverage_90"]["interval"]
    assert lo <= bad["coverage_90"]["rate"] <= hi < 0.8


def test_rank_intervals_cover_exactly_where_the_hdi_of_200_draws_falls_short():
    """An exact posterior (draws and truth from N(0, 1)), 4000 replicates of 200 draws: the
    central rank interval's coverage is inside the binomial band of a calibrated method
    (it is exactly Bernoulli(0.9)); the draws' shortest 90 % interval holds the truth about
    0.87 of the time (measured 0.872 over 4000), so a check counting it would call this
    method miscalibrated."""
    rng = np.random.default_rng(11)
    q = summarize_quantity(_rows(rng, 4000, 1.0))
    assert q["coverage_90"]["inside_band"] and q["coverage_50"]["inside_band"], q["coverage_90"]
    assert q["hdi_coverage_90"]["inside_band"] is False and q["hdi_coverage_90"]["interval"][1] < 0.89


def test_coverage_band_and_interval():
    c = coverage(np.r_[np.ones(90, bool), np.zeros(10, bool)], 0.9)
    assert c["rate"] == 0.9 and c["inside_band"] and c["band"][0] < 0.9 < c["band"][1]
    assert c["interval"][0] < 0.9 < c["interval"][1]
    assert coverage(np.zeros(0, bool), 0.9)["rate"] is None


def test_page_and_figures_name_the_quantity_outside_its_band(tmp_path):
    rng = np.random.default_rng(5)
    quantities = {"CD0": summarize_quantity(_rows(rng, 60, 1.0)) | {"group": "weight"},
                  "Cmq0": summarize_quantity(_rows(rng, 60, 3.0)) | {"group": "weight"},
                  "loglik": summarize_quantity(_rows(rng, 60, 1.0)) | {"group": "data"}}
    doc = {"settings": {"method": "laplace", "draws": 200, "noise_scale": 1.0, "prior_shift_sd": 0.0},
           "n_done": 60, "n_replicates": 61, "n_failed": 1, "failures": {"rep-00060": {"reason": "LaplaceError: x"}},
           "verdict": "miscalibrated", "reasons": ["rank ECDF outside its simultaneous 99% band: Cmq0"],
           "pooled": {"shared_weights": coverage(np.array([r for q in ("CD0", "Cmq0") for r in
                                                           [True] * 50 + [False] * 10]), 0.9)},
           "quantities": quantities, "band_prob": 0.99, "replicate_wall_s": {"mean": 12.0}, "plan": {"name": "t"}}
    fig = plot_ecdf_differences(doc, "weights")
    gids = {line.get_gid() for ax in fig.axes for line in ax.lines}
    assert {"ecdf-CD0", "ecdf-Cmq0"} <= gids
    titles = {ax.get_title().split()[0]: ax.title.get_color() for ax in fig.axes}
    assert titles["Cmq0"] == "C3" and titles["CD0"] == "k"
    paths = write_calibration_report(doc, tmp_path)
    names = {p.name for p in paths}
    assert {"ecdf_weights.png", "ranks_weights.png", "ecdf_derived.png", "report.html"} <= names
    page = (tmp_path / "report.html").read_text()
    assert "Verdict: miscalibrated" in page and "rep-00060" in page and "OUTSIDE" in page


def test_many_failed_replicates_keep_the_verdict_from_calibrated():
    """Ranks of the replicates that finished leave out the truths the estimation fails on:
    above 5 % failures the check says it cannot show calibration (issue 13: failures are
    counted, never dropped)."""
    from bayesaero.calibrate.run import MAX_FAILED_FRACTION, verdict_of

    rng = np.random.default_rng(7)
    per = {"Cma0": summarize_quantity(_rows(rng, 100, 1.0))}
    hits = np.r_[np.ones(90, bool), np.zeros(10, bool)]
    pooled = {"shared_weights": coverage(hits, 0.9), "derived_quantities": coverage(hits, 0.9)}
    assert verdict_of(pooled, per, 100, 0) == ("calibrated", [])
    allowed = int(MAX_FAILED_FRACTION * 105)
    assert verdict_of(pooled, per, 100, allowed)[0] == "calibrated"
    verdict, reasons = verdict_of(pooled, per, 100, 20)
    assert verdict == "not shown: too many failed replicates"
    assert "20 of 120 replicates failed" in reasons[0]
    bad = {"Cma0": summarize_quantity(_rows(rng, 100, 2.0))}
    verdict, reasons = verdict_of(pooled, bad, 100, 20)
    assert verdict == "miscalibrated" and len(reasons) == 2
    assert verdict_of(pooled, per, 1, 0)[0] == "not enough replicates"


def test_a_partial_run_is_not_called_calibrated():
    """A run summarized before all its replicates ran (interrupted, or resumed over several
    sessions) shows too few ranks to call it calibrated; a miscalibration it already shows
    stands (issue 13: 5 of 100 NUTS replicates were summarized as "calibrated" before)."""
    from bayesaero.calibrate.run import verdict_of

    rng = np.random.default_rng(7)
    per = {"Cma0": summarize_quantity(_rows(rng, 100, 1.0))}
    hits = np.r_[np.ones(90, bool), np.zeros(10, bool)]
    pooled = {"shared_weights": coverage(hits, 0.9), "derived_quantities": coverage(hits, 0.9)}
    assert verdict_of(pooled, per, 100, 0, 100) == ("calibrated", [])
    verdict, reasons = verdict_of(pooled, per, 5, 0, 100)
    assert verdict == "not shown: replicates not run"
    assert "95 of the 100 replicates asked for have not run" in reasons[0]
    bad = {"Cma0": summarize_quantity(_rows(rng, 100, 2.0))}
    verdict, reasons = verdict_of(pooled, bad, 60, 0, 100)
    assert verdict == "miscalibrated" and len(reasons) == 2
