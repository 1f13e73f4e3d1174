"""The command line on a small simulated campaign: simulate -> check -> predict, and refusals.

Exit codes: 0 success, 2 bad input (never a traceback), 3 numerical failure.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bayesaero.campaign import load_campaign
from bayesaero.cli import main

SMALL_PLAN = """
name = "small"
vehicle = "basic_finner"
[atmosphere]
temperature_K = 288.15
pressure_Pa = 101325.0
[earth_field]
north = 2.1e-5
east = 0.5e-6
down = 4.3e-5
[[trials]]
id = "a"
model = "C2"
mach0 = 1.8
alpha0_deg = 3.0
beta0_deg = 1.0
azimuth_deg = 20.0
free_flight_from_s = 0.03
duration_s = 0.08
radar_rate_hz = 200.0
magnetometer_rate_hz = 2000.0
noise_radar_m_s = 0.3
noise_magnetometer = 1.0e-7
magnetometer_dropouts_s = [[0.05, 0.052]]
[[trials]]
id = "b"
model = "D2"
mach0 = 2.6
alpha0_deg = 2.0
free_flight_from_s = 0.03
duration_s = 0.08
radar_rate_hz = 200.0
magnetometer_rate_hz = 2000.0
noise_radar_m_s = 0.3
noise_magnetometer = 1.0e-7
frame = "raw"
gain = [2.0e4, 2.1e4, 1.9e4]
misalignment = [[1.0, 0.01, 0.0], [0.0, 1.0, -0.02], [0.01, 0.0, 1.0]]
offset = [0.1, -0.05, 0.02]
"""


@pytest.fixture(scope="module")
def small_campaign(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("cli")
    plan = root / "plan.toml"
    plan.write_text(SMALL_PLAN)
    assert main(["simulate", str(plan), "--out", str(root / "camp"), "--seed", "4"]) == 0
    return root / "camp"


def test_simulated_campaign_checks_and_has_truth(small_campaign, capsys):
    assert main(["check", str(small_campaign)]) == 0
    assert "OK" in capsys.readouterr().out
    c = load_campaign(small_campaign)
    assert set(c.trials) == {"a", "b"} and c.truth is not None
    mag = c.trials["a"].magnetometer
    gap = (mag.time_s >= 0.05) & (mag.time_s < 0.052)
    assert np.isnan(mag.values[gap]).all() and np.isfinite(mag.values[~gap]).all()
    assert c.trials["b"].magnetometer_calibration.frame == "raw"


def test_same_seed_same_numbers(small_campaign, tmp_path):
    assert main(["simulate", str(small_campaign.parent / "plan.toml"), "--out", str(tmp_path / "again"), "--seed", "4"]) == 0
    a, b = load_campaign(small_campaign), load_campaign(tmp_path / "again")
    np.testing.assert_array_equal(a.trials["a"].radar.velocity_m_s, b.trials["a"].radar.velocity_m_s)


def test_predict_reproduces_signals_within_noise(small_campaign, tmp_path):
    out = tmp_path / "pred"
    assert main(["predict", str(small_campaign), "--coefficients", str(small_campaign / "truth.toml"), "--out", str(out)]) == 0
    meas, pred = load_campaign(small_campaign), load_campaign(out)
    for tid in meas.trials:
        rv = meas.trials[tid].radar.velocity_m_s - pred.trials[tid].radar.velocity_m_s
        assert 0.2 < np.nanstd(rv) < 0.4  # simulated radar noise 0.3 m/s
        scale = 2.1e4 if tid == "b" else 1.0  # raw frame: volts (gain x field)
        rm = meas.trials[tid].magnetometer.values - pred.trials[tid].magnetometer.values
        assert np.nanstd(rm) < 2e-7 * scale


def test_existing_output_needs_force(small_campaign, capsys):
    code = main(["simulate", str(small_campaign.parent / "plan.toml"), "--out", str(small_campaign)])
    assert code == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize("mutation,expect", [
    (lambda d: (d / "trials/a/radar.csv").unlink(), ["radar.csv", "missing"]),
    (lambda d: (d / "trials/a/radar.csv").write_text("time_s,speed\n0.03,600\n"), ["radar.csv", "velocity_m_s"]),
    (lambda d: (d / "trials/a/radar.csv").write_text("time_s,velocity_m_s\n0.03,600\n0.04,abc\n"), ["radar.csv:3", "velocity_m_s"]),
    (lambda d: (d / "trials/a/radar.csv").write_text("time_s,velocity_m_s\n0.04,600\n0.03,599\n"), ["radar.csv:3", "increasing"]),
    (lambda d: (d / "campaign.toml").write_text('name = "x"\n[earth_field]\nnorth = 1.0\neast = 0.0\ndown = 1.0\n'), ["campaign.toml", "vehicle"]),
    (lambda d: _edit(d / "trials/a/trial.toml", 'model = "C2"', 'model = "Z9"'), ["trial.toml:2", "Z9"]),
    (lambda d: _edit(d / "trials/a/trial.toml", 'model = "C2"', 'model = "C2"\n[mass]\nmass_kg = -1.0'), ["trial.toml", "mass_kg", "positive"]),
    (lambda d: _edit(d / "trials/b/trial.toml", "gain = [20000.0, 21000.0, 19000.0]", "gain = [0.0, 21000.0, 19000.0]"), ["trial.toml", "singular"]),
])
def test_check_refuses_malformed_campaigns(small_campaign, tmp_path, capsys, mutation, expect):
    bad = tmp_path / "bad"
    shutil.copytree(small_campaign, bad)
    mutation(bad)
    code = main(["check", str(bad)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    for word in expect:
        assert word in err, (word, err)


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, text)
    path.write_text(text.replace(old, new))


def test_check_accepts_crlf_extra_columns_and_nan(small_campaign, tmp_path, capsys):
    ok = tmp_path / "ok"
    shutil.copytree(small_campaign, ok)
    f = ok / "trials/a/radar.csv"
    lines = f.read_text().splitlines()
    lines[0] += ",snr_db"
    lines[1:] = [ln + ",12.5" for ln in lines[1:]]
    lines[5] = lines[5].split(",")[0] + ",nan,12.5"
    lines[6] = lines[6].split(",")[0] + ",,12.5"
    f.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    assert main(["check", str(ok)]) == 0


def test_every_subcommand_has_help(capsys):
    for cmd in ("check", "simulate", "predict", "identifiability", "fit", "sample", "demo"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        assert "usage: bayesaero " + cmd in capsys.readouterr().out


def test_identifiability_command_writes_the_report(small_campaign, tmp_path, capsys):
    import json

    out = tmp_path / "ident"
    code = main(["identifiability", str(small_campaign), "--parameters", "CD0,CD1,CD2,Cma0,Cmq0", "--out", str(out)])
    assert code == 0
    assert "identifiable subset" in capsys.readouterr().out
    report = json.loads((out / "identifiability.json").read_text())
    for key in ("parameters", "measures", "fim", "collinearity", "identifiable_subset", "insensitive"):
        assert key in report
    assert {"rank", "condition_number"} <= set(report["fim"])
    assert report["collinearity"]["by_size"][0]["k"] == 1
    assert (out / "collinearity.png").is_file()
    assert main(["identifiability", str(small_campaign), "--parameters", "CD9", "--out", str(tmp_path / "x")]) == 2


def test_fit_command_exits_0_when_the_fit_converges(small_campaign, tmp_path, capsys):
    """The five Mach-constant weights are pinned by two 0.08 s trials: the fit converges,
    says so and exits 0, every weight determined (an exit status is about convergence of
    the optimizer; a weight the data cannot pin is a status, not a failure)."""
    import json

    code = main(["fit", str(small_campaign), "--out", str(tmp_path / "fit"), "--parameters", "CD0,Cma0,Cmq0,Cld0,Clp0"])
    doc = json.loads((tmp_path / "fit" / "estimates.json").read_text())
    assert code == 0 and doc["converged"] is True
    assert {n: p["status"] for n, p in doc["parameters"].items()} == dict.fromkeys(["CD0", "Cma0", "Cmq0", "Cld0", "Clp0"], "determined")
    assert "multiple fit converged" in capsys.readouterr().out
    # The c.g. transfer the engine applied is in the results, per trial, with a note where it applies.
    assert set(doc["cg_transfer"]) == set(doc["trials"])
    for tid, t in doc["cg_transfer"].items():
        assert t["Cma_shift"] == pytest.approx(t["CNa"] * t["dx_over_d"])
        assert t["applied"] == any(n.startswith(f"{tid} (model") for n in doc["notes"])


def test_fit_command_exits_3_when_the_fit_does_not_converge(small_campaign, tmp_path, capsys, monkeypatch):
    """The same fit stopped by its evaluation budget (3 residual evaluations: the real
    optimizer, really not converged) must say so: exit 3, "NOT converged", and no weight
    reported as determined."""
    import json

    import bayesaero.pipeline

    run_fit = bayesaero.pipeline.run_fit
    monkeypatch.setattr(bayesaero.pipeline, "run_fit", lambda *a, **kw: run_fit(*a, options={"max_nfev": 3}, **kw))
    code = main(["fit", str(small_campaign), "--out", str(tmp_path / "fit"), "--parameters", "CD0,Cma0,Cmq0,Cld0,Clp0"])
    doc = json.loads((tmp_path / "fit" / "estimates.json").read_text())
    assert code == 3 and doc["converged"] is False
    assert all(p["status"] == "not converged" for p in doc["parameters"].values()), doc["parameters"]
    assert "multiple fit NOT converged" in capsys.readouterr().out


def test_check_reports_data_faults(small_campaign, tmp_path, capsys):
    """A spike is a warning naming its line (exit 0); a trial with too few samples is an error (exit 2)."""
    bad = tmp_path / "faults"
    shutil.copytree(small_campaign, bad)
    f = bad / "trials/a/magnetometer.csv"
    lines = f.read_text().splitlines()
    cells = lines[100].split(",")
    cells[2] = repr(float(cells[2]) + 5e-6)  # a 50-sigma spike on hy
    lines[100] = ",".join(cells)
    f.write_text("\n".join(lines) + "\n")
    assert main(["check", str(bad)]) == 0
    captured = capsys.readouterr()
    assert "spike" in captured.err and "101" in captured.err
    assert "data warning" in captured.out
    r = bad / "trials/b/radar.csv"
    r.write_text("\n".join(r.read_text().splitlines()[:5]) + "\n")
    assert main(["check", str(bad)]) == 2
    assert "too_few_samples" in capsys.readouterr().err
