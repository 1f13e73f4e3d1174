"""AeroDescription.design: the linear map from weights to a coefficient (shared by the
fit's delta-method sds, the Bayes priors and CNa). Coefficients are linear in the
weights, so the map must reproduce evaluate() exactly (up to rounding)."""

import numpy as np

from bayesaero.vehicle import load_vehicle

#: Rounding of a sum of a dozen basis terms of size ~1e3.
ROUND_OFF = 1e-12


def test_design_reproduces_evaluate_on_the_description_names():
    aero = load_vehicle("basic_finner").aero
    m, a = np.array([1.5, 2.0, 2.6]), np.radians([0.0, 4.0, 9.0])
    for c in ("CD", "CLa", "Clp", "Cld", "Cma", "Cmq"):
        np.testing.assert_allclose(aero.design(c, m, a) @ aero.vector, aero.evaluate(c, m, a), rtol=ROUND_OFF, atol=ROUND_OFF)


def test_design_on_other_names_has_zero_columns_for_foreign_entries():
    aero = load_vehicle("basic_finner").aero
    names = ["case1.V0", "Cmq1", "CD0", "Cmq0"]
    g = aero.design("Cmq", 2.0, 0.0, names)[0]
    assert g[0] == 0.0 and g[2] == 0.0 and g[3] == 1.0
    full = aero.design("Cmq", 2.0, 0.0)[0]
    assert g[1] == full[list(aero.parameter_names).index("Cmq1")]


def test_normal_force_design_is_cd_plus_cla_at_zero_incidence():
    aero = load_vehicle("basic_finner").aero
    for m in (1.8, 2.6):
        cna = aero.evaluate("CD", m, 0.0) + aero.evaluate("CLa", m, 0.0)
        np.testing.assert_allclose(aero.normal_force_design(m)[0] @ aero.vector, cna, rtol=ROUND_OFF)
