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
