"""First guesses of one trial from its raw signals, without hand tuning (issue 4, item 4).

Three small fits, each on the instrument that sees the quantity best, then linear theory:

1. **Speed and drag, radar.** The point-mass drag law ``dV/dt = -k V^2 - g sin(gamma)``
   has the closed form ``V = V0 / (1 + k V0 tau) - g sin(gamma) tau`` (``tau = t - t0``,
   gravity to first order); a least-squares fit gives ``V0`` and ``k`` and
   ``CD = 2 m k / (rho S)`` at the trial's mean Mach number.
2. **Roll, radial magnetometers.** With ``(h1, h2, h3) = T_BE(0, theta, psi) H_E`` the
   field in the non-rolling frame, the body reads ``hy + i hz = (h2 + i h3) e^{-i phi}``,
   so ``phi(t) = arg(h2 + i h3) - arg(hy + i hz)`` (unwrapped). The phase is fitted with
   the roll equation ``pdot = (qS d / Ix) (Clp p d / (2V) + Cld delta)`` (MODEL.md)
   along the radar's ``V(t)``: ``phi0``, ``p0`` and, when the vehicle has them and the
   data show them, ``Clp`` (roll-up or spin decay) and ``Cld`` (fin cant).
3. **Yaw, axial magnetometer.** ``hx`` depends on ``theta, psi`` only (not on the roll),
   i.e. on the non-rolling complex yaw, which linear theory writes as two damped modes
   (``stability.py``). In arc length ``s`` (``ds = V dt``) the modes have constant
   frequency and damping even though the speed falls, so ``hx(s)`` is fitted with
   ``c0 + c1 s + c2 s^2 + sum_{f,s} e^{lambda s} (a cos(omega s) + b sin(omega s))``
   by variable projection, with the exact linear-theory constraint
   ``omega_fast + omega_slow = P / V`` (``P = Ix p / Iy``) that ties the two
   frequencies to the measured spin. The characteristic equation of
   :mod:`bayesaero.stability` in arc-length units,
   ``sigma^2 + (h - i P') sigma - (m + t (t - h) + i P' t) = 0``, then gives::

       h = -(lambda_f + lambda_s)                          (sum of the roots)
       m = -Re(sigma_f sigma_s) - t (t - h)                (product of the roots)
       Cma(c.g.) = 2 Iy m / (rho S d),   Cmq = 4 Iy (t - dv - h) / (rho S d^2)

   with ``t = rho S CLa / (2 m)`` (lift, from the vehicle's nominal CLa: the magnetometer
   barely sees it) and ``dv = rho S CD / (2 m)`` (drag, from step 1).

The angles of attack and the pitch and yaw rates start at zero and the attitude at the
launch elevation and azimuth: the first stage of the single fit (initial state only,
coefficients held) recovers them, the output being nearly linear in them.

Every estimate that the data cannot give (a coefficient the signal does not show, a fit
that fails its sanity check) falls back to the vehicle description's nominal value at the
trial's mean Mach number, and :attr:`FirstGuess.sources` says which came from where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
from scipy.optimize import least_squares

from ..dynamics import GRAVITY, INITIAL_STATE_NAMES, euler_to_dcm_BE
from ..vehicle import Envelope

#: Fewest oscillation cycles of the yaw motion over the flight for the yaw fit to be used.
MIN_YAW_CYCLES = 1.5
#: The oscillating part of ``hx`` must exceed this many noise sigmas (rms) to be used.
MIN_YAW_SNR = 3.0
#: Least Mach span (max - min) of a flight for the roll fit to try Clp's and Cld's Mach slopes as well.
MIN_ROLL_SLOPE_MACH_SPAN = 0.1
#: The roll fit with the Mach slopes is kept when its rms phase misfit is below this
#: fraction of the fit without them (slopes that only trade with Clp and Cld do not pay).
ROLL_SLOPE_GAIN = 0.5
#: The roll fit's p0 stays within this fraction of the spin of the first 5 ms (their phase slope).
ROLL_P0_RANGE = 0.5
#: The roll fit's Clp, Cld and their slopes stay within this many magnitudes (max(|start|, 1))
#: of their start (the vehicle's nominal values).
ROLL_COEFFICIENT_RANGE = 10.0


@dataclass(frozen=True)
class DragEstimate:
    """Result of the radar drag-law fit.

    Attributes
    ----------
    t0 : float
        Start of free flight, s.
    V0 : float
        Speed at ``t0``, m/s.
    k : float
        ``rho S CD / (2 m)``, 1/m.
    g_sin_gamma : float
        Gravity along the path, m/s^2.
    CD : float
    mach_mean : float
        Time mean of ``V / a`` over the radar samples.
    residual_sd : float
        rms residual of the fit, m/s.
    speed_of_sound : float
        m/s.
    """

    t0: float
    V0: float
    k: float
    g_sin_gamma: float
    CD: float
    mach_mean: float
    residual_sd: float
    speed_of_sound: float

    def speed(self, t: Any) -> np.ndarray:
        """``V(t)``, m/s."""
        tau = np.asarray(t, float) - self.t0
        return self.V0 / (1.0 + self.k * self.V0 * tau) - self.g_sin_gamma * tau

    def arc_length(self, t: Any) -> np.ndarray:
        """``s(t) = int V dt`` from ``t0``, m (the drag part; gravity is negligible here)."""
        tau = np.asarray(t, float) - self.t0
        return np.log1p(self.k * self.V0 * tau) / self.k if self.k > 0 else self.V0 * tau


def drag_from_radar(time_s: np.ndarray, velocity_m_s: np.ndarray, t0: float, mass_kg: float, area_m2: float,
                    density_kg_m3: float, speed_of_sound_m_s: float, elevation_rad: float = 0.0) -> DragEstimate:
    """Fit the point-mass drag law to the radar samples after free flight.

    Parameters
    ----------
    time_s, velocity_m_s : ndarray
        Radar samples (``nan`` = missing); only ``t >= t0`` are used.
    t0 : float
        Start of free flight, s.
    mass_kg, area_m2, density_kg_m3, speed_of_sound_m_s : float
        Model mass, reference area ``S``, air density and speed of sound.
    elevation_rad : float
        Path angle ``gamma`` for the gravity term.
    """
    t = np.asarray(time_s, float)
    v = np.asarray(velocity_m_s, float)
    keep = (t >= t0) & np.isfinite(v)
    t, v = t[keep], v[keep]
    tau = t - t0
    g = GRAVITY * math.sin(elevation_rad)
    # Linear start: 1/V = 1/V0 + k tau is exact without gravity.
    A = np.column_stack([np.ones_like(tau), tau])
    c, *_ = np.linalg.lstsq(A, 1.0 / v, rcond=None)
    V0, k = 1.0 / c[0], max(float(c[1]), 0.0)

    def res(x):
        return x[0] / (1.0 + x[1] * x[0] * tau) - g * tau - v

    sol = least_squares(res, [V0, k], x_scale=[max(V0, 1.0), max(k, 1e-6)], method="lm")
    V0, k = map(float, sol.x)
    CD = 2.0 * mass_kg * k / (density_kg_m3 * area_m2)
    est = DragEstimate(t0, V0, k, g, CD, 0.0, float(np.sqrt(np.mean(sol.fun ** 2))), speed_of_sound_m_s)
    mach_mean = float(np.mean(est.speed(np.linspace(t0, t[-1], 200)))) / speed_of_sound_m_s
    return replace(est, mach_mean=mach_mean)


# --------------------------------------------------------------------------- roll


def unwrap_with_gaps(t: np.ndarray, wrapped: np.ndarray) -> np.ndarray:
    """Unwrap a phase that may have gaps in time.

    Within a run of consecutive samples ``numpy.unwrap`` is exact while the phase moves
    less than pi per sample; across a gap (a telemetry dropout) the next run is shifted
    by the multiple of 2 pi that puts it closest to the straight-line extrapolation of the
    rate at the end of the previous run.
    """
    t = np.asarray(t, float)
    wrapped = np.asarray(wrapped, float)
    if t.size < 2:
        return wrapped.copy()
    dt = np.diff(t)
    step = float(np.median(dt))
    breaks = np.flatnonzero(dt > 1.5 * step) + 1
    runs = np.split(np.arange(t.size), breaks)
    out = np.empty_like(wrapped)
    for i, run in enumerate(runs):
        out[run] = np.unwrap(wrapped[run])
        if i == 0:
            continue
        prev = runs[i - 1]
        tail = prev[-min(len(prev), 10):]
        rate = np.polyfit(t[tail], out[tail], 1)[0] if len(tail) >= 2 else 0.0
        predicted = out[prev[-1]] + rate * (t[run[0]] - t[prev[-1]])
        out[run] += 2 * math.pi * round((predicted - out[run[0]]) / (2 * math.pi))
    return out


@dataclass(frozen=True)
class RollEstimate:
    """Result of the radial-magnetometer roll fit.

    Attributes
    ----------
    phi0 : float
        Roll angle at ``t0``, rad.
    p0 : float
        Roll rate at ``t0``, rad/s.
    Clp, Cld : float or None
        Roll damping and fin-cant roll moment (per rad) when fitted.
    p_over_V : float
        Time mean of ``p / V`` along the fitted roll history, rad/m.
    residual_sd : float
        rms phase residual, rad.
    Clp_slope, Cld_slope : float
        Corrections to the Mach slopes of Clp's and Cld's shapes (per Mach number) when the
        fit needed them (:data:`ROLL_SLOPE_GAIN`), else 0 (Cld's: 0 too when Cld is not
        fitted).
    """

    phi0: float
    p0: float
    Clp: float | None
    Cld: float | None
    p_over_V: float
    residual_sd: float
    Clp_slope: float = 0.0
    Cld_slope: float = 0.0


def _roll_history(t: np.ndarray, p0: float, Clp: np.ndarray | float, Cld: np.ndarray | float, drag: DragEstimate,
                  a_roll: np.ndarray, delta: float, d: float) -> np.ndarray:
    """Roll rate along ``t`` from ``pdot = A (Clp p d / (2V) + Cld delta)``, exponential integrator.

    ``a_roll`` (``A = qS d / Ix``) and ``Clp``, ``Cld`` are given at the midpoints of ``t``.
    """
    V_mid = drag.speed(0.5 * (t[1:] + t[:-1]))
    h = np.diff(t)
    decay = -a_roll * Clp * d / (2.0 * V_mid)          # 1/s, > 0 for roll damping
    forcing = a_roll * Cld * delta                      # rad/s^2
    e = np.exp(-decay * h)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(np.abs(decay * h) > 1e-12, (1.0 - e) / decay, h)
    p = np.empty(t.size)
    p[0] = p0
    for i in range(h.size):
        p[i + 1] = p[i] * e[i] + forcing[i] * gain[i]
    return p


def roll_from_magnetometer(time_s: np.ndarray, h_body: np.ndarray, earth_field: np.ndarray, theta: float, psi: float,
                           drag: DragEstimate, *, Ix: float, d: float, area_m2: float, density_kg_m3: float,
                           delta: float, Clp_start: float | None, Cld_start: float | None,
                           Clp_shape=None, Cld_shape=None) -> RollEstimate:
    """Fit roll angle, roll rate and (when given a start) ``Clp``, ``Cld`` to the radial phase.

    Parameters
    ----------
    time_s : ndarray (n,)
        Magnetometer times after free flight, s.
    h_body : ndarray (n, 3)
        Body-axis field (``nan`` = missing).
    earth_field : ndarray (3,)
        ``H_E`` (N, E, down).
    theta, psi : float
        Pitch and yaw attitude used for the non-rolling field, rad.
    drag : DragEstimate
        Supplies ``V(t)``.
    Ix, d, area_m2, density_kg_m3 : float
        Axial inertia, diameter, reference area, air density.
    delta : float
        Fin cant, rad.
    Clp_start, Cld_start : float or None
        Starts of the roll coefficients at the trial's mean Mach number; None: the
        coefficient is not fitted (absent from the vehicle, or ``Cld`` without fin cant).
    Clp_shape, Cld_shape : callable, optional
        ``f(mach) -> C(mach) - C(mach_mean)``: how the coefficient varies along the flight
        about its fitted value (the vehicle's nominal shape); default constant.

    Raises
    ------
    ValueError
        When the radial field is too weak to give a phase (flight along the Earth field).
    """
    t = np.asarray(time_s, float)
    h = np.asarray(h_body, float)
    ok = np.isfinite(h[:, 1]) & np.isfinite(h[:, 2])
    t, h = t[ok], h[ok]
    T = np.array(euler_to_dcm_BE(0.0, theta, psi), float)
    hn = T @ np.asarray(earth_field, float)
    radial = hn[1] + 1j * hn[2]
    if abs(radial) < 0.05 * np.linalg.norm(earth_field):
        raise ValueError("the radial Earth field is too weak for a roll phase (flight nearly along the field)")
    phase = unwrap_with_gaps(t, np.angle(radial * np.conj(h[:, 1] + 1j * h[:, 2])))
    # Start: straight line through the first 5 ms (at least 10 samples).
    n0 = max(10, int(np.searchsorted(t, t[0] + 0.005)))
    p_lin, phi_lin = np.polyfit(t[:n0] - drag.t0, phase[:n0], 1)
    V_mid = drag.speed(0.5 * (t[1:] + t[:-1]))
    a_roll = 0.5 * density_kg_m3 * V_mid ** 2 * area_m2 * d / Ix
    mach_mid = V_mid / drag.speed_of_sound
    clp_var = Clp_shape(mach_mid) if Clp_shape is not None else 0.0
    cld_var = Cld_shape(mach_mid) if Cld_shape is not None else 0.0
    fit_clp = Clp_start is not None
    fit_cld = fit_clp and Cld_start is not None and delta != 0.0

    dmach = mach_mid - drag.mach_mean
    # Clp's Mach slope (a correction to the nominal shape) can be fitted when the flight
    # spans enough Mach numbers; it is kept when it explains the phase far better.
    try_slope = fit_clp and float(np.ptp(mach_mid)) >= MIN_ROLL_SLOPE_MACH_SPAN
    n_base = 2 + fit_clp + fit_cld  # phi0, p0 (, Clp (, Cld)); the slopes come last when fitted

    def slopes_of(x):
        if x.size == n_base:
            return 0.0, 0.0
        return x[n_base], (x[n_base + 1] if fit_cld else 0.0)

    def unpack(x):
        clp = x[2] if fit_clp else 0.0
        cld = x[3] if fit_cld else (Cld_start or 0.0)
        return x[0], x[1], clp, cld

    def model(x):
        phi0, p0, clp, cld = unpack(x)
        clp_slope, cld_slope = slopes_of(x)
        p = _roll_history(t, p0, clp + clp_var + clp_slope * dmach, cld + cld_var + cld_slope * dmach, drag, a_roll,
                          delta, d)
        return phi0 + np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))]), p

    start = [phi_lin + p_lin * (t[0] - drag.t0), p_lin]
    if fit_clp:
        start.append(Clp_start)
    if fit_cld:
        start.append(Cld_start)
    # phi0 refers to t[0] inside the model; shifted to t0 below.
    scale = [1.0, max(abs(p_lin), 10.0)] + [max(abs(v), 1.0) for v in start[2:]]
    # Bounded: with Clp and Cld free, the phase is matched as well by a spin that relaxes
    # within a few samples to its fin-cant equilibrium (-2 V Cld delta / (Clp d)), and in that
    # valley p0 is undetermined (measured on calibration replicates: Clp -8e5, Cld 3e5,
    # p0 7600 rad/s for 897; its start tumbled). The spin at launch is the first 5 ms' phase
    # slope within ROLL_P0_RANGE; the roll coefficients stay within ROLL_COEFFICIENT_RANGE of
    # their magnitudes.
    lo = [-np.inf, p_lin - ROLL_P0_RANGE * scale[1]] + [v - ROLL_COEFFICIENT_RANGE * s for v, s in zip(start[2:], scale[2:])]
    hi = [np.inf, p_lin + ROLL_P0_RANGE * scale[1]] + [v + ROLL_COEFFICIENT_RANGE * s for v, s in zip(start[2:], scale[2:])]
    sol = least_squares(lambda x: model(x)[0] - phase, start, x_scale=scale, bounds=(lo, hi), method="trf",
                        max_nfev=2000)
    if try_slope:
        # A Clp whose Mach slope differs from the nominal shape makes the spin rise and fall
        # within the flight in a way the nominal shape cannot follow; the fit then lands on
        # a wrong p0 (measured on calibration replicates: p0 1553 rad/s for 868, 1.5 rad rms).
        # Cld's slope as well: a fin-cant moment whose Mach slope is not nominal does the same.
        slope_scale = [max(abs(v), 1.0) for v in sol.x[2:n_base]]
        with_slope = least_squares(lambda x: model(x)[0] - phase, np.r_[sol.x, np.zeros(len(slope_scale))],
                                   x_scale=scale + slope_scale, method="trf", max_nfev=2000,
                                   bounds=(lo + [-ROLL_COEFFICIENT_RANGE * v for v in slope_scale],
                                           hi + [ROLL_COEFFICIENT_RANGE * v for v in slope_scale]))
        if np.sqrt(np.mean(with_slope.fun ** 2)) < ROLL_SLOPE_GAIN * np.sqrt(np.mean(sol.fun ** 2)):
            sol = with_slope
    phi_t, p_t = model(sol.x)
    phi0, p0, clp, cld = unpack(sol.x)
    # Back to t0 (the first present sample may come a little later).
    phi0 = phi0 - p0 * (t[0] - drag.t0)
    V = drag.speed(t)
    return RollEstimate(
        phi0=float(math.remainder(phi0, 2 * math.pi)), p0=float(p_t[0]),
        Clp=float(clp) if fit_clp else None, Cld=float(cld) if fit_cld else None,
        p_over_V=float(np.mean(p_t / V)), residual_sd=float(np.sqrt(np.mean(sol.fun ** 2))),
        Clp_slope=float(slopes_of(sol.x)[0]), Cld_slope=float(slopes_of(sol.x)[1]),
    )


# --------------------------------------------------------------------------- yaw


@dataclass(frozen=True)
class YawEstimate:
    """Damped two-mode fit of the axial magnetometer in arc length.

    Attributes
    ----------
    omega_fast, omega_slow : float
        Magnitudes of the mode frequencies, rad/m.
    lambda_fast, lambda_slow : float
        Damping rates, 1/m (negative = damped).
    amplitude_rms : float
        rms of the oscillating part of ``hx``, field unit.
    amplitude_start : float
        Sum of the modes' amplitudes in ``hx`` at the start of the record, field unit (the
        damped modes are largest there).
    snr : float
        ``amplitude_rms`` over the noise sigma.
    cycles : float
        Yaw cycles over the flight.
    """

    omega_fast: float
    omega_slow: float
    lambda_fast: float
    lambda_slow: float
    amplitude_rms: float
    snr: float
    cycles: float
    amplitude_start: float = 0.0


def _fft_peak(s: np.ndarray, y: np.ndarray) -> float:
    """Angular frequency (rad per unit of ``s``) of the strongest oscillation of ``y(s)``."""
    n = s.size
    su = np.linspace(s[0], s[-1], n)
    yu = np.interp(su, s, y)
    yu = yu - np.polyval(np.polyfit(su, yu, 2), su)
    spec = np.abs(np.fft.rfft(yu * np.hanning(n), 8 * n))
    freq = np.fft.rfftfreq(8 * n, su[1] - su[0])
    low = 2.0 / (s[-1] - s[0])                      # at least two cycles over the record
    spec[freq < low] = 0.0
    return 2 * math.pi * float(freq[int(np.argmax(spec))])


def _varpro_design(s: np.ndarray, omegas: tuple[float, ...], lambdas: tuple[float, ...]) -> np.ndarray:
    cols = [np.ones_like(s), s, s * s]
    for w, lam in zip(omegas, lambdas):
        e = np.exp(lam * s)
        cols += [e * np.cos(w * s), e * np.sin(w * s)]
    return np.column_stack(cols)


def yaw_from_axial(s_m: np.ndarray, hx: np.ndarray, spin_per_m: float, noise_sigma: float) -> YawEstimate | None:
    """Frequencies and damping of the two yaw modes from ``hx`` against arc length.

    Parameters
    ----------
    s_m : ndarray (n,)
        Arc length of every sample, m (increasing).
    hx : ndarray (n,)
        Axial field, body axes (``nan`` = missing).
    spin_per_m : float
        ``P / V = Ix p / (Iy V)``, rad/m: the split between the two frequencies.
    noise_sigma : float
        Magnetometer noise, to judge whether an oscillation is seen.

    Returns
    -------
    YawEstimate or None
        None when the signal shows no usable oscillation.
    """
    ok = np.isfinite(hx)
    s, y = np.asarray(s_m, float)[ok], np.asarray(hx, float)[ok]
    if s.size < 50:
        return None
    L = float(s[-1] - s[0])
    x = (s - s[0]) / L                                   # unit record: well-conditioned columns
    w0 = _fft_peak(x, y)
    split = abs(spin_per_m) * L
    two_modes = split > 2 * math.pi                      # at least one beat of the two modes over the record
    ys = float(np.std(y)) or 1.0

    def parts(z):
        wbar = z[0]
        if two_modes:
            return (wbar + split / 2, abs(wbar - split / 2)), (z[1], z[2])
        return (wbar,), (z[1],)

    def res(z):
        om, lam = parts(z)
        A = _varpro_design(x, om, lam)
        c, *_ = np.linalg.lstsq(A, y / ys, rcond=None)
        return A @ c - y / ys

    # The strongest peak may be either mode or their blend: start from each.
    starts = [w0, w0 - split / 2, w0 + split / 2] if two_modes else [w0]
    best = None
    for w in starts:
        if w <= split / 2 + 1e-9 and two_modes:
            continue
        z0 = [w, 0.0, 0.0] if two_modes else [w, 0.0]
        lo = [0.5 * w] + [-30.0] * (len(z0) - 1)
        hi = [2.0 * w] + [30.0] * (len(z0) - 1)
        try:
            sol = least_squares(res, z0, bounds=(lo, hi), x_scale=[max(w, 1.0)] + [1.0] * (len(z0) - 1))
        except ValueError:
            continue
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        return None
    sol = best
    om, lam = parts(sol.x)
    A = _varpro_design(x, om, lam)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    osc = A[:, 3:] @ c[3:]
    amp = float(np.sqrt(np.mean(osc ** 2)))
    amp0 = float(sum(math.hypot(c[3 + 2 * k], c[4 + 2 * k]) for k in range(len(om))))
    wf, ws = (om[0], om[1]) if two_modes else (om[0] + split / 2, abs(om[0] - split / 2))
    lf, ls = (lam[0], lam[1]) if two_modes else (lam[0], lam[0])
    return YawEstimate(wf / L, ws / L, lf / L, ls / L, amp, amp / noise_sigma, float(np.mean(om)) / (2 * math.pi), amp0)


def moments_from_yaw(yaw: YawEstimate, *, density_kg_m3: float, area_m2: float, d: float, mass_kg: float, Iy: float,
                     CD: float, CLa: float, spin_per_m: float) -> tuple[float, float]:
    """``(Cma at the model's c.g., Cmq)`` from the yaw modes through linear theory.

    Statically stable branch (``Cma < 0``: the two modes turn in opposite senses), see
    the module docstring for the relations.
    """
    sgn = 1.0 if spin_per_m >= 0 else -1.0
    sigma_f = complex(yaw.lambda_fast, sgn * yaw.omega_fast)
    sigma_s = complex(yaw.lambda_slow, -sgn * yaw.omega_slow)
    t = density_kg_m3 * area_m2 * CLa / (2.0 * mass_kg)
    dv = density_kg_m3 * area_m2 * CD / (2.0 * mass_kg)
    h = -(yaw.lambda_fast + yaw.lambda_slow)
    m = -(sigma_f * sigma_s).real - t * (t - h)
    cma = 2.0 * Iy * m / (density_kg_m3 * area_m2 * d)
    cmq = 4.0 * Iy * (t - dv - h) / (density_kg_m3 * area_m2 * d * d)
    return float(cma), float(cmq)


# --------------------------------------------------------------------------- assembly


@dataclass(frozen=True)
class FirstGuess:
    """Start of the single fit of one trial.

    Attributes
    ----------
    trial_id : str
    x0 : ndarray (9,)
        Initial state, order :data:`~bayesaero.dynamics.INITIAL_STATE_NAMES`.
    coefficients : dict
        Constant value of every coefficient of the vehicle description at the trial's
        mean Mach number; ``Cma`` about the model's own c.g.
    mach_mean : float
    slope_corrections : dict
        Coefficient -> correction to its nominal Mach slope (per Mach number) that the
        signals showed (the roll fit's ``Clp``); the others follow the nominal shape.
    sources : dict
        Coefficient or state name -> where the value came from.
    drag, roll, yaw
        The intermediate fits (``yaw`` None when no oscillation was usable).
    notes : tuple of str
    """

    trial_id: str
    x0: np.ndarray
    coefficients: dict[str, float]
    mach_mean: float
    sources: dict[str, str]
    drag: DragEstimate
    roll: RollEstimate
    yaw: YawEstimate | None
    notes: tuple[str, ...] = field(default=())
    slope_corrections: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "x0": {n: float(v) for n, v in zip(INITIAL_STATE_NAMES, self.x0)},
            "coefficients": {c: float(v) for c, v in self.coefficients.items()},
            "mach_mean": self.mach_mean, "sources": dict(self.sources), "notes": list(self.notes),
            "slope_corrections": {c: float(v) for c, v in self.slope_corrections.items()},
        }


def nominal_constants(vehicle, mach: float) -> dict[str, float]:
    """The vehicle's nominal coefficients at ``mach`` and zero incidence (reference c.g.)."""
    return {c: float(vehicle.aero.evaluate(c, mach, 0.0)) for c in vehicle.aero.tables}


def shape_function(vehicle, coefficient: str, mach_mean: float, shape: str):
    """``f(mach) = C_nominal(mach, 0) - C_nominal(mach_mean, 0)`` (``shape="nominal"``) or None (``"constant"``)."""
    if shape == "constant" or coefficient not in vehicle.aero.tables:
        return None
    c0 = float(vehicle.aero.evaluate(coefficient, mach_mean, 0.0))
    return lambda mach: vehicle.aero.evaluate(coefficient, mach, 0.0) - c0


def first_guess(trial, vehicle, sigma_magnetometer: float, shape: str = "nominal",
                envelope: Mapping[str, Envelope] | None = None) -> FirstGuess:
    """Automatic start of the single fit of one trial (see the module docstring).

    Parameters
    ----------
    trial : Trial
    vehicle : Vehicle
    sigma_magnetometer : float
        Magnetometer noise in body-axis field units (to judge the yaw signal).
    shape : {"nominal", "constant"}
        How the roll coefficients vary along the flight about their value at the mean Mach
        number (see :class:`~bayesaero.fit.single.SingleFit`).
    envelope : mapping coefficient -> Envelope, optional
        The vehicle's envelopes (``vehicle.envelopes``): a yaw-derived Cmq outside its
        bounds at the trial's mean Mach number is not trusted.

    Returns
    -------
    FirstGuess
        Coefficients at the trial's mean Mach number and zero incidence, ``Cma`` about the
        vehicle's reference c.g. (the engine moves it to the model's c.g.).
    """
    from ..stability import cma_at_cg

    model, atm, launch = trial.model, trial.atmosphere, trial.launch
    t0 = launch.free_flight_from_s
    rho, a = atm.density_kg_m3, atm.speed_of_sound_m_s
    S, d = model.reference_area_m2, model.diameter_m
    theta0, psi0 = math.radians(launch.elevation_deg), math.radians(launch.azimuth_deg)
    delta = math.radians(launch.cant_deg)
    dx_over_d = vehicle.cg_offset(model)
    notes: list[str] = []
    slopes: dict[str, float] = {}
    sources: dict[str, str] = {}

    drag = drag_from_radar(trial.radar.time_s, trial.radar.velocity_m_s, t0, model.mass_kg, S, rho, a, theta0)
    nominal = nominal_constants(vehicle, drag.mach_mean)
    coefficients = dict(nominal)
    sources.update({c: "vehicle nominal" for c in coefficients})
    if "CD" in coefficients:
        coefficients["CD"] = drag.CD
        sources["CD"] = "radar drag law"
    sources["V0"] = "radar drag law"

    mag = trial.magnetometer_body
    keep = mag.time_s >= t0
    mt, H = mag.time_s[keep], mag.values[keep]
    has_clp = "Clp" in vehicle.aero.tables
    has_cld = "Cld" in vehicle.aero.tables and delta != 0.0
    try:
        roll = roll_from_magnetometer(
            mt, H, trial.earth_field, theta0, psi0, drag, Ix=model.Ix, d=d, area_m2=S, density_kg_m3=rho, delta=delta,
            Clp_start=nominal.get("Clp") if has_clp else None, Cld_start=nominal.get("Cld") if has_cld else None,
            Clp_shape=shape_function(vehicle, "Clp", drag.mach_mean, shape),
            Cld_shape=shape_function(vehicle, "Cld", drag.mach_mean, shape))
    except ValueError as exc:
        from ..errors import InputError, Problem

        where = str(trial.path / "magnetometer.csv") if getattr(trial, "path", None) else f"trial {trial.id}"
        raise InputError(Problem(where, f"no roll angle from the radial magnetometers: {exc}; give x0 by hand",
                                 key="magnetometer")) from None
    sources["phi0"] = sources["p0"] = "radial magnetometer phase"
    # Roll damping must damp; otherwise keep nominal.
    if roll.Clp is not None:
        if roll.Clp < 0:
            coefficients["Clp"] = roll.Clp
            sources["Clp"] = "radial magnetometer phase (roll equation)"
            if roll.Clp_slope:
                slopes["Clp"] = roll.Clp_slope
                sources["Clp"] += ", with its Mach slope"
        else:
            notes.append(f"roll fit gave Clp = {roll.Clp:.3g} >= 0; nominal value kept" +
                         (f", and nominal Cld (the fit's {roll.Cld:.3g} came with that Clp)" if roll.Cld is not None
                          else ""))
    # Clp and Cld come from one fit of the spin history: a Cld whose Clp was refused is
    # refused with it (calibration replicate 52 of prior scale 0.25: Cld -0.53 for a true
    # 9.2 with Clp 1.09; the single fit then ended at reduced chi-square 4e4 and failed).
    if roll.Cld is not None and (roll.Clp is None or roll.Clp < 0):
        coefficients["Cld"] = roll.Cld
        sources["Cld"] = "radial magnetometer phase (roll equation)"
        if roll.Cld_slope:
            slopes["Cld"] = roll.Cld_slope
            sources["Cld"] += ", with its Mach slope"

    Iy = 0.5 * (model.Iy + model.Iz)
    spin_per_m = model.Ix * roll.p_over_V / Iy
    yaw = yaw_from_axial(drag.arc_length(mt), H[:, 0], spin_per_m, sigma_magnetometer)
    usable = yaw is not None and yaw.cycles >= MIN_YAW_CYCLES and yaw.snr >= MIN_YAW_SNR
    if usable and "Cma" in coefficients:
        cma_cg, cmq = moments_from_yaw(yaw, density_kg_m3=rho, area_m2=S, d=d, mass_kg=model.mass_kg, Iy=Iy,
                                       CD=coefficients.get("CD", 0.0), CLa=coefficients.get("CLa", 0.0),
                                       spin_per_m=spin_per_m)
        if cma_cg < 0:
            # Back to the reference c.g. with the same transfer the engine applies.
            coefficients["Cma"] = cma_cg - float(cma_at_cg(0.0, coefficients.get("CD", 0.0),
                                                           coefficients.get("CLa", 0.0), dx_over_d))
            sources["Cma"] = "axial magnetometer modes + linear theory"
            env = (envelope or {}).get("Cmq")
            lo, hi = (float(b) for b in env.bounds(drag.mach_mean)) if env is not None else (-math.inf, math.inf)
            if "Cmq" in coefficients and lo <= cmq <= hi:
                coefficients["Cmq"] = cmq
                sources["Cmq"] = "axial magnetometer modes + linear theory"
            elif "Cmq" in coefficients:
                notes.append(f"yaw damping gave Cmq = {cmq:.3g}, outside its envelope [{lo:g}, {hi:g}]; nominal kept")
        else:
            notes.append(f"yaw fit gave Cma = {cma_cg:.3g} >= 0 at the c.g. (not statically stable); nominal Cma and "
                         "Cmq kept")
    elif "Cma" in coefficients:
        why = "no yaw oscillation found" if yaw is None else (
            f"yaw oscillation too weak or too slow (snr {yaw.snr:.2g}, {yaw.cycles:.2g} cycles)")
        notes.append(f"{why}; nominal Cma and Cmq kept")
    x0 = np.array([drag.V0, 0.0, 0.0, roll.p0, 0.0, 0.0, roll.phi0, theta0, psi0])
    for n in ("alpha0", "beta0", "q0", "r0"):
        sources[n] = "zero (fitted first, coefficients held)"
    sources["theta0"] = sources["psi0"] = "launch elevation / azimuth"
    return FirstGuess(trial.id, x0, coefficients, drag.mach_mean, sources, drag, roll, yaw if usable else None, tuple(notes),
                      slopes)
