"""Messy data through ``run_fit`` (issue 6, item 1; docs/FAULTS.md "Fault -> behaviour").

Campaign: the five built-in Basic Finner trials cut to 0.15 s of flight with a 2 kHz
magnetometer (radar 500 Hz; noise 0.3 m/s and 1e-7), off-nominal truth and seed 11, as in
``test_fit_campaign.py``: its clean multiple fit covers the truth (every weight within
2.3 sd). Each test injects one fault into that campaign and fits it with
``run_fit(..., plots=False)`` (3-5 s a fit): the fault is either fitted (the estimates stay
within AERO_SD sd of the truth, the initial states within X0_SD) with a report that names
what was found and done, or refused with a clear error.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from bayesaero.campaign import write_campaign
from bayesaero.errors import InputError
from bayesaero.pipeline import run_fit

from tests.campaign_factory import with_mag, with_radar
from tests.end_to_end.test_fit_campaign import errors_in_sd, off_nominal_campaign

#: Largest |estimate - truth| / sd of a weight (and of an initial state) for "fitted".
AERO_SD = 3.0
X0_SD = 3.5
#: A radar clock offset estimate must be this close to the injected one, s.
CLOCK_TOL_S = 1e-3
#: 20 noise sigmas: a sky-screen spike (docs/FAULTS.md).
MAG_SPIKE = 2e-6
RADAR_SPIKE = 6.0


@pytest.fixture(scope="module")
def clean(basic_finner_plan):
    return off_nominal_campaign(basic_finner_plan, 11)


def with_trials(campaign, **trials):
    return dataclasses.replace(campaign, trials={**campaign.trials, **trials})



def assert_covers_truth(doc, campaign, x0_skip=()):
    assert doc["converged"]
    aero, x0 = errors_in_sd(doc, campaign)
    assert len(aero) >= 9
    worst = max(aero, key=lambda n: abs(aero[n]))
    assert abs(aero[worst]) < AERO_SD, (worst, aero[worst])
    x0 = {k: v for k, v in x0.items() if k.split(".")[0] not in x0_skip}
    worst = max(x0, key=lambda n: abs(x0[n]))
    assert abs(x0[worst]) < X0_SD, (worst, x0[worst])
    json.dumps(doc, allow_nan=False)  # the report is strict JSON
    return aero


def fit(campaign, tmp_path_factory, name, **kw):
    return run_fit(campaign, "multiple", tmp_path_factory.mktemp(name), plots=False, command="test", **kw)


@pytest.fixture(scope="module")
def clean_doc(clean, tmp_path_factory):
    return fit(clean, tmp_path_factory, "clean")


# --- (a) telemetry loss: nan runs and absent rows in the magnetometer ---------------------


def test_magnetometer_gaps_are_fitted_and_reported(clean, tmp_path_factory):
    c2, c3, c4 = clean.trials["case2"], clean.trials["case3"], clean.trials["case4"]
    m2 = np.array(c2.magnetometer.values)
    m2[100:140] = np.nan                      # 20 ms of every channel: 13 % of the flight
    m4 = np.array(c4.magnetometer.values)
    m4[150:200, 1] = np.nan                   # 25 ms of hy only
    keep = np.r_[0:200, 230:len(c3.magnetometer)]  # 30 rows absent from the file
    faulty = with_trials(clean, case2=with_mag(c2, values=m2), case4=with_mag(c4, values=m4),
                         case3=with_mag(c3, t=c3.magnetometer.time_s[keep], values=c3.magnetometer.values[keep]))
    doc = fit(faulty, tmp_path_factory, "gaps")
    assert_covers_truth(doc, faulty)
    trials = doc["data"]["trials"]
    (g2,) = trials["case2"]["gaps"]
    assert g2["samples"] == [[100, 140]] and g2["lines"] == [[102, 141]] and g2["severity"] == "warning"
    (g4,) = trials["case4"]["gaps"]
    assert g4["channel"] == "hy" and g4["samples"] == [[150, 200]]
    (g3,) = trials["case3"]["gaps"]
    assert g3["kind"] == "time_gap" and g3["n"] == 30
    assert trials["case2"]["fitted_samples"]["magnetometer"] == 3 * (len(c2.magnetometer) - 40)
    assert doc["data"]["n_blanked"] == 0
    assert sum("not fitted" in n and n.startswith("data: case") for n in doc["notes"]) == 3


# --- (b) short spikes (sky screens) ---------------------------------------------------------

SPIKES = {"case1": (1, [40, 120, 200, 260]), "case2": (2, [30, 90, 150, 210]), "case3": (1, [50, 111, 170, 230]),
          "case4": (2, [25, 101, 180, 240]), "case5": (1, [60, 61, 140, 250])}
RADAR_SPIKES = {"case2": 30, "case4": 50}


@pytest.fixture(scope="module")
def spiky(clean):
    trials = {}
    for tid, (k, idx) in SPIKES.items():
        tr = clean.trials[tid]
        m = np.array(tr.magnetometer.values)
        m[idx, k] += MAG_SPIKE * np.where(np.arange(len(idx)) % 2, -1.0, 1.0)
        v = np.array(tr.radar.velocity_m_s)
        if tid in RADAR_SPIKES:
            v[RADAR_SPIKES[tid]] += RADAR_SPIKE
        trials[tid] = with_radar(with_mag(tr, values=m), v=v)
    return with_trials(clean, **trials)


@pytest.fixture(scope="module")
def spiky_doc(spiky, tmp_path_factory):
    return fit(spiky, tmp_path_factory, "spikes")


def test_spikes_are_named_blanked_and_the_fit_covers_the_truth(spiky, spiky_doc):
    doc = spiky_doc
    assert_covers_truth(doc, spiky)
    for tid, (k, idx) in SPIKES.items():
        blanked = doc["data"]["trials"][tid]["blanked"]
        mag = [b for b in blanked if b["file"].endswith("magnetometer.csv")]
        assert [b["channel"] for b in mag] == [("hx", "hy", "hz")[k]]
        named = [i for a, b in mag[0]["samples"] for i in range(a, b)]
        assert named == idx                                          # exactly the spiked samples
        assert [i for a, b in mag[0]["lines"] for i in range(a, b + 1)] == [i + 2 for i in idx]
        radar = [b for b in blanked if b["file"].endswith("radar.csv")]
        assert [b["samples"] for b in radar] == ([[[RADAR_SPIKES[tid], RADAR_SPIKES[tid] + 1]]] if tid in RADAR_SPIKES else [])
    assert doc["data"]["n_blanked"] == 20 + 2
    assert doc["reduced_chi2"] == pytest.approx(1.0, abs=0.05)
    assert any("line 1" in n and "blanked, not fitted" in n for n in doc["notes"])


def test_without_cleaning_the_spikes_dominate_the_gaussian_fit(spiky, tmp_path_factory):
    """The same spikes left in (``clean=False``, ``bayesaero fit --no-clean``), on case3 alone
    and its single fit (a multiple fit of the five trials with the spikes kept runs into
    its evaluation limit, ~10 times the clean fit's time: docs/FAULTS.md)."""
    one = dataclasses.replace(spiky, trials={"case3": spiky.trials["case3"]})
    cleaned = run_fit(one, "single", tmp_path_factory.mktemp("spikes_single"), plots=False)
    kept = run_fit(one, "single", tmp_path_factory.mktemp("spikes_kept"), plots=False, clean=False)
    assert kept["data"]["cleaned"] is False and kept["data"]["n_blanked"] == 0
    assert cleaned["data"]["n_blanked"] == 4
    assert any("NOT blanked" in n for n in kept["notes"])
    c, k = cleaned["cost"]["case3"], kept["cost"]["case3"]
    assert c["magnetometer_chi2_per_sample"] == pytest.approx(1.0, abs=0.15)
    # 4 samples of 20 sigma add ~1600 to a magnetometer chi-square of ~900: most of it.
    chi2_clean = c["magnetometer_chi2_per_sample"] * 3 * c["n_magnetometer"]              # per cell x cells
    chi2_kept = k["magnetometer_chi2_per_sample"] * 3 * k["n_magnetometer"]
    assert (chi2_kept - chi2_clean) / chi2_kept > 0.5


# --- (c) a magnetometer channel clipped at the supply rail ---------------------------------


def test_clipped_channel_is_blanked_and_fitted(clean, tmp_path_factory):
    tr = clean.trials["case5"]
    m = np.array(tr.magnetometer.values)
    rail = 0.7 * np.nanmax(m[:, 2])
    hit = m[:, 2] >= rail
    m[hit, 2] = rail
    faulty = with_trials(clean, case5=with_mag(tr, values=m))
    doc = fit(faulty, tmp_path_factory, "clipped")
    assert_covers_truth(doc, faulty)
    t = doc["data"]["trials"]["case5"]
    (b,) = t["blanked"]
    assert b["kind"] == "clipped" and b["channel"] == "hz"
    assert sorted(i for a, z in b["samples"] for i in range(a, z)) == list(np.flatnonzero(hit))   # every flat sample
    assert t["n_blanked"]["magnetometer"] == hit.sum() > 30
    assert t["findings"][0]["value"] == rail and t["findings"][0]["action"] == "blanked: not fitted"


# --- (d) radar and magnetometer samples before free flight ----------------------------------


def test_samples_before_free_flight_are_not_used(clean, clean_doc, tmp_path_factory):
    tr = clean.trials["case1"]
    t0 = tr.free_flight_from_s
    rng = np.random.default_rng(5)
    rt = np.r_[t0 - 0.002 * np.arange(10, 0, -1), tr.radar.time_s]
    rv = np.r_[np.full(10, 690.0), tr.radar.velocity_m_s]          # sabot separation: not the model's speed
    mt = np.r_[t0 - 0.0005 * np.arange(40, 0, -1), tr.magnetometer.time_s]
    mv = np.r_[rng.normal(0.0, 1e-4, (40, 3)), tr.magnetometer.values]  # launch transients
    faulty = with_trials(clean, case1=with_mag(with_radar(tr, t=rt, v=rv), t=mt, values=mv))
    doc = fit(faulty, tmp_path_factory, "early")
    assert_covers_truth(doc, faulty)
    t = doc["data"]["trials"]["case1"]
    assert t["not_used_before_free_flight"] == {"radar": 10, "magnetometer": 40}
    assert t["fitted_samples"]["radar"] == len(tr.radar)
    assert {f["kind"] for f in t["findings"]} == {"before_free_flight"}
    assert [f["action"] for f in t["findings"]] == ["not used (before free flight)"] * 2
    # Not used at all: the fit is the clean campaign's.
    for n, e in clean_doc["parameters"].items():
        assert doc["parameters"][n]["estimate"] == pytest.approx(e["estimate"], rel=1e-6, abs=1e-9), n


# --- (e) a radar clock offset ----------------------------------------------------------------


def shifted(clean, tid, tau):
    tr = clean.trials[tid]
    return with_trials(clean, **{tid: with_radar(tr, t=tr.radar.time_s + tau)})


def test_radar_clock_offset_is_flagged_with_its_estimate(clean, tmp_path_factory):
    """-5 ms: the radar stamps are early; the start-time check cannot see it (the radar then
    simply has samples before free flight), the fit does."""
    tau = -0.005
    faulty = shifted(clean, "case4", tau)
    doc = fit(faulty, tmp_path_factory, "clock_early")
    trials = doc["data"]["trials"]
    clock = trials["case4"]["clock_offset"]
    assert clock["trigger_check"]["flagged"] is False
    est = clock["fit"]
    assert est["flagged"] and est["radar_offset_s"] == pytest.approx(tau, abs=CLOCK_TOL_S)
    assert abs(est["z"]) > 5
    for tid in ("case1", "case2", "case3", "case5"):             # no offset there, none flagged
        other = trials[tid]["clock_offset"]["fit"]
        assert not other["flagged"] and abs(other["radar_offset_s"]) < max(CLOCK_TOL_S, 3 * other["sd_s"]), tid
    assert trials["case2"]["clock_offset"]["fit"]["sd_s"] < 2e-4     # the Mach 2.6 spinning trials resolve 0.2 ms
    assert trials["case1"]["clock_offset"]["fit"]["status"] == "not determined"   # B2, no spin: sd ~6 ms
    said = f"clock: case4: the radar clock appears offset by {est['radar_offset_s'] * 1e3:+.2f} ms"
    assert any(n.startswith(said) for n in doc["notes"])
    assert doc["reduced_chi2"] > 1.1                     # uncorrected, the offset shows in the misfit
    assert f"radar clock offset flagged: case4 {est['radar_offset_s'] * 1e3:+.2f} ms" in doc["data"]["summary"]


def test_radar_clock_offset_flagged_by_the_start_check_is_corrected(clean, tmp_path_factory):
    """+5 ms: the radar starts 5 ms after the magnetometer (start-time check); the fit
    estimates the offset, the stamps are corrected and the refit covers the truth."""
    tau = 0.005
    faulty = shifted(clean, "case4", tau)
    doc = fit(faulty, tmp_path_factory, "clock_late", correct_clock=True)
    clock = doc["data"]["trials"]["case4"]["clock_offset"]
    assert clock["trigger_check"]["flagged"] and clock["trigger_check"]["radar_offset_s"] == pytest.approx(tau)
    before = clock["fit_before_correction"]
    assert before["flagged"] and before["radar_offset_s"] == pytest.approx(tau, abs=CLOCK_TOL_S)
    assert clock["corrected_by_s"] == before["radar_offset_s"]
    assert abs(clock["fit"]["radar_offset_s"]) < 3 * clock["fit"]["sd_s"]          # nothing left after the refit
    assert_covers_truth(doc, faulty)
    assert doc["reduced_chi2"] == pytest.approx(1.0, abs=0.05)
    said = f"clock: case4: the radar clock appeared offset by {before['radar_offset_s'] * 1e3:+.2f} ms"
    assert any(n.startswith(said) and "refitted" in n for n in doc["notes"])


# --- (f) a trial with too few samples --------------------------------------------------------


def test_trial_with_too_few_samples_is_refused(clean, tmp_path, capsys):
    from bayesaero.cli import main

    tr = clean.trials["case2"]
    v = np.full(len(tr.radar), np.nan)
    v[:5] = tr.radar.velocity_m_s[:5]
    write_campaign(with_trials(clean, case2=with_radar(tr, v=v)), tmp_path / "camp")
    with pytest.raises(InputError) as err:
        run_fit(tmp_path / "camp", "multiple", tmp_path / "fit", plots=False)
    (p,) = err.value.problems
    assert p.file == str(tmp_path / "camp" / "trials" / "case2" / "radar.csv")
    assert "trial case2 cannot be fitted" in p.rule and "5 valid radar samples" in p.rule and "at least 10" in p.rule
    assert not (tmp_path / "fit").exists()                   # refused before anything is written
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "camp"), "--out", str(tmp_path / "cli")]) == 2
    stderr = capsys.readouterr().err
    assert "case2" in stderr and "radar.csv" in stderr and "too_few_samples" in stderr


def test_cli_fit_passes_no_clean_and_prints_the_summary(monkeypatch, tmp_path, capsys):
    import bayesaero.cli
    import bayesaero.pipeline
    from bayesaero.cli import main

    seen = {}

    def fake(*args, **kw):
        seen.update(kw)
        return {"converged": True, "data": {"summary": "data: blanked 3 spike samples"}}

    monkeypatch.setattr(bayesaero.pipeline, "run_fit", fake)
    monkeypatch.setattr(bayesaero.cli, "_load", lambda path: object())  # the campaign is not read here
    assert main(["fit", "camp", "--out", str(tmp_path / "o"), "--no-clean"]) == 0
    assert seen["clean"] is False and seen["correct_clock"] is False
    assert "data: blanked 3 spike samples" in capsys.readouterr().out
    assert main(["fit", "camp", "--out", str(tmp_path / "p"), "--correct-clock"]) == 0
    assert seen["clean"] is True and seen["correct_clock"] is True


def test_clipped_channel_kept_does_not_crash_the_fit(clean, tmp_path_factory):
    """With cleaning off, the clipped case5 spoils its single fit (its projected weights
    used to tumble case1): the multiple fit leaves that single fit out of its start weights
    and fits case5's initial state again under them (said in the notes), and says that it
    did not converge -- it never stops with an integration error. The clipping stays named
    in the notes. Where the
    optimizer stops at a point whose residuals are far above the noise (reduced chi^2 above
    MISFIT_CHI2) that is reported as not converged too, never as a determined estimate."""
    tr = clean.trials["case5"]
    m = np.array(tr.magnetometer.values)
    rail = 0.7 * np.nanmax(m[:, 2])
    m[m[:, 2] >= rail, 2] = rail
    doc = fit(with_trials(clean, case5=with_mag(tr, values=m)), tmp_path_factory, "clipped_kept", clean=False)
    notes = " ".join(doc["notes"])
    assert "case5 missed its data" in notes
    assert "clipped" in notes and "NOT blanked" in notes
    assert doc["reduced_chi2"] > 4.0 and "not converged" in notes
    assert doc["converged"] is False and all(p["status"] == "not converged" for p in doc["parameters"].values()
                                             if not p.get("fixed"))
