"""Prior-sensitivity studies (``bayesaero sensitivity``) and the resume rules of fit and
sensitivity (issue 6, item 4): an interruption keeps every finished result readable; the
same command resumes; other settings are refused without ``--force``.

One short Basic Finner trial (0.08 s, 2 kHz), three free weights, Laplace variants.
"""

import json

import pytest

from bayesaero.cli import main

from tests.campaign_factory import one_trial_sweep_folder, sweep_text

#: Long end-to-end runs (posteriors, the demo): `make test` runs them, `make test-fast` does not.
pytestmark = pytest.mark.slow

SWEEP = sweep_text(800, 2, '[[variant]]\nname = "tight-cmq"\nparameters = ["CD0", "Cma0", "Cmq0"]\npriors = "tight.toml"',
                   '[[variant]]\nname = "no-cd0"\nparameters = ["Cma0", "Cmq0"]')

# A prior on Cmq far narrower than the data's information (sd 1 per rad vs a posterior
# sd of ~14) and 30 per rad off the truth (-474.5 at Mach 2.6): the data cannot overrule it.
TIGHT = """
[curves.Cmq]
source = "deliberately wrong and narrow, for the test"
mach = [1.5, 2.0, 2.6, 3.0]
value = [-444.5, -444.5, -444.5, -444.5]
width = 1.0
min_relative_width = 0.0
"""


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    return one_trial_sweep_folder(tmp_path_factory, "sens", {"sweep.toml": SWEEP, "tight.toml": TIGHT})


@pytest.mark.long
def test_interrupted_study_keeps_finished_variants_and_resumes(campaign, monkeypatch, capsys):
    """KeyboardInterrupt after the first variant: exit 130, that variant's estimates
    readable; the re-run keeps it (not recomputed) and finishes the others; the narrow,
    wrong Cmq prior is found prior-sensitive, the ten-times wider priors move nothing."""
    import bayesaero.pipeline as pipeline

    out = campaign / "study"
    # Serial: the interruption lands after exactly one finished variant.
    args = ["sensitivity", str(campaign / "campaign"), "--sweep", str(campaign / "sweep.toml"), "--out", str(out),
            "--scheduler", "none"]
    real = pipeline.run_sensitivity

    def interrupted(*a, progress=None, **kw):
        def stop(line):
            raise KeyboardInterrupt

        return real(*a, progress=stop, **kw)

    monkeypatch.setattr(pipeline, "run_sensitivity", interrupted)
    assert main(args) == 130
    done = json.loads((out / "variants" / "baseline" / "estimates.json").read_text())
    assert done["method"] == "laplace" and (out / "variants" / "baseline" / "variant.json").is_file()
    assert not (out / "variants" / "wide" / "variant.json").exists() and not (out / "sensitivity.json").exists()
    mtime = (out / "variants" / "baseline" / "estimates.json").stat().st_mtime_ns
    monkeypatch.setattr(pipeline, "run_sensitivity", real)
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "resuming" in err and "baseline: finished before (kept)" in err
    assert (out / "variants" / "baseline" / "estimates.json").stat().st_mtime_ns == mtime
    summary = json.loads((out / "sensitivity.json").read_text())
    assert summary["variants"] == ["baseline", "wide", "tight-cmq", "no-cd0"]
    # One start fit per free set, each fitting exactly that set.
    fits = {tuple(sorted(json.loads((d / "estimates.json").read_text())["parameters"])) for d in out.glob("fit-*")}
    assert fits == {("CD0", "Cma0", "Cmq0"), ("Cma0", "Cmq0")}
    assert "Cmq0" in summary["prior_sensitive"]
    assert abs(summary["shift_sd"]["tight-cmq"]["Cmq0"]) > 1.0
    assert all(abs(v) < 0.5 for v in summary["shift_sd"]["wide"].values())
    assert (out / "prior_sensitivity.png").stat().st_size > 1000
    assert summary["provenance"]["seed"] == 2
    assert main(args) == 0 and "complete" in capsys.readouterr().out


def test_bad_sweep_is_refused_before_anything_is_written(campaign, capsys):
    """An unknown variant key names the file, line and key; --out is not created."""
    bad = campaign / "bad.toml"
    bad.write_text(SWEEP.replace("prior_width_scale = 10.0", "prior_widht_scale = 10.0"))
    out = campaign / "never"
    assert main(["sensitivity", str(campaign / "campaign"), "--sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "prior_widht_scale" in err and "unknown key" in err
    assert not out.exists()


def test_fit_interrupted_after_its_estimates_resumes_and_refuses_other_settings(campaign, monkeypatch, capsys):
    """An interruption while the fit's figures are drawn leaves estimates.json complete
    (atomic) and run.json 'running'; the same command fits again and completes; a third
    run has nothing to do; another --strategy on that folder is refused (exit 2)."""
    import bayesaero.report.fit as report_fit

    out = campaign / "fit"
    args = ["fit", str(campaign / "campaign"), "--out", str(out), "--parameters", "CD0,Cma0,Cmq0"]

    def boom(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_fit, "write_fit_figures", boom)
    assert main(args) == 130
    doc = json.loads((out / "estimates.json").read_text())
    assert doc["converged"] and json.loads((out / "run.json").read_text())["status"] == "running"
    monkeypatch.undo()
    assert main(args) == 0
    assert json.loads((out / "run.json").read_text())["status"] == "complete"
    assert (out / "correlation.png").is_file() or list(out.glob("*.png"))
    capsys.readouterr()
    assert main(args) == 0 and "nothing to do" in capsys.readouterr().out
    assert main(["fit", str(campaign / "campaign"), "--out", str(out), "--strategy", "single"]) == 2
    assert "other settings" in capsys.readouterr().err
