"""Property-based tests: bad plans, vehicles, coefficient, states and prior files give an
:class:`~bayesaero.errors.InputError` that names the file, the line or key and the rule —
never another exception (a traceback on the command line).

Each test starts from a valid file (a built-in one where there is one) and lets
hypothesis break it the way files get broken in practice: a key line lost in an edit, a
value of the wrong type (string, array, table, boolean, date), a physical quantity set to
0, negative, nan, inf or 1000 times too large (millimetres where metres are expected), an
unknown key, coefficient term or table, the file cut short, emptied, replaced by random
bytes, saved with a BOM or CRLF line ends. A mutation may be harmless (a comment line
deleted): then the file must load.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ holds campaign_factory

from campaign_factory import write_minimal_campaign  # noqa: E402
from mutations import load_or_refuse, toml_mutation  # noqa: E402

from bayesaero import tomlfile  # noqa: E402
from bayesaero.bayes.priors import load_prior_tables  # noqa: E402
from bayesaero.campaign import load_campaign  # noqa: E402
from bayesaero.dynamics import INITIAL_STATE_NAMES  # noqa: E402
from bayesaero.errors import InputError  # noqa: E402
from bayesaero.predict import cli_states, load_coefficients  # noqa: E402
from bayesaero.simulate import builtin_plan_path, load_plan  # noqa: E402
from bayesaero.vehicle import MODELS_DIR, PRIORS_FILE, SWEEPS_FOLDER, VEHICLE_FILE, load_vehicle  # noqa: E402

# BAYESAERO_PROPERTY_EXAMPLES=3000 searches deeper (a few minutes); 50 keeps the suite fast.
SETTINGS = settings(max_examples=int(os.environ.get("BAYESAERO_PROPERTY_EXAMPLES", 50)), deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# ------------------------------------------------------------------------ plans
RAW_TRIAL = """
frame = "raw"
gain = [2.0e4, 2.1e4, 1.9e4]
misalignment = [[1.0, 0.01, 0.0], [0.0, 1.0, -0.02], [0.01, 0.0, 1.0]]
offset = [0.1, -0.05, 0.02]
magnetometer_dropouts_s = [[0.12, 0.125]]
radar_dropouts_s = []
"""


def _plan_bases() -> dict[str, str]:
    bf = builtin_plan_path("basic-finner").read_text()
    # A plan whose first trial has a raw-frame magnetometer calibration and dropouts, so
    # that the calibration keys are mutated too.
    raw = bf.replace('noise_magnetometer = 1.0e-7\n', 'noise_magnetometer = 1.0e-7\n' + RAW_TRIAL, 1)
    return {"basic-finner": bf, "space-probe": builtin_plan_path("space-probe").read_text(), "raw": raw}


PLAN_BASES = _plan_bases()
PLAN_INSERTS = (
    'frame = "raw"', 'frame = "sensor"', "gain = [0.0, 1.0, 1.0]", "gain = [1.0, 1.0]",
    "misalignment = [[1, 0, 0], [1, 0, 0], [0, 0, 1]]", "offset = [1.0, 2.0]", 'model = "Z9"', 'id = "case1"',
    "magnetometer_dropouts_s = [[0.2, 0.1]]", "radar_dropouts_s = [0.1, 0.2]", "p0_rad_s = 1e400",
    "[coefficients.Clp]\nClp0 = 0.0\nClp1 = 0.0", "[coefficients.CD]\nCD0 = nan", '[atmosphere]\ntemperature_K = 15.0',
    "[earth_field]\nnorth = 0.0\neast = 0.0\ndown = 0.0", 'vehicle = "../basic_finner/vehicle.toml"', "spin_fraction = inf",
)



def assert_refused(load, path: Path, key: str, words: list[str]) -> None:
    """``load()`` raises InputError with a problem at ``key`` naming ``path``, a line and every word of the rule."""
    with pytest.raises(InputError) as exc:
        load()
    hits = [p for p in exc.value.problems if p.key == key]
    assert hits, exc.value.problems
    assert hits[0].file == str(path) and hits[0].line is not None
    for w in words:
        assert w in hits[0].rule, (w, hits[0])

def test_builtin_plans_load() -> None:
    """The starting points are valid (else every mutation would be refused trivially)."""
    for name, text in PLAN_BASES.items():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{name}.toml"
            path.write_text(text)
            plan = load_plan(path)
            assert len(plan.trials) == 5


@SETTINGS
@given(st.data())
def test_mutated_plans_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """A damaged plan loads, or is refused naming the plan (or its vehicle file), the line
    or key and the rule; no other exception escapes ``load_plan``."""
    text = PLAN_BASES[data.draw(st.sampled_from(sorted(PLAN_BASES)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.toml"
        bad = data.draw(toml_mutation(text, PLAN_INSERTS))
        plan = load_or_refuse(load_plan, path, bad, others=(MODELS_DIR / "basic_finner" / VEHICLE_FILE, MODELS_DIR / "space_probe" / VEHICLE_FILE))
        if plan is not None:
            assert plan.trials and all(np.all(np.isfinite(t.x0)) for t in plan.trials)
            for t in plan.trials:
                assert t.duration_s > 0 and t.radar_rate_hz > 0 and t.magnetometer_rate_hz > 0
                assert not t.calibration.is_singular


@pytest.mark.parametrize("old,new,key,words", [
    ("mach0 = 2.6", "mach0 = 2600.0", "trials.0.mach0", ["implausible"]),
    ("duration_s = 0.3", "duration_s = 0.0", "trials.0.duration_s", ["positive"]),
    ("noise_radar_m_s = 0.3", "noise_radar_m_s = -0.3", "trials.0.noise_radar_m_s", ["positive"]),
    ("radar_rate_hz = 500.0", 'radar_rate_hz = "fast"', "trials.0.radar_rate_hz", ["number"]),
    ('model = "B2"', 'model = "Z9"', "trials.0.model", ["unknown model", "Z9"]),
    ("gain = [2.0e4, 2.1e4, 1.9e4]", "gain = [0.0, 2.1e4, 1.9e4]", "trials.0.gain", ["singular"]),
    ("misalignment = [[1.0, 0.01, 0.0], [0.0, 1.0, -0.02], [0.01, 0.0, 1.0]]",
     "misalignment = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]", "trials.0.misalignment", ["singular"]),
    ("offset = [0.1, -0.05, 0.02]", "offset = [0.1, nan, 0.02]", "trials.0.offset", ["finite"]),
    ("gain = [2.0e4, 2.1e4, 1.9e4]", "gain = [2.0e4, 2.1e4]", "trials.0.gain", ["3 finite numbers"]),
    ("magnetometer_dropouts_s = [[0.12, 0.125]]", "magnetometer_dropouts_s = [[0.125, 0.12]]",
     "trials.0.magnetometer_dropouts_s", ["start < end"]),
    ("north = 2.10e-5", "north = 0.0\nbogus = 1", "earth_field.bogus", ["unknown key"]),
    ('vehicle = "basic_finner"', 'vehicle = "basic_finer"', "vehicle", ["not found"]),
    ("density_kg_m3 = 1.225", "density_kg_m3 = 1225.0", "atmosphere.density_kg_m3", ["implausible"]),
])
def test_plan_refusals_name_the_key_and_rule(tmp_path: Path, old: str, new: str, key: str, words: list[str]) -> None:
    """Typical plan mistakes: each is refused with the plan's path, the key's line and the rule."""
    text = PLAN_BASES["raw"]
    assert old in text
    path = tmp_path / "plan.toml"
    path.write_text(text.replace(old, new, 1))
    assert_refused(lambda: load_plan(path), path, key, words)


# ------------------------------------------------------------------------ vehicles
VEHICLE_BASES = {name: (MODELS_DIR / name / VEHICLE_FILE).read_text() for name in ("basic_finner", "space_probe")}
VEHICLE_INSERTS = (
    "[models.Z9]\nmass_kg = 345.2\nxcg_from_nose_m = 0.17\nIx = 4.1e-5\nIy = 1.7e-3\nIz = 1.7e-3",
    "[models.Z9]\nmass_kg = 0.345\nxcg_from_nose_m = 0.17\nIx = 41.0\nIy = 1.7e-3\nIz = 1.7e-3",
    "[models.Z9]\nmass_kg = 0.345\nxcg_from_nose_m = 0.17\nIx = 4.1e-3\nIy = 1.7e-3\nIz = 1.7e-3",
    "[models.Z9]", "[models]", "models = 3", "[reference]", "diameter_m = 28.0", "length_m = 280.3",
    "[envelope.Cmq]\nlower = 2.0\nupper = -2.0", "[envelope.CX]\nlower = -2.0\nupper = 2.0", "[envelope]\nCmq = 1.0",
    "[envelope.Cmq]\nmach = [1.0, 2.0]\nlower = [-2.0]\nupper = 2.0", "[fit]\nparameters = [\"CD0\", \"CX9\"]",
    "[fit]\nparameters = \"CD0\"", "[coefficients.Cmq]\nspline_from_deg = 95.0", "mach_ref = nan",
    'description = ["a", "b"]',
)


@SETTINGS
@given(st.data())
def test_mutated_vehicles_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """A damaged vehicle description loads, or is refused naming the file, the line or key
    and the rule (plausibility included: a diameter in millimetres names ``diameter_m``)."""
    text = VEHICLE_BASES[data.draw(st.sampled_from(sorted(VEHICLE_BASES)))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vehicle.toml"
        vehicle = load_or_refuse(load_vehicle, path, data.draw(toml_mutation(text, VEHICLE_INSERTS)))
        if vehicle is not None:
            assert vehicle.models and 0.002 <= vehicle.diameter_m <= 1.0
            for m in vehicle.models.values():
                assert 0 < m.mass_kg and 0 < m.Ix and 0 < m.Iy and 0 < m.Iz
            assert all(np.isfinite(vehicle.aero.vector))


@pytest.mark.parametrize("name,old,new,key,words", [
    ("basic_finner", "diameter_m = 0.028", "diameter_m = 28.0", "reference.diameter_m", ["millimetres"]),
    ("basic_finner", "length_m = 0.2803\n# Moment", "length_m = 280.3\n# Moment", "reference.length_m", ["millimetres"]),
    ("basic_finner", "diameter_m = 0.028", "diameter_m = 0.0", "reference.diameter_m", ["positive"]),
    ("basic_finner", "mass_kg = 0.3456", "mass_kg = 345.6", "models.A2.mass_kg", ["grams"]),
    ("basic_finner", "mass_kg = 0.3456", "mass_kg = nan", "models.A2.mass_kg", ["finite"]),
    ("basic_finner", "Ix = 4.14e-5", "Ix = 4.14e-2", "models.A2.Ix", ["g cm^2"]),
    ("basic_finner", "Iy = 1.76e-3", "Iy = -1.76e-3", "models.A2.Iy", ["positive"]),
    ("basic_finner", "cant_deg = 2.0", "cant_deg = 200.0", "models.C2.cant_deg", ["implausible"]),
    ("basic_finner", "CD0 = 1.30", "CD0 = inf", "coefficients.CD.CD0", ["finite"]),
    ("basic_finner", "Cma2 = -6.62", "Cma9 = -6.62", "coefficients.Cma.Cma9", ["unknown term"]),
    ("space_probe", "diameter_m = 0.08002\nlength_m = 0.04574\nxcg", "diameter_m = 80.02\nlength_m = 0.04574\nxcg",
     "reference.diameter_m", ["millimetres"]),
    ("space_probe", "lower = -2.0", "lower = 3.0", "envelope.Cmq", ["lower < upper"]),
    ("space_probe", "[envelope.Cmq]", "[envelope.CLa]", "envelope.CLa", ["no coefficient table"]),
])
def test_vehicle_refusals_name_the_key_and_rule(tmp_path: Path, name: str, old: str, new: str, key: str, words: list[str]) -> None:
    """Unit slips and impossible values in a vehicle description: refused with the key's line and the rule."""
    text = VEHICLE_BASES[name]
    assert old in text
    path = tmp_path / "v.toml"
    path.write_text(text.replace(old, new, 1))
    assert_refused(lambda: load_vehicle(path), path, key, words)


# ------------------------------------------------------------------------ predict inputs
@functools.cache
def _campaign():
    """A small valid campaign (trials case1, case2 of the Basic Finner), loaded once."""
    with tempfile.TemporaryDirectory() as tmp:
        return load_campaign(write_minimal_campaign(Path(tmp) / "camp", n_radar=20, n_magnetometer=40))


def _coefficient_text() -> str:
    v = load_vehicle("basic_finner")
    return tomlfile.dumps(v.aero.to_toml())


COEFFICIENT_INSERTS = ("[coefficients.CLb]\nCLb0 = 1.0", "[coefficients.Cma]\nCma0 = 1.0", "Clp5 = 1.0", "Cmq0 = 2.0",
                       "[coefficients.CD]\nmach_ref = 1e400", "Da = 1.0", "[coefficients.Cmq]\nDa = 1.0")


def _states_text(campaign) -> str:
    x0 = (612.0, 0.05, 0.01, 20.0, 0.5, -0.5, 0.1, 0.01, 0.02)
    return tomlfile.dumps({tid: dict(zip(INITIAL_STATE_NAMES, x0)) for tid in campaign.trials})


STATES_INSERTS = ("[case9]\nV0 = 1.0", "V0 = 1.0", "case1 = 3", "[case1.V0]\nestimate = 1.0", "bogus = 1.0")


@SETTINGS
@given(st.data())
def test_mutated_coefficient_files_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """``bayesaero predict --coefficients``: a damaged coefficient file loads (with finite
    weights of the vehicle only) or is refused with file, line or key and rule."""
    campaign = _campaign()
    text = _coefficient_text()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "coefficients.toml"
        desc = load_or_refuse(lambda p: load_coefficients(p, campaign), path, data.draw(toml_mutation(text, COEFFICIENT_INSERTS)))
        if desc is not None:
            assert set(desc.parameter_names) <= set(campaign.vehicle.aero.parameter_names)
            assert np.all(np.isfinite(desc.vector))


@SETTINGS
@given(st.data())
def test_mutated_states_files_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """``bayesaero predict --states FILE.toml``: a damaged states file gives the initial
    state of every trial (finite numbers) or is refused with file, line or key and rule."""
    campaign = _campaign()
    text = _states_text(campaign)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "states.toml"
        states = load_or_refuse(lambda p: cli_states(str(p), campaign), path, data.draw(toml_mutation(text, STATES_INSERTS)))
        if states is not None:
            assert set(states) == set(campaign.trials)
            assert all(x.shape == (9,) and np.all(np.isfinite(x)) for x in states.values())


def _estimates_json(campaign) -> str:
    x0 = (612.0, 0.05, 0.01, 20.0, 0.5, -0.5, 0.1, 0.01, 0.02)
    return json.dumps({"strategy": "multiple", "trials": {
        tid: {n: {"estimate": v, "sd": 0.1} for n, v in zip(INITIAL_STATE_NAMES, x0)} for tid in campaign.trials}}, indent=1)


@st.composite
def json_mutation(draw: st.DrawFn, text: str) -> bytes:
    data = text.encode()
    kind = draw(st.sampled_from(["truncate", "random_file", "insert_bytes", "wrong_value", "delete_line", "bom"]))
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data) - 1))]
    if kind == "random_file":
        return draw(st.binary(max_size=100))
    if kind == "insert_bytes":
        at = draw(st.integers(0, len(data)))
        return data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    if kind == "bom":
        return b"\xef\xbb\xbf" + data
    lines = text.split("\n")
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "delete_line":
        del lines[i]
    else:
        lines[i] = re.sub(r'(:\s*)([^,{\[]+|\{\})', lambda m: m.group(1) + draw(st.sampled_from(
            ['"x"', "[]", "{}", "null", "true", "NaN", "Infinity", "1e999", "[1, 2]", '{"estimate": "x"}'])), lines[i], count=1)
    return "\n".join(lines).encode()


@SETTINGS
@given(st.data())
def test_mutated_estimates_json_is_refused_with_file_and_rule(data: st.DataObject) -> None:
    """``--states estimates.json``: a damaged results file gives finite initial states or
    an InputError naming the file (JSON has no line numbers in our messages: the key)."""
    campaign = _campaign()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "estimates.json"
        raw = data.draw(json_mutation(_estimates_json(campaign)))
        path.write_bytes(raw)
        try:
            states = cli_states(str(path), campaign)
        except InputError as exc:
            assert exc.problems and all(p.file == str(path) and p.rule for p in exc.problems), exc.problems
        else:
            assert set(states) == set(campaign.trials)
            assert all(np.all(np.isfinite(x)) for x in states.values())


def test_missing_files_are_refused(tmp_path: Path) -> None:
    """A path that does not exist (or is a folder) is refused naming it, for every reader."""
    campaign = _campaign()
    for path in (tmp_path / "nope.toml", tmp_path):
        for load in (load_plan, load_vehicle, lambda p: load_coefficients(p, campaign), lambda p: cli_states(str(p), campaign),
                     lambda p: cli_states(str(p) + ".json", campaign), load_prior_tables):
            with pytest.raises(InputError) as exc:
                load(path)
            assert all(str(path) in p.file for p in exc.value.problems), exc.value.problems


# ------------------------------------------------------------------------ priors
PRIOR_BASE = (MODELS_DIR / "basic_finner" / PRIORS_FILE).read_text()
PRIOR_INSERTS = (
    "[curves.CX]\nmach = [1.0]\nvalue = [1.0]\nwidth = 1.0", "[curves.Cma]\nmach = [1.0, 2.0]\nvalue = [-20.0]\nwidth = 1.0",
    "xcg_from_nose_m = 0.2", "uncorrelated_fraction = 0.0", "correlation_mach = 0.0", "min_relative_width = -1.0",
    "width = 0.0", "mach = []", "[curves]", "curves = 1", "bogus = 1.0", 'source = 3', "alpha_t_deg = 95.0",
)


@SETTINGS
@given(st.data())
def test_mutated_prior_files_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """A damaged prior file (``[curves.<C>]`` tables) loads, or is refused naming the file,
    the line or key and the rule; the curves it gives can be projected on the weights."""
    from bayesaero.bayes.priors import FlightEnvelope, curve_prior, default_aero_prior

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "priors.toml"
        tables = load_or_refuse(load_prior_tables, path, data.draw(toml_mutation(PRIOR_BASE, PRIOR_INSERTS)))
        if tables is not None:
            v = load_vehicle("basic_finner")
            env = FlightEnvelope(1.5, 2.9)
            prior = default_aero_prior(v.aero, env)
            for c, table in tables.items():
                prior = curve_prior(prior, v.aero, v, c, table, env)
            assert np.all(np.isfinite(prior.mean)) and np.all(np.isfinite(prior.cov))


@pytest.mark.parametrize("old,new,key,words", [
    ("[curves.Cmq]", "[curves.Cmx]", "curves.Cmx", ["unknown coefficient"]),
    ("width = [35.67", "widths = [35.67", "curves.Cmq.width", ["required key is missing"]),
    ("value = [-427.81, ", "value = [", "curves.Cmq.value", ["as many as mach"]),
    ("width = [35.67", "width = [-35.67", "curves.Cmq.width", ["implausible"]),
    ("mach = [0.50", "mach = [nan", "curves.Cmq.mach", ["finite numbers"]),
    ("value = [-427.81", "value = [-427810000.0", "curves.Cmq.value", ["implausible"]),
    ("correlation_mach = 0.5", "correlation_mach = 0.0", "curves.Cmq.correlation_mach", ["implausible"]),
    ("correlation_mach = 0.5", "uncorrelated_fraction = 0", "curves.Cmq.uncorrelated_fraction", ["implausible"]),
    ("correlation_mach = 0.5", "xcg_from_nose_m = 0.17", "curves.Cmq.xcg_from_nose_m", ["Cma curves only"]),
    ("alpha_t_deg = 0.0", "alpha_t = 0.0", "curves.Cmq.alpha_t", ["unknown key"]),
    ("alpha_t_deg = 0.0", 'alpha_t_deg = "0"', "curves.Cmq.alpha_t_deg", ["must be a number"]),
])
def test_prior_refusals_name_the_key_and_rule(tmp_path: Path, old: str, new: str, key: str, words: list[str]) -> None:
    """Typical prior-file mistakes: each is refused with the file, the key's line and the rule."""
    assert old in PRIOR_BASE
    path = tmp_path / "priors.toml"
    path.write_text(PRIOR_BASE.replace(old, new, 1))
    assert_refused(lambda: load_prior_tables(path), path, key, words)


def test_states_and_coefficient_refusals_name_the_key(tmp_path: Path) -> None:
    """A nan initial state, a missing trial and an unknown term are named by key and line."""
    campaign = _campaign()
    path = tmp_path / "states.toml"
    text = _states_text(campaign)
    path.write_text(text.replace("V0 = 612.0", "V0 = nan", 1).replace("[case2]", "[case3]"))
    with pytest.raises(InputError) as exc:
        cli_states(str(path), campaign)
    where = {(p.key, p.line) for p in exc.value.problems}
    assert ("case1.V0", 2) in where and ("case2", None) in where, where
    path = tmp_path / "c.toml"
    path.write_text(_coefficient_text().replace("CD0 = 1.3", "CD7 = 1.3"))
    with pytest.raises(InputError) as exc:
        load_coefficients(path, campaign)
    assert [(p.key, p.line) for p in exc.value.problems] == [("coefficients.CD.CD7", 2)]


def test_builtin_prior_file_loads() -> None:
    """The built-in prior file is valid."""
    assert set(load_prior_tables(MODELS_DIR / "basic_finner" / PRIORS_FILE)) == {"Cmq"}


# ------------------------------------------------------------------------ sweeps
SWEEP_INSERTS = ('baseline = ["baseline"]', 'baseline = "nope"', "seed = -1", "draws = 0", "chains = 1.5", 'method = "mcmc"',
                 'priors = "no/such/file.toml"', 'priors = "a\u0000b"', "prior_width_scale = 0.0", "nu = -4.0",
                 "hierarchical = 1", 'likelihood = "cauchy"', 'parameters = "CD0"', 'name = "../x"', "[[variant]]",
                 'name = "baseline"', "[variant]", "bogus = 1")


@SETTINGS
@given(st.data())
def test_mutated_sweep_files_are_refused_with_file_line_and_rule(data: st.DataObject) -> None:
    """``bayesaero sensitivity --sweep``: a damaged sweep file loads (variants with safe
    names, positive scales) or is refused with file, line or key and rule."""
    from bayesaero.bayes.sweep import load_sweep

    text = (MODELS_DIR / "basic_finner" / SWEEPS_FOLDER / "prior_sensitivity.toml").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sweep.toml"
        sweep = load_or_refuse(load_sweep, path, data.draw(toml_mutation(text, SWEEP_INSERTS)))
        if sweep is not None:
            assert sweep.variants and sweep.baseline in {v.name for v in sweep.variants}
            assert all(v.prior_width_scale > 0 and "/" not in v.name for v in sweep.variants)


# ------------------------------------------------------------------------ never evaluated
def test_files_are_data_never_code(tmp_path: Path) -> None:
    """Expressions in a file are refused as "not a number", never evaluated (no eval, no sympify)."""
    marker = tmp_path / "evaluated"
    code = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    text = VEHICLE_BASES["basic_finner"].replace("CD0 = 1.30", f'CD0 = "{code}"')
    path = tmp_path / "v.toml"
    path.write_text(text)
    with pytest.raises(InputError, match="CD0"):
        load_vehicle(path)
    path.write_text(_coefficient_text().replace("CD0 = 1.3", 'CD0 = "1 + 0.3"'))
    with pytest.raises(InputError, match="CD0"):
        load_coefficients(path)
    assert not marker.exists()
    sources = Path(__file__).resolve().parents[2] / "bayesaero"
    for module in ("tomlfile.py", "vehicle.py", "simulate.py", "predict.py", "atmosphere.py", "aero.py",
                   "bayes/priors.py", "campaign/reader.py", "campaign/csvfile.py"):
        body = (sources / module).read_text()
        for word in ("eval(", "exec(", "sympify", "parse_expr", "pickle"):
            assert word not in body, (module, word)
