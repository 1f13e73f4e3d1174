"""Envelope pressure in diagnostics.json and per-model values, on a hand-made campaign model.

The functions of :mod:`bayesaero.bayes.draws` read only the fields of the campaign model
they need, so a namespace with those fields stands in for a built one.
"""

from types import SimpleNamespace

import numpy as np
import xarray as xr

from bayesaero.bayes.draws import envelope_pressures, per_trial_values
from bayesaero.bayes.priors import EnvelopeGrid


def _fake(draws_aero, dev=None):
    names = ("Cmq0", "Cmq1")
    m = np.array([1.0, 2.0, 3.0])
    design = np.stack([np.ones(3), m - 2.0], axis=1)  # Cmq(M) = Cmq0 + Cmq1 (M - 2)
    env = EnvelopeGrid("Cmq", m, np.zeros(3), design, np.full(3, -2.0), np.full(3, 2.0))
    hier = {"Cmq0": (0, 1)} if dev is not None else {}
    campaign_model = SimpleNamespace(parameter_names=names, trial_ids=("t1", "t2"), hierarchy=hier,
                                     envelopes=(env,), mass_property_names=("A", "B"))
    data = {"aero": (("chain", "draw", "parameter"), draws_aero)}
    if dev is not None:
        data["dev_Cmq0"] = (("chain", "draw", "model"), dev)
    return campaign_model, xr.Dataset(data, coords={"parameter": list(names)})


def test_envelope_pressure_reported_per_coefficient():
    rng = np.random.default_rng(0)
    inside = np.stack([rng.normal(0.0, 0.1, (1, 400)), rng.normal(0.0, 0.05, (1, 400))], axis=-1)
    cm, post = _fake(inside)
    p = envelope_pressures(cm, post)["Cmq"]
    assert p == {"near_lower": 0.0, "near_upper": 0.0, "outside": 0.0, "pressed": False}
    # Half the draws at the upper bound at Mach 3 (Cmq0 + Cmq1 = 2): pressed, some outside.
    pressing = inside.copy()
    pressing[0, :200, 0] = 1.0
    pressing[0, :200, 1] = 1.05
    cm, post = _fake(pressing)
    p = envelope_pressures(cm, post)["Cmq"]
    assert p["pressed"] and 0.45 < p["near_upper"] < 0.55 and p["outside"] == 0.5 and p["near_lower"] == 0.0


def test_per_model_deviation_enters_the_pressure():
    a = np.zeros((1, 100, 2))
    dev = np.zeros((1, 100, 2))
    dev[..., 1] = 1.99  # mass-property set B of trial t2 sits at the upper bound, the shared curve does not
    cm, post = _fake(a, dev)
    vals = per_trial_values(cm, post)
    assert vals.shape == (1, 100, 2, 2)
    np.testing.assert_allclose(vals[0, :, 1, 0], 1.99)
    np.testing.assert_allclose(vals[0, :, 0, 0], 0.0)
    p = envelope_pressures(cm, post)["Cmq"]
    assert p["near_upper"] == 0.0 and p["per_model"]["B"]["near_upper"] == 1.0
    assert p["per_model"]["A"]["near_upper"] == 0.0 and p["pressed"]


def _whitened_draws(rng, n=4000, dim=4):
    return rng.standard_normal((2, n // 2, dim))


def test_geometry_of_the_gaussian_the_sampler_was_whitened_for_is_not_curved():
    """Draws of N(0, I) in z: every eigenvalue near 1, no excess kurtosis, not curved."""
    from bayesaero.bayes.draws import whitened_geometry

    rng = np.random.default_rng(0)
    g = whitened_geometry(_whitened_draws(rng), np.eye(4), ["a", "b", "c", "d"])
    lo, hi = g["variance_range"]
    assert 0.85 < lo <= hi < 1.15, g["variance_range"]
    assert not g["curved"]
    assert all(abs(d["excess_kurtosis"]) < 0.3 for d in g["directions"])


def test_geometry_names_a_direction_wider_than_the_whitening_and_what_it_moves():
    """A Gaussian 3 times wider than the whitening along z1 (a variance of 9) is the widest
    direction, with the quantities it moves named through L (here L maps z1 onto "b" and
    "c"); Gaussian, it is not curved (a mass matrix corrects it)."""
    from bayesaero.bayes.draws import whitened_geometry

    rng = np.random.default_rng(1)
    z = _whitened_draws(rng)
    z[..., 1] *= 3.0
    L = np.eye(4)
    L[2, 1] = 1.0  # c = z2 + z1: c moves with the wide direction too
    g = whitened_geometry(z, L, ["a", "b", "c", "d"])
    top = g["directions"][0]
    assert 8.0 < top["variance"] < 10.0 and not g["curved"]
    assert list(top["correlation"])[:2] in (["b", "c"], ["c", "b"])
    assert abs(top["correlation"]["b"]) > 0.99  # b is z1 alone


def test_geometry_flags_heavy_tails_of_a_curved_ridge_at_unit_variance():
    """A banana, z2 = (z1^2 - 1)/sqrt(2) + small noise rescaled to unit variance, has the
    variance the whitening assumed but heavy tails along z2: flagged by the kurtosis."""
    from bayesaero.bayes.draws import whitened_geometry

    rng = np.random.default_rng(2)
    z = _whitened_draws(rng)
    ridge = (z[..., 0] ** 2 - 1.0) / np.sqrt(2.0) + 0.1 * z[..., 1]
    z[..., 1] = ridge / ridge.std()
    g = whitened_geometry(z, np.eye(4), ["a", "b", "c", "d"])
    assert g["curved"]
    assert max(d["excess_kurtosis"] for d in g["directions"] if d["curved"]) > 2.0


def test_a_short_run_is_not_called_curved_for_the_noise_of_its_kurtosis():
    """40 draws of a Student-t with 8 degrees of freedom (excess kurtosis 1.5): this seed's
    widest direction has an excess kurtosis of 1.9 at an ESS of 38, within 4 standard
    errors (4 sqrt(24/38) = 3.2) of a Gaussian's. Above 1, yet not called curved."""
    from bayesaero.bayes.draws import whitened_geometry

    rng = np.random.default_rng(4)
    z = rng.standard_t(8, size=(2, 20, 3))
    g = whitened_geometry(z, np.eye(3), ["a", "b", "c"])
    assert max(d["excess_kurtosis"] for d in g["directions"]) > 1.0  # the bare threshold would flag it
    assert not g["curved"]


def test_a_curved_posterior_is_a_warning_not_a_problem():
    """The convergence verdict is unchanged; the warning names the quantities of the direction."""
    from bayesaero.bayes.summary import convergence

    good = {"rhat": {"a": 1.002}, "ess_bulk": {"a": 900.0}, "ess_tail": {"a": 800.0}, "divergences": 0,
            "divergence_fraction": 0.0, "tree_depth": {"max": 5}}
    geometry = {"curved": True, "directions": [
        {"variance": 24.4, "excess_kurtosis": 1.6, "ess_bulk": 295.0, "correlation": {"CD4": 0.09, "x0[a,beta0]": -0.06},
         "curved": True},
        {"variance": 1.2, "excess_kurtosis": 0.1, "ess_bulk": 1200.0, "correlation": {"Cma0": 0.2}, "curved": False}]}
    ok, problems, warnings = convergence(good | {"sampler_geometry": geometry}, 2)
    assert ok and not problems
    assert len(warnings) == 1 and "CD4, x0[a,beta0]" in warnings[0] and "24.4" in warnings[0]
    assert convergence(good | {"sampler_geometry": geometry | {"curved": False}}, 2) == (True, [], [])
