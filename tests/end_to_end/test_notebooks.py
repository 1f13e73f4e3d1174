"""The notebooks run: every code cell of each notebook, in order, in a fresh folder.

Their figures are checked elsewhere through their data (tests/unit/test_*report*.py);
here a notebook must run to its end without an exception (last expressions are
evaluated, not displayed).
"""

import json
from pathlib import Path

import pytest

#: Long end-to-end runs (posteriors, the demo): `make test` runs them, `make test-fast` does not.
pytestmark = pytest.mark.slow

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))


#: Notebooks that sample a posterior: the long tier (`make test-long`).
LONG_NOTEBOOKS = {"02_posterior_analysis.ipynb"}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.long) if p.name in LONG_NOTEBOOKS else p
                                  for p in NOTEBOOKS], ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    """Run the code cells of ``path`` with the folder ``tmp_path`` as working directory."""
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert cells
    monkeypatch.chdir(tmp_path)
    scope: dict = {"__name__": "__notebook__"}
    for i, cell in enumerate(cells):
        exec(compile("".join(cell["source"]), f"{path.name}[{i}]", "exec"), scope)  # noqa: S102 - our own notebook
