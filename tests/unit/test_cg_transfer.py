"""The c.g. transfer and calibre applied to each trial are stated (issue 12, item 6)."""

from types import SimpleNamespace

import pytest

from bayesaero.cli import main
from bayesaero.problem import cg_transfer, cg_transfer_notes
from bayesaero.vehicle import load_vehicle


def _campaign(vehicle, **models_and_mach):
    trials = {tid: SimpleNamespace(model=vehicle.models[m], launch=SimpleNamespace(mach0=mach))
              for tid, (m, mach) in models_and_mach.items()}
    return SimpleNamespace(vehicle=vehicle, trials=trials)


def test_shift_is_cna_times_the_offset_in_calibres_and_the_reference_model_has_none():
    """Basic Finner (models/basic_finner/vehicle.toml): B2's c.g. 0.1827 m, the reference 0.16915 m,
    28 mm: 0.484 calibres aft; CNa = CD + CLa of the nominal tables at Mach 2.6 (mach_ref 0)."""
    v = load_vehicle("basic_finner")
    t = cg_transfer(_campaign(v, shot_b=("B2", 2.6), shot_a=("A2", 2.6)))
    w = v.aero.values
    cna = (w["CD0"] + w["CD1"] * 2.6 + w["CD2"] * 2.6**2) + (w["CLa0"] + w["CLa1"] * 2.6)
    dx = (0.1827 - 0.16915) / 0.028
    assert t["shot_b"]["dx_over_d"] == pytest.approx(dx, rel=1e-12)
    assert t["shot_b"]["CNa"] == pytest.approx(cna, rel=1e-12)
    assert t["shot_b"]["Cma_shift"] == pytest.approx(cna * dx, rel=1e-12)
    assert t["shot_b"]["applied"] and not t["shot_a"]["applied"] and t["shot_a"]["Cma_shift"] == 0.0
    notes = cg_transfer_notes(t)
    assert len(notes) == 1 and notes[0].startswith("shot_b (model B2)") and "+0.484 calibres" in notes[0]


def test_check_and_the_fit_results_name_the_transfer(tmp_path, capsys):
    camp = tmp_path / "bf"
    assert main(["simulate", "--builtin", "basic-finner", "--out", str(camp)]) == 0
    capsys.readouterr()
    assert main(["check", str(camp)]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("note: [c.g. transfer]")]
    # The five thesis cases fly B2, C2, D2: none sits at the reference c.g. (A2).
    assert len(lines) == 5 and any("case1 (model B2)" in ln for ln in lines)
