"""The multiple fit's start and its per-trial misfit (fit/multiple.py).

Calibration replicate 14 (prior scale 0.25, seed 0) had one trial whose single fit ended in
a wrong minimum (reduced chi-square 7e4, not converged) with small sds: projected with the
others it gave Clp1 = 243 for a true 6.2 and a start that flew no trial, so the multiple fit
failed. Here a single fit of the short two-trial campaign is made to look like that one (its
fitted description and initial state far off, not converged) and the multiple fit must
neither take its weights nor its state.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bayesaero.fit.multiple import MultipleFit, project_tabular, single_fit_matched
from bayesaero.fit.single import SingleFit

FREE = ["CD0", "CLa0", "Clp0", "Cld0", "Cma0", "Cmq0"]
#: Estimated weights of a converged fit within this many stated sds of the truth (a normal
#: deviate beyond 3.5 has probability 5e-4 per weight).
Z_MAX = 3.5


@pytest.fixture(scope="module")
def single_fits(short_finner_campaign):
    return SingleFit().fit(short_finner_campaign)


def _missed(single: SingleFit, tid: str) -> SingleFit:
    """``single`` with trial ``tid``'s fit replaced by a wrong minimum: moments and roll
    damping off by 60-100 %, a 0.5 rad incidence and q0 of -150 rad/s, not converged."""
    r = single.results_[tid]
    vals = r.aero.values
    wrong = r.aero.with_values({"Cma0": 2.0 * vals["Cma0"], "Cmq0": 1.6 * vals["Cmq0"], "Clp0": 1.8 * vals["Clp0"]})
    x0 = r.x0.copy()
    x0[1], x0[4] = 0.5, -150.0
    bad = dataclasses.replace(r, aero=wrong, x0=x0, minimum=dataclasses.replace(r.minimum, status=0))
    out = SingleFit()
    out.results_ = {**single.results_, tid: bad}
    return out


def test_a_missed_single_fit_shapes_neither_the_start_weights_nor_its_state(single_fits, short_finner_campaign):
    campaign = short_finner_campaign
    aero = campaign.vehicle.aero
    missed = _missed(single_fits, "case5")
    assert single_fit_matched(single_fits.results_["case5"]) and not single_fit_matched(missed.results_["case5"])
    with_it = project_tabular(missed, aero, FREE)
    without = project_tabular(missed, aero, FREE, skip=["case5"])
    clean = project_tabular(single_fits, aero, FREE, skip=["case5"])
    i = aero.parameter_names.index("Cma0")
    assert abs(with_it[i] - clean[i]) > 0.1 * abs(clean[i])  # the wrong fit would bend the start
    np.testing.assert_array_equal(without, clean)

    fit = MultipleFit(FREE, single=missed).fit(campaign)
    assert any("case5 missed its data" in n and "fitted again" in n for n in fit.notes_), fit.notes_
    assert fit.converged_, fit.message_
    truth = campaign.truth.values
    z = {n: (fit.estimates_[n] - truth[n]) / fit.sd_[n] for n in FREE}
    assert max(abs(v) for v in z.values()) < Z_MAX, z


def _state_off(single: SingleFit, tid: str) -> SingleFit:
    """``single`` with trial ``tid``'s fitted initial state replaced by one that tumbles (a
    0.5 rad incidence pitching at -400 rad/s), its fit still converged and matched: the
    situation of calibration replicate 17, whose slow-spinning case1 flew with its own
    single fit's weights but tumbled with the projected ones."""
    r = single.results_[tid]
    x0 = r.x0.copy()
    x0[1], x0[4] = 0.5, -400.0
    out = SingleFit()
    out.results_ = {**single.results_, tid: dataclasses.replace(r, x0=x0)}
    return out


def test_a_state_that_does_not_fly_under_the_projection_is_fitted_under_the_others_fit(single_fits, short_finner_campaign):
    campaign = short_finner_campaign
    off = _state_off(single_fits, "case1")
    assert single_fit_matched(off.results_["case1"])
    fit = MultipleFit(FREE, single=off).fit(campaign)
    assert any("does not fly case1" in n and "fit without case1" in n for n in fit.notes_), \
        fit.notes_
    assert not any("nominal weights" in n for n in fit.notes_), fit.notes_
    assert fit.converged_, fit.message_
    truth = campaign.truth.values
    z = {n: (fit.estimates_[n] - truth[n]) / fit.sd_[n] for n in FREE}
    assert max(abs(v) for v in z.values()) < Z_MAX, z



def test_a_trial_left_in_a_wrong_minimum_is_fitted_again_from_the_others(single_fits, short_finner_campaign,
                                                                          monkeypatch):
    """Calibration replicate 284 (prior scale 0.25): the multiple fit ended with case1 at
    chi^2 per value 10 (the others 1.0-1.1; the campaign's 2.85 below MISFIT_CHI2), a wrong
    minimum of its yaw phase although its single fit had found the right one; fitted again
    from a fit of the others, every weight came within 2.2 sd of the truth. Here the first
    fit's case1 is reported at chi^2 10: the fit must fit case5 alone, case1's state under
    its weights, then both, keep the better of the two fits and say so."""
    import bayesaero.fit.multiple as multiple

    real_fit, real_chi2, calls, reported = multiple.fit_selected, multiple._trial_chi2, [], []

    def counted(*args, **kwargs):
        calls.append(len(args[1]))
        return real_fit(*args, **kwargs)

    def case1_misfit_first(sel):
        out = real_chi2(sel)
        reported.append(dict(out))
        return out | {"case1": 10.0} if len(reported) <= 2 else out

    monkeypatch.setattr(multiple, "fit_selected", counted)
    monkeypatch.setattr(multiple, "_trial_chi2", case1_misfit_first)
    campaign = short_finner_campaign
    fit = MultipleFit(FREE, single=single_fits).fit(campaign)
    assert calls == [2, 1, 2], (calls, fit.notes_)  # both trials, case5 alone, both again
    assert any(n.startswith("case1 misfit the data after the fit (chi^2 per value 10)") for n in fit.notes_), fit.notes_
    assert fit.converged_ and not fit.misfit_trials_, (fit.message_, fit.trial_chi2_)
    truth = campaign.truth.values
    z = {n: (fit.estimates_[n] - truth[n]) / fit.sd_[n] for n in FREE}
    assert max(abs(v) for v in z.values()) < Z_MAX, z


def test_a_trial_chi2_above_the_limit_makes_the_fit_not_converged(single_fits, short_finner_campaign, monkeypatch):
    """The campaign's reduced chi^2 can stay below MISFIT_CHI2 while one trial misfits
    (replicate 177: case1 at 12.6 in a campaign at 3.28): the fit is then not converged and
    its note names the trial."""
    import bayesaero.fit.multiple as multiple

    values = iter([1.0, 12.6])  # case1, case5
    monkeypatch.setattr(multiple, "chi2_per_value", lambda rv, rm: next(values))
    monkeypatch.setattr(multiple, "_trial_chi2", lambda sel: {d.trial_id: 1.0 for d in sel.data})
    fit = MultipleFit(FREE, single=single_fits).fit(short_finner_campaign)
    assert fit.misfit_trials_ == ["case5"] and not fit.converged_
    assert any("residuals of case5 are far larger than the noise" in n for n in fit.notes_), fit.notes_
