"""Chain checkpoints are reused only for the same data and model (sample.fingerprint).

An edited prior file under the same path, or another model revision, must not resume the
chains of the old model.
"""

import dataclasses

import pytest

from bayesaero.bayes import build_model
from bayesaero.bayes import model as model_mod
from bayesaero.bayes.sample import fingerprint
from bayesaero.simulate import builtin_plan_path, load_plan, simulate

PRIOR = """
[curves.Cmq]
source = "test"
mach = [2.0, 3.0]
value = [{v}, {v}]
width = 30.0
"""


@pytest.fixture(scope="module")
def campaign():
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = (dataclasses.replace(plan.trials[0], duration_s=0.05, magnetometer_rate_hz=2000.0),)
    return simulate(dataclasses.replace(plan, trials=trials), seed=0)


def _fp(campaign, **kw):
    return fingerprint(campaign, build_model(campaign, free=["CD0", "Cmq0"], **kw), kw)


def test_same_model_same_fingerprint(campaign, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(PRIOR.format(v=-470.0))
    assert _fp(campaign, priors=f) == _fp(campaign, priors=f)


def test_edited_prior_file_changes_the_fingerprint(campaign, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(PRIOR.format(v=-470.0))
    before = _fp(campaign, priors=f)
    f.write_text(PRIOR.format(v=-400.0))
    assert _fp(campaign, priors=f) != before


def test_model_revision_changes_the_fingerprint(campaign, monkeypatch):
    before = _fp(campaign)
    monkeypatch.setattr(model_mod, "MODEL_REVISION", model_mod.MODEL_REVISION + 1)
    assert _fp(campaign) != before
