"""Data faults (issue 6 item 1, docs/FAULTS.md): each fault injected into a simulated trial is
found, with the right samples named; clean simulated campaigns give no findings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bayesaero.campaign.faults import (
    DEFAULT_THRESHOLDS,
    Finding,
    clean_trial,
    diagnose,
    diagnose_trial,
    estimate_clock_offset,
    find_clipping,
    find_spikes,
    nan_runs,
    prepare_campaign,
    runs,
    shift_radar_clock,
    start_offset_s,
    time_gaps,
)
from bayesaero.simulate import builtin_plan_path, load_plan, simulate
from bayesaero.fit.clock import fitted_clock_offsets
from tests.campaign_factory import spiky_channel, with_mag, with_radar


@pytest.fixture(scope="module")
def finner(basic_finner_campaign):
    return basic_finner_campaign


@pytest.fixture(scope="module")
def probe(space_probe_campaign):
    return space_probe_campaign



def kinds(findings, kind):
    return [f for f in findings if f.kind == kind]


# --- clean data: no false positives -------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1])
def test_clean_campaigns_give_no_findings(seed, finner, probe):
    # Spinning Basic Finner (case2-case5 roll at up to ~150 Hz at 10 kHz) and the space probe.
    for campaign in (finner, probe) if seed == 0 else (
            simulate(load_plan(builtin_plan_path("basic-finner")), seed=seed),
            simulate(load_plan(builtin_plan_path("space-probe")), seed=seed)):
        assert diagnose(campaign) == []


def test_clean_short_coarse_trials_give_no_findings():
    # 2 kHz: only ~13 samples per spin cycle; the robust scale adapts, nothing is flagged.
    plan = load_plan(builtin_plan_path("basic-finner"))
    plan = dataclasses.replace(plan, trials=tuple(dataclasses.replace(tp, duration_s=0.1, magnetometer_rate_hz=2000.0)
                                                  for tp in plan.trials))
    assert diagnose(simulate(plan, seed=3)) == []


# --- 1. gaps ------------------------------------------------------------------------------


def test_nan_run_in_one_channel_is_named(finner):
    tr = finner.trials["case4"]
    m = np.array(tr.magnetometer.values)
    m[1000:1100, 1] = np.nan  # 10 ms of hy: 3 % of the flight -> info
    m[2000:2003, :] = np.nan  # 3 samples: below gap_min_samples, not reported
    fs = diagnose_trial(with_mag(tr, values=m))
    gaps = kinds(fs, "gap")
    assert len(gaps) == 1 and len(fs) == 1
    g = gaps[0]
    assert g.samples == ((1000, 1100),) and g.lines == ((1002, 1101),)
    assert g.channel == "hy" and g.severity == "info" and g.file.endswith("magnetometer.csv")
    assert g.times[0] == pytest.approx((tr.magnetometer.time_s[1000], tr.magnetometer.time_s[1099]))
    assert "hy" in g.message and "line" in g.message


def test_long_gap_is_a_warning(finner):
    tr = finner.trials["case2"]
    m = np.array(tr.magnetometer.values)
    m[500:1500] = np.nan  # 0.1 s of a 0.3 s flight
    (g,) = diagnose_trial(with_mag(tr, values=m))
    assert g.kind == "gap" and g.severity == "warning" and g.samples == ((500, 1500),)


def test_rows_absent_from_the_file_are_a_time_gap(finner):
    tr = finner.trials["case3"]
    keep = np.r_[0:700, 800:len(tr.magnetometer)]
    fs = diagnose_trial(with_mag(tr, t=tr.magnetometer.time_s[keep], values=tr.magnetometer.values[keep]))
    (g,) = kinds(fs, "time_gap")
    assert g.samples == ((699, 701),) and g.value == 100
    assert g.times[0] == pytest.approx((tr.magnetometer.time_s[699], tr.magnetometer.time_s[800]))
    assert kinds(fs, "spike") == []  # the fit is not carried across the jump


def test_radar_dropout_is_named(finner):
    tr = finner.trials["case1"]
    v = np.array(tr.radar.velocity_m_s)
    v[40:60] = np.nan
    (g,) = diagnose_trial(with_radar(tr, v=v))
    assert g.kind == "gap" and g.samples == ((40, 60),) and g.file.endswith("radar.csv")


# --- 2. spikes ----------------------------------------------------------------------------


def test_magnetometer_spikes_are_named_on_spinning_trial(finner):
    tr = finner.trials["case4"]  # spinning, 10 kHz
    m = np.array(tr.magnetometer.values)
    m[[400, 1234], 1] += 2e-6  # 20 noise sigmas on a 3e-5 oscillation
    m[2500:2502, 1] -= 3e-6   # a two-sample spike
    m[1800, 2] += 1e-3        # a huge one: must not flag its neighbours
    fs = diagnose_trial(with_mag(tr, values=m))
    spikes = {f.channel: f for f in kinds(fs, "spike")}
    assert set(spikes) == {"hy", "hz"} and len(fs) == 2
    assert spikes["hy"].samples == ((400, 401), (1234, 1235), (2500, 2502))
    assert spikes["hy"].lines[0] == (402, 402)
    assert spikes["hz"].samples == ((1800, 1801),)
    assert f"{tr.magnetometer.time_s[1234]:.6f}" in spikes["hy"].message and "line 1236" in spikes["hy"].message
    # blanking the flagged samples removes the findings
    assert diagnose_trial(clean_trial(with_mag(tr, values=m), fs)) == []


def test_radar_spike_is_named(probe):
    tr = probe.trials["case2"]
    v = np.array(tr.radar.velocity_m_s)
    v[77] += 6.0  # 20 noise sigmas
    v[200] -= 50.0
    (f,) = diagnose_trial(with_radar(tr, v=v))
    assert f.kind == "spike" and f.channel == "velocity_m_s" and f.samples == ((77, 78), (200, 201))
    cleaned = clean_trial(with_radar(tr, v=v), [f])
    assert np.isnan(cleaned.radar.velocity_m_s[[77, 200]]).all()
    assert np.isfinite(cleaned.radar.velocity_m_s).sum() == len(v) - 2


def test_find_spikes_array_layer_handles_nan_and_edges():
    # Its time (< 0.2 s for 10 000 samples) is measured by benchmarks/bench_timings.py.
    t, x, spikes = spiky_channel()
    flags = find_spikes(x, 15, 6, 7.0, t=t)
    assert list(np.flatnonzero(flags)) == spikes


# --- 3. clipping --------------------------------------------------------------------------


def test_clipped_channel_is_named_with_its_flat_tops(finner):
    tr = finner.trials["case5"]
    m = np.array(tr.magnetometer.values)
    rail = 0.8 * np.nanmax(m[:, 2])
    hit = m[:, 2] >= rail
    m[hit, 2] = rail
    fs = diagnose_trial(with_mag(tr, values=m))
    (c,) = kinds(fs, "clipped")
    assert kinds(fs, "spike") == []  # the corners of the flat tops are not spikes
    assert c.channel == "hz" and c.value == rail and c.severity == "warning"
    expected = tuple(map(tuple, runs(hit)[(np.diff(runs(hit), axis=1)[:, 0] >= DEFAULT_THRESHOLDS.clip_min_run)]))
    assert c.samples == expected and len(expected) >= 5
    assert "maximum" in c.message
    cleaned = clean_trial(with_mag(tr, values=m), fs)
    assert np.isnan(cleaned.magnetometer.values[c.indices, 2]).all()


def test_find_clipping_both_rails():
    x = np.sin(np.linspace(0, 20, 2000))
    y = np.clip(x, -0.9, 0.7)
    out = find_clipping(y, 3)
    assert {s for *_, s in out} == {"max", "min"}
    assert all(y[a:b].max() == y[a:b].min() for a, b, _, _ in out)
    assert find_clipping(x, 3) == []


# --- 4. before free flight ----------------------------------------------------------------


def test_radar_before_free_flight_is_counted_not_used(probe):
    tr = probe.trials["case1"]
    t0 = tr.free_flight_from_s
    early_t = t0 - 0.002 * np.arange(10, 0, -1)
    t = np.r_[early_t, tr.radar.time_s]
    v = np.r_[np.full(10, 690.0), tr.radar.velocity_m_s]
    fs = diagnose_trial(with_radar(tr, t=t, v=v))
    (f,) = fs
    assert f.kind == "before_free_flight" and f.severity == "info" and f.value == 10
    assert f.samples == ((0, 10),) and "not used" in f.message


# --- 5. clock offset ----------------------------------------------------------------------


def test_start_offset_is_flagged(finner):
    tr = finner.trials["case1"]
    fs = diagnose_trial(with_mag(tr, t=tr.magnetometer.time_s + 0.005))
    (f,) = kinds(fs, "clock_offset")
    assert f.value == pytest.approx(0.005) and f.severity == "warning"
    # a shift of less than a radar period is within the trigger check's resolution
    assert kinds(diagnose_trial(with_mag(tr, t=tr.magnetometer.time_s + 0.001)), "clock_offset") == []
    assert start_offset_s(tr.radar.time_s, tr.magnetometer.time_s, tr.free_flight_from_s) == 0


def test_estimate_clock_offset_recovers_a_known_shift(finner):
    from bayesaero.engine import FlightCase, solve

    tr = finner.trials["case4"]
    sol = solve(FlightCase.from_trial(tr, finner.vehicle), finner.truth)[tr.id]
    t = tr.magnetometer.time_s
    for tau in (0.00073, -0.00241):
        est, rms = estimate_clock_offset(t + tau, tr.magnetometer.values, t, sol.magnetometer, max_shift_s=0.005)
        assert est == pytest.approx(tau, abs=2e-6)
        assert rms < 1.5e-7  # back to the noise
    # radar: the slow V(t) gives the offset too, less precisely
    tv = tr.radar.time_s
    est, _ = estimate_clock_offset(tv + 0.004, tr.radar.velocity_m_s, tv, sol.velocity, max_shift_s=0.01)
    assert est == pytest.approx(0.004, abs=2e-4)


def test_estimate_clock_offset_synthetic_and_errors():
    t = np.linspace(0, 1, 2001)
    y = np.sin(2 * np.pi * 3 * t) + 0.3 * t
    est, rms = estimate_clock_offset(t[100:-100] + 0.0123, y[100:-100], t, y, max_shift_s=0.04)
    assert est == pytest.approx(0.0123, abs=1e-5) and rms < 1e-3
    with pytest.raises(ValueError):
        estimate_clock_offset(t, y, t[::-1], y, 0.01)
    with pytest.raises(ValueError):
        estimate_clock_offset(t, np.c_[y, y], t, y, 0.01)


# --- 6. too few samples -------------------------------------------------------------------


def test_too_few_samples_is_an_error(finner):
    tr = finner.trials["case2"]
    v = np.full(len(tr.radar), np.nan)
    v[:5] = tr.radar.velocity_m_s[:5]
    fs = diagnose_trial(with_radar(tr, v=v))
    assert fs[0].kind == "too_few_samples" and fs[0].severity == "error" and fs[0].file.endswith("radar.csv")
    assert fs[0].value == 5
    short = with_mag(tr, t=tr.magnetometer.time_s[:60], values=tr.magnetometer.values[:60])
    errors = [f for f in diagnose_trial(short) if f.severity == "error"]
    assert len(errors) == 1 and errors[0].file.endswith("magnetometer.csv") and errors[0].value == 60


def test_diagnose_campaign_orders_errors_first(finner):
    tr = finner.trials["case2"]
    m = np.array(tr.magnetometer.values)
    m[100, 0] += 1e-5
    camp = dataclasses.replace(finner, trials={**finner.trials, "case2": with_mag(tr, t=tr.magnetometer.time_s[:50],
                                                                                 values=m[:50])})
    fs = diagnose(camp)
    assert {f.trial for f in fs} == {"case2"} and fs[0].severity == "error"
    assert all(isinstance(f, Finding) and str(f).startswith("trials/case2/") for f in fs)


# --- array layer and robustness -----------------------------------------------------------


def test_runs_and_gaps_primitives():
    assert runs([]).shape == (0, 2)
    assert runs([1, 1, 0, 1]).tolist() == [[0, 2], [3, 4]]
    assert nan_runs([np.nan, 1, np.nan, np.nan, 2], 2).tolist() == [[2, 4]]
    after, missing = time_gaps(np.r_[0:10, 15:20] * 0.1)
    assert after.tolist() == [9] and missing.tolist() == [5]
    with pytest.raises(ValueError):
        Finding("a", "gap", "fatal", "m", "f")


series = st.integers(0, 400).flatmap(lambda n: st.tuples(
    st.just(n),
    st.floats(-1e3, 1e3), st.floats(0, 1e2), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1),
    st.sampled_from(["none", "const", "quantised", "nan"]),
))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(series)
def test_detectors_do_not_crash_on_clean_ish_series(finner, args):
    n, level, amp, nan_frac, seed, style = args
    rng = np.random.default_rng(seed)
    t = 0.03 + np.arange(n) * 1e-4
    x = level + amp * np.sin(2 * np.pi * 120 * t)[:, None] * np.ones(3) + 1e-3 * amp * rng.normal(size=(n, 3))
    if style == "const":
        x[:] = level
    elif style == "quantised":
        x = np.round(x * 10) / 10
    elif style == "nan":
        x[rng.random((n, 3)) < nan_frac] = np.nan
    for k in range(3):
        flags = find_spikes(x[:, k], 15, 6, t=t)
        assert flags.shape == (n,) and not flags[~np.isfinite(x[:, k])].any()
        for a, b, level_, side in find_clipping(x[:, k]):
            assert 0 <= a < b <= n and side in ("max", "min")
    tr = finner.trials["case1"]
    tv = 0.03 + np.arange(max(n // 20, 0)) * 2e-3
    trial = with_radar(with_mag(tr, t=t, values=x), t=tv, v=800 - 300 * (tv - 0.03))
    for f in diagnose_trial(trial):
        assert f.severity in ("info", "warning", "error")
        for a, b in f.samples:
            assert 0 <= a < b


def test_findings_of_a_read_campaign_name_its_files(finner, tmp_path):
    from bayesaero.campaign import load_campaign, write_campaign

    tr = finner.trials["case3"]
    m = np.array(tr.magnetometer.values)
    m[1500, 0] += 2e-6
    camp = dataclasses.replace(finner, trials={"case3": with_mag(tr, values=m)})
    write_campaign(camp, tmp_path / "c")
    (f,) = diagnose(load_campaign(tmp_path / "c"))
    assert f.file == str(tmp_path / "c" / "trials" / "case3" / "magnetometer.csv")
    assert f.samples == ((1500, 1501),)
    line = (tmp_path / "c" / "trials" / "case3" / "magnetometer.csv").read_text().splitlines()[f.lines[0][0] - 1]
    assert float(line.split(",")[0]) == pytest.approx(tr.magnetometer.time_s[1500])
    assert float(line.split(",")[1]) == pytest.approx(m[1500, 0])


# --- acting on the diagnosis before a fit (prepare_campaign) -------------------------------


def test_find_clipping_names_short_runs_at_the_rail_of_a_clipped_channel():
    x = np.sin(np.linspace(0, 200, 260))  # ~8 samples per cycle: flat tops of 1-2 samples
    y = np.minimum(x, 0.8)
    y[100:106] = 0.8                       # and one long one
    out = find_clipping(y, 3)
    at_rail = np.flatnonzero(y == 0.8)
    assert sorted(i for a, b, *_ in out for i in range(a, b)) == list(at_rail)
    assert min(b - a for a, b, *_ in out) < 3 <= max(b - a for a, b, *_ in out)
    # a channel whose maximum is reached once or twice only is not clipped
    z = x.copy()
    z[[10, 11]] = 2.0
    assert find_clipping(z, 3) == []


def test_prepare_campaign_blanks_spikes_and_clips_and_reports_every_action(finner):
    import json

    tr = finner.trials["case4"]
    m = np.array(tr.magnetometer.values)
    m[[400, 1234], 1] += 2e-6
    rail = 0.8 * np.nanmax(m[:, 2])
    m[m[:, 2] >= rail, 2] = rail
    m[2000:2100, 0] = np.nan
    messy = dataclasses.replace(finner, trials={**finner.trials, "case4": with_mag(tr, values=m)})
    prepared, report = prepare_campaign(messy)
    out = prepared.trials["case4"].magnetometer.values
    assert np.isnan(out[[400, 1234], 1]).all() and np.isnan(out[m[:, 2] == rail, 2]).all()
    assert prepared.trials["case1"] is finner.trials["case1"]
    doc = json.loads(json.dumps(report.as_dict(), allow_nan=False))
    t = doc["trials"]["case4"]
    spike = next(b for b in t["blanked"] if b["kind"] == "spike")
    assert spike["channel"] == "hy" and spike["lines"] == [[402, 402], [1236, 1236]]
    assert t["n_blanked"]["magnetometer"] == 2 + int((m[:, 2] == rail).sum())
    assert [g["samples"] for g in t["gaps"]] == [[[2000, 2100]]]
    assert {f["kind"]: f["action"] for f in t["findings"]} == {
        "spike": "blanked: not fitted", "clipped": "blanked: not fitted", "gap": "not fitted (missing samples)"}
    assert t["fitted_samples"]["magnetometer"] == int(np.isfinite(out).sum())
    assert doc["trials"]["case1"]["findings"] == [] and doc["cleaned"] is True
    assert report.summary().startswith("data: blanked ") and "1 gap not fitted" in report.summary()
    assert sum("blanked, not fitted" in n for n in report.notes()) == 2
    # --no-clean: the same report, nothing blanked
    kept, report2 = prepare_campaign(messy, clean=False)
    assert kept is messy and report2.n_blanked == 0
    assert {f["action"] for f in report2.as_dict()["trials"]["case4"]["findings"]} >= {"kept (cleaning off): fitted as measured"}


def test_prepare_campaign_refuses_a_trial_with_too_few_samples(finner):
    from bayesaero.errors import InputError

    tr = finner.trials["case2"]
    v = np.full(len(tr.radar), np.nan)
    v[:5] = tr.radar.velocity_m_s[:5]
    with pytest.raises(InputError) as err:
        prepare_campaign(dataclasses.replace(finner, trials={**finner.trials, "case2": with_radar(tr, v=v)}))
    (p,) = err.value.problems
    assert p.file == "trials/case2/radar.csv" and p.rule.startswith("trial case2 cannot be fitted: [too_few_samples]")


def test_prepare_clean_campaign_changes_nothing_and_reports_the_start_check(finner):
    prepared, report = prepare_campaign(finner)
    assert prepared is finner and report.n_blanked == 0 and report.summary() == "data: no faults found"
    assert report.notes() == [] and report.trigger_flagged == ()
    chk = report.as_dict()["trials"]["case1"]["clock_offset"]["trigger_check"]
    assert chk["radar_offset_s"] == 0 and chk["flagged"] is False
    tr = finner.trials["case1"]
    late = dataclasses.replace(finner, trials={**finner.trials, "case1": with_radar(tr, t=tr.radar.time_s + 0.005)})
    _, report = prepare_campaign(late)
    assert report.trigger_flagged == ("case1",)
    assert report.as_dict()["trials"]["case1"]["clock_offset"]["trigger_check"]["radar_offset_s"] == pytest.approx(0.005)


def test_shift_radar_clock_and_single_fit_offsets(finner):
    tr = finner.trials["case3"]
    moved = shift_radar_clock(finner, {"case3": 0.004})
    assert np.allclose(moved.trials["case3"].radar.time_s, tr.radar.time_s - 0.004)
    assert moved.trials["case1"] is finner.trials["case1"]

    class SingleLike:  # a fitted SingleFit has results_ and no solutions_
        results_ = {"case3": None}

    (e,) = fitted_clock_offsets(SingleLike()).values()
    assert e["status"] == "not determined" and "single fit" in e["reason"] and not e["flagged"]
