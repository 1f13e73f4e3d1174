"""Re-running a fit gives the same numbers, and its estimates.json says how it was made (issue 6, item 4).

Campaign: two 0.08 s Basic Finner trials simulated with seed 3 (as in
``tests/unit/test_provenance.py``), fitted twice by the multiple fit (CD0, Cma0 and the
initial states; about 3 s a fit) and once by the single fit.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import bayesaero
from bayesaero.pipeline import run_fit
from bayesaero.provenance import PACKAGES, read_provenance
from bayesaero.simulate import simulate_to

from tests.unit.test_provenance import TINY_PLAN


def without_time(doc: dict) -> dict:
    """A results document less its time stamp (the one entry a re-run may change)."""
    doc = json.loads(json.dumps(doc))
    doc["provenance"].pop("created")
    return doc


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproducible")
    (root / "plan.toml").write_text(TINY_PLAN)
    simulate_to(root / "plan.toml", root / "camp", seed=3, command="bayesaero simulate plan.toml --out camp --seed 3")
    return root / "camp"


def test_multiple_fit_twice_gives_identical_estimates(campaign, tmp_path):
    """Two multiple fits of the same campaign write the same numbers: estimates.json equal
    but for ``provenance.created``, and byte-identical predicted signals. The provenance
    holds the command, the versions and seed null (the fit draws no random numbers)."""
    docs = []
    for run in ("one", "two"):
        run_fit(campaign, "multiple", tmp_path / run, parameters="CD0,Cma0", plots=False, command="bayesaero fit camp")
        docs.append(json.loads((tmp_path / run / "estimates.json").read_text()))
    assert docs[0]["converged"] and set(docs[0]["parameters"]) == {"CD0", "Cma0"}
    assert without_time(docs[0]) == without_time(docs[1])
    for tid in ("a", "b"):
        for name in ("radar.csv", "magnetometer.csv"):
            first = (tmp_path / "one" / "predictions" / "trials" / tid / name).read_bytes()
            assert (tmp_path / "two" / "predictions" / "trials" / tid / name).read_bytes() == first
    p = docs[0]["provenance"]
    assert p["command"] == "bayesaero fit camp" and p["seed"] is None
    assert p["bayesaero"] == bayesaero.__version__ and p["numpy"] == np.__version__
    assert p["python"] == ".".join(map(str, sys.version_info[:3])) and set(PACKAGES) <= set(p)


def test_single_fit_records_provenance(campaign, tmp_path):
    """The single fit's estimates.json carries the same provenance layout."""
    run_fit(campaign, "single", tmp_path, plots=False, command="bayesaero fit camp --strategy single")
    p = json.loads((tmp_path / "estimates.json").read_text())["provenance"]
    assert p["command"] == "bayesaero fit camp --strategy single" and p["seed"] is None
    assert p["bayesaero"] == bayesaero.__version__ and p["numpy"] == np.__version__
    assert read_provenance(campaign)["seed"] == 3             # the data's seed is the campaign's
