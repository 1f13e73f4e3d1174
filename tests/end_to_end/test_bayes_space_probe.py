"""Space-probe posterior (issue 5): Cmq inside its envelope, dynamically unstable near Mach 1
and stable at Mach 2.5-3, as in the truth.

CI uses the Laplace approximation of the same model (the full NUTS posterior, 2 x 1000
draws, is in benchmarks/bayes.json ``space_probe``: R-hat 1.006, the same sign pattern
with probability 1). The built-in campaign (table 1.4 test matrix: Mach 2 -> 0.9 and
Mach 3 -> 1.3) starts from its multiple fit.
"""

import numpy as np
import pytest

from bayesaero.bayes import build_model
from bayesaero.bayes.laplace import laplace
from bayesaero.bayes.priors import coefficient_design, envelope_pressure
from bayesaero.fit import fit_campaign

#: Statistical checks on long posteriors or studies: `make test-long` (and `make bench`) runs them, `make test` does not.
pytestmark = [pytest.mark.slow, pytest.mark.long]

#: Posterior probability that counts as "shows": the truth's sign at 95 %.
SIGN_PROBABILITY = 0.95


@pytest.fixture(scope="module")
def posterior(space_probe_campaign, space_probe_fit):
    camp = space_probe_campaign
    campaign_model = build_model(camp, init=space_probe_fit)
    return camp, campaign_model, laplace(campaign_model, draws=2000, seed=0)


def _cmq(camp, tree, mach):
    G = coefficient_design(camp.vehicle.aero, "Cmq", np.array([mach]), 0.0)[0]
    a = tree["posterior"]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter").values
    return a @ G, float(G @ camp.truth.vector)


def test_cmq_unstable_near_mach1_and_stable_at_high_mach(posterior):
    """P(Cmq > 0) at Mach 1 and P(Cmq < 0) at Mach 2.5 and 3 above 95 %, each within 3 sd of the
    truth's value (a recovery check on one noise draw; coverage is judged by simulation-based
    calibration, ``bayesaero calibrate``)."""
    camp, _, tree = posterior
    for mach, sign in ((1.0, 1), (2.5, -1), (3.0, -1)):
        d, truth = _cmq(camp, tree, mach)
        assert np.sign(truth) == sign
        assert np.mean(np.sign(d) == sign) > SIGN_PROBABILITY, mach
        assert abs(np.mean(d) - truth) <= 3.0 * np.std(d), (mach, np.mean(d), np.std(d), truth)


def test_cmq_stays_inside_its_envelope(posterior):
    """No draw leaves the vehicle's Cmq envelope and none presses against it."""
    _, campaign_model, tree = posterior
    (env,) = [e for e in campaign_model.envelopes if e.coefficient == "Cmq"]
    a = tree["posterior"]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter").values
    p = envelope_pressure(env, a)
    assert p["outside"] == 0.0 and p["near_lower"] < 0.05 and p["near_upper"] < 0.05


def test_posterior_correlations_reproduce_the_collinearity_findings(space_probe_campaign, space_probe_fit):
    """Issue 5 vs issue 3 on the same campaign, all 17 weights free: the drag trio that the
    radar cannot separate well (a posteriori collinearity index of [CD0, CD1, CD2] from
    radar above 100; thesis 158) is strongly correlated in the posterior (|r| > 0.9) and
    the condition number of its posterior correlation sub-matrix (the Bayesian gamma_K)
    is above 100 too, while the determined Mach terms contract by more than 0.9."""
    from bayesaero.bayes.posterior import identifiability
    from bayesaero.identifiability import analyse

    camp = space_probe_campaign  # started from the same multiple fit as the posterior above
    campaign_model = build_model(camp, init=space_probe_fit, free="all")
    tree = laplace(campaign_model, draws=4000, seed=1, prior_draws=4000)
    names = list(campaign_model.free)
    post = identifiability(tree, names)
    corr = np.array(post["correlation"])
    trio = [names.index(n) for n in ("CD0", "CD1", "CD2")]
    assert min(abs(corr[i, j]) for i in trio for j in trio if i < j) > 0.9
    assert np.linalg.cond(corr[np.ix_(trio, trio)]) > 100
    radar = analyse(camp, parameters=["CD0", "CD1", "CD2", "CD3", "CD4", "CD5"], outputs=("radar",))
    assert radar.gamma(["CD0", "CD1", "CD2"]) > 100
    for n in ("CD0", "Cma0", "Cmq0"):
        assert post["contraction"][n] > 0.9, n


#: Five Monte Carlo sds of a contraction near 0.1 from 4000 Laplace draws (relative sd of
#: a sd estimate 1/sqrt(2 n) = 1.1 %, times 2 (1 - contraction)).
CONTRACTION_MC_MARGIN = 0.1
#: identifiability()'s default threshold of a prior-dominated weight.
PRIOR_DOMINATED_THRESHOLD = 0.1


def test_insensitive_weights_are_prior_dominated_on_the_basic_finner(basic_finner_campaign, tmp_path):
    """Built-in Basic Finner campaign, all 24 weights free, CFD priors: the weights the a
    posteriori analysis finds insensitive (C1 fails: CLa4, Cmq4 on flights below 11 deg)
    are the two least contracted, both at the prior-dominated threshold (measured
    2026-12-20: CLa4 -0.003, Cmq4 0.037, then CD4 0.158; which of the two is least is
    within the Monte Carlo noise: asserting Cmq4 failed on d6726bd), and the drag trio
    is the most correlated set (|r| > 0.99), as the collinearity analysis says.
    Contractions from 4000 draws carry a Monte Carlo sd of about 0.02
    (``CONTRACTION_MC_MARGIN``), so both are checked against the threshold plus that
    margin, not against the threshold itself."""
    from bayesaero.bayes.posterior import identifiability
    from bayesaero.identifiability import analyse

    camp = basic_finner_campaign
    _, doc, _ = fit_campaign(camp, "multiple", tmp_path / "fit", None)
    campaign_model = build_model(camp, init=doc, free="all")
    tree = laplace(campaign_model, draws=4000, seed=1, prior_draws=4000)
    names = list(campaign_model.free)
    post = identifiability(tree, names)
    insensitive = set(analyse(camp).insensitive) & set(names)
    assert insensitive == {"CLa4", "Cmq4"}
    contraction = post["contraction"]
    assert set(sorted(contraction, key=contraction.get)[:2]) == {"CLa4", "Cmq4"}
    assert max(contraction["Cmq4"], contraction["CLa4"]) < PRIOR_DOMINATED_THRESHOLD + CONTRACTION_MC_MARGIN
    corr = np.array(post["correlation"])
    trio = [names.index(n) for n in ("CD0", "CD1", "CD2")]
    assert min(abs(corr[i, j]) for i in trio for j in trio if i < j) > 0.99
