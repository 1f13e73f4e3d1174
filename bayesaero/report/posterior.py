"""Posterior figures of ``bayesaero sample``: they draw what the Bayesian layer computed.

Inputs are plain numbers computed in :mod:`bayesaero.bayes` (the ``identifiability`` dict
of :func:`bayesaero.bayes.posterior.identifiability`, the coefficient bands of
:func:`bayesaero.bayes.summary.coefficient_bands`, the predictive bands of
:func:`bayesaero.bayes.predictive.predictive_check`, the comparison of
:func:`bayesaero.bayes.sweep.compare`); nothing here reads the priors or the model.
Figures are :class:`matplotlib.figure.Figure` objects on an Agg canvas (no pyplot, no
global state).

- :func:`plot_posterior_correlation`: heat map of the posterior correlation matrix of
  the sampled weights (diverging colour map, -1 ... 1).
- :func:`plot_contraction`: one bar per weight, ``1 - var_post / var_prior``, with the
  prior-dominated threshold; prior-dominated weights in grey.
- :func:`plot_cmq_bands`: Cmq over Mach, posterior median with 50 % and 90 % bands
  (and optionally the prior's 90 % band and the truth), with the envelope's lower and
  upper curves (thesis figure 4.12), from :func:`bayesaero.bayes.summary.coefficient_bands`.

Artists carry gids for tests: ``"correlation"``, ``"contraction-bars"``,
``"contraction-threshold"``, ``"band-90"``, ``"band-50"``, ``"median"``, ``"prior-90"``,
``"truth"``, ``"envelope-lower"``, ``"envelope-upper"``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .flight import save_figure_atomic


def _figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_posterior_correlation(correlation: Any, names: Sequence[str], *, title: str = "Posterior correlation",
                               annotate: bool | None = None, figsize: tuple[float, float] | None = None) -> Figure:
    """Heat map of a correlation matrix (n x n) with the weight names on both axes.

    ``annotate`` writes the values into the cells (default when n <= 12).
    """
    C = np.asarray(correlation, float)
    n = len(names)
    if C.shape != (n, n):
        raise ValueError(f"correlation has shape {C.shape}, names give {n}")
    size = max(4.0, 0.35 * n + 2.0)
    fig = _figure(figsize or (size + 1.0, size))
    ax = fig.add_subplot()
    im = ax.imshow(C, cmap="RdBu_r", vmin=-1.0, vmax=1.0, interpolation="nearest")
    im.set_gid("correlation")
    ax.set_xticks(range(n), names, rotation=90, fontsize=8)
    ax.set_yticks(range(n), names, fontsize=8)
    if annotate if annotate is not None else n <= 12:
        for i in range(n):
            for j in range(n):
                ax.text(j, i, f"{C[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if abs(C[i, j]) > 0.6 else "black")
    fig.colorbar(im, ax=ax, label="correlation")
    ax.set_title(title)
    return fig


def plot_contraction(contraction: Mapping[str, float], *, threshold: float = 0.1,
                     figsize: tuple[float, float] | None = None) -> Figure:
    """Posterior contraction per weight as bars; those below ``threshold`` (prior-dominated) grey."""
    names = list(contraction)
    v = np.array([contraction[n] for n in names], float)
    fig = _figure(figsize or (max(5.0, 0.35 * len(names) + 2.0), 4.0))
    ax = fig.add_subplot()
    colors = ["tab:blue" if x >= threshold else "0.6" for x in v]
    bars = ax.bar(range(len(names)), np.clip(v, -0.05, 1.0), color=colors)
    for b in bars.patches:
        b.set_gid("contraction-bars")
    ax.axhline(threshold, color="k", ls=":", lw=1.0, gid="contraction-threshold")
    ax.set_xticks(range(len(names)), names, rotation=90, fontsize=8)
    ax.set_ylim(min(-0.05, float(np.min(v, initial=0.0))), 1.05)
    ax.set_ylabel("contraction  1 - var_post / var_prior")
    ax.set_title("Posterior contraction (grey: prior-dominated)")
    return fig


def plot_cmq_bands(data: Mapping[str, Any], *, figsize: tuple[float, float] = (6.5, 4.0)) -> Figure:
    """Posterior bands of Cmq over Mach with the envelope.

    ``data``: :func:`bayesaero.bayes.summary.coefficient_bands` (quantiles over Mach, prior
    band, truth, envelope curves).
    """
    fig = _figure(figsize)
    ax = fig.add_subplot()
    m = np.asarray(data["mach"], float)
    if "prior_q05" in data:
        ax.fill_between(m, data["prior_q05"], data["prior_q95"], color="0.85", label="prior 90 %", gid="prior-90")
    ax.fill_between(m, data["q05"], data["q95"], color="tab:blue", alpha=0.25, label="posterior 90 %", gid="band-90")
    ax.fill_between(m, data["q25"], data["q75"], color="tab:blue", alpha=0.45, label="posterior 50 %", gid="band-50")
    ax.plot(m, data["q50"], color="tab:blue", lw=1.5, label="posterior median", gid="median")
    if "truth" in data:
        ax.plot(m, data["truth"], "k--", lw=1.0, label="truth", gid="truth")
    if "lower" in data:
        ax.plot(data["envelope_mach"], data["lower"], color="tab:red", lw=1.2, label="envelope", gid="envelope-lower")
        ax.plot(data["envelope_mach"], data["upper"], color="tab:red", lw=1.2, gid="envelope-upper")
    ax.axhline(0.0, color="k", lw=0.5)
    c = data.get("coefficient", "Cmq")
    ax.set_xlabel("Mach")
    ax.set_ylabel(f"{c} (alpha_t = {np.degrees(float(data.get('alpha_t', 0.0))):.0f} deg)")
    ax.set_title(f"{c} posterior over Mach")
    ax.legend(fontsize=8)
    return fig


def plot_predictive_bands(bands: Mapping[str, Mapping[str, Any]], *, trial: str = "", prob: float = 0.9,
                          figsize: tuple[float, float] = (7.0, 6.0)) -> Figure:
    """Posterior predictive band and measurements of one trial, one panel per channel.

    ``bands`` is ``predictive_check(...)["bands"][trial]``: per channel ``time``,
    ``lower``, ``median``, ``upper`` and ``observed``. Artists: gids ``"band-<channel>"``,
    ``"median-<channel>"``, ``"observed-<channel>"``.
    """
    fig = _figure(figsize)
    channels = list(bands)
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, ch in zip(axes, channels):
        b = bands[ch]
        t = np.asarray(b["time"], float)
        ax.fill_between(t, b["lower"], b["upper"], color="C0", alpha=0.3, lw=0, gid=f"band-{ch}",
                        label=f"{prob:.0%} predictive")
        ax.plot(t, b["median"], color="C0", lw=0.8, gid=f"median-{ch}", label="median")
        ax.plot(t, b["observed"], ".", color="k", ms=1.0, gid=f"observed-{ch}", label="measured")
        ax.set_ylabel("V (m/s)" if ch == "V" else ch)
    axes[0].set_title(f"{trial}: posterior predictive")
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return fig


def write_posterior_figures(ident: Mapping[str, Any], out_dir: str | Path, *,
                            cmq_bands: Mapping[str, Any] | None = None,
                            predictive: Mapping[str, Any] | None = None, dpi: float = 120.0,
                            on_error: Callable[[str, BaseException], None] | None = None) -> list[Path]:
    """Correlation heat map, contraction bars, Cmq bands and predictive bands as PNGs in ``out_dir``.

    Parameters
    ----------
    ident : mapping
        :func:`bayesaero.bayes.posterior.identifiability` of the sampled weights.
    cmq_bands : mapping, optional
        :func:`bayesaero.bayes.summary.coefficient_bands` of Cmq: ``cmq_posterior.png``.
    predictive : mapping, optional
        :func:`bayesaero.bayes.predictive.predictive_check`: one
        ``predictive_<trial>.png`` per trial.
    on_error : callable, optional
        ``on_error(file_name, exception)`` for a figure that cannot be drawn or written:
        it is skipped and the others are still drawn. Without it the exception is raised.

    Returns
    -------
    list of Path
        The figures written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    draw: dict[str, Callable[[], Figure]] = {
        "posterior_correlation.png": lambda: plot_posterior_correlation(ident["correlation"], ident["names"]),
        "posterior_contraction.png": lambda: plot_contraction(ident["contraction"])}
    if cmq_bands is not None:
        draw["cmq_posterior.png"] = lambda: plot_cmq_bands(cmq_bands)
    for trial, bands in (predictive or {}).get("bands", {}).items():
        draw[f"predictive_{trial}.png"] = (lambda b=bands, t=trial: plot_predictive_bands(
            b, trial=t, prob=predictive.get("prob", 0.9)))
    paths = []
    for name, make in draw.items():
        p = out / name
        try:
            save_figure_atomic(make(), p, dpi)
        except Exception as exc:  # noqa: BLE001 - a figure never ends a run whose results are written
            if on_error is None:
                raise
            on_error(name, exc)
            continue
        paths.append(p)
    return paths


def plot_prior_sensitivity(summary: Mapping[str, Any], *, figsize: tuple[float, float] | None = None) -> Figure:
    """Shift of every weight's posterior mean per variant, in baseline posterior sds.

    ``summary`` is :func:`bayesaero.bayes.sweep.compare`'s result. One row per weight, one
    marker per variant; the band +-``limits.shift_sd`` is shaded. Artists: gid
    ``"shift-<variant>"`` per variant, ``"shift-limit"``.
    """
    names = list(summary["parameters"])
    variants = [v for v in summary["variants"] if v != summary["baseline"]]
    fig = _figure(figsize or (6.5, 1.2 + 0.3 * len(names)))
    ax = fig.add_subplot()
    lim = float(summary["limits"]["shift_sd"])
    ax.axvspan(-lim, lim, color="0.9", gid="shift-limit")
    ax.axvline(0.0, color="0.5", lw=0.8)
    y = np.arange(len(names))
    for k, v in enumerate(variants):
        dy = (k - (len(variants) - 1) / 2) * 0.6 / max(len(variants), 1)
        x = [summary["shift_sd"][v].get(n, np.nan) for n in names]
        ax.plot(x, y + dy, "o", ms=4, label=v, gid=f"shift-{v}")
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel(f"posterior mean shift (baseline '{summary['baseline']}' sd)")
    ax.set_title("Prior sensitivity")
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_leave_one_out(doc: Mapping[str, Any], *, figsize: tuple[float, float] | None = None) -> Figure:
    """Leave-one-trial-out scores: how well the other trials predict each trial.

    ``doc`` is ``loo.json`` (:func:`bayesaero.pipeline.run_leave_one_out`). Left: per
    trial the pooled surprise per sample (held-out log predictive density less what the
    prediction expects of itself, nats) minus the median of the other trials', with the
    limit ``-limits.lpd_gap`` (dashed); per-channel surprises as small markers. Right: the
    share of each channel's samples inside the 90 % predictive interval, with 0.9 and the
    limit ``limits.coverage_90``. Trials named as disagreeing are red. Artists: gids
    ``"loo-gap"``, ``"loo-gap-limit"``, ``"loo-coverage-<channel>"``, ``"loo-coverage-limit"``.
    """
    trials = [t for t in doc["trials"] if t in doc.get("scores", {})]
    verdict = doc.get("per_trial") or {}
    flagged = set(doc.get("disagreeing") or [])
    lim = doc.get("limits") or {}
    fig = _figure(figsize or (9.0, 1.6 + 0.35 * len(trials)))
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    y = np.arange(len(trials))
    gaps = [verdict.get(t, {}).get("gap") for t in trials]
    colors = ["tab:red" if t in flagged else "tab:blue" for t in trials]
    ax1.barh(y, [g if g is not None else np.nan for g in gaps], color=colors, gid="loo-gap")
    for i, t in enumerate(trials):
        med = verdict.get(t, {}).get("others_median")
        for ch, sc in doc["scores"][t]["channels"].items():
            if sc.get("n") and med is not None:
                ax1.plot(sc["surprise_per_sample"] - med, i, "|", color="0.3", ms=8)
    if lim.get("lpd_gap") is not None:
        ax1.axvline(-float(lim["lpd_gap"]), color="k", ls="--", lw=1, gid="loo-gap-limit")
    ax1.axvline(0.0, color="0.5", lw=0.8)
    ax1.set_yticks(y, trials)
    ax1.invert_yaxis()
    ax1.set_xlabel("held-out surprise per sample minus the others' median (nats)")
    ax1.set_title("Predicted from the other trials")
    channels = ("V", "hx", "hy", "hz")
    for k, ch in enumerate(channels):
        cov = [doc["scores"][t]["channels"].get(ch, {}).get("coverage_90") for t in trials]
        dy = (k - 1.5) * 0.18
        ax2.plot([c if c is not None else np.nan for c in cov], y + dy, "o", ms=4, label=ch, gid=f"loo-coverage-{ch}")
    ax2.axvline(0.9, color="0.5", lw=0.8)
    if lim.get("coverage_90") is not None:
        ax2.axvline(float(lim["coverage_90"]), color="k", ls="--", lw=1, gid="loo-coverage-limit")
    for lab in ax1.get_yticklabels():
        if lab.get_text() in flagged:
            lab.set_color("tab:red")
    ax2.set_xlim(0.0, 1.02)
    ax2.set_xlabel("share of samples in the 90 % predictive interval")
    ax2.legend(fontsize=7, loc="lower left")
    ax2.set_title("Predictive coverage")
    return fig
