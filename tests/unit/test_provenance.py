"""Provenance (issue 6, item 4): every result records command, package versions and seed;
the same seed gives the same numbers.

The record itself (:mod:`bayesaero.provenance`) and the results of ``bayesaero simulate``,
``predict`` and ``identifiability`` on a two-trial, 0.08 s campaign (a few seconds in
all). The fit, which takes longer, is in ``tests/end_to_end/test_reproducible.py``.
"""

from __future__ import annotations

import ast
import json
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import bayesaero
from bayesaero.cli import main
from tests.campaign_factory import PLAN_HEADER, plan_trial
from bayesaero.provenance import PACKAGES, package_version, provenance, read_provenance, write_provenance

TINY_PLAN = PLAN_HEADER + "".join(
    plan_trial(tid, model, mach, **keys, free_flight_from_s=0.03, duration_s=0.08, radar_rate_hz=200.0,
               magnetometer_rate_hz=2000.0)
    for tid, model, mach, keys in (("a", "C2", 1.8, {"alpha0_deg": 3.0, "beta0_deg": 1.0}),
                                   ("b", "D2", 2.6, {"alpha0_deg": 2.0})))

DATA_FILES = ("radar.csv", "magnetometer.csv")


def assert_records_the_run(record: dict, command_words: list[str], seed: int | None) -> None:
    """The versions (bayesaero, numpy, python and the rest), the command and the seed are there."""
    assert record["bayesaero"] == bayesaero.__version__
    assert record["numpy"] == np.__version__
    assert record["python"] == ".".join(map(str, sys.version_info[:3]))
    assert set(PACKAGES) <= set(record)
    assert record["command"].split() == ["bayesaero", *command_words]
    assert record["seed"] == seed
    assert record["created"].endswith("+00:00")


def without_time(doc: dict) -> dict:
    """A results document less its time stamp (the one entry a re-run may change)."""
    doc = json.loads(json.dumps(doc))
    doc["provenance"].pop("created")
    return doc


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """A simulated two-trial campaign (``<root>/camp``, seed 3) beside its plan."""
    root = tmp_path_factory.mktemp("provenance")
    (root / "plan.toml").write_text(TINY_PLAN)
    assert main(["simulate", str(root / "plan.toml"), "--out", str(root / "camp"), "--seed", "3"]) == 0
    return root


# ------------------------------------------------------------------------- the record

def test_record_holds_versions_time_command_seed_and_extras():
    """The flat record: bayesaero and python, each package of PACKAGES at its installed
    version (from the metadata), platform, UTC time, the command, the seed and the caller's keys."""
    r = provenance("bayesaero fit camp --out x", seed=7, campaign="camp")
    assert r["bayesaero"] == bayesaero.__version__ and r["python"] == ".".join(map(str, sys.version_info[:3]))
    assert r["numpy"] == np.__version__ == metadata.version("numpy")
    for name in PACKAGES:
        assert r[name] == package_version(name)
    assert r["command"] == "bayesaero fit camp --out x" and r["seed"] == 7 and r["campaign"] == "camp"
    assert r["created"].endswith("+00:00") and "T" in r["created"]
    assert r["platform"] and r["machine"]
    assert json.loads(json.dumps(r, allow_nan=False)) == r          # JSON-ready as it is


def test_missing_package_is_null_and_default_command_is_argv(monkeypatch):
    """A package that is not installed is None (not an error); without a command the
    record takes ``sys.argv``, shell-quoted; the seed defaults to None."""
    assert package_version("surely-no-such-distribution-xyz") is None
    monkeypatch.setattr(sys, "argv", ["bayesaero", "simulate", "--out", "my folder"])
    r = provenance()
    assert r["command"] == "bayesaero simulate --out 'my folder'" and r["seed"] is None


def test_extras_cannot_replace_standard_entries():
    """An extra key that would overwrite a standard one (``numpy=...``) is refused."""
    with pytest.raises(ValueError, match="numpy"):
        provenance("x", numpy="1.0")


def test_module_imports_only_the_standard_library():
    """Layering: every layer may record provenance, so the module imports only the standard
    library at its top (``bayesaero.__version__`` is read lazily, inside the function)."""
    tree = ast.parse(Path(sys.modules["bayesaero.provenance"].__file__).read_text())
    top = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            top |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "no relative imports at module level"
            top.add(node.module.split(".")[0])
    assert top - {"__future__"} <= set(sys.stdlib_module_names), top


def test_write_and_read_back(tmp_path):
    """``provenance.json`` is written atomically (no temporary file left) and reads back."""
    path = write_provenance(tmp_path / "out", command="c", seed=1, plan="p.toml")
    assert path.name == "provenance.json"
    back = read_provenance(tmp_path / "out")
    assert back["command"] == "c" and back["seed"] == 1 and back["plan"] == "p.toml"
    assert [p.name for p in path.parent.iterdir()] == ["provenance.json"]
    assert read_provenance(tmp_path) is None


# ------------------------------------------------------------------------- simulate

def test_simulated_campaign_records_its_provenance_and_checks_clean(tiny, capsys):
    """``provenance.json`` beside campaign.toml holds the command, versions, seed and plan;
    the reader ignores it: ``bayesaero check`` says OK with no warning."""
    record = read_provenance(tiny / "camp")
    assert_records_the_run(record, ["simulate", str(tiny / "plan.toml"), "--out", str(tiny / "camp"), "--seed", "3"], 3)
    assert record["plan"] == str((tiny / "plan.toml").resolve()) and record["plan_name"] == "tiny"
    capsys.readouterr()
    assert main(["check", str(tiny / "camp")]) == 0
    captured = capsys.readouterr()
    # Clean: nothing on stderr but the notes of the c.g. transfer the engine applies (C2 and D2 are off the reference).
    assert "OK" in captured.out and "warning" not in captured.out
    assert all(ln.startswith("note: [c.g. transfer]") for ln in captured.err.splitlines())


def test_same_seed_gives_byte_identical_files_and_another_seed_other_data(tiny, tmp_path):
    """Re-running ``simulate`` with seed 3 rewrites radar.csv and magnetometer.csv byte for
    byte; seed 4 gives other noise (every file differs)."""
    plan = str(tiny / "plan.toml")
    assert main(["simulate", plan, "--out", str(tmp_path / "same"), "--seed", "3"]) == 0
    assert main(["simulate", plan, "--out", str(tmp_path / "other"), "--seed", "4"]) == 0
    assert read_provenance(tmp_path / "other")["seed"] == 4
    for tid in ("a", "b"):
        for name in DATA_FILES:
            first = (tiny / "camp" / "trials" / tid / name).read_bytes()
            assert (tmp_path / "same" / "trials" / tid / name).read_bytes() == first, (tid, name)
            assert (tmp_path / "other" / "trials" / tid / name).read_bytes() != first, (tid, name)
        assert ((tmp_path / "same" / "trials" / tid / "trial.toml").read_bytes()
                == (tiny / "camp" / "trials" / tid / "trial.toml").read_bytes())


def test_library_simulate_to_records_the_effective_seed(tmp_path, monkeypatch):
    """Called from Python, ``simulate_to`` records ``sys.argv`` unless given a command, and
    seed None as the seed 0 it draws from (so that the record re-runs)."""
    from bayesaero.simulate import load_plan, simulate_to

    (tmp_path / "plan.toml").write_text(TINY_PLAN)
    monkeypatch.setattr(sys, "argv", ["my_script.py", "--flag"])
    simulate_to(tmp_path / "plan.toml", tmp_path / "a", seed=None)
    assert read_provenance(tmp_path / "a")["command"] == "my_script.py --flag"
    assert read_provenance(tmp_path / "a")["seed"] == 0
    simulate_to(load_plan(tmp_path / "plan.toml"), tmp_path / "b", seed=0, command="notebook cell 3")
    assert read_provenance(tmp_path / "b")["command"] == "notebook cell 3"
    for name in DATA_FILES:
        assert (tmp_path / "a/trials/a" / name).read_bytes() == (tmp_path / "b/trials/a" / name).read_bytes()


# ------------------------------------------------------------------------- predict

def test_predicted_campaign_records_its_provenance(tiny, tmp_path, capsys):
    """``bayesaero predict`` writes ``provenance.json`` into its campaign folder (no seed:
    a prediction draws no random numbers), with the inputs it read; the folder still loads."""
    from bayesaero.campaign import load_campaign

    out = tmp_path / "pred"
    words = ["predict", str(tiny / "camp"), "--coefficients", str(tiny / "camp" / "truth.toml"), "--out", str(out)]
    assert main(words) == 0
    record = read_provenance(out)
    assert_records_the_run(record, words, None)
    assert record["campaign"] == str((tiny / "camp").resolve()) and record["states"] == "truth"
    assert set(load_campaign(out).trials) == {"a", "b"}


# ------------------------------------------------------------------------- identifiability

def test_identifiability_records_provenance_and_repeats_exactly(tiny, tmp_path):
    """``identifiability.json`` has a ``provenance`` entry (command, versions, seed null);
    two runs give the same numbers (the files are equal but for the time stamp)."""
    docs = []
    for run in ("one", "two"):
        words = ["identifiability", str(tiny / "camp"), "--parameters", "CD0,CD1,Cma0,Cmq0", "--out", str(tmp_path / run)]
        assert main(words) == 0
        doc = json.loads((tmp_path / run / "identifiability.json").read_text())
        assert_records_the_run(doc["provenance"], words, None)
        docs.append(doc)
    a, b = without_time(docs[0]), without_time(docs[1])
    a["provenance"].pop("command"), b["provenance"].pop("command")     # differs only by --out
    assert a == b
    assert a["collinearity"]["by_size"] and a["measures"]


def test_run_identifiability_takes_the_command(tiny, tmp_path):
    """The library entry point passes ``command`` through to the file."""
    from bayesaero.pipeline import run_identifiability

    run_identifiability(tiny / "camp", tmp_path, parameters="CD0,Cma0", outputs="radar", command="from a notebook")
    doc = json.loads((tmp_path / "identifiability.json").read_text())
    assert doc["provenance"]["command"] == "from a notebook" and doc["provenance"]["seed"] is None
