"""estimates.json: strict JSON, atomic write, read-back checks with clear errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bayesaero.errors import InputError
from bayesaero.problem import read_estimates, write_estimates

X0 = ("V0", "alpha0", "beta0", "p0", "q0", "r0", "phi0", "theta0", "psi0")


def document():
    trial = {n: {"estimate": 1.0, "sd": 0.1} for n in X0}
    trial["mach_mean"] = 2.55
    return {"strategy": "multiple",
            "parameters": {"CD0": {"estimate": np.float64(0.55), "sd": 0.002, "status": "determined"},
                           "CD4": {"estimate": 0.0, "sd": math.nan, "status": "not determined"}},
            "trials": {"case1": trial},
            "correlation": {"names": ["CD0", "CD4"], "matrix": np.array([[1.0, np.nan], [np.nan, 1.0]])},
            "noise": {"case1": {"radar_m_s": 0.3, "magnetometer": 1e-7}},
            "cost": {"case1": {"radar_per_sample": 0.01, "magnetometer_per_sample": 0.9}},
            "converged": np.bool_(True)}


def test_write_and_read_back(tmp_path):
    path = write_estimates(tmp_path / "out" / "estimates.json", document())
    text = path.read_text()
    assert "NaN" not in text
    doc = read_estimates(path)
    assert doc["parameters"]["CD0"] == {"estimate": 0.55, "sd": 0.002, "status": "determined"}
    assert doc["parameters"]["CD4"]["sd"] is None                 # not garbage: null
    assert doc["correlation"]["matrix"][0][1] is None
    assert doc["converged"] is True and doc["trials"]["case1"]["mach_mean"] == 2.55
    assert not list(path.parent.glob(".*tmp*"))                   # the temporary file is gone


@pytest.mark.parametrize("text, match", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "must be a JSON object"),
    (json.dumps({"strategy": "guess"}), "strategy must be"),
    (json.dumps({**{k: {} for k in ("parameters", "correlation", "noise", "cost")}, "strategy": "single",
                 "trials": {"case1": {"V0": {"sd": 1}}}}), "every initial state"),
])
def test_bad_files_are_refused_clearly(tmp_path, text, match):
    path = tmp_path / "estimates.json"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_estimates(path)
    assert all(p.file == str(path) for p in err.value.problems)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_estimates(tmp_path / "nope.json")


def test_predict_reads_the_initial_states(tmp_path, basic_finner_plan):
    """``bayesaero predict --states estimates.json`` takes trials.<id>.<x0>.estimate."""
    from types import SimpleNamespace

    from bayesaero.predict import load_states

    doc = document()
    path = write_estimates(tmp_path / "estimates.json", doc)
    states = load_states(path, SimpleNamespace(trials={"case1": None}))
    assert states["case1"].shape == (9,) and np.all(states["case1"] == 1.0)


def test_a_fit_that_cannot_start_the_posterior_says_why():
    """The multiple fit only starts a posterior: converged, its estimates; not converged, its
    last iterate; not integrable (a trial tumbling from the automatic first guess, as on
    calibration replicates of the built-in Basic Finner), the nominal weights and the reason."""
    from bayesaero.errors import IntegrationError
    from bayesaero.fit.results import posterior_start

    start = posterior_start(lambda: {"converged": True, "parameters": {}})
    doc, note = start.estimates, start.note
    assert doc == {"converged": True, "parameters": {}} and note is None
    assert posterior_start(lambda: {"converged": True}).origin == "least-squares fit"
    start = posterior_start(lambda: {"converged": False})
    doc, note = start.estimates, start.note
    assert start.fit == {"converged": False} and doc == {"converged": False}
    assert "did not converge" in note and "its last iterate" in note and start.origin.startswith("last iterate")

    def tumbles():
        raise IntegrationError("case4", 0.327, "total angle of attack exceeded 90 deg (the model tumbles)")

    start = posterior_start(tumbles)
    doc, note = start.estimates, start.note
    assert doc is None and "could not be integrated" in note and "case4" in note and "nominal weights" in note


def test_sample_job_starts_from_the_nominal_weights_when_the_fit_tumbles(tmp_path, basic_finner_campaign, monkeypatch):
    """``bayesaero sample``'s start (pipeline._start_fit): a fit that raises IntegrationError
    no longer ends the job; nothing is kept in ``fit/`` and the note names the trial."""
    import bayesaero.pipeline as pipeline
    from bayesaero.errors import IntegrationError

    def tumbling_fit(*args, **kwargs):
        raise IntegrationError("case2", 0.038, "sideslip beta reached the 85 deg limit (beta -> 90 deg singularity)")

    monkeypatch.setattr(pipeline, "run_fit", tumbling_fit)
    path, start = pipeline._start_fit(basic_finner_campaign, tmp_path, None, None)
    note = start.note
    assert path is None
    assert "case2" in note and "sampling started from the nominal weights" in note
    assert not (tmp_path / "fit" / "estimates.json").exists()
