"""One folder per vehicle: ``<models>/<vehicle>/{vehicle.toml, priors.toml, plans/, sweeps/}``.

A new vehicle is a new folder, found by name on the search path (``BAYESAERO_MODELS``, then
the repository's ``models/``) or by path, with its priors, plans and sweeps; a folder
without ``vehicle.toml`` is refused naming the folder and the rule.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from campaign_factory import write_minimal_campaign

from bayesaero.bayes.priors import load_prior_tables, prior_file
from bayesaero.bayes.sweep import load_sweep
from bayesaero.campaign import load_campaign
from bayesaero.errors import InputError
from bayesaero.simulate import builtin_plan_path, load_plan
from bayesaero.vehicle import (
    MODELS_DIR, PLANS_FOLDER, PRIORS_FILE, SWEEPS_FOLDER, VEHICLE_FILE, available_vehicles, builtin_plans,
    load_vehicle, resolve_vehicle_path, vehicle_folder,
)

BUILTIN = MODELS_DIR / "basic_finner"


def _new_vehicle(models: Path, name: str) -> Path:
    """A vehicle folder ``models/<name>/`` copied from the Basic Finner's, the name given by
    the folder only (the copied description's ``name`` key is removed)."""
    folder = models / name
    (folder / PLANS_FOLDER).mkdir(parents=True)
    (folder / SWEEPS_FOLDER).mkdir()
    text = (BUILTIN / VEHICLE_FILE).read_text()
    (folder / VEHICLE_FILE).write_text(re.sub(r'(?m)^name = "basic_finner"\n', "", text, count=1))
    shutil.copy(BUILTIN / PRIORS_FILE, folder / PRIORS_FILE)
    plan = (BUILTIN / PLANS_FOLDER / "thesis.toml").read_text().replace('vehicle = "basic_finner"', f'vehicle = "{name}"', 1)
    (folder / PLANS_FOLDER / "range.toml").write_text(plan)
    shutil.copy(BUILTIN / SWEEPS_FOLDER / "prior_sensitivity.toml", folder / SWEEPS_FOLDER / "prior_sensitivity.toml")
    return folder


@pytest.fixture
def models(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An extra models folder, searched before the repository's."""
    root = tmp_path / "models"
    root.mkdir()
    monkeypatch.setenv("BAYESAERO_MODELS", str(root))
    return root


def test_builtin_vehicles_are_folders(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every built-in vehicle is a folder with its description; its priors and thesis plan sit beside it."""
    monkeypatch.delenv("BAYESAERO_MODELS", raising=False)
    assert available_vehicles() == ["basic_finner", "space_probe"]
    for name in available_vehicles():
        v = load_vehicle(name)
        assert v.path == MODELS_DIR / name / VEHICLE_FILE and vehicle_folder(v) == MODELS_DIR / name
        assert builtin_plan_path(f"{name}/thesis") == builtin_plan_path(name.replace("_", "-"))
        assert load_plan(builtin_plan_path(name.replace("_", "-"))).vehicle.path == v.path
    assert prior_file(load_vehicle("basic_finner")) == BUILTIN / PRIORS_FILE
    assert prior_file(load_vehicle("space_probe")) is None
    # Nothing is left at the top level of models/: one naming style.
    assert sorted(p.name for p in MODELS_DIR.iterdir() if not p.name.startswith(".")) == ["basic_finner", "space_probe"]


def test_a_new_vehicle_is_a_new_folder(models: Path, tmp_path: Path) -> None:
    """A folder in a models directory is found by name with its priors, plans and sweeps,
    and a campaign.toml naming it (``vehicle = "dart"``) resolves."""
    folder = _new_vehicle(models, "dart")
    assert "dart" in available_vehicles()
    v = load_vehicle("dart")
    assert v.name == "dart" and v.path == folder / VEHICLE_FILE and vehicle_folder(v) == folder
    assert prior_file(v) == folder / PRIORS_FILE and set(load_prior_tables(prior_file(v))) == {"Cmq"}
    assert builtin_plans()["dart/range"] == folder / PLANS_FOLDER / "range.toml"
    assert "dart" not in builtin_plans()  # no thesis.toml: no short name
    plan = load_plan(builtin_plan_path("dart/range"))
    assert plan.vehicle.name == "dart" and len(plan.trials) == 5
    assert load_sweep(folder / SWEEPS_FOLDER / "prior_sensitivity.toml").variants
    camp = load_campaign(write_minimal_campaign(tmp_path / "camp", vehicle="dart"))
    assert camp.vehicle.path == folder / VEHICLE_FILE and prior_file(camp.vehicle) == folder / PRIORS_FILE


def test_a_vehicle_folder_or_file_given_by_path(tmp_path: Path) -> None:
    """Outside the search path a vehicle is given by its folder or its ``.toml`` file, and
    a campaign.toml may name it by a relative path; the priors are its folder's."""
    folder = _new_vehicle(tmp_path / "elsewhere", "dart")
    for given in (folder, folder / VEHICLE_FILE, str(folder) + "/"):
        v = load_vehicle(given)
        assert v.name == "dart" and v.path == folder / VEHICLE_FILE and prior_file(v) == folder / PRIORS_FILE
    camp = write_minimal_campaign(tmp_path / "camp", vehicle="../elsewhere/dart/vehicle.toml")
    assert load_campaign(camp).vehicle.path.resolve() == (folder / VEHICLE_FILE).resolve()
    assert resolve_vehicle_path("dart") is None  # not on the search path


def test_the_first_folder_of_the_search_path_wins(models: Path) -> None:
    """A folder in BAYESAERO_MODELS shadows a built-in vehicle of the same name, with its plans."""
    folder = _new_vehicle(models, "basic_finner")
    (folder / PLANS_FOLDER / "range.toml").rename(folder / PLANS_FOLDER / "thesis.toml")
    assert load_vehicle("basic_finner").path == folder / VEHICLE_FILE
    assert builtin_plan_path("basic-finner") == folder / PLANS_FOLDER / "thesis.toml"


def test_a_folder_without_vehicle_toml_is_refused(models: Path, tmp_path: Path) -> None:
    """A folder holding priors but no ``vehicle.toml`` (say ``Vehicle.toml``) is no vehicle:
    not listed, and naming it gives an error that names the folder and the missing file."""
    folder = models / "rocket"
    folder.mkdir()
    shutil.copy(BUILTIN / PRIORS_FILE, folder / PRIORS_FILE)
    (folder / "Vehicle.toml").write_text((BUILTIN / VEHICLE_FILE).read_text())
    assert "rocket" not in available_vehicles()
    for given in ("rocket", folder):
        with pytest.raises(InputError) as exc:
            load_vehicle(given)
        assert f"{folder} has no {VEHICLE_FILE}" in str(exc.value), str(exc.value)
    camp = write_minimal_campaign(tmp_path / "camp", vehicle="rocket")
    with pytest.raises(InputError) as exc:
        load_campaign(camp)
    (problem,) = [p for p in exc.value.problems if p.key == "vehicle"]
    assert problem.file.endswith("campaign.toml") and problem.line == 2 and f"has no {VEHICLE_FILE}" in problem.rule


def test_an_unknown_vehicle_names_the_search_path_and_the_known_ones(models: Path) -> None:
    with pytest.raises(InputError) as exc:
        load_vehicle("no_such_vehicle")
    msg = str(exc.value)
    assert str(models) in msg and str(MODELS_DIR) in msg and "basic_finner, space_probe" in msg
