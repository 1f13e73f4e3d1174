"""The import contracts of pyproject.toml (docs/ARCHITECTURE.md) hold, and a wrong import breaks them.

``lint-imports`` runs as ``make test`` runs it: in a subprocess, on the configuration in
``pyproject.toml``. The negative cases run it on a copy of the package in a temporary
folder with one import injected, so that the real tree is never touched.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
CONTRACTS = {c["id"]: c["name"] for c in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]}


def lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` on the package and pyproject.toml under ``root`` (no graph cache)."""
    if not LINT_IMPORTS.exists():
        pytest.fail(f"{LINT_IMPORTS} not found: install the test extra (pip install -e '.[test]')")
    env = {**os.environ, "PYTHONPATH": str(root), "NO_COLOR": "1"}
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def tree_copy(tmp_path: Path) -> Path:
    """The package and its pyproject.toml copied to a temporary folder."""
    shutil.copytree(ROOT / "bayesaero", tmp_path / "bayesaero", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def append(path: Path, line: str) -> None:
    path.write_text((path.read_text() if path.exists() else "") + f"\n{line}\n")


def broken_contracts(out: str) -> set[str]:
    """Names of the contracts that ``lint-imports`` reports BROKEN."""
    return {name for name in CONTRACTS.values() if re.search(rf"^{re.escape(name)} BROKEN", out, re.M)}


def test_contracts_hold_on_the_tree() -> None:
    res = lint_imports(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    for name in CONTRACTS.values():
        assert re.search(rf"^{re.escape(name)} KEPT", res.stdout, re.M), f"{name!r} not kept:\n{res.stdout}"


#: (module under bayesaero/, line appended to it, contract it breaks, text of the report).
WRONG_IMPORTS = [
    # The estimation side must not reach the Bayesian stack, directly or through bayes.
    ("fit/__init__.py", "import pymc", "bayesian-stack", "bayesaero.fit -> pymc"),
    ("identifiability/__init__.py", "import nutpie", "bayesian-stack", "bayesaero.identifiability -> nutpie"),
    ("fit/__init__.py", "from ..bayes import model", "layers", "bayesaero.fit is not allowed to import bayesaero.bayes"),
    ("identifiability/__init__.py", "from .. import fit", "layers",
     "bayesaero.identifiability is not allowed to import bayesaero.fit"),
    # A lower layer importing a higher one.
    ("engine/__init__.py", "from .. import stability", "layers", "bayesaero.engine is not allowed to import bayesaero.stability"),
    ("aero.py", "from . import vehicle", "layers", "bayesaero.aero is not allowed to import bayesaero.vehicle"),
    # A module outside every layer.
    ("orphan.py", "", "layers", "- bayesaero.orphan"),
    # A cycle between two modules of one package.
    ("fit/uncertainty.py", "from . import single", "acyclic", "No cycles are allowed in bayesaero.fit"),
]


def test_a_wrong_import_breaks_its_contract(tree_copy: Path) -> None:
    """Each wrong import is reported under its contract (one run for all: lint-imports lists every violation)."""
    for module, line, _, _ in WRONG_IMPORTS:
        append(tree_copy / "bayesaero" / module, line)
    res = lint_imports(tree_copy)
    assert res.returncode != 0
    assert broken_contracts(res.stdout) == set(CONTRACTS.values()), res.stdout
    sections = re.split(r"^(" + "|".join(re.escape(n) for n in CONTRACTS.values()) + r")\n-+\n", res.stdout, flags=re.M)
    report = dict(zip(sections[1::2], sections[2::2]))
    for module, line, contract, message in WRONG_IMPORTS:
        assert message in report[CONTRACTS[contract]], f"{line!r} in {module} not reported:\n{res.stdout}"


def test_bayes_and_report_may_import_pymc(tree_copy: Path) -> None:
    append(tree_copy / "bayesaero" / "report" / "__init__.py", "import pymc")
    append(tree_copy / "bayesaero" / "bayes" / "__init__.py", "import arviz_plots")
    res = lint_imports(tree_copy)
    assert res.returncode == 0, res.stdout + res.stderr


def test_the_problem_layer_sits_between_the_engine_and_the_analyses(tree_copy: Path) -> None:
    """``bayesaero.problem`` may use the engine but not an analysis, and predict may use problem."""
    init = tree_copy / "bayesaero" / "problem" / "__init__.py"
    append(init, "from .. import engine, stability, vehicle")
    res = lint_imports(tree_copy)
    assert res.returncode == 0, res.stdout + res.stderr
    append(init, "from .. import fit")  # fit imports problem: also a cycle between siblings
    res = lint_imports(tree_copy)
    assert broken_contracts(res.stdout) == {CONTRACTS["layers"], CONTRACTS["acyclic"]}, res.stdout
    assert "bayesaero.problem is not allowed to import bayesaero.fit" in res.stdout


def test_make_test_lints_imports_before_pytest() -> None:
    """CI (.ci/run) calls ``make test``: the contracts must be part of that target."""
    recipe = re.search(r"^test:.*\n((?:\t.*\n)+)", (ROOT / "Makefile").read_text(), re.M)
    assert recipe is not None
    steps = recipe.group(1)
    assert "lint-imports" in steps and steps.index("lint-imports") < steps.index("pytest")
