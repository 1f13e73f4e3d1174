"""``bayesaero demo`` end to end (the main job of ``make demo``), with a short posterior.

The full demo samples 2 x 1000 after 1000 (about 350 s); here 2 x 20 after 20, so
the posterior is not expected to converge: the test checks that every stage writes its
files and says what it found, not the numbers of the benchmark (benchmarks/bayes.json).
"""

import json

import pytest

#: Long end-to-end runs (posteriors, the demo): `make test` runs them, `make test-fast` does not.
pytestmark = pytest.mark.slow


def test_demo_runs_every_stage(demo_run):
    """The demo (run once per session by the ``demo_run`` fixture of conftest.py, shared with the report tests)."""
    out, lines = demo_run.out, demo_run.lines
    assert demo_run.status == 0
    assert any(line.startswith("multiple fit converged") for line in lines)
    post = next(line for line in lines if line.startswith("posterior "))
    assert "on this noise draw 90 % intervals hold the truth for" in post and "bayesaero calibrate" in post
    assert "CNa" in post
    # It ends with the report of everything and prints its path.
    assert lines[-1].startswith("report of every result") and lines[-1].endswith(str(out / "report.html"))
    assert "not drawn" not in lines[-1]
    for f in ("index.html", "report.html", "report-coefficients.csv", "campaign/provenance.json", "identifiability/identifiability.json", "fit/estimates.json",
              "posterior/posterior.nc", "posterior/estimates.json", "posterior/diagnostics.json",
              "posterior/posterior_identifiability.json", "posterior/report.html"):
        assert (out / f).is_file(), f
    est = json.loads((out / "posterior" / "estimates.json").read_text())
    assert set(est["CNa"]) == {"M1.8", "M2.6"}
    assert est["provenance"]["command"].startswith("bayesaero demo")
    # The chains start at the posterior mode found from the demo's own fit (not a second
    # fit in posterior/fit).
    assert est["start"].startswith("posterior mode (from least-squares") and not (out / "posterior" / "fit").exists()
    assert list((out / "posterior" / "figures").glob("predictive_*.png"))
    index = (out / "index.html").read_text()
    for href in ("posterior/report.html", "fit/estimates.json", "identifiability/identifiability.json", "report.html"):
        assert f'href="{href}"' in index and (out / href).is_file(), href
