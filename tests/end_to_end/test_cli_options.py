"""Bad command-line options and bad input files, for every subcommand: exit status 2 and a
message naming the option (or file) and the rule, never a Python traceback.

Option values are checked by argparse ``type=`` validators (``bayesaero.cli``:
``positive_int``, ``seed_int``, ``gamma_bound``, ``name_list``, ``output_list``,
``existing_file``, ``out_folder``); names that need the campaign (parameters, trials) are
checked by the commands before any computation. Property-based tests (hypothesis) show
that the validators accept exactly the valid values and refuse the rest by name.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ holds mutations

from campaign_factory import PLAN_HEADER, plan_trial  # noqa: E402
from mutations import toml_mutation  # noqa: E402

from bayesaero.cli import MAX_SEED, build_parser, main  # noqa: E402
from bayesaero.vehicle import MODELS_DIR, VEHICLE_FILE  # noqa: E402

# BAYESAERO_PROPERTY_EXAMPLES=1000 searches deeper; the defaults keep the file near 10 s.
EXAMPLES = int(os.environ.get("BAYESAERO_PROPERTY_EXAMPLES", 40))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FILE_SETTINGS = settings(SETTINGS, max_examples=max(1, EXAMPLES * 5 // 8))  # each example may run a command

TINY_PLAN = PLAN_HEADER + plan_trial(
    "a", "C2", 1.8, alpha0_deg=3.0, free_flight_from_s=0.01, duration_s=0.1, radar_rate_hz=1000.0,
    magnetometer_rate_hz=2000.0) + plan_trial(
    "b", "D2", 2.6, alpha0_deg=2.0, free_flight_from_s=0.01, duration_s=0.1, radar_rate_hz=1000.0,
    magnetometer_rate_hz=2000.0, frame="raw", gain=[2.0e4, 2.1e4, 1.9e4],
    misalignment=[[1.0, 0.01, 0.0], [0.0, 1.0, -0.02], [0.01, 0.0, 1.0]], offset=[0.1, -0.05, 0.02])


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a tiny simulated campaign ``camp`` (trials a, b), its plan, a plain
    file ``afile`` and a JSON file that is not an estimates.json."""
    root = tmp_path_factory.mktemp("options")
    (root / "plan.toml").write_text(TINY_PLAN)
    assert main(["simulate", str(root / "plan.toml"), "--out", str(root / "camp")]) == 0
    (root / "afile").write_text("not a folder\n")
    (root / "list.json").write_text('{"trials": [1, 2]}\n')
    return root


def run(capsys: pytest.CaptureFixture, argv: list[str]) -> tuple[int, str]:
    """Exit status and stderr of ``bayesaero ARGV`` (argparse errors exit via SystemExit)."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def assert_refused(capsys: pytest.CaptureFixture, argv: list[str], *words: str) -> str:
    code, err = run(capsys, argv)
    assert code == 2, (argv, code, err)
    assert "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


# (argv from the fixture folder, words the message must hold: the option or file, and the rule)
CASES: list[tuple[str, Callable[[Path], list[str]], tuple[str, ...]]] = [
    # sample: counts and seeds
    ("draws-zero", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--draws", "0"], ("--draws", "positive integer")),
    ("draws-negative", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--draws=-5"], ("--draws", "positive integer")),
    ("draws-float", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--draws", "1.5"], ("--draws", "positive integer")),
    ("tune-negative", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--tune=-1"], ("--tune", ">= 0")),
    ("chains-zero", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--chains", "0"], ("--chains", "positive integer")),
    ("cores-zero", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--cores", "0"], ("--cores", "positive integer")),
    ("predictive-negative", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--predictive=-2"], ("--predictive", ">= 0")),
    ("seed-negative", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--seed=-1"], ("--seed", "0 to")),
    ("seed-huge", lambda r: ["simulate", f"{r}/plan.toml", "--out", f"{r}/o", "--seed", str(2**40)], ("--seed", "0 to")),
    ("seed-text", lambda r: ["demo", "--out", f"{r}/o", "--seed", "abc"], ("--seed", "integer")),
    ("sampler-unknown", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--sampler", "emcee"], ("--sampler", "invalid choice")),
    ("sample-parameters", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--parameters", "CD0,XX9"], ("--parameters", "XX9")),
    ("init-missing", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--init", f"{r}/nope.json"], ("--init", "not found")),
    ("init-not-json", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--init", f"{r}/plan.toml",
                                 "--parameters", "CD0"], ("plan.toml", "--init", "not valid JSON")),
    ("init-wrong-shape", lambda r: ["sample", f"{r}/camp", "--out", f"{r}/o", "--init", f"{r}/list.json",
                                    "--parameters", "CD0"], ("list.json", "--init", "trials")),
    # identifiability: bounds, names, outputs, trials
    ("gamma-negative", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--gamma-max=-5"], ("--gamma-max", ">= 1")),
    ("gamma-zero", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--gamma-max", "0"], ("--gamma-max", ">= 1")),
    ("gamma-nan", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--gamma-max", "nan"], ("--gamma-max", "finite")),
    ("gamma-inf", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--gamma-max", "inf"], ("--gamma-max", "finite")),
    ("parameters-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--parameters", "CD0,XX9"],
     ("--parameters", "unknown parameter 'XX9'")),
    ("parameters-empty", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--parameters", ","], ("--parameters", "empty")),
    ("parameters-twice", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--parameters", "CD0,CD0"],
     ("--parameters", "twice")),
    ("parameters-stage", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--stage", "aero", "--parameters", "V0"],
     ("--parameters", "stage 'aero'")),
    ("prior-known-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--prior-known", "CX1"],
     ("--prior-known", "unknown parameter 'CX1'")),
    ("outputs-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--outputs", "radar,sonar"],
     ("--outputs", "unknown output 'sonar'")),
    ("outputs-empty", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--outputs", ""], ("--outputs", "empty")),
    ("trials-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--trials", "a,zz"], ("--trials", "no trial 'zz'")),
    ("stage-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--stage", "both"], ("--stage", "invalid choice")),
    ("normalization-unknown", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--normalization", "max"],
     ("--normalization", "invalid choice")),
    ("ident-coefficients-missing", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/no.toml"],
     ("--coefficients", "not found")),
    ("ident-states-folder", lambda r: ["identifiability", f"{r}/camp", "--out", f"{r}/o", "--states", f"{r}/camp"],
     ("--states", "must be a file")),
    # fit
    ("fit-parameters", lambda r: ["fit", f"{r}/camp", "--out", f"{r}/o", "--parameters", "CD0,XX9"], ("--parameters", "XX9")),
    ("fit-single-weights", lambda r: ["fit", f"{r}/camp", "--out", f"{r}/o", "--strategy", "single", "--parameters", "CD0"],
     ("--parameters", "coefficient 'CD0'")),
    ("fit-strategy", lambda r: ["fit", f"{r}/camp", "--out", f"{r}/o", "--strategy", "joint"], ("--strategy", "invalid choice")),
    ("fit-parameters-gap", lambda r: ["fit", f"{r}/camp", "--out", f"{r}/o", "--parameters", "CD0,,CD1"], ("--parameters", "empty")),
    # predict
    ("coefficients-missing", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/no.toml"],
     ("--coefficients", "not found")),
    ("coefficients-folder", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/camp"],
     ("--coefficients", "must be a file")),
    ("coefficients-wrong-file", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/plan.toml"],
     ("plan.toml", "coefficients")),
    ("states-missing", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/camp/truth.toml",
                                  "--states", f"{r}/no.toml"], ("--states", "not found")),
    ("states-wrong-file", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/camp/truth.toml",
                                     "--states", f"{r}/plan.toml"], ("plan.toml", "a: no initial state")),
    ("states-wrong-json", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o", "--coefficients", f"{r}/camp/truth.toml",
                                     "--states", f"{r}/list.json"], ("list.json", "trials")),
    # sensitivity (prior-sensitivity sweep)
    ("sweep-missing", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--sweep", f"{r}/no.toml"], ("--sweep", "not found")),
    ("sweep-wrong-file", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--sweep", f"{r}/plan.toml"],
     ("plan.toml", "unknown key")),
    ("sweep-cores", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--sweep", f"{r}/plan.toml", "--cores", "0"],
     ("--cores", "positive integer")),
    ("sensitivity-neither", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o"],
     ("command line", "--sweep FILE", "--leave-one-out")),
    ("sensitivity-both", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--sweep", f"{r}/plan.toml",
                                    "--leave-one-out"], ("command line", "either --sweep")),
    ("sweep-with-loo-option", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--sweep", f"{r}/plan.toml",
                                         "--method", "nuts"], ("--method", "belongs to --leave-one-out")),
    ("sensitivity-scheduler", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--leave-one-out",
                                         "--scheduler", "my cluster"], ("--scheduler", "'local', 'none'")),
    ("loo-fraction", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--leave-one-out",
                                "--condition-fraction", "1.5"], ("--condition-fraction", "(0, 1]")),
    ("loo-parameters", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--leave-one-out",
                                  "--parameters", "CD0,XX9"], ("--parameters", "XX9")),
    ("loo-method", lambda r: ["sensitivity", f"{r}/camp", "--out", f"{r}/o", "--leave-one-out", "--method", "vi"],
     ("--method", "invalid choice")),
    # simulate, check, demo: paths
    ("plan-missing", lambda r: ["simulate", f"{r}/no.toml", "--out", f"{r}/o"], ("plan", "not found")),
    ("plan-folder", lambda r: ["simulate", f"{r}/camp", "--out", f"{r}/o"], ("plan", "must be a file")),
    ("plan-and-builtin", lambda r: ["simulate", f"{r}/plan.toml", "--builtin", "space-probe", "--out", f"{r}/o"], ("--builtin",)),
    ("builtin-unknown", lambda r: ["simulate", "--builtin", "apollo", "--out", f"{r}/o"], ("--builtin", "invalid choice")),
    ("out-is-file", lambda r: ["simulate", f"{r}/plan.toml", "--out", f"{r}/afile"], ("--out", "must be a folder")),
    ("out-under-file", lambda r: ["simulate", f"{r}/plan.toml", "--out", f"{r}/afile/sub"], ("--out", "is a file")),
    ("out-empty", lambda r: ["predict", f"{r}/camp", "--coefficients", f"{r}/camp/truth.toml", "--out", ""], ("--out", "empty")),
    ("out-not-empty", lambda r: ["simulate", f"{r}/plan.toml", "--out", f"{r}/camp"], ("--out", "--force")),
    ("demo-out-file", lambda r: ["demo", "--out", f"{r}/afile"], ("--out", "must be a folder")),
    ("check-missing", lambda r: ["check", f"{r}/nope"], ("nope", "not found")),
    ("check-file", lambda r: ["check", f"{r}/afile"], ("afile", "must be a folder")),
    ("fit-campaign-missing", lambda r: ["fit", f"{r}/nope", "--out", f"{r}/o"], ("nope", "not found")),
    ("sample-campaign-file", lambda r: ["sample", f"{r}/plan.toml", "--out", f"{r}/o", "--parameters", "CD0"],
     ("plan.toml", "must be a folder")),
    ("predict-campaign-missing", lambda r: ["predict", f"{r}/nope", "--coefficients", f"{r}/camp/truth.toml", "--out", f"{r}/o"],
     ("nope", "not found")),
    ("unknown-option", lambda r: ["check", f"{r}/camp", "--verbse"], ("--verbse", "unrecognized")),
    ("missing-required", lambda r: ["predict", f"{r}/camp", "--out", f"{r}/o"], ("--coefficients", "required")),
]


@pytest.mark.parametrize("name,argv,words", CASES, ids=[c[0] for c in CASES])
def test_bad_options_exit_2_naming_the_option_and_rule(root: Path, capsys, tmp_path: Path, name: str, argv,
                                                      words: tuple[str, ...]) -> None:
    """Each bad option (or path given to one) exits with status 2, a message naming the
    option or file and the rule, and no traceback."""
    out = str(tmp_path / "o")
    assert_refused(capsys, [out if a == f"{root}/o" else a for a in argv(root)], *words)


# ------------------------------------------------------------------------ properties
def _int_or_none(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None


def _float_or_none(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


#: option -> (subcommand prefix, rule as an oracle: is the text a valid value?)
NUMERIC_OPTIONS: dict[str, tuple[list[str], Callable[[str], bool]]] = {
    "--draws": (["sample", "C"], lambda t: (v := _int_or_none(t)) is not None and v >= 1),
    "--chains": (["sample", "C"], lambda t: (v := _int_or_none(t)) is not None and v >= 1),
    "--cores": (["sample", "C"], lambda t: (v := _int_or_none(t)) is not None and v >= 1),
    "--tune": (["sample", "C"], lambda t: (v := _int_or_none(t)) is not None and v >= 0),
    "--predictive": (["sample", "C"], lambda t: (v := _int_or_none(t)) is not None and v >= 0),
    "--seed": (["simulate", "--builtin", "space-probe"], lambda t: (v := _int_or_none(t)) is not None and 0 <= v <= MAX_SEED),
    "--gamma-max": (["identifiability", "C"], lambda t: (v := _float_or_none(t)) is not None and math.isfinite(v) and v >= 1),
    "--target-accept": (["sample", "C"], lambda t: (v := _float_or_none(t)) is not None and 0 < v < 1),
}
FLOAT_OPTIONS = ("--gamma-max", "--target-accept")

VALUE_TEXT = st.one_of(
    st.integers(-10**12, 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", " ", "0", "-0", "1", "1.0", "1e3", " 3 ", "0x10", "nan", "-inf", "1_000", "２", "++1", "4294967296"]),
    st.text(max_size=8),
)


@SETTINGS
@given(option=st.sampled_from(sorted(NUMERIC_OPTIONS)), text=VALUE_TEXT)
def test_numeric_options_accept_exactly_the_valid_values(root: Path, capsys, option: str, text: str) -> None:
    """For any text given to a count, seed or bound option: a valid value parses (the
    command is not run here), anything else exits 2 naming the option and the rule."""
    prefix, valid = NUMERIC_OPTIONS[option]
    argv = [str(root / "camp") if a == "C" else a for a in prefix] + ["--out", str(root / "o"), f"{option}={text}"]
    if valid(text):
        args = build_parser().parse_args(argv)
        assert getattr(args, option[2:].replace("-", "_")) == (float(text) if option in FLOAT_OPTIONS else int(text))
    else:
        assert_refused(capsys, argv, f"argument {option}", "must be")


OUTPUT_NAMES = ["radar", "magnetometer", "hx", "hy", "hz"]


@SETTINGS
@given(st.lists(st.sampled_from(OUTPUT_NAMES + ["sonar", "", " radar ", "RADAR", "h x", "gps"]), max_size=5))
def test_outputs_accept_exactly_known_unique_names(root: Path, capsys, names: list[str]) -> None:
    """``--outputs``: a comma list of known, distinct output names parses; anything else
    (unknown, empty item, repeated) exits 2 naming ``--outputs``."""
    text = ",".join(names)
    argv = ["identifiability", str(root / "camp"), "--out", str(root / "o"), f"--outputs={text}"]
    stripped = [n.strip() for n in names]
    if stripped and all(n in OUTPUT_NAMES for n in stripped) and len(set(stripped)) == len(stripped):
        assert build_parser().parse_args(argv).outputs == text
    else:
        assert_refused(capsys, argv, "argument --outputs")


IDENT = st.text(alphabet="abcdefghijklmnopqrstuvwxyzCDLmaqp0123456789_", min_size=1, max_size=6)


@SETTINGS
@given(known=st.lists(st.sampled_from(["CD0", "Cma0", "Cmq1", "V0", "a.p0"]), unique=True, max_size=3),
       unknown=IDENT.filter(lambda n: n not in {"CD0", "Cma0", "Cmq1", "V0"}),
       option=st.sampled_from(["--parameters", "--prior-known", "--trials"]))
def test_unknown_names_are_refused_before_any_computation(root: Path, capsys, known: list[str], unknown: str, option: str) -> None:
    """An unknown parameter or trial name (among known ones) exits 2 naming the option
    and the unknown name; the analysis is not started."""
    from bayesaero.dynamics import INITIAL_STATE_NAMES
    from bayesaero.vehicle import load_vehicle

    names = ["a", "b"] if option == "--trials" else known
    if unknown in names or unknown in INITIAL_STATE_NAMES or unknown in load_vehicle("basic_finner").aero.parameter_names:
        return
    text = ",".join(names + [unknown])
    assert_refused(capsys, ["identifiability", str(root / "camp"), "--out", str(root / "o"), option, text], option, repr(unknown))
    assert not (root / "o").exists()


@FILE_SETTINGS
@given(st.data())
def test_broken_plan_files_exit_2_or_simulate(root: Path, capsys, data: st.DataObject) -> None:
    """``bayesaero simulate PLAN`` with a damaged plan: it simulates (exit 0; 3 when the
    flight cannot be integrated), or exits 2 with messages naming the plan (or the vehicle
    file) — never a traceback."""
    with tempfile.TemporaryDirectory() as tmp:
        plan = Path(tmp) / "plan.toml"
        plan.write_bytes(data.draw(toml_mutation(TINY_PLAN)))
        code, err = run(capsys, ["simulate", str(plan), "--out", str(Path(tmp) / "out")])
        assert code in (0, 2, 3), (code, err)
        assert "Traceback" not in err
        if code == 2:
            assert err.strip() and all(line.startswith((str(plan), str(Path(__file__).resolve().parents[2] / "models")))
                                       for line in err.strip().splitlines()), err


@FILE_SETTINGS
@given(st.data())
def test_broken_coefficient_files_exit_2_or_predict(root: Path, capsys, data: st.DataObject) -> None:
    """``bayesaero predict --coefficients FILE`` with a damaged file: it predicts (0, or 3
    when the coefficients make the flight impossible to integrate) or exits 2 naming the file."""
    text = (root / "camp" / "truth.toml").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        coefficients = Path(tmp) / "coefficients.toml"
        coefficients.write_bytes(data.draw(toml_mutation(text)))
        code, err = run(capsys, ["predict", str(root / "camp"), "--coefficients", str(coefficients), "--out", str(Path(tmp) / "out")])
        assert code in (0, 2, 3), (code, err)
        assert "Traceback" not in err
        if code == 2:
            assert err.strip() and all(line.startswith(str(coefficients)) for line in err.strip().splitlines()), err


def test_broken_vehicle_of_a_campaign_exits_2(root: Path, capsys, tmp_path: Path) -> None:
    """A campaign whose vehicle file (beside campaign.toml) has a diameter in millimetres:
    every command that reads the campaign exits 2 naming that file, key and rule."""
    camp = Path(shutil.copytree(root / "camp", tmp_path / "camp"))
    vehicle = (MODELS_DIR / "basic_finner" / VEHICLE_FILE).read_text()
    (camp / "basic_finner.toml").write_text(vehicle.replace("diameter_m = 0.028", "diameter_m = 28.0"))
    for argv in (["check", str(camp)], ["fit", str(camp), "--out", str(tmp_path / "o1")],
                 ["identifiability", str(camp), "--out", str(tmp_path / "o2")],
                 ["predict", str(camp), "--coefficients", str(camp / "truth.toml"), "--out", str(tmp_path / "o3")],
                 ["sample", str(camp), "--out", str(tmp_path / "o4"), "--parameters", "CD0"]):
        assert_refused(capsys, argv, str(camp / "basic_finner.toml"), "reference.diameter_m", "millimetres")
