"""Data faults of a campaign, found from the data alone (issue 6, item 1; docs/FAULTS.md).

``diagnose(campaign)`` runs every detector on every trial and returns a list of
:class:`Finding` (trial, kind, severity, message, file, samples, suggestion). No model is
fitted: the detectors only look at the measured series (except :func:`bayesaero.fit.clock.fitted_clock_offsets`,
which reads a finished fit).

Layers:

* **array layer** -- small pure, vectorised functions on numpy arrays (``runs``,
  ``nan_runs``, ``time_gaps``, ``find_spikes``, ``find_clipping``, ``start_offset_s``,
  ``estimate_clock_offset``); 10k-sample series take milliseconds;
* **campaign layer** -- :func:`diagnose_trial` and :func:`diagnose` wrap them into findings
  that name the file, the samples (0-based index ranges into the file's series; CSV line =
  index + 2) and their times; :func:`clean_trial` blanks flagged samples so that a fit
  ignores them (blank samples are "missing" to every fit, DATA_FORMAT.md);
  :func:`prepare_campaign` does all of it before a fit (``bayesaero fit``): refuses a trial
  that cannot be fitted, blanks spike and clipped samples and returns a :class:`DataReport`
  (JSON-ready: per trial what was found and what was done);
* **after a fit** -- :func:`bayesaero.fit.clock.fitted_clock_offsets` estimates each trial's radar clock
  offset relative to its magnetometer jointly with the fitted parameters (a data-only
  check cannot; docs/FAULTS.md), and :func:`shift_radar_clock` corrects the stamps.

Severities: ``"error"`` (the trial cannot be fitted), ``"warning"`` (a fault that can bias
a fit unless handled), ``"info"`` (a note: short dropouts, samples before free flight
that are not used).

Example::

    from bayesaero.campaign import load_campaign
    from bayesaero.campaign.faults import diagnose, prepare_campaign
    for f in diagnose(load_campaign("my-campaign")):
        print(f)
    cleaned, report = prepare_campaign(load_campaign("my-campaign"))   # what bayesaero fit does
    print(report.summary())
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from functools import lru_cache, wraps
from pathlib import Path
from typing import Any, Iterable, Literal, Mapping, Sequence

import numpy as np
from scipy.ndimage import maximum_filter1d, median_filter
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_coeffs, savgol_filter

from .model import MAGNETOMETER_CHANNELS, Campaign, MagnetometerSeries, RadarSeries, Trial

Severity = Literal["info", "warning", "error"]
SEVERITIES: tuple[str, ...] = ("info", "warning", "error")

#: Standard deviation of Gaussian noise per unit of its median absolute deviation (1 / Phi^-1(3/4)).
MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class Thresholds:
    """Detector settings (docs/FAULTS.md explains each value).

    Parameters
    ----------
    gap_min_samples : int
        A missing run (nan or a jump in the time stamps) is reported when it is at least
        this many samples long (5 samples: 0.5 ms at 10 kHz, 10 ms at 500 Hz).
    gap_warn_fraction : float
        A missing run longer than this fraction of the series' in-flight span is a warning
        (shorter ones are info).
    time_jump_factor : float
        A step in the time stamps larger than this times the median step is a gap.
    spike_threshold : float
        A sample is a spike when its residual from a local polynomial exceeds this many
        robust sigmas (7: a false alarm per 10^11 Gaussian samples).
    magnetometer_window, magnetometer_order : int
        Savitzky-Golay window (samples, odd) and polynomial order of the magnetometer's
        local fit (15, 6: resolves a 150 Hz spin at 10 kHz to well below the noise).
    radar_window, radar_order : int
        Same for the radar (15 samples, quadratic: 30 ms at 500 Hz; V(t) is smooth).
    scale_window : int
        Samples of the running median of |residual| that gives the local noise scale.
    spike_max_run : int
        Longest run of consecutive flagged samples still called a spike (longer runs are
        not short spikes; they are reported as such but still named).
    clip_min_run : int
        A run of at least this many consecutive samples exactly at a channel's maximum
        or minimum is a clipped (flat) top.
    clock_offset_warn_s : float
        Start-time mismatch of radar and magnetometer above which a clock offset is
        suspected (also at least 1.5 sample periods of the slower series).
    min_radar_samples, min_magnetometer_samples : int
        Fewest valid samples after free flight (radar velocities; magnetometer rows with
        all three channels) for a fit: below this the trial is an error.
    fit_clock_offset_warn_s, fit_clock_offset_z : float
        A radar clock offset estimated from a fit (:func:`bayesaero.fit.clock.fitted_clock_offsets`) is
        flagged when it exceeds this many seconds (1 ms: the radar velocity moves by
        ``|dV/dt| x 1 ms``, about 0.3 m/s = one radar sigma on the built-in cases) and
        this many of its standard deviations.
    """

    gap_min_samples: int = 5
    gap_warn_fraction: float = 0.1
    time_jump_factor: float = 1.5
    spike_threshold: float = 7.0
    magnetometer_window: int = 15
    magnetometer_order: int = 6
    radar_window: int = 15
    radar_order: int = 2
    scale_window: int = 201
    spike_max_run: int = 3
    clip_min_run: int = 3
    clock_offset_warn_s: float = 2e-3
    min_radar_samples: int = 10
    min_magnetometer_samples: int = 100
    fit_clock_offset_warn_s: float = 1e-3
    fit_clock_offset_z: float = 5.0


DEFAULT_THRESHOLDS = Thresholds()


@dataclass(frozen=True)
class Finding:
    """One data fault in one file of one trial.

    Parameters
    ----------
    trial : str
        Trial id.
    kind : str
        ``gap``, ``time_gap``, ``spike``, ``clipped``, ``before_free_flight``,
        ``clock_offset``, ``too_few_samples``.
    severity : {"info", "warning", "error"}
    message : str
        What is wrong, in words a range engineer understands (names times and lines).
    file : str
        The file concerned (``trials/<id>/radar.csv`` when the trial has no path).
    samples : tuple of (int, int)
        Half-open 0-based index ranges ``[start, stop)`` into the file's series; CSV lines
        are ``index + 2`` (one header line).
    suggestion : str
        What to do about it.
    times : tuple of (float, float)
        ``(first, last)`` time stamp of each sample range, s.
    channel : str or None
        Magnetometer channel (``hx``, ``hy``, ``hz``) or ``velocity_m_s``; None when not
        about one channel.
    value : float or None
        A number the finding is about (estimated offset in s, clip level, count).
    """

    trial: str
    kind: str
    severity: Severity
    message: str
    file: str
    samples: tuple[tuple[int, int], ...] = ()
    suggestion: str = ""
    times: tuple[tuple[float, float], ...] = ()
    channel: str | None = None
    value: float | None = None

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")

    @property
    def lines(self) -> tuple[tuple[int, int], ...]:
        """CSV line ranges (1-based, inclusive) of :attr:`samples`."""
        return tuple((a + 2, b + 1) for a, b in self.samples)

    @property
    def indices(self) -> np.ndarray:
        """Every 0-based sample index named, sorted."""
        if not self.samples:
            return np.zeros(0, dtype=int)
        return np.concatenate([np.arange(a, b) for a, b in self.samples])

    def as_dict(self) -> dict:
        """JSON-ready form: every field, plus the CSV ``lines`` of the samples."""
        return {"trial": self.trial, "kind": self.kind, "severity": self.severity, "message": self.message,
                "file": self.file, "channel": self.channel, "value": self.value,
                "samples": [list(r) for r in self.samples], "lines": [list(r) for r in self.lines],
                "times": [list(r) for r in self.times], "suggestion": self.suggestion}

    def __str__(self) -> str:
        s = f"{self.file}: {self.severity}: [{self.kind}] {self.message}"
        return s + (f" ({self.suggestion})" if self.suggestion else "")


# ---------------------------------------------------------------------------------------
# Array layer
# ---------------------------------------------------------------------------------------


def _quiet(func):
    """Run ``func`` with floating-point warnings off: extreme readings (near the float
    range) overflow harmlessly and must not become warnings (errors under pytest)."""

    @wraps(func)
    def wrapper(*args, **kwargs):
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return func(*args, **kwargs)

    return wrapper


def runs(mask: Any) -> np.ndarray:
    """Half-open ``[start, stop)`` index ranges of the True runs of a 1-D mask, shape (k, 2)."""
    m = np.asarray(mask, dtype=bool).ravel()
    if m.size == 0:
        return np.zeros((0, 2), dtype=int)
    d = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    return np.stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)], axis=1)


def nan_runs(x: Any, min_length: int = 1) -> np.ndarray:
    """Runs of non-finite samples of a 1-D series at least ``min_length`` long, shape (k, 2)."""
    r = runs(~np.isfinite(np.asarray(x, dtype=float)))
    return r[(r[:, 1] - r[:, 0]) >= min_length]


@_quiet
def time_gaps(t: Any, factor: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Steps in the time stamps larger than ``factor`` times the median step.

    Returns
    -------
    after : ndarray of int
        Index ``i`` of the last sample before each gap (the gap is between ``t[i]`` and
        ``t[i + 1]``).
    missing : ndarray of int
        About how many samples are missing in each gap (``round(step / median) - 1``).
    """
    t = np.asarray(t, dtype=float)
    if t.size < 3 or not np.all(np.isfinite(t)):
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    dt = np.diff(t)
    med = float(np.median(dt))
    if not np.isfinite(med) or med <= 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    after = np.flatnonzero(dt > factor * med)
    missing = np.maximum(np.rint(dt[after] / med).astype(int) - 1, 1)
    return after, missing


def _segments(x: np.ndarray, t: np.ndarray | None, factor: float) -> np.ndarray:
    """Runs of finite samples not broken by a time gap, shape (k, 2)."""
    ok = np.isfinite(x)
    r = runs(ok)
    if t is None or len(r) == 0:
        return r
    after, _ = time_gaps(t, factor)
    if after.size == 0:
        return r
    cuts = after + 1  # a new segment starts after each gap
    out = []
    for a, b in r:
        inner = cuts[(cuts > a) & (cuts < b)]
        edges = np.concatenate(([a], inner, [b]))
        out.extend(zip(edges[:-1], edges[1:]))
    return np.array(out, dtype=int).reshape(-1, 2)


def _robust_scale(r: np.ndarray, scale_window: int, floor: float) -> np.ndarray:
    """Local 1-sigma of residuals: running median of |r|, no less than half the global one."""
    a = np.abs(r)
    glob = MAD_TO_SIGMA * float(np.median(a))
    if a.size >= 3:
        size = int(min(scale_window, a.size | 1))
        local = MAD_TO_SIGMA * median_filter(a, size=size, mode="mirror")
    else:
        local = np.full_like(a, glob)
    return np.maximum(np.maximum(local, 0.5 * glob), floor)


@_quiet
def find_spikes(
    x: Any,
    window: int,
    order: int,
    threshold: float = 7.0,
    t: Any = None,
    scale_window: int = 201,
    time_jump_factor: float = 1.5,
    iterations: int = 30,
) -> np.ndarray:
    """Samples that stand out of a robust local polynomial fit of a 1-D series.

    Each run of finite, evenly sampled samples (broken at nan and at jumps in ``t``) is
    fitted by :func:`robust_local_fit` (``window`` samples,
    degree ``order``, spikes weighted out); a sample is a spike when its residual exceeds
    ``threshold`` times the local robust noise sigma (:data:`MAD_TO_SIGMA` x running median of the
    plain fit's |residual| over ``scale_window`` samples, at least half the run's own,
    corrected for the fit's own weight; see :func:`robust_local_fit`). Runs shorter than
    ``window`` are not judged. The first and last ``window // 2`` samples of a run are seen
    less well, since the edge fit follows them (the very first and last sample carry
    97 % of their own fit with the magnetometer defaults, so a spike there must be ~30
    times larger than elsewhere to be seen).

    Returns
    -------
    ndarray of bool, shape (n,)
        True at spikes; never True at non-finite samples.
    """
    x = np.asarray(x, dtype=float).ravel()
    tt = None if t is None else np.asarray(t, dtype=float).ravel()
    flags = np.zeros(x.shape, dtype=bool)
    window = int(window) | 1
    order = int(max(0, min(order, window - 3)))
    finite = np.isfinite(x)
    if not finite.any():
        return flags
    # A floor keeps an exactly constant (or exactly polynomial) series from dividing by 0.
    floor = 1e-12 * float(np.max(np.abs(x[finite]))) + 1e-300
    for a, b in _segments(x, tt, time_jump_factor):
        if b - a < window:
            continue
        seg = x[a:b]
        fit, sigma, _ = robust_local_fit(seg, window, order, threshold, scale_window, floor, iterations)
        flag = np.abs(seg - fit) > threshold * sigma
        flags[a:b] = flag
    return flags


@lru_cache(maxsize=64)
def _leverage(window: int, order: int) -> tuple[np.ndarray, float]:
    """Weight of a sample on its own Savitzky-Golay value (mode "interp"): at the first
    ``window // 2`` positions, and at the centre."""
    half = window // 2
    edge = np.array([savgol_coeffs(window, order, pos=i, use="dot")[i] for i in range(half)])
    return edge, float(savgol_coeffs(window, order, use="dot")[half])


def _centre_weight(window: int, order: int) -> float:
    return _leverage(window, order)[1]


@_quiet
def robust_local_fit(
    y: Any, window: int, order: int, threshold: float = 7.0, scale_window: int = 201, floor: float = 0.0,
    iterations: int = 30,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust local polynomial fit of an evenly sampled, finite 1-D series.

    Each sample's value is the least-squares polynomial (degree ``order``) over the
    ``window`` samples centred on it (the first and last ``window // 2`` samples take the
    polynomial of the first or last full window, as ``savgol_filter(mode="interp")``),
    over the samples that carry weight. The weights start at 1 (the Savitzky-Golay
    filter); then, pass by pass, the sample with the largest excess over ``threshold``
    noise sigmas in each window is weighted out and every weighted-out sample that the
    new fit explains is weighted back in, until nothing changes. A last round starts
    with the gaps of up to 3 samples between weighted-out samples closed (the largest
    excess of a 2-3 sample spike can sit on a neighbour, through the filter's side
    lobes). So spikes drag neither their own fitted value nor their neighbours'. Only
    the windows that hold a weighted-out sample are refitted (batched normal equations),
    so the cost is one Savitzky-Golay filter plus O(outliers).

    Returns
    -------
    fit : ndarray, shape (n,)
    sigma : ndarray, shape (n,)
        Local robust 1-sigma of the noise: :data:`MAD_TO_SIGMA` x running median of the plain fit's
        |residual|, over ``sqrt(1 - h)`` (h: the centre sample's weight on its own value).
    out : ndarray of bool, shape (n,)
        The samples weighted out at the end.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    half = window // 2
    p = order + 1
    offs = np.arange(-half, half + 1)
    V = (offs / max(half, 1))[:, None] ** np.arange(p)  # (window, p)
    centre = np.clip(np.arange(n), half, n - 1 - half)  # the window each sample is fitted in
    at = ((np.arange(n) - centre) / max(half, 1))[:, None] ** np.arange(p)  # (n, p): where it is evaluated
    plain = savgol_filter(y, window, order, mode="interp")
    lev_edge, lev_mid = _leverage(window, order)
    lev = np.full(n, lev_mid)
    lev[:half] = lev_edge
    lev[n - half:] = lev_edge[::-1]
    r = y - plain
    sigma = _robust_scale(r, scale_window, floor) / np.sqrt(max(1.0 - _centre_weight(window, order), 1e-6))
    out = np.zeros(n, dtype=bool)
    fit = plain
    closed = False
    for _ in range(iterations):
        u = np.abs(y - fit) / (threshold * sigma)
        # The peak is chosen by the studentised excess u / sqrt(1 - h): near the ends a
        # sample weighs much on its own fit, and its neighbours' residuals can be larger.
        e = np.where(out, 0.0, u / np.sqrt(np.maximum(1.0 - lev, 1e-6)))
        peak = e >= maximum_filter1d(e, size=window, mode="constant")
        new = np.where(out, u > 1.0, (u > 1.0) & peak)
        if np.array_equal(new, out):
            if closed or not out.any():
                break
            closed = True
            rr = runs(~out)
            inner = rr[(rr[:, 0] > 0) & (rr[:, 1] < n) & (rr[:, 1] - rr[:, 0] <= 3)]
            for a, b in inner:
                new[a:b] = True
        out = new
        fit = plain.copy()
        if out.any():
            # Refit the samples whose window holds a weighted-out sample.
            hit = np.flatnonzero(np.convolve(out, np.ones(window), mode="same")[centre] > 0)
            idx = centre[hit][:, None] + offs  # (k, window)
            wk = (~out[idx]).astype(float)
            A = np.einsum("kw,wi,wj->kij", wk, V, V)
            B = np.einsum("kw,wi,kw->ki", wk, V, y[idx])
            A += 1e-10 * (A[:, :1, :1] + 1e-300) * np.eye(p)
            coef = np.linalg.solve(A, B[..., None])[..., 0]
            fit[hit] = np.einsum("ki,ki->k", coef, at[hit])
    return fit, sigma, out


@_quiet
def find_clipping(x: Any, min_run: int = 3) -> list[tuple[int, int, float, str]]:
    """Runs of samples stuck exactly at the series' maximum or minimum (a flat top).

    A side is clipped when at least one run at its level is ``min_run`` samples long;
    then *every* sample at that level is returned, shorter runs too (a reading exactly
    equal to the rail of a clipped channel is clipped: at 2 kHz a flat top of a spinning
    channel can last one or two samples).

    Returns
    -------
    list of (start, stop, level, side)
        Half-open index ranges, the clip level and ``"max"`` or ``"min"``.
    """
    x = np.asarray(x, dtype=float).ravel()
    finite = np.isfinite(x)
    if finite.sum() < min_run:
        return []
    out: list[tuple[int, int, float, str]] = []
    hi, lo = float(np.max(x[finite])), float(np.min(x[finite]))
    if hi == lo:  # a constant channel is dead, not clipped at one side; report it as max
        sides: list[tuple[float, str]] = [(hi, "max")]
    else:
        sides = [(hi, "max"), (lo, "min")]
    for level, side in sides:
        r = runs(x == level)
        if not ((r[:, 1] - r[:, 0]) >= min_run).any():
            continue
        for a, b in r:
            out.append((int(a), int(b), level, side))
    out.sort()
    return out


def first_valid_time(t: Any, x: Any) -> float:
    """Time of the first sample with any finite value (nan when there is none)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    ok = np.isfinite(x) if x.ndim == 1 else np.isfinite(x).any(axis=1)
    i = np.flatnonzero(ok)
    return float(t[i[0]]) if i.size else float("nan")


def start_offset_s(radar_t: Any, mag_t: Any, from_s: float = -np.inf) -> float:
    """First magnetometer time stamp minus first radar time stamp at or after ``from_s``, s.

    The trigger check: both series count time from the same trigger and both normally
    cover free flight from its start, so their first stamps at or after free flight agree
    to within a sample period of the slower series; a larger difference suggests a clock
    offset. Stamps of blank (missing) rows count, so a dropout at the start does not look
    like an offset. nan when either series has no stamp there.
    """
    r = np.asarray(radar_t, dtype=float)
    m = np.asarray(mag_t, dtype=float)
    r, m = r[r >= from_s], m[m >= from_s]
    if r.size == 0 or m.size == 0:
        return float("nan")
    return float(m[0] - r[0])


@_quiet
def estimate_clock_offset(
    t_data: Any,
    y_data: Any,
    t_pred: Any,
    y_pred: Any,
    max_shift_s: float,
    step_s: float | None = None,
) -> tuple[float, float]:
    """Clock offset of measured data against a model prediction, by least squares.

    The data stamped ``t`` are taken to be the prediction at ``t - tau``; ``tau`` is found
    on a grid of shifts in ``[-max_shift_s, max_shift_s]`` (step ``step_s``, default half
    the data's median sample period) by the mean squared misfit over the overlapping
    samples (the prediction linearly interpolated), then refined by a bounded scalar
    search around the best grid point. Equivalent to the peak of the cross-correlation
    for a signal of constant energy, but insensitive to offsets in level.

    Parameters
    ----------
    t_data : ndarray, shape (n,)
    y_data : ndarray, shape (n,) or (n, k)
        Measurements (``nan`` where missing).
    t_pred : ndarray, shape (m,)
        Strictly increasing times of the prediction; should cover ``t_data`` widened by
        ``max_shift_s`` (samples that fall outside are left out of the misfit).
    y_pred : ndarray, shape (m,) or (m, k)
    max_shift_s : float

    Returns
    -------
    tau : float
        Estimated offset, s (positive: the data's clock is late).
    rms : float
        Root-mean-square misfit at ``tau``.
    """
    td = np.asarray(t_data, dtype=float).ravel()
    yd = np.asarray(y_data, dtype=float).reshape(len(td), -1)
    tp = np.asarray(t_pred, dtype=float).ravel()
    yp = np.asarray(y_pred, dtype=float).reshape(len(tp), -1)
    if yd.shape[1] != yp.shape[1]:
        raise ValueError(f"data have {yd.shape[1]} channels, the prediction {yp.shape[1]}")
    if len(tp) < 2 or not np.all(np.diff(tp) > 0):
        raise ValueError("t_pred must be strictly increasing with at least 2 samples")
    if step_s is None:
        step_s = 0.5 * float(np.median(np.diff(td))) if len(td) > 1 else max_shift_s / 10
    step_s = max(float(step_s), 1e-12)
    n_grid = int(np.ceil(max_shift_s / step_s))
    shifts = np.arange(-n_grid, n_grid + 1) * step_s

    def misfit(taus: np.ndarray) -> np.ndarray:
        q = td[None, :] - np.asarray(taus, float).reshape(-1, 1)  # (s, n)
        inside = (q >= tp[0]) & (q <= tp[-1])
        out = np.empty(q.shape[0])
        total = np.zeros(q.shape)
        count = np.zeros(q.shape)
        for k in range(yd.shape[1]):
            pk = np.interp(q, tp, yp[:, k])
            ok = inside & np.isfinite(yd[:, k])[None, :] & np.isfinite(pk)
            total += np.where(ok, (yd[None, :, k] - pk) ** 2, 0.0)
            count += ok
        n = count.sum(axis=1)
        out[:] = np.where(n > 0, total.sum(axis=1) / np.maximum(n, 1), np.inf)
        return out

    # The grid is evaluated in blocks so that memory stays ~ 50 x n floats.
    J = np.concatenate([misfit(shifts[i:i + 50]) for i in range(0, len(shifts), 50)])
    if not np.isfinite(J).any():
        raise ValueError("the prediction does not overlap the data at any shift")
    i = int(np.argmin(J))
    lo, hi = shifts[max(i - 1, 0)], shifts[min(i + 1, len(shifts) - 1)]
    if hi > lo:
        res = minimize_scalar(lambda s: float(misfit(np.array([s]))[0]), bounds=(lo, hi), method="bounded",
                              options={"xatol": step_s * 1e-4})
        tau, j = float(res.x), float(res.fun)
        if j > J[i]:
            tau, j = float(shifts[i]), float(J[i])
    else:
        tau, j = float(shifts[i]), float(J[i])
    return tau, float(np.sqrt(j))


# ---------------------------------------------------------------------------------------
# Campaign layer
# ---------------------------------------------------------------------------------------


def _file(trial: Trial, name: str) -> str:
    if trial.path is not None:
        return str(Path(trial.path) / name)
    return f"trials/{trial.id}/{name}"


def _ranges(r: Iterable[Sequence[int]], t: np.ndarray) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[float, float], ...]]:
    samples = tuple((int(a), int(b)) for a, b in r)
    times = tuple((float(t[a]), float(t[b - 1])) for a, b in samples)
    return samples, times


def _where(samples: Sequence[tuple[int, int]], times: Sequence[tuple[float, float]], limit: int = 5) -> str:
    parts = []
    for (a, b), (ta, tb) in list(zip(samples, times))[:limit]:
        if b - a == 1:
            parts.append(f"t = {ta:.6f} s (line {a + 2})")
        else:
            parts.append(f"t = {ta:.6f}-{tb:.6f} s (lines {a + 2}-{b + 1})")
    more = len(samples) - limit
    return ", ".join(parts) + (f" and {more} more" if more > 0 else "")


def _span(t: np.ndarray, t0: float) -> float:
    tf = t[t >= t0]
    return float(tf[-1] - tf[0]) if tf.size > 1 else 0.0


def _gap_findings(trial: Trial, name: str, t: np.ndarray, cols: np.ndarray, channels: Sequence[str],
                  th: Thresholds) -> list[Finding]:
    out: list[Finding] = []
    f = _file(trial, name)
    span = _span(t, trial.free_flight_from_s)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    # nan runs: rows where any channel is missing; the message says which channels.
    missing = ~np.isfinite(cols)
    r = runs(missing.any(axis=1))
    r = r[(r[:, 1] - r[:, 0]) >= th.gap_min_samples]
    for a, b in r:
        chans = [c for k, c in enumerate(channels) if missing[a:b, k].any()]
        length = float(t[b - 1] - t[a]) + dt
        warn = span > 0 and length > th.gap_warn_fraction * span
        samples, times = _ranges([(a, b)], t)
        out.append(Finding(
            trial.id, "gap", "warning" if warn else "info",
            f"{b - a} missing samples ({', '.join(chans)}) at {_where(samples, times)}, {length * 1e3:.1f} ms"
            + (f" = {100 * length / span:.0f} % of the flight" if span > 0 else ""),
            f, samples, "missing samples are not fitted" + ("; the fit loses much of this flight" if warn else ""),
            times, chans[0] if len(chans) == 1 else None, float(b - a)))
    after, miss = time_gaps(t, th.time_jump_factor)
    for i, m in zip(after, miss):
        if m < th.gap_min_samples:
            continue
        length = float(t[i + 1] - t[i]) - dt
        warn = span > 0 and length > th.gap_warn_fraction * span
        samples = ((int(i), int(i) + 2),)
        times = ((float(t[i]), float(t[i + 1])),)
        out.append(Finding(
            trial.id, "time_gap", "warning" if warn else "info",
            f"about {m} samples are absent from the file between t = {t[i]:.6f} s (line {i + 2}) and "
            f"t = {t[i + 1]:.6f} s (line {i + 3}), {length * 1e3:.1f} ms",
            f, samples, "absent samples are not fitted" + ("; the fit loses much of this flight" if warn else ""),
            times, None, float(m)))
    return out


def _spike_findings(trial: Trial, name: str, t: np.ndarray, x: np.ndarray, channel: str, window: int, order: int,
                    th: Thresholds) -> list[Finding]:
    # Samples before free flight are not used (and launch transients are not spikes).
    x = np.where(t >= trial.free_flight_from_s, x, np.nan)
    flags = find_spikes(x, window, order, th.spike_threshold, t=t, scale_window=th.scale_window,
                        time_jump_factor=th.time_jump_factor)
    if not flags.any():
        return []
    r = runs(flags)
    samples, times = _ranges(r, t)
    longest = int((r[:, 1] - r[:, 0]).max())
    n = int(flags.sum())
    what = ("short spike" + ("s" if n != 1 else "") if longest <= th.spike_max_run
            else "outliers (runs up to %d samples)" % longest)
    return [Finding(
        trial.id, "spike", "warning",
        f"{channel}: {n} {what} at {_where(samples, times)}",
        _file(trial, name), samples,
        "bayesaero fit blanks these samples (unless --no-clean); bayesaero sample: use --likelihood student_t",
        times, channel, float(n))]


def _clip_findings(trial: Trial, t: np.ndarray, x: np.ndarray, channel: str, th: Thresholds) -> tuple[list[Finding], np.ndarray]:
    clips = find_clipping(x, th.clip_min_run)
    mask = np.zeros(x.shape, dtype=bool)
    if not clips:
        return [], mask
    out = []
    for side in ("max", "min"):
        rr = [(a, b) for a, b, _, s in clips if s == side]
        if not rr:
            continue
        level = next(lv for _, _, lv, s in clips if s == side)
        for a, b in rr:
            mask[a:b] = True
        samples, times = _ranges(rr, t)
        n = sum(b - a for a, b in rr)
        out.append(Finding(
            trial.id, "clipped", "warning",
            f"{channel}: {n} samples stuck at the channel's {side}imum {level:.6g} (clipped at the rail) at "
            f"{_where(samples, times)}",
            _file(trial, "magnetometer.csv"), samples,
            "clipped samples are not the field; bayesaero fit blanks them (unless --no-clean)",
            times, channel, level))
    return out, mask


def diagnose_trial(trial: Trial, vehicle: Any = None, thresholds: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Every data fault of one trial (see the module docstring and docs/FAULTS.md).

    ``vehicle`` is accepted for symmetry with the fitting API and is not used: every
    detector works on the data alone.
    """
    with np.errstate(all="ignore"), warnings.catch_warnings():  # see _quiet
        warnings.simplefilter("ignore", RuntimeWarning)
        return _diagnose_trial(trial, thresholds)


def _diagnose_trial(trial: Trial, th: Thresholds) -> list[Finding]:
    out: list[Finding] = []
    t0 = trial.free_flight_from_s
    rt, rv = np.asarray(trial.radar.time_s), np.asarray(trial.radar.velocity_m_s)
    mt, mv = np.asarray(trial.magnetometer.time_s), np.asarray(trial.magnetometer.values)
    rfile, mfile = _file(trial, "radar.csv"), _file(trial, "magnetometer.csv")

    # 6. too few samples to fit
    n_radar = int((np.isfinite(rv) & (rt >= t0)).sum())
    n_mag = int((np.isfinite(mv).all(axis=1) & (mt >= t0)).sum())
    if n_radar < th.min_radar_samples:
        out.append(Finding(trial.id, "too_few_samples", "error",
                           f"{n_radar} valid radar samples after free flight (t >= {t0:g} s); a fit needs at least "
                           f"{th.min_radar_samples}", rfile, (), "leave this trial out or supply its radar data",
                           value=float(n_radar)))
    if n_mag < th.min_magnetometer_samples:
        out.append(Finding(trial.id, "too_few_samples", "error",
                           f"{n_mag} complete magnetometer rows after free flight (t >= {t0:g} s); a fit needs at least "
                           f"{th.min_magnetometer_samples}", mfile, (), "leave this trial out or supply its magnetometer data",
                           value=float(n_mag)))

    # 4. samples before free flight
    for name, t, ok, label in ((rfile, rt, np.isfinite(rv), "radar"),
                               (mfile, mt, np.isfinite(mv).any(axis=1), "magnetometer")):
        before = (t < t0) & ok
        if before.any():
            r = runs(t < t0)
            samples, times = _ranges(r, t)
            out.append(Finding(trial.id, "before_free_flight", "info",
                               f"{int(before.sum())} {label} samples before free flight (t < {t0:g} s, "
                               f"{_where(samples, times)}) are not used", name, samples,
                               "nothing to do; move launch.free_flight_from_s if free flight starts earlier",
                               times, None, float(before.sum())))

    # 1. gaps
    out += _gap_findings(trial, "radar.csv", rt, rv.reshape(-1, 1), ("velocity_m_s",), th)
    out += _gap_findings(trial, "magnetometer.csv", mt, mv, MAGNETOMETER_CHANNELS, th)

    # 3. clipping (first, so that flat tops are not also called spikes)
    clipped = np.zeros(mv.shape, dtype=bool)
    for k, c in enumerate(MAGNETOMETER_CHANNELS):
        fs, mask = _clip_findings(trial, mt, mv[:, k], c, th)
        out += fs
        clipped[:, k] = mask

    # 2. spikes
    out += _spike_findings(trial, "radar.csv", rt, rv, "velocity_m_s", th.radar_window, th.radar_order, th)
    for k, c in enumerate(MAGNETOMETER_CHANNELS):
        x = np.where(clipped[:, k], np.nan, mv[:, k])
        out += _spike_findings(trial, "magnetometer.csv", mt, x, c, th.magnetometer_window, th.magnetometer_order, th)

    # 5. clock offset (trigger check)
    off = start_offset_s(rt, mt, t0)
    if np.isfinite(off):
        periods = [float(np.median(np.diff(t))) for t in (rt, mt) if len(t) > 1]
        limit = max(th.clock_offset_warn_s, 1.5 * max(periods, default=0.0))
        if abs(off) > limit:
            out.append(Finding(trial.id, "clock_offset", "warning",
                               f"the magnetometer starts {abs(off) * 1e3:.2f} ms {'after' if off > 0 else 'before'} the radar "
                               f"(first samples after free flight at t = {mt[mt >= t0][0]:.6f} s and "
                               f"{rt[rt >= t0][0]:.6f} s); if both cover free flight from its start their clocks "
                               f"are offset by about that much", mfile, (),
                               "check the recorders' trigger; the multiple fit estimates the offset "
                               "(fit.clock.fitted_clock_offsets)", (), None, off))
    order = {"error": 0, "warning": 1, "info": 2}
    out.sort(key=lambda f: order[f.severity])
    return out


def diagnose(campaign: Any, thresholds: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Every data fault of every trial of a campaign, errors first within each trial."""
    out: list[Finding] = []
    for trial in campaign.trials.values():
        out += diagnose_trial(trial, getattr(campaign, "vehicle", None), thresholds)
    return out


#: Kinds of finding whose samples :func:`clean_trial` blanks by default.
CLEANED_KINDS: tuple[str, ...] = ("spike", "clipped")


def clean_trial(trial: Trial, findings: Iterable[Finding], kinds: Sequence[str] = CLEANED_KINDS) -> Trial:
    """The trial with the samples named by ``findings`` of ``kinds`` set to ``nan`` (missing).

    A finding about one magnetometer channel blanks that channel only; one without a
    channel blanks whole rows. Findings of other trials are ignored.
    """
    import dataclasses

    v = np.array(trial.radar.velocity_m_s, dtype=float)
    m = np.array(trial.magnetometer.values, dtype=float)
    for f in findings:
        if f.trial != trial.id or f.kind not in kinds or not f.samples:
            continue
        idx = f.indices
        if Path(f.file).name == "radar.csv":
            v[idx[idx < len(v)]] = np.nan
        else:
            idx = idx[idx < len(m)]
            if f.channel in MAGNETOMETER_CHANNELS:
                m[idx, MAGNETOMETER_CHANNELS.index(f.channel)] = np.nan
            else:
                m[idx, :] = np.nan
    return dataclasses.replace(trial, radar=RadarSeries(trial.radar.time_s, v),
                               magnetometer=MagnetometerSeries(trial.magnetometer.time_s, m))


# ---------------------------------------------------------------------------------------
# Before a fit: act on the diagnosis
# ---------------------------------------------------------------------------------------

#: What the fits do about each kind of finding (the ``action`` in a :class:`DataReport`).
ACTIONS: dict[str, str] = {
    "gap": "not fitted (missing samples)",
    "time_gap": "not fitted (absent samples)",
    "spike": "blanked: not fitted",
    "clipped": "blanked: not fitted",
    "before_free_flight": "not used (before free flight)",
    "clock_offset": "flagged; the multiple fit estimates the offset",
    "too_few_samples": "refused",
}
#: Action of a spike or clipped finding when cleaning is off.
KEPT = "kept (cleaning off): fitted as measured"


def _name(file: str) -> str:
    return Path(file).name


@dataclass(frozen=True)
class DataReport:
    """What :func:`prepare_campaign` found in the data and did about it; JSON via :meth:`as_dict`.

    Attributes
    ----------
    findings : tuple of Finding
        Every finding of :func:`diagnose` (none is an error: those are refused).
    cleaned : bool
        Whether spike and clipped samples were blanked.
    trials : dict trial id -> dict
        Per trial (JSON-ready): ``findings`` (each with its ``action``), ``blanked``
        (file, kind, channel, count, samples, CSV lines, times of every blanked range),
        ``n_blanked`` (radar samples, magnetometer cells), ``gaps``,
        ``not_used_before_free_flight`` (radar, magnetometer samples), ``fitted_samples``
        (radar samples, magnetometer cells after free flight that the fit uses) and
        ``clock_offset`` (``trigger_check``: the data-only start check; ``fit``: the
        model-based estimate, once :meth:`with_clock_offsets` has added it).
    thresholds : Thresholds
    clock_offsets : dict trial id -> dict
        From :func:`bayesaero.fit.clock.fitted_clock_offsets` (empty before a fit).
    clock_correction_s : dict trial id -> float
        Radar clock offsets removed from the time stamps before a refit (empty unless a
        correction was asked for, :func:`shift_radar_clock`).
    clock_offsets_before_correction : dict trial id -> dict
        The estimates that led to the correction.
    """

    findings: tuple[Finding, ...]
    cleaned: bool
    trials: Mapping[str, Mapping[str, Any]]
    thresholds: Thresholds = DEFAULT_THRESHOLDS
    clock_offsets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    clock_correction_s: Mapping[str, float] = field(default_factory=dict)
    clock_offsets_before_correction: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def n_blanked(self) -> int:
        """Radar samples plus magnetometer cells blanked."""
        return sum(t["n_blanked"]["radar"] + t["n_blanked"]["magnetometer"] for t in self.trials.values())

    @property
    def trigger_flagged(self) -> tuple[str, ...]:
        """Trials whose radar and magnetometer start times disagree (data-only clock check)."""
        return tuple(t for t, e in self.trials.items() if e["clock_offset"]["trigger_check"]["flagged"])

    @property
    def clock_flagged(self) -> tuple[str, ...]:
        """Trials whose fitted radar clock offset is flagged."""
        return tuple(t for t, e in self.clock_offsets.items() if e.get("flagged"))

    def with_clock_offsets(self, offsets: Mapping[str, Mapping[str, Any]]) -> "DataReport":
        """The report with the fit-based clock offsets (:func:`bayesaero.fit.clock.fitted_clock_offsets`) added."""
        return replace(self, clock_offsets=dict(offsets))

    def with_clock_correction(self, correction_s: Mapping[str, float],
                              offsets_after: Mapping[str, Mapping[str, Any]]) -> "DataReport":
        """The report after the radar stamps were shifted by ``-correction_s`` and the campaign refitted."""
        return replace(self, clock_correction_s=dict(correction_s), clock_offsets_before_correction=dict(self.clock_offsets),
                       clock_offsets=dict(offsets_after))

    def as_dict(self) -> dict:
        """JSON-ready: ``{"cleaned", "summary", "n_blanked", "thresholds", "trials", ...}``."""
        trials = {}
        for tid, e in self.trials.items():
            entry = {k: v for k, v in e.items() if k != "clock_offset"}
            clock = dict(e["clock_offset"])
            if tid in self.clock_offsets:
                clock["fit"] = dict(self.clock_offsets[tid])
            if tid in self.clock_correction_s:
                clock["corrected_by_s"] = float(self.clock_correction_s[tid])
                clock["fit_before_correction"] = dict(self.clock_offsets_before_correction.get(tid, {}))
            entry["clock_offset"] = clock
            trials[tid] = entry
        th = {f: getattr(self.thresholds, f) for f in self.thresholds.__dataclass_fields__}
        return _json({"cleaned": self.cleaned, "summary": self.summary(), "n_blanked": self.n_blanked,
                      "clock_offset_convention": "radar_offset_s > 0: the radar's time stamps are late, a radar sample "
                                                 "stamped t is the speed at t - radar_offset_s (magnetometer clock as "
                                                 "reference)",
                      "thresholds": th, "trials": trials})

    def summary(self) -> str:
        """One line: what was cleaned, left out and flagged."""
        parts = []
        by_kind: dict[str, int] = {}
        for e in self.trials.values():
            for b in e["blanked"]:
                by_kind[b["kind"]] = by_kind.get(b["kind"], 0) + b["n"]
        if by_kind:
            parts.append("blanked " + " and ".join(f"{n} {k} sample{'s' if n != 1 else ''}" for k, n in sorted(by_kind.items())))
        kept = sum(f.kind in ("spike", "clipped") for f in self.findings) if not self.cleaned else 0
        if kept:
            parts.append(f"{kept} spike/clipped finding{'s' if kept != 1 else ''} NOT blanked (cleaning off)")
        gaps = sum(len(e["gaps"]) for e in self.trials.values())
        if gaps:
            parts.append(f"{gaps} gap{'s' if gaps != 1 else ''} not fitted")
        early = sum(sum(e["not_used_before_free_flight"].values()) for e in self.trials.values())
        if early:
            parts.append(f"{early} sample{'s' if early != 1 else ''} before free flight not used")
        if self.clock_correction_s:
            parts.append("radar clock offset corrected and refitted: " + ", ".join(
                f"{t} {v * 1e3:+.2f} ms" for t, v in self.clock_correction_s.items()))
        if self.clock_flagged:
            parts.append("radar clock offset flagged: " + ", ".join(
                f"{t} {self.clock_offsets[t]['radar_offset_s'] * 1e3:+.2f} ms" for t in self.clock_flagged))
        elif self.trigger_flagged and not self.clock_correction_s:
            parts.append("start times disagree in " + ", ".join(self.trigger_flagged)
                         + (" (not confirmed by the fit)" if self.clock_offsets else ""))
        return "data: " + ("; ".join(parts) if parts else "no faults found")

    def notes(self) -> list[str]:
        """Human-readable lines for ``estimates.json`` ``notes`` (one per finding and per flagged offset)."""
        out = []
        for f in self.findings:
            where = _name(f.file)
            if f.kind in ("spike", "clipped"):
                what = "blanked, not fitted" if self.cleaned else "NOT blanked (cleaning off): fitted as measured"
                out.append(f"data: {f.trial}: {where}: {f.message}: {what}")
            elif f.kind in ("gap", "time_gap"):
                out.append(f"data: {f.trial}: {where}: {f.message}: not fitted")
            elif f.kind == "before_free_flight":
                out.append(f"data: {f.trial}: {where}: {f.message}")
            elif f.kind == "clock_offset":
                out.append(f"data: {f.trial}: {f.message}")
        for tid, e in self.clock_offsets.items():
            out += _clock_notes(tid, e, self.trials.get(tid, {}), self.clock_correction_s.get(tid),
                                self.clock_offsets_before_correction.get(tid))
        return out


def _clock_notes(tid: str, e: Mapping[str, Any], trial: Mapping[str, Any], corrected: float | None,
                 before: Mapping[str, Any] | None) -> list[str]:
    trig = trial.get("clock_offset", {}).get("trigger_check", {})
    out = []
    if corrected is not None:
        b = before or {}
        out.append(f"clock: {tid}: the radar clock appeared offset by {corrected * 1e3:+.2f} ms "
                   f"(sd {b.get('sd_s', float('nan')) * 1e3:.2f} ms) relative to the magnetometer; its time stamps were "
                   f"shifted by {-corrected * 1e3:+.2f} ms and the campaign refitted"
                   + (f" (offset left after the refit: {e['radar_offset_s'] * 1e3:+.2f} ms)"
                      if e.get("radar_offset_s") is not None else ""))
        return out
    if e.get("flagged"):
        tau, sd = e["radar_offset_s"], e["sd_s"]
        late = "late" if tau > 0 else "early"
        line = (f"clock: {tid}: the radar clock appears offset by {tau * 1e3:+.2f} ms (sd {sd * 1e3:.2f} ms) relative to "
                f"the magnetometer: its time stamps are {abs(tau) * 1e3:.2f} ms {late} (a radar sample stamped t is the "
                f"speed at t {'-' if tau > 0 else '+'} {abs(tau) * 1e3:.2f} ms), worth about "
                f"{e.get('velocity_shift_m_s', float('nan')):.2f} m/s of speed. The fit took it up in V0 and in the "
                "coefficients it shares with the other trials, which are biased: check the recorders' trigger and "
                "time base, or refit with the stamps shifted (bayesaero fit --correct-clock)")
        alt = e.get("alternative")
        if alt and alt.get("delta_chi2") is not None and alt["delta_chi2"] < 10.0:
            line += (f"; the data tell this only weakly from an offset of {alt['radar_offset_s'] * 1e3:+.2f} ms in "
                     f"{alt['trial']} (chi-square difference {alt['delta_chi2']:.1f})")
        out.append(line)
    elif trig.get("flagged"):
        if e.get("radar_offset_s") is None:
            out.append(f"clock: {tid}: the start-time check suggests a radar clock offset of "
                       f"{trig['radar_offset_s'] * 1e3:+.2f} ms; this fit cannot check it ({e.get('reason', 'not determined')})")
        else:
            out.append(f"clock: {tid}: the start-time check suggested a radar clock offset of "
                       f"{trig['radar_offset_s'] * 1e3:+.2f} ms, but the fit finds {e['radar_offset_s'] * 1e3:+.2f} ms "
                       f"(sd {e['sd_s'] * 1e3:.2f} ms): more likely a recorder that started late than an offset")
    return out


def _json(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def _trial_report(before: Trial, after: Trial, findings: Sequence[Finding], cleaned: bool) -> dict:
    t0 = before.free_flight_from_s
    rt, mt = np.asarray(before.radar.time_s), np.asarray(before.magnetometer.time_s)
    rv0, mv0 = np.asarray(before.radar.velocity_m_s), np.asarray(before.magnetometer.values)
    rv1, mv1 = np.asarray(after.radar.velocity_m_s), np.asarray(after.magnetometer.values)
    entries = []
    for f in findings:
        d = f.as_dict()
        d["action"] = KEPT if (f.kind in CLEANED_KINDS and not cleaned) else ACTIONS.get(f.kind, "reported")
        entries.append(d)
    blanked = [{"file": f.file, "kind": f.kind, "channel": f.channel, "n": int(sum(b - a for a, b in f.samples)),
                "samples": [list(r) for r in f.samples], "lines": [list(r) for r in f.lines],
                "times": [list(r) for r in f.times]}
               for f in findings if cleaned and f.kind in CLEANED_KINDS and f.samples]
    gaps = [{"file": f.file, "kind": f.kind, "severity": f.severity, "channel": f.channel, "n": f.value,
             "samples": [list(r) for r in f.samples], "lines": [list(r) for r in f.lines],
             "times": [list(r) for r in f.times]} for f in findings if f.kind in ("gap", "time_gap")]
    off = start_offset_s(rt, mt, t0)
    trig = [f for f in findings if f.kind == "clock_offset"]
    return {
        "findings": entries,
        "blanked": blanked,
        "n_blanked": {"radar": int((np.isfinite(rv0) & ~np.isfinite(rv1)).sum()),
                      "magnetometer": int((np.isfinite(mv0) & ~np.isfinite(mv1)).sum())},
        "gaps": gaps,
        "not_used_before_free_flight": {"radar": int(((rt < t0) & np.isfinite(rv0)).sum()),
                                        "magnetometer": int(((mt < t0) & np.isfinite(mv0).any(axis=1)).sum())},
        "fitted_samples": {"radar": int(((rt >= t0) & np.isfinite(rv1)).sum()),
                           "magnetometer": int(np.isfinite(mv1[mt >= t0]).sum())},
        "clock_offset": {"trigger_check": {
            "magnetometer_minus_radar_start_s": off if np.isfinite(off) else None,
            "radar_offset_s": -off if np.isfinite(off) else None,
            "flagged": bool(trig),
            "method": "first time stamps at or after free flight of the two series (data only)"}},
    }


def prepare_campaign(campaign: Campaign, *, clean: bool = True,
                     thresholds: Thresholds = DEFAULT_THRESHOLDS) -> tuple[Campaign, DataReport]:
    """Diagnose a campaign before a fit, refuse what cannot be fitted, blank what would bias it.

    Runs :func:`diagnose`; a trial with an error finding (too few samples) is refused
    with an :class:`~bayesaero.errors.InputError` that names the trial, the file and the
    rule (as ``bayesaero check``). With ``clean`` the samples of spike and clipped
    findings are blanked (:func:`clean_trial`; blank = missing to every fit). Gaps,
    samples before free flight and a start-time mismatch change nothing in the data (the
    fits already skip missing and early samples); they are reported.

    Returns
    -------
    campaign : Campaign
        The campaign to fit (the same object when nothing was blanked).
    report : DataReport
        Per trial what was found and what was done (``report.as_dict()`` is JSON-ready;
        ``report.notes()`` gives lines for a results file, ``report.summary()`` one line).

    Raises
    ------
    InputError
        One problem per error finding.
    """
    from ..errors import InputError, Problem

    findings = diagnose(campaign, thresholds)
    errors = [f for f in findings if f.severity == "error"]
    if errors:
        raise InputError([Problem(f.file, f"trial {f.trial} cannot be fitted: [{f.kind}] {f.message}"
                                          + (f" ({f.suggestion})" if f.suggestion else "")) for f in errors])
    by_trial = {tid: [f for f in findings if f.trial == tid] for tid in campaign.trials}
    trials, reports = {}, {}
    for tid, trial in campaign.trials.items():
        fs = by_trial[tid]
        new = clean_trial(trial, fs) if clean and any(f.kind in CLEANED_KINDS for f in fs) else trial
        trials[tid] = new
        reports[tid] = _trial_report(trial, new, fs, clean)
    changed = any(trials[t] is not campaign.trials[t] for t in trials)
    out = replace(campaign, trials=trials) if changed else campaign
    return out, DataReport(tuple(findings), bool(clean), reports, thresholds)


def shift_radar_clock(campaign: Campaign, offsets_s: Mapping[str, float]) -> Campaign:
    """The campaign with the radar time stamps of some trials moved by ``-offset`` (s).

    ``offsets_s`` holds radar clock offsets in the convention of
    :func:`bayesaero.fit.clock.fitted_clock_offsets` (positive: the stamps are late); after the shift a radar
    sample stamped t is the speed at t. Samples that move before free flight are then
    not used.
    """
    trials = dict(campaign.trials)
    for tid, tau in offsets_s.items():
        tr = trials[tid]
        trials[tid] = replace(tr, radar=RadarSeries(np.asarray(tr.radar.time_s) - float(tau), tr.radar.velocity_m_s))
    return replace(campaign, trials=trials)


# ---------------------------------------------------------------------------------------
# After a fit: the radar clock offset from the fitted model
# ---------------------------------------------------------------------------------------


__all__ = [
    "Finding", "Thresholds", "DEFAULT_THRESHOLDS", "diagnose", "diagnose_trial", "clean_trial",
    "runs", "nan_runs", "time_gaps", "find_spikes", "robust_local_fit", "find_clipping", "first_valid_time", "start_offset_s",
    "estimate_clock_offset", "DataReport", "prepare_campaign", "shift_radar_clock", "ACTIONS",
]
