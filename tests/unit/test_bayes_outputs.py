"""Envelope pressure in diagnostics.json and per-model values, on a hand-made model info."""

from types import SimpleNamespace

import numpy as np
import xarray as xr

from bayesaero.bayes import model as model_mod
from bayesaero.bayes.priors import EnvelopeGrid
from bayesaero.bayes.sample import _per_trial_values, envelope_pressures


def _fake(draws_aero, dev=None):
    names = ("Cmq0", "Cmq1")
    m = np.array([1.0, 2.0, 3.0])
    design = np.stack([np.ones(3), m - 2.0], axis=1)  # Cmq(M) = Cmq0 + Cmq1 (M - 2)
    env = EnvelopeGrid("Cmq", m, np.zeros(3), design, np.full(3, -2.0), np.full(3, 2.0))
    hier = {"Cmq0": [0, 1]} if dev is not None else {}
    info = SimpleNamespace(parameter_names=names, trial_ids=("t1", "t2"), hierarchy=hier, envelopes=[env],
                           model_names=("A", "B"))
    key = object()
    model_mod._INFO[id(key)] = info
    data = {"aero": (("chain", "draw", "parameter"), draws_aero)}
    if dev is not None:
        data["dev_Cmq0"] = (("chain", "draw", "model"), dev)
    return key, xr.Dataset(data, coords={"parameter": list(names)})


def test_envelope_pressure_reported_per_coefficient():
    rng = np.random.default_rng(0)
    inside = np.stack([rng.normal(0.0, 0.1, (1, 400)), rng.normal(0.0, 0.05, (1, 400))], axis=-1)
    key, post = _fake(inside)
    p = envelope_pressures(key, post)["Cmq"]
    assert p == {"near_lower": 0.0, "near_upper": 0.0, "outside": 0.0, "pressed": False}
    # Half the draws at the upper bound at Mach 3 (Cmq0 + Cmq1 = 2): pressed, some outside.
    pressing = inside.copy()
    pressing[0, :200, 0] = 1.0
    pressing[0, :200, 1] = 1.05
    key, post = _fake(pressing)
    p = envelope_pressures(key, post)["Cmq"]
    assert p["pressed"] and 0.45 < p["near_upper"] < 0.55 and p["outside"] == 0.5 and p["near_lower"] == 0.0


def test_per_model_deviation_enters_the_pressure():
    a = np.zeros((1, 100, 2))
    dev = np.zeros((1, 100, 2))
    dev[..., 1] = 1.99  # model of trial t2 sits at the upper bound, the shared curve does not
    key, post = _fake(a, dev)
    vals = _per_trial_values(key, post)
    assert vals.shape == (1, 100, 2, 2)
    np.testing.assert_allclose(vals[0, :, 1, 0], 1.99)
    np.testing.assert_allclose(vals[0, :, 0, 0], 0.0)
    p = envelope_pressures(key, post)["Cmq"]
    assert p["near_upper"] == 0.0 and p["per_model"]["B"]["near_upper"] == 1.0
    assert p["per_model"]["A"]["near_upper"] == 0.0 and p["pressed"]
