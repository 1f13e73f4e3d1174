"""Writing campaign folders: exact layout, round trip, refusal to clobber."""

from __future__ import annotations

import dataclasses
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ holds campaign_factory

from campaign_factory import write_minimal_campaign  # noqa: E402

from bayesaero.atmosphere import Atmosphere  # noqa: E402
from bayesaero.campaign import (  # noqa: E402
    Campaign,
    Launch,
    MagnetometerCalibration,
    MagnetometerSeries,
    Noise,
    RadarSeries,
    Trial,
    load_campaign,
    validate_campaign,
    write_campaign,
)
from bayesaero.errors import InputError  # noqa: E402
from bayesaero.vehicle import load_vehicle  # noqa: E402


def rich_campaign() -> Campaign:
    """A campaign using every feature of the format (overrides, raw frame, dropouts, truth)."""
    vehicle = load_vehicle("basic_finner")
    rng = np.random.default_rng(1)
    earth = np.array([2.1e-5, 0.05e-5, 4.3e-5])
    atm = Atmosphere(1.225, 340.3)
    t_r = np.arange(40) * 0.0025 + 0.001
    v = 612.0 - 30 * t_r + rng.normal(0, 0.3, t_r.size)
    v[[3, 17]] = np.nan
    t_m = np.arange(150) * 0.0007
    phi = 2 * np.pi * 15 * t_m
    h = np.column_stack([np.full_like(t_m, 2.1e-5), 4.3e-5 * np.sin(phi), 4.3e-5 * np.cos(phi)])
    raw_cal = MagnetometerCalibration("raw", [1.1e4, 0.9e4, 1.0e4], [[1, 0.01, -0.02], [0.0, 1, 0.005], [0.01, 0, 1]], [2.5, 2.5, 2.4])
    raw = raw_cal.from_body(h)
    raw[5, 1] = np.nan
    c2 = vehicle.models["C2"]
    trials = [
        Trial(
            "case1", c2, Launch(1.8, 4.0, 2.0, 0.5, 10.0, 0.01), atm, earth, MagnetometerCalibration(), Noise(0.3, 1e-7),
            RadarSeries(t_r, v), MagnetometerSeries(t_m, h), truth={"V0": 611.9, "alpha0": 0.07, "phi0": 0.1},
        ),
        Trial(
            "case2", c2.replace(mass_kg=0.351, Ix=4.2e-5), Launch(2.2, cant_deg=2.0), Atmosphere.from_temperature_pressure(300.0, 98000.0),
            earth * 1.01, raw_cal, Noise(radar_m_s=0.5), RadarSeries(t_r, v * 2.2 / 1.8 + 10), MagnetometerSeries(t_m, raw), truth={},
        ),
        Trial(
            "own-mass", dataclasses.replace(c2, name="own-mass", xcg_from_nose_m=0.17), Launch(1.5, free_flight_from_s=0.0), atm, earth,
            MagnetometerCalibration(), Noise(), RadarSeries(t_r, v * 1.5 / 1.8), MagnetometerSeries(t_m, h),
        ),
    ]
    truth = vehicle.aero.with_values({"CD0": 1.25, "Cma0": -80.0})
    return Campaign("rich", vehicle, trials, atm, earth, truth=truth)


def test_round_trip_is_exact(tmp_path: Path) -> None:
    original = rich_campaign()
    folder = write_campaign(original, tmp_path / "out")
    assert validate_campaign(folder) == []
    loaded = load_campaign(folder)
    assert loaded == original
    for tid, t in original.trials.items():
        u = loaded.trials[tid]
        np.testing.assert_array_equal(u.radar.velocity_m_s, t.radar.velocity_m_s)  # nan in the same places
        np.testing.assert_array_equal(u.magnetometer.values, t.magnetometer.values)
        assert u.model == t.model and u.launch == t.launch and u.noise == t.noise and u.truth == t.truth
    assert loaded.truth == original.truth and loaded.path == folder
    # ... and writing what was read gives the same bytes.
    again = write_campaign(loaded, tmp_path / "again")
    for f in sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file()):
        assert (again / f).read_bytes() == (folder / f).read_bytes(), f


def test_layout(tmp_path: Path) -> None:
    folder = write_campaign(rich_campaign(), tmp_path / "out")
    files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    trial_files = [f"trials/{t}/{n}" for t in ("case1", "case2", "own-mass") for n in ("magnetometer.csv", "radar.csv", "trial.toml")]
    assert files == sorted(["campaign.toml", "truth.toml", *trial_files])
    campaign = tomllib.loads((folder / "campaign.toml").read_text())
    assert campaign["vehicle"] == "basic_finner"
    assert set(campaign) == {"name", "vehicle", "atmosphere", "earth_field"}
    case1 = tomllib.loads((folder / "trials/case1/trial.toml").read_text())
    assert case1["model"] == "C2" and "mass" not in case1 and "atmosphere" not in case1
    case2 = tomllib.loads((folder / "trials/case2/trial.toml").read_text())
    assert case2["mass"] == {"mass_kg": 0.351, "Ix": 4.2e-5} and "atmosphere" in case2 and "earth_field" in case2
    assert case2["noise"] == {"radar_m_s": 0.5} and case2["truth"] == {}
    own = tomllib.loads((folder / "trials/own-mass/trial.toml").read_text())
    assert "model" not in own and set(own["mass"]) >= {"mass_kg", "Ix", "diameter_m"} and "noise" not in own
    radar = (folder / "trials/case1/radar.csv").read_text().splitlines()
    assert radar[0] == "time_s,velocity_m_s" and radar[4].endswith(",nan")
    assert (folder / "trials/case1/magnetometer.csv").read_text().startswith("time_s,hx,hy,hz\n")
    assert tomllib.loads((folder / "truth.toml").read_text())["coefficients"]["CD"]["CD0"] == 1.25


def test_round_trip_of_a_read_campaign(tmp_path: Path) -> None:
    original = load_campaign(write_minimal_campaign(tmp_path / "in"))
    assert load_campaign(write_campaign(original, tmp_path / "out")) == original


def test_parts_instead_of_a_campaign(tmp_path: Path) -> None:
    c = rich_campaign()
    folder = write_campaign({"name": "parts", "vehicle": c.vehicle, "trials": list(c.trials.values())}, tmp_path / "out")
    loaded = load_campaign(folder)
    assert loaded.name == "parts" and loaded.trials == c.trials
    assert loaded.atmosphere == c.trials["case1"].atmosphere  # campaign defaults from the first trial


def test_refuses_a_non_empty_folder(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(InputError) as info:
        write_campaign(rich_campaign(), target)
    assert info.value.problems[0].file == str(target) and "not empty" in str(info.value)
    assert not (target / "campaign.toml").exists()
    write_campaign(rich_campaign(), target, overwrite=True)
    assert (target / "notes.txt").read_text() == "mine"  # other files are left alone


def test_overwrite_removes_stale_trials_and_truth(tmp_path: Path) -> None:
    target = write_campaign(rich_campaign(), tmp_path / "out")
    smaller = rich_campaign()
    smaller = dataclasses.replace(smaller, trials={"case1": smaller.trials["case1"]}, truth=None)
    write_campaign(smaller, target, overwrite=True)
    loaded = load_campaign(target)
    assert loaded.trial_ids == ("case1",) and loaded.truth is None


def test_empty_existing_folder_is_fine(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    write_campaign(rich_campaign(), tmp_path / "out")


def test_refuses_a_file(tmp_path: Path) -> None:
    (tmp_path / "out").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        write_campaign(rich_campaign(), tmp_path / "out")


def test_vehicle_outside_models_is_written_as_path(tmp_path: Path) -> None:
    src = Path(load_vehicle("basic_finner").path)
    local = tmp_path / "vehicles" / "finner_v2.toml"
    local.parent.mkdir()
    local.write_text(src.read_text().replace('name = "basic_finner"', 'name = "finner_v2"'))
    c = dataclasses.replace(rich_campaign(), vehicle=load_vehicle(local))
    folder = write_campaign(c, tmp_path / "out")
    assert tomllib.loads((folder / "campaign.toml").read_text())["vehicle"] == local.resolve().as_posix()
    assert load_campaign(folder).vehicle.name == "finner_v2"


def test_vehicle_inside_the_campaign_folder_is_written_relative(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    folder.mkdir()
    local = folder / "dart.toml"
    local.write_text(Path(load_vehicle("basic_finner").path).read_text().replace('name = "basic_finner"', 'name = "my_dart"'))
    c = dataclasses.replace(rich_campaign(), vehicle=load_vehicle(local))
    write_campaign(c, folder, overwrite=True)
    assert tomllib.loads((folder / "campaign.toml").read_text())["vehicle"] == "dart.toml"
    assert load_campaign(folder) == c


def test_in_memory_vehicle_that_matches_models_is_written_by_name(tmp_path: Path) -> None:
    c = rich_campaign()
    c = dataclasses.replace(c, vehicle=dataclasses.replace(c.vehicle, path=None))
    folder = write_campaign(c, tmp_path / "out")
    assert tomllib.loads((folder / "campaign.toml").read_text())["vehicle"] == "basic_finner"
    changed = dataclasses.replace(c.vehicle, diameter_m=0.03)
    with pytest.raises(InputError, match="no file"):
        write_campaign(dataclasses.replace(c, vehicle=changed), tmp_path / "out2")


def test_refuses_a_campaign_without_trials(tmp_path: Path) -> None:
    c = dataclasses.replace(rich_campaign(), trials={})
    with pytest.raises(InputError, match="no trials"):
        write_campaign(c, tmp_path / "out")


def test_toml_dumps_writes_arrays_of_tables_that_read_back_equal():
    """A list of mappings is an array of tables (a plan's ``[[trials]]``), sub-tables of an
    element included; lists of scalars stay inline arrays."""
    import tomllib

    from bayesaero.tomlfile import dumps

    doc = {"name": "p", "coefficients": {"CD": {"CD3": 4.5}},
           "trials": [{"id": "a", "mach0": 2.0, "gain": [1.0, 2.0, 3.0], "noise": {"radar_m_s": 0.3}},
                      {"id": "b", "mach0": 1.5, "dropouts_s": [[0.1, 0.2]]}]}
    text = dumps(doc)
    assert text.count("[[trials]]") == 2 and "[trials.noise]" in text
    assert tomllib.loads(text) == doc
