"""Campaign and per-trial flight sections: trials, launch conditions, sensors, data findings;
measured vs simulated signals with residuals, alpha_t and Mach against time, polar diagram
(thesis figures 4.4-4.10, 4.15-4.24, drawn by :mod:`bayesaero.report.flight`), and the
posterior predictive bands.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...problem.estimates import weight_values
from ..blocks import (Block, ReportContext, ResultFolder, Section, TableBlock, bullets, figure,
                        report_section, text)

#: Estimate folders whose flights are drawn, in order of preference for the figure per trial.
FLIGHT_SOURCES = ("fit", "sample")
#: Dense state samples per trial for alpha_t, Mach and the polar diagram.
STATE_SAMPLES = 1500


def _median_rate(t: np.ndarray) -> int | None:
    """Sampling rate from the median time step, Hz (rounded: a rate is read, not computed with)."""
    dt = np.diff(np.asarray(t, float))
    dt = dt[dt > 0]
    return int(round(1.0 / np.median(dt))) if dt.size else None


def campaign_tables(campaign: Any) -> dict[str, list[list[Any]]]:
    """Rows of the trial, launch and sensor tables of a campaign (numbers as drawn)."""
    trials, sensors = [], []
    for tid, t in campaign.trials.items():
        m, la, at = t.model, t.launch, t.atmosphere
        trials.append([tid, m.name, m.mass_kg, m.xcg_from_nose_m, m.Ix, m.Iy, la.mach0, la.alpha0_deg,
                       la.elevation_deg, la.azimuth_deg, la.cant_deg, la.free_flight_from_s, at.density_kg_m3,
                       at.speed_of_sound_m_s])
        r, g = t.radar, t.magnetometer
        sensors.append([tid, int(np.isfinite(r.velocity_m_s).sum()), _median_rate(r.time_s),
                        float(np.nanmax(r.time_s) - np.nanmin(r.time_s)) if len(r.time_s) else None,
                        t.noise.radar_m_s, int(np.isfinite(g.values).any(axis=1).sum()), _median_rate(g.time_s),
                        str(t.magnetometer_calibration.frame), t.noise.magnetometer])
    return {"trials": trials, "sensors": sensors}


def data_findings(ctx: ReportContext) -> tuple[list[dict], str | None]:
    """The data faults of the campaign (``Finding.as_dict`` rows) and the fit's summary line.

    Read from the ``data`` report a fit or sampler wrote into ``estimates.json`` (the
    faults it acted on); only without one is the campaign diagnosed here.
    """
    for f in ctx.of_kind("fit", "sample"):
        data = (f.json("estimates.json") or {}).get("data")
        if isinstance(data, dict) and isinstance(data.get("trials"), dict):
            return ([x for t in data["trials"].values() for x in (t.get("findings") or [])], data.get("summary"))
    from ...campaign.faults import diagnose

    return [x.as_dict() for x in diagnose(ctx.campaign)], None


@report_section("campaign", title="Campaign", order=10)
def campaign_section(ctx: ReportContext) -> list[Block]:
    """Trials, launch conditions, sensors and what ``bayesaero check`` finds in the data."""
    c = ctx.campaign
    if c is None:
        return []
    v = c.vehicle
    blocks: list[Block] = [text(
        f"Campaign {c.name}: vehicle {v.name} (d = {v.diameter_m:g} m, L = {v.length_m:g} m, reference c.g. "
        f"{v.xcg_ref_from_nose_m:g} m from the nose), {len(c.trials)} trials"
        + (" (simulated: the true coefficients are known and drawn as 'truth')." if c.truth is not None else "."))]
    rows = campaign_tables(c)
    blocks.append(TableBlock("campaign-trials", ["trial", "model", "mass (kg)", "Xcg (m)", "Ix (kg m²)", "Iy (kg m²)",
                                                 "Mach₀", "α₀ (deg)", "elevation (deg)", "azimuth (deg)",
                                                 "cant (deg)", "free flight from (s)", "ρ (kg/m³)", "a (m/s)"],
                             rows["trials"], "Trials and launch conditions"))
    blocks.append(TableBlock("campaign-sensors", ["trial", "radar samples", "radar rate (Hz)", "radar span (s)",
                                                  "σ radar (m/s)", "magnetometer samples", "magnetometer rate (Hz)",
                                                  "frame", "σ magnetometer"], rows["sensors"], "Sensors"))
    findings, summary = data_findings(ctx)
    shown = [f for f in findings if f["severity"] != "info"]
    if shown:
        blocks.append(TableBlock("campaign-findings", ["trial", "severity", "kind", "file", "finding"],
                                 [[f["trial"], f["severity"], f["kind"], f["file"],
                                   f["message"] + (f" ({f['suggestion']})" if f.get("suggestion") else "")]
                                  for f in shown], "Data findings (bayesaero check; docs/FAULTS.md)"))
    n_info = len(findings) - len(shown)
    blocks.append(text(f"Data findings: {len(shown) or 'no'} warning{'s' if len(shown) != 1 else ''} or error"
                       f"{'s' if len(shown) != 1 else ''}"
                       f"{f', {n_info} informational' if n_info else ''}" + (f" ({summary})." if summary else ".")))
    notes = [n for f in ctx.of_kind("fit", "sample") for n in (f.json("estimates.json") or {}).get("notes") or []]
    if notes:
        blocks += [text("What the fits and the sampler did with the data:"), bullets(dict.fromkeys(notes))]
    return blocks


# ----------------------------------------------------------------------------- flights


def estimate_values(estimates: dict, aero: Any) -> dict[str, float]:
    """Weights of an ``estimates.json`` (estimates, and the fixed ones) that ``aero`` has."""
    names = set(aero.parameter_names)
    return {n: v for n, v in weight_values(estimates).items() if n in names}


def predicted_flights(ctx: ReportContext, folder: ResultFolder) -> dict[str, Any]:
    """Solutions (with states) of every trial of a folder's estimates: its weights and initial states.

    For a posterior these are the posterior means. Trials of the campaign that the
    estimates do not hold (refused by the fit) are left out.
    """
    def compute():
        from ...predict import load_states, predict

        est = folder.json("estimates.json")
        c = ctx.campaign
        c = replace(c, trials={t: tr for t, tr in c.trials.items() if t in (est.get("trials") or {})})
        aero = c.vehicle.aero.with_values(estimate_values(est, c.vehicle.aero))
        states = load_states(folder.path / "estimates.json", c)
        return dict(predict(c, aero, states, state_samples=STATE_SAMPLES).trials)
    return ctx.cached(("flights", folder.path), compute)


def _flight_source(ctx: ReportContext) -> ResultFolder | None:
    for kind in FLIGHT_SOURCES:
        for f in ctx.of_kind(kind):
            if (f.json("estimates.json") or {}).get("strategy") in ("multiple", "bayes"):
                return f
    return None


def predictive_bands(folder: ResultFolder) -> dict[str, Any]:
    """Posterior predictive 90 % bands per trial and channel (``predictive_check``), or {}."""
    tree = folder.datatree
    if tree is None or "posterior_predictive" not in tree.children:
        return {}
    from ...bayes.predictive import predictive_check

    return predictive_check(tree["posterior_predictive"].to_dataset(), tree["observed_data"].to_dataset())


@report_section("flights", title="Flights: measured and simulated", order=20)
def flights_section(ctx: ReportContext) -> list[Section]:
    """Per trial, the flight figure of the preferred estimates, and the posterior predictive bands."""
    if ctx.campaign is None:
        return []
    from ..flight import flight_plot_data, plot_trial

    src = _flight_source(ctx)
    post = next((f for f in ctx.of_kind("sample") if f.datatree is not None
                 and "posterior_predictive" in f.datatree.children), None)
    if src is None and post is None:
        return []
    what = None
    if src is not None:
        what = ("posterior mean" if src.kind == "sample" else "least-squares multiple fit") + f" ({src.path.name})"
    sections = []
    for tid, trial in ctx.campaign.trials.items():
        blocks: list[Block] = []
        if src is not None:
            def data(tid=tid, trial=trial):
                sols = predicted_flights(ctx, src)
                if tid not in sols:
                    raise KeyError(f"trial {tid} is not in the estimates of {src.path}")
                return flight_plot_data(trial, sols[tid])
            blocks.append(figure(f"flight-{tid}", f"Trial {tid}: measured (dots) and simulated from the {what} "
                                 "radar velocity and magnetometer, residuals (measured − simulated) with ±1σ of the "
                                 "stated noise; total angle of attack and Mach number; polar diagram of the yaw in "
                                 "the non-rolling frame (thesis figures 4.15–4.24).", data,
                                 lambda d, tid=tid: plot_trial(d, title=f"Trial {tid} — {what}")))
        if post is not None:
            def bands(tid=tid):
                check = ctx.cached(("bands", post.path), lambda: predictive_bands(post))
                return {"prob": check["prob"], "coverage": check["coverage"].get(tid), "bands": check["bands"][tid]}
            blocks.append(figure(f"predictive-{tid}", f"Trial {tid}: posterior predictive check ({post.path.name}): "
                                 "the 90 % predictive band and the measurements, both relative to the predictive "
                                 "median (a band around the signal itself would be thinner than its line); each "
                                 "panel's title gives the share of measurements inside the band.", bands,
                                 lambda d, tid=tid: plot_predictive_residuals(d, trial=tid)))
        sections.append(Section(f"trial-{tid}", f"Trial {tid}", blocks))
    return sections


def plot_predictive_residuals(data: dict[str, Any], *, trial: str = "") -> Figure:
    """Predictive band and measurements minus the predictive median, one panel per channel.

    ``data``: ``{"prob", "coverage": {channel: share}, "bands": {channel: {"time", "lower",
    "median", "upper", "observed"}}}`` (one trial of ``predictive_check``). Axes are
    labelled by channel; artists carry gids ``"band"``, ``"observed"``.
    """
    bands = data["bands"]
    fig = Figure(figsize=(13.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    channels = list(bands)
    for k, ch in enumerate(channels):
        ax = fig.add_subplot(2, (len(channels) + 1) // 2, k + 1)
        ax.set_label(ch)
        b = bands[ch]
        t, med = np.asarray(b["time"], float), np.asarray(b["median"], float)
        ax.fill_between(t, np.asarray(b["lower"]) - med, np.asarray(b["upper"]) - med, color="tab:blue", alpha=0.3,
                        lw=0, gid="band", label=f"{data['prob']:.0%} predictive band")
        ax.plot(t, np.asarray(b["observed"], float) - med, ".", ms=1.5, color="k", gid="observed", label="measured")
        ax.axhline(0.0, color="0.4", lw=0.6)
        cov = (data.get("coverage") or {}).get(ch)
        ax.set_title(f"{ch}" + (f": {cov:.0%} of the measurements inside" if cov is not None else ""), fontsize=9)
        ax.set_ylabel(f"{ch} − median" + (" (m/s)" if ch == "V" else ""))
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Trial {trial}: posterior predictive check")
    return fig


def flight_range(ctx: ReportContext) -> dict[str, float]:
    """Mach range and largest total angle of attack of the campaign's flights.

    From the predicted flights when there are estimates (the states), else from the
    measured radar velocity and the launch angles.
    """
    c = ctx.campaign
    src = _flight_source(ctx)
    mach, alpha = [], []
    if src is not None:
        try:
            from ..flight import flight_plot_data

            for tid, sol in predicted_flights(ctx, src).items():
                d = flight_plot_data(c.trials[tid], sol)
                mach += [float(np.nanmin(d.mach)), float(np.nanmax(d.mach))]
                alpha.append(float(np.nanmax(d.alpha_t_deg)))
        except Exception:  # the flights are drawn (and their failure shown) in their own section
            mach, alpha = [], []
    if not mach:
        for t in c.trials.values():
            v = np.asarray(t.radar.velocity_m_s, float)
            v = v[np.isfinite(v)]
            if v.size:
                mach += [float(v.min()) / t.atmosphere.speed_of_sound_m_s, float(v.max()) / t.atmosphere.speed_of_sound_m_s]
            alpha.append(abs(t.launch.alpha0_deg))
    return {"mach_min": min(mach), "mach_max": max(mach), "alpha_t_max_deg": max(max(alpha), 1.0)}


__all__ = ["campaign_section", "campaign_tables", "data_findings", "plot_predictive_residuals", "estimate_values", "flight_range", "flights_section",
           "predicted_flights", "predictive_bands"]
