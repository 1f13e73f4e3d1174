"""power_scaling on conjugate normal posteriors whose prior/likelihood balance is known.

One weight theta, prior N(m0, s0), n observations y ~ N(theta, 1): the posterior is
normal with precision 1/s0^2 + n. Draws of that posterior with their exact log prior and
log likelihood make the tree; the three cases are the textbook ones of Kallioinen et al.
(2024, section 4): a vague prior (likelihood-dominated), a tight prior and little data
(weak likelihood) and a tight prior far from the data (prior-data conflict).
"""

import numpy as np
import pytest
import xarray as xr

from bayesaero.bayes.posterior import POWER_SCALING_THRESHOLD, power_scaling


def _tree(m0, s0, n, ybar, draws=4000, seed=0):
    rng = np.random.default_rng(seed)
    prec = 1.0 / s0**2 + n
    mean = (m0 / s0**2 + n * ybar) / prec
    th = mean + rng.standard_normal((2, draws)) / np.sqrt(prec)
    coords = {"chain": [0, 1], "draw": np.arange(draws), "parameter": ["CD0"]}
    post = xr.Dataset({"aero": (("chain", "draw", "parameter"), th[..., None])}, coords=coords)
    lp = xr.Dataset({"aero": (("chain", "draw"), -0.5 * ((th - m0) / s0) ** 2)}, coords=coords)
    # n unit-variance observations with mean ybar: log likelihood up to a constant.
    ll = xr.Dataset({"loglik": (("chain", "draw"), -0.5 * n * (th - ybar) ** 2)}, coords=coords)
    return xr.DataTree.from_dict({"posterior": post, "log_prior": lp, "log_likelihood": ll})


@pytest.mark.parametrize("m0, s0, n, ybar, expected", [
    (0.0, 100.0, 50, 1.0, "likelihood-dominated"),
    (0.0, 0.1, 1, 0.0, "potential strong prior / weak likelihood"),
    (0.0, 0.05, 400, 1.0, "potential prior-data conflict"),
])
def test_diagnosis_of_conjugate_cases(m0, s0, n, ybar, expected):
    out = power_scaling(_tree(m0, s0, n, ybar), ["CD0"])
    assert out["diagnosis"]["CD0"] == expected, out
    assert out["threshold"] == POWER_SCALING_THRESHOLD


def test_without_log_groups_there_is_nothing_to_scale():
    tree = _tree(0.0, 1.0, 10, 0.0)
    assert power_scaling(xr.DataTree.from_dict({"posterior": tree["posterior"].to_dataset()}), ["CD0"]) is None
