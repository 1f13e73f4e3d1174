"""The multiple fit's start when a single fit missed its data (fit/multiple.py).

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
