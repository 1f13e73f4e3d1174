"""Vehicle descriptions: the built-in files load, bad files are refused with file, line, key and rule."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bayesaero.errors import InputError
from bayesaero.vehicle import MODELS_DIR, VEHICLE_FILE, load_vehicle

GOOD = (MODELS_DIR / "basic_finner" / VEHICLE_FILE).read_text()


def _refusal(tmp_path: Path, text: str) -> str:
    f = tmp_path / "v.toml"
    f.write_text(text)
    with pytest.raises(InputError) as exc:
        load_vehicle(f)
    return str(exc.value)


def test_builtin_vehicles_match_the_thesis_tables():
    """Mass properties of thesis tables 1.2/1.3 (shared/data/vehicles.toml), in SI."""
    bf = load_vehicle("basic_finner")
    assert bf.models["C2"].mass_kg == pytest.approx(0.3452) and bf.models["C2"].cant_deg == 2.0
    assert bf.models["B2"].xcg_from_nose_m == pytest.approx(0.1827)
    sp = load_vehicle("space_probe")
    assert sp.models["A1"].Ix == pytest.approx(7.6918e-4) and sp.models["D1"].mass_kg == pytest.approx(1.2333)
    assert "Da" in sp.aero.parameter_names and "CLa0" not in sp.aero.parameter_names


def test_nominal_coefficients_are_plausible():
    """Basic Finner CD 0.5-1.0 over Mach 1.3-2.7 (thesis fig. 4.29) and Cma near table 4.3;
    space probe CD 1.3-1.55 (thesis 4.1.3), Cmq > 0 near Mach 1, < 0 at 2.5-3, inside +/-2."""
    bf = load_vehicle("basic_finner").aero
    mach = np.linspace(1.3, 2.7, 15)
    assert np.all((bf.evaluate("CD", mach, 0.0) > 0.5) & (bf.evaluate("CD", mach, 0.0) < 1.0))
    assert np.all(np.diff(bf.evaluate("CD", mach, 0.0)) < 0)
    assert float(bf.evaluate("Cma", 1.77, 0.0)) == pytest.approx(-24.93, abs=2.0)
    assert float(bf.evaluate("Cma", 2.59, 0.0)) == pytest.approx(-11.98, abs=2.0)
    sp = load_vehicle("space_probe").aero
    m, at = np.meshgrid(np.linspace(1.0, 3.0, 21), np.radians(np.linspace(0, 20, 11)))
    cd = sp.evaluate("CD", m, at)
    assert cd.min() >= 1.3 and cd.max() <= 1.55
    cmq = sp.evaluate("Cmq", m, at)
    assert cmq.min() > -2.0 and cmq.max() < 2.0
    assert float(sp.evaluate("Cmq", 1.0, 0.0)) > 0 and np.all(sp.evaluate("Cmq", np.linspace(2.5, 3.0, 6), 0.0) < 0)


@pytest.mark.parametrize("old,new,words", [
    ("diameter_m = 0.028", "diameter_m = 28.0", ["reference.diameter_m", "millimetres"]),
    ("mass_kg = 0.3452", "mass_kg = 345.2", ["models.C2.mass_kg", "grams"]),
    ("Ix = 4.167e-5", "Ix = 416.7", ["models.C2.Ix"]),
    ("Ix = 4.167e-5", "Ix = -4.167e-5", ["models.C2.Ix", "positive"]),
    ("Cma2 = -6.62", "Cma7 = -6.62", ["coefficients.Cma.Cma7", "unknown term"]),
    ("Cma2 = -6.62", 'Cma2 = "big"', ["coefficients.Cma.Cma2", "number"]),
    ("[coefficients.CLa]", "[coefficients.CLb]", ["coefficients.CLb", "unknown coefficient"]),
    ("mass_kg = 0.3452", "", ["models.C2.mass_kg", "missing"]),
])
def test_bad_vehicle_files_are_refused(tmp_path, old, new, words):
    assert old in GOOD
    msg = _refusal(tmp_path, GOOD.replace(old, new, 1))
    assert "v.toml:" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_line_numbers_point_at_the_key(tmp_path):
    text = GOOD.replace("mass_kg = 0.3452", "mass_kg = 345.2")
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("mass_kg = 345.2"))
    assert f"v.toml:{line}:" in _refusal(tmp_path, text)


def test_unknown_vehicle_lists_the_known_ones():
    with pytest.raises(InputError, match="basic_finner"):
        load_vehicle("no_such_vehicle")


def test_spline_start_is_in_radians():
    sp = load_vehicle("space_probe")
    assert sp.aero.tables["Cmq"].alpha_bar == pytest.approx(math.radians(10.0))


def test_envelopes_are_typed_once(tmp_path):
    """``[envelope.<C>]`` becomes one checked :class:`Envelope` (numbers or lists over Mach)."""
    sp = load_vehicle("space_probe")
    (env,) = sp.envelopes.values()
    assert env.coefficient == "Cmq" and env.is_constant and env.as_dict() == {"lower": -2.0, "upper": 2.0}
    assert "envelope" not in sp.extra
    lo, hi = env.bounds(np.array([0.5, 2.0]))
    np.testing.assert_array_equal(lo, [-2.0, -2.0])
    np.testing.assert_array_equal(hi, [2.0, 2.0])
    f = tmp_path / "v.toml"
    f.write_text(GOOD + "\n[envelope.Cmq]\nmach = [1.0, 2.0, 3.0]\nlower = [-30.0, -20.0, -10.0]\nupper = 0.0\n")
    env = load_vehicle(f).envelopes["Cmq"]
    assert env.mach == (1.0, 2.0, 3.0) and env.upper == (0.0, 0.0, 0.0)
    lo, hi = env.bounds(np.array([0.5, 1.5, 3.5]))
    np.testing.assert_allclose(lo, [-30.0, -25.0, -10.0])                # held beyond the ends
    assert "over Mach 1-3" in env.describe()


def test_cg_offset_is_calibres_aft_of_the_reference():
    bf = load_vehicle("basic_finner")
    b2 = bf.models["B2"]
    assert bf.cg_offset(b2) == pytest.approx((0.1827 - bf.xcg_ref_from_nose_m) / b2.diameter_m)
    assert bf.cg_offset(bf.models["A2"]) == 0.0
