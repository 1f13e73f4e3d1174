"""Reading and checking campaign folders: one test per rule of DATA_FORMAT.md."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ holds campaign_factory

from campaign_factory import EARTH_FIELD, csv_text, magnetometer_rows, radar_rows, replace_in, set_line, write_minimal_campaign  # noqa: E402

from bayesaero.campaign import Campaign, MagnetometerCalibration, load_campaign, validate_campaign  # noqa: E402
from bayesaero.errors import InputError, Problem  # noqa: E402


@pytest.fixture
def camp(tmp_path: Path) -> Path:
    return write_minimal_campaign(tmp_path / "camp")


def trial_file(camp: Path, name: str, trial: str = "case1") -> Path:
    return camp / "trials" / trial / name


def only_problem(camp: Path, file: Path, *words: str, line: int | None = None, key: str | None = None) -> Problem:
    """The one problem of ``camp``; it must name ``file``, ``line``, ``key`` and ``words``."""
    problems = validate_campaign(camp)
    assert len(problems) == 1, "\n".join(map(str, problems))
    return check(problems[0], file, *words, line=line, key=key)


def check(p: Problem, file: Path, *words: str, line: int | None = None, key: str | None = None) -> Problem:
    assert p.file == str(file), str(p)
    if line is not None:
        assert p.line == line, str(p)
    if key is not None:
        assert p.key == key, str(p)
    for w in words:
        assert w in p.rule, str(p)
    return p


# ---------------------------------------------------------------------------- valid input
def test_valid_campaign_loads(camp: Path) -> None:
    assert validate_campaign(camp) == []
    c = load_campaign(camp)
    assert isinstance(c, Campaign)
    assert c.name == "test-campaign" and c.vehicle.name == "basic_finner"
    assert c.trial_ids == ("case1", "case2")
    t = c.trials["case1"]
    assert t.model == c.vehicle.models["C2"]
    assert t.launch.mach0 == 1.8 and t.launch.cant_deg == 2.0 and t.free_flight_from_s == 0.01
    assert t.noise.radar_m_s == 0.3 and t.noise.magnetometer == 1e-7
    assert t.atmosphere.density_kg_m3 == 1.225 and t.atmosphere.speed_of_sound_m_s == 340.3
    np.testing.assert_array_equal(t.earth_field, EARTH_FIELD)
    assert t.radar.time_s.shape == (50,) and t.magnetometer.values.shape == (200, 3)
    np.testing.assert_allclose(t.radar.velocity_m_s, [v for _, v in radar_rows()], rtol=1e-9)
    assert t.truth is None and c.truth is None
    assert not t.radar.time_s.flags.writeable  # frozen means frozen
    assert len(t.radar_in_flight) == 45 and len(t.magnetometer_in_flight) == 180


def test_trials_sorted_by_folder_name(tmp_path: Path) -> None:
    c = load_campaign(write_minimal_campaign(tmp_path / "c", trials=("b", "a", "c")))
    assert list(c.trials) == ["a", "b", "c"]


def test_loads_10k_rows(tmp_path: Path) -> None:
    """20 000 rows in two files are read whole (the time, < 0.5 s, is measured by
    benchmarks/bench_timings.py, not here: a loaded CI machine must not fail a unit test)."""
    camp = write_minimal_campaign(tmp_path / "c", trials=("big",), n_radar=10_000, n_magnetometer=10_000)
    t = load_campaign(camp).trials["big"]
    assert t.radar.time_s.shape == (10_000,) and t.magnetometer.values.shape == (10_000, 3)


def test_accepts_crlf_bom_spaces_and_extra_columns(camp: Path) -> None:
    radar = trial_file(camp, "radar.csv")
    text = csv_text("time_s , velocity_m_s,comment", [(t, v, 7) for t, v in radar_rows()], newline="\r\n")
    radar.write_bytes(b"\xef\xbb\xbf" + text.replace(",", " , ").encode())
    mag = trial_file(camp, "magnetometer.csv")
    mag.write_text(csv_text("temperature,time_s,hx,hy,hz", [(20.0, *r) for r in magnetometer_rows()]))
    assert validate_campaign(camp) == []
    t = load_campaign(camp).trials["case1"]
    np.testing.assert_allclose(t.radar.velocity_m_s, [v for _, v in radar_rows()], rtol=1e-9)
    np.testing.assert_allclose(t.magnetometer.values[:, 0], [r[1] for r in magnetometer_rows()], rtol=1e-9)


def test_nan_and_blank_cells_are_missing_samples(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 5, "0.006,")
    set_line(trial_file(camp, "radar.csv"), 6, "0.008,NaN")
    set_line(trial_file(camp, "magnetometer.csv"), 3, "0.0005,nan,,1e-5")
    t = load_campaign(camp).trials["case1"]
    assert np.isnan(t.radar.velocity_m_s[3:5]).all() and t.radar.valid.sum() == 48
    np.testing.assert_array_equal(t.magnetometer.valid[1], [False, False, True])
    assert t.magnetometer.values[1, 2] == 1e-5  # the other channels of the row stay


def test_trial_atmosphere_override_from_temperature(camp: Path) -> None:
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write("[atmosphere]\ntemperature_K = 288.15\n")
    c = load_campaign(camp)
    a = c.trials["case1"].atmosphere
    assert a.density_kg_m3 == 1.225 and a.speed_of_sound_m_s == pytest.approx(340.29, abs=0.01)
    assert c.trials["case2"].atmosphere.speed_of_sound_m_s == 340.3


def test_mass_override_and_model_of_its_own(camp: Path) -> None:
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write("[mass]\nmass_kg = 0.35\n")
    replace_in(trial_file(camp, "trial.toml", "case2"), 'model = "C2"\n', "")
    with trial_file(camp, "trial.toml", "case2").open("a") as fh:
        fh.write("[mass]\nmass_kg = 0.3452\nxcg_from_nose_m = 0.168\nIx = 4.1e-5\nIy = 1.75e-3\nIz = 1.75e-3\n")
    c = load_campaign(camp)
    m1, m2 = c.trials["case1"].model, c.trials["case2"].model
    assert m1.name == "C2" and m1.mass_kg == 0.35 and m1.Ix == c.vehicle.models["C2"].Ix
    assert m2.name == "case2" and m2.diameter_m == c.vehicle.diameter_m and m2.Ix == 4.1e-5


def test_trials_with_identical_mass_tables_are_one_model(camp: Path) -> None:
    """Two trials giving the same [mass] and no model name fly one physical model (one set for the
    hierarchy); a [mass] equal to a vehicle model's values is that model."""
    own = "[mass]\nmass_kg = 0.3452\nxcg_from_nose_m = 0.168\nIx = 4.1e-5\nIy = 1.75e-3\nIz = 1.75e-3\n"
    for tid in ("case1", "case2"):
        replace_in(trial_file(camp, "trial.toml", tid), 'model = "C2"\n', "")
        with trial_file(camp, "trial.toml", tid).open("a") as fh:
            fh.write(own)
    c = load_campaign(camp)
    assert c.trials["case1"].model.name == c.trials["case2"].model.name == "case1"
    assert c.trials["case1"].model == c.trials["case2"].model

    a2 = load_campaign(camp).vehicle.models["A2"]
    a2_mass = "".join(f"{k} = {getattr(a2, k)!r}\n" for k in ("mass_kg", "xcg_from_nose_m", "Ix", "Iy", "Iz",
                                                            "diameter_m", "length_m", "cant_deg"))
    path = trial_file(camp, "trial.toml", "case2")
    path.write_text(path.read_text().replace(own, "[mass]\n" + a2_mass))
    c = load_campaign(camp)
    assert c.trials["case2"].model.name == "A2" and c.trials["case1"].model.name == "case1"


def test_raw_frame_calibration(camp: Path) -> None:
    cal = MagnetometerCalibration("raw", [2.0, 3.0, 4.0], [[1, 0.01, 0], [0, 1, 0.02], [0, 0, 1]], [0.5, -0.5, 1.0])
    rows = magnetometer_rows()
    raw = cal.from_body(np.array([r[1:] for r in rows]))
    trial_file(camp, "magnetometer.csv").write_text(csv_text("time_s,hx,hy,hz", [(r[0], *h) for r, h in zip(rows, raw.tolist())], fmt=repr))
    replace_in(
        trial_file(camp, "trial.toml"),
        'frame = "body"\ngain = [1.0, 1.0, 1.0]\nmisalignment = [[1,0,0],[0,1,0],[0,0,1]]\noffset = [0.0, 0.0, 0.0]',
        'frame = "raw"\ngain = [2.0, 3.0, 4.0]\nmisalignment = [[1,0.01,0],[0,1,0.02],[0,0,1]]\noffset = [0.5, -0.5, 1.0]',
    )
    t = load_campaign(camp).trials["case1"]
    assert t.magnetometer_calibration == cal
    np.testing.assert_allclose(t.magnetometer_body.values, [r[1:] for r in rows], rtol=1e-9, atol=1e-15)


def test_truth_toml_and_trial_truth(camp: Path) -> None:
    (camp / "truth.toml").write_text("[coefficients.CD]\nCD0 = 1.2\nCD1 = -0.3\n")
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write("[truth]\nV0 = 612.0\nalpha0 = 0.05\n")
    c = load_campaign(camp)
    assert c.truth.values == {"CD0": 1.2, "CD1": -0.3}
    assert c.trials["case1"].truth == {"V0": 612.0, "alpha0": 0.05} and c.trials["case1"].truth_x0 is None


# ---------------------------------------------------------------------------- CSV rules
def test_missing_csv_file(camp: Path) -> None:
    trial_file(camp, "radar.csv").unlink()
    only_problem(camp, trial_file(camp, "radar.csv"), "missing")


def test_empty_csv_file(camp: Path) -> None:
    trial_file(camp, "magnetometer.csv").write_text("\n\n")
    only_problem(camp, trial_file(camp, "magnetometer.csv"), "empty")


def test_header_only_csv_file(camp: Path) -> None:
    trial_file(camp, "radar.csv").write_text("time_s,velocity_m_s\n")
    only_problem(camp, trial_file(camp, "radar.csv"), "no data rows", line=1)


def test_missing_column_is_named(camp: Path) -> None:
    replace_in(trial_file(camp, "magnetometer.csv"), "time_s,hx,hy,hz", "time_s,hx,hy,hzz")
    p = only_problem(camp, trial_file(camp, "magnetometer.csv"), "'hz'", "lacks required column", line=1, key="hz")
    assert "hzz" in p.rule  # says what it found


def test_semicolon_separator_gets_a_hint(camp: Path) -> None:
    trial_file(camp, "radar.csv").write_text("time_s;velocity_m_s\n0.0;612.0\n")
    problems = validate_campaign(camp)
    assert problems and all("separator must be ','" in p.rule for p in problems)


def test_non_numeric_cell(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 17, "0.03,61x.2")
    only_problem(camp, trial_file(camp, "radar.csv"), "not a number", "61x.2", line=17, key="velocity_m_s")


def test_infinite_cell(camp: Path) -> None:
    set_line(trial_file(camp, "magnetometer.csv"), 9, "0.0035,1e-5,inf,1e-5")
    only_problem(camp, trial_file(camp, "magnetometer.csv"), "finite", line=9, key="hy")


def test_time_not_increasing(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 17, "0.0345,610.0")  # line 18 holds t = 0.032
    only_problem(camp, trial_file(camp, "radar.csv"), "strictly increasing", "(0.032 after 0.0345)", line=18, key="time_s")


def test_repeated_time(camp: Path) -> None:
    set_line(trial_file(camp, "magnetometer.csv"), 4, "0.001,1e-5,1e-5,1e-5")
    set_line(trial_file(camp, "magnetometer.csv"), 5, "0.001,1e-5,1e-5,1e-5")
    only_problem(camp, trial_file(camp, "magnetometer.csv"), "strictly increasing", "0.001 after 0.001", line=5)


def test_missing_time(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 10, "nan,600.0")
    only_problem(camp, trial_file(camp, "radar.csv"), "time is missing", line=10, key="time_s")


def test_row_with_too_few_cells(camp: Path) -> None:
    set_line(trial_file(camp, "magnetometer.csv"), 20, "0.0095,1e-5,2e-5")
    only_problem(camp, trial_file(camp, "magnetometer.csv"), "3 cell(s)", "header has 4", line=20)


def test_decimal_comma_row(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 3, "0,004,611,9")
    only_problem(camp, trial_file(camp, "radar.csv"), "decimal comma", line=3)


def test_negative_radar_velocity(camp: Path) -> None:
    set_line(trial_file(camp, "radar.csv"), 30, "0.056,-605.0")
    only_problem(camp, trial_file(camp, "radar.csv"), "must be positive", line=30, key="velocity_m_s")


def test_many_bad_rows_are_summarised(camp: Path) -> None:
    rows = list(reversed(radar_rows()))
    trial_file(camp, "radar.csv").write_text(csv_text("time_s,velocity_m_s", rows))
    problems = validate_campaign(camp)
    assert len(problems) == 11 and "39 more lines" in problems[-1].rule


def test_no_samples_in_free_flight(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "free_flight_from_s = 0.01", "free_flight_from_s = 0.5")
    problems = validate_campaign(camp)
    assert len(problems) == 2, problems
    check(problems[0], trial_file(camp, "radar.csv"), "no radar velocity", "free_flight_from_s")
    check(problems[1], trial_file(camp, "magnetometer.csv"), "no magnetometer sample", "free_flight_from_s")


def test_radar_in_ft_per_s(camp: Path) -> None:
    rows = [(t, v / 0.3048) for t, v in radar_rows()]
    trial_file(camp, "radar.csv").write_text(csv_text("time_s,velocity_m_s", rows))
    only_problem(camp, trial_file(camp, "radar.csv"), "ft/s", "mach0", line=7, key="velocity_m_s")


def test_magnetometer_in_other_unit_than_earth_field(camp: Path) -> None:
    rows = [(r[0], *(1e9 * h for h in r[1:])) for r in magnetometer_rows()]  # nT against T
    trial_file(camp, "magnetometer.csv").write_text(csv_text("time_s,hx,hy,hz", rows))
    only_problem(camp, trial_file(camp, "magnetometer.csv"), "same unit", "earth_field")


def test_csv_not_utf8(camp: Path) -> None:
    trial_file(camp, "radar.csv").write_bytes(b"time_s,velocity_m_s\n0.0,6\xff12\n")
    only_problem(camp, trial_file(camp, "radar.csv"), "UTF-8", line=2)


# ---------------------------------------------------------------------------- campaign.toml
def test_missing_campaign_folder(tmp_path: Path) -> None:
    (p,) = validate_campaign(tmp_path / "nowhere")
    assert "not found" in p.rule
    with pytest.raises(InputError):
        load_campaign(tmp_path / "nowhere")


def test_missing_campaign_toml(camp: Path) -> None:
    (camp / "campaign.toml").unlink()
    only_problem(camp, camp / "campaign.toml", "missing")


def test_invalid_campaign_toml(camp: Path) -> None:
    replace_in(camp / "campaign.toml", "density_kg_m3 = 1.225", "density_kg_m3 = = 1.225")
    only_problem(camp, camp / "campaign.toml", "not valid TOML", line=4)


def test_missing_vehicle_key(camp: Path) -> None:
    replace_in(camp / "campaign.toml", 'vehicle = "basic_finner"\n', "")
    only_problem(camp, camp / "campaign.toml", "required", key="vehicle")


def test_unknown_vehicle(camp: Path) -> None:
    replace_in(camp / "campaign.toml", '"basic_finner"', '"basic_finer"')
    p = only_problem(camp, camp / "campaign.toml", "'basic_finer'", "not found", line=2, key="vehicle")
    assert "basic_finner" in p.rule  # lists the known ones


def test_broken_local_vehicle_file_problems_pass_through(camp: Path) -> None:
    (camp / "dart.toml").write_text('name = "dart"\n[reference]\ndiameter_m = 28\nlength_m = 0.3\nxcg_from_nose_m = 0.2\n'
                                    "[models.A]\nmass_kg = 0.3\nxcg_from_nose_m = 0.2\nIx = 4e-5\nIy = 2e-3\nIz = 2e-3\n"
                                    "[coefficients.CD]\nCD0 = 1.0\n")
    replace_in(camp / "campaign.toml", '"basic_finner"', '"dart"')
    problems = validate_campaign(camp)
    check(problems[0], camp / "dart.toml", "millimetres", line=3, key="reference.diameter_m")


def test_earth_field_rules(camp: Path) -> None:
    replace_in(camp / "campaign.toml", "north = 2.1e-05", 'north = "21 uT"')
    only_problem(camp, camp / "campaign.toml", "must be a number", line=7, key="earth_field.north")


def test_earth_field_all_zero(camp: Path) -> None:
    text = (camp / "campaign.toml").read_text().split("[earth_field]")[0]
    (camp / "campaign.toml").write_text(text + "[earth_field]\nnorth = 0\neast = 0.0\ndown = 0\n")
    only_problem(camp, camp / "campaign.toml", "must not be zero", key="earth_field")


def test_earth_field_missing(camp: Path) -> None:
    text = (camp / "campaign.toml").read_text().split("[earth_field]")[0]
    (camp / "campaign.toml").write_text(text)
    only_problem(camp, camp / "campaign.toml", "[earth_field]", "missing")


def test_atmosphere_in_wrong_unit(camp: Path) -> None:
    replace_in(camp / "campaign.toml", "speed_of_sound_m_s = 340.3", "speed_of_sound_m_s = 1116.5")
    only_problem(camp, camp / "campaign.toml", "implausible", "ft/s", line=5, key="atmosphere.speed_of_sound_m_s")


def test_no_atmosphere_anywhere(camp: Path) -> None:
    replace_in(camp / "campaign.toml", "[atmosphere]\ndensity_kg_m3 = 1.225\nspeed_of_sound_m_s = 340.3\n", "")
    problems = validate_campaign(camp)
    assert len(problems) == 2
    check(problems[0], trial_file(camp, "trial.toml"), "[atmosphere]", "campaign.toml", key="atmosphere")


def test_no_trials_folder(camp: Path) -> None:
    import shutil

    shutil.rmtree(camp / "trials")
    only_problem(camp, camp / "trials", "missing")


def test_no_trials(camp: Path) -> None:
    import shutil

    for t in ("case1", "case2"):
        shutil.rmtree(camp / "trials" / t)
    only_problem(camp, camp / "trials", "no trials")


def test_unknown_key_in_campaign_toml(camp: Path) -> None:
    replace_in(camp / "campaign.toml", "name =", "nmae =")
    only_problem(camp, camp / "campaign.toml", "unknown key", "'name'", line=1, key="nmae")


def test_truth_parameter_not_in_vehicle(camp: Path) -> None:
    (camp / "truth.toml").write_text("[coefficients.CD]\nCD0 = 1.2\nCD5 = 0.1\n")
    only_problem(camp, camp / "truth.toml", "not in the vehicle", line=3, key="coefficients.CD.CD5")


# ---------------------------------------------------------------------------- trial.toml
def test_missing_trial_toml(camp: Path) -> None:
    trial_file(camp, "trial.toml").unlink()
    only_problem(camp, trial_file(camp, "trial.toml"), "missing")


def test_trial_id_differs_from_folder(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'id = "case1"', 'id = "case7"')
    only_problem(camp, trial_file(camp, "trial.toml"), "'case7'", "folder name", line=1, key="id")


def test_unknown_model(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml", "case2"), 'model = "C2"', 'model = "C3"')
    p = only_problem(camp, trial_file(camp, "trial.toml", "case2"), "unknown model", "'C3'", line=2, key="model")
    assert "A2, B2, C2, D2" in p.rule


def test_no_model_and_no_mass(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'model = "C2"\n', "")
    only_problem(camp, trial_file(camp, "trial.toml"), "model", "[mass]", key="model")


@pytest.mark.parametrize(
    ("entry", "key", "words"),
    [
        ("mass_kg = -0.3", "mass.mass_kg", ("positive",)),
        ("Ix = 0.0", "mass.Ix", ("positive",)),
        ("mass_kg = 3452.0", "mass.mass_kg", ("implausible", "grams")),
        ("Iy = 1.0e-2\nIz = 1.0e-4", "mass", ("triangle",)),
    ],
)
def test_mass_override_rules(camp: Path, entry: str, key: str, words: tuple[str, ...]) -> None:
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write(f"[mass]\n{entry}\n")
    only_problem(camp, trial_file(camp, "trial.toml"), *words, line=18 if key == "mass" else 19, key=key)


def test_mach0_missing_and_negative_free_flight(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "mach0 = 1.8\n", "")
    replace_in(trial_file(camp, "trial.toml"), "free_flight_from_s = 0.01", "free_flight_from_s = -0.01")
    problems = validate_campaign(camp)
    assert len(problems) == 2, problems
    check(problems[0], trial_file(camp, "trial.toml"), "required", key="launch.mach0")
    check(problems[1], trial_file(camp, "trial.toml"), "negative", line=8, key="launch.free_flight_from_s")  # line 9 before


def test_mach0_in_m_per_s(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "mach0 = 1.8", "mach0 = 612.0")
    only_problem(camp, trial_file(camp, "trial.toml"), "implausible", "m/s", line=4, key="launch.mach0")


def test_bad_frame(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'frame = "body"', 'frame = "sensor"')
    only_problem(camp, trial_file(camp, "trial.toml"), '"body" or "raw"', "'sensor'", line=11, key="magnetometer.frame")


def test_singular_calibration(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'frame = "body"', 'frame = "raw"')
    replace_in(trial_file(camp, "trial.toml"), "[[1,0,0],[0,1,0],[0,0,1]]", "[[1,0,0],[0,1,0],[1,1,0]]")
    only_problem(camp, trial_file(camp, "trial.toml"), "singular", line=13, key="magnetometer.misalignment")


def test_zero_gain_is_singular(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'frame = "body"', 'frame = "raw"')
    replace_in(trial_file(camp, "trial.toml"), "gain = [1.0, 1.0, 1.0]", "gain = [1.0, 0.0, 1.0]")
    only_problem(camp, trial_file(camp, "trial.toml"), "singular", line=12, key="magnetometer.gain")


def test_calibration_wrong_shape(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "offset = [0.0, 0.0, 0.0]", 'offset = [0.0, "x"]')
    only_problem(camp, trial_file(camp, "trial.toml"), "3 finite numbers", line=14, key="magnetometer.offset")


def test_body_frame_with_calibration(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "offset = [0.0, 0.0, 0.0]", "offset = [0.1, 0.0, 0.0]")
    only_problem(camp, trial_file(camp, "trial.toml"), '"raw" only', key="magnetometer.frame")


def test_noise_must_be_positive(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "radar_m_s = 0.3", "radar_m_s = 0.0")
    only_problem(camp, trial_file(camp, "trial.toml"), "positive", line=16, key="noise.radar_m_s")


def test_truth_keys(camp: Path) -> None:
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write('[truth]\nV0 = 600.0\nalpha = 0.1\np0 = "fast"\n')
    problems = validate_campaign(camp)
    assert len(problems) == 2, problems
    check(problems[0], trial_file(camp, "trial.toml"), "unknown key", "'alpha0'", line=20, key="truth.alpha")
    check(problems[1], trial_file(camp, "trial.toml"), "finite number", line=21, key="truth.p0")


def test_unknown_key_in_trial_toml(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), "alpha0_deg = 4.0", "alpha_deg = 4.0")
    only_problem(camp, trial_file(camp, "trial.toml"), "unknown key", "'alpha0_deg'", line=5, key="launch.alpha_deg")


def test_unknown_table_in_trial_toml(camp: Path) -> None:
    with trial_file(camp, "trial.toml").open("a") as fh:
        fh.write("[lauch]\nmach0 = 2.0\n")
    only_problem(camp, trial_file(camp, "trial.toml"), "unknown key", "'launch'", line=18, key="lauch")


def test_every_problem_is_reported_at_once(camp: Path) -> None:
    replace_in(trial_file(camp, "trial.toml"), 'model = "C2"', 'model = "X"')
    set_line(trial_file(camp, "radar.csv", "case2"), 4, "oops,1")
    replace_in(camp / "campaign.toml", "north =", "nort =")
    problems = validate_campaign(camp)
    files = {Path(p.file).relative_to(camp).as_posix() for p in problems}
    assert files == {"campaign.toml", "trials/case1/trial.toml", "trials/case2/radar.csv"}
    with pytest.raises(InputError) as info:
        load_campaign(camp)
    assert info.value.problems == problems
    assert "trials/case2/radar.csv:4: time_s: not a number: 'oops'" in str(info.value)
