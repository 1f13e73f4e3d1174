"""Solve flights: the fixed-step RK4 solver, its accuracy guard, and named solutions.

One entry point, :func:`solve`, takes the model (vehicle aerodynamics + flight cases),
the parameters and a :class:`RK4` solver and returns a :class:`Solution`. Derivatives are
forward sensitivities integrated with the same RK4 stages, i.e. the exact derivatives of
the discrete solution, with respect to the initial state x0 (9 values) and every
aerodynamic weight of the vehicle description.

Fixed steps carry no error control, so the step is chosen from the flight (spin rate and
yaw frequency at launch) and :meth:`RK4.error_estimate` compares the outputs with those
of half the step (Richardson: ``|y_h - y_h/2| * 16/15`` estimates the error of
``y_h``); :func:`solve` raises :class:`~bayesaero.errors.IntegrationError` when that
estimate exceeds a fraction (1 %) of the measurement noise, or when the flight leaves the
model's domain (non-finite state, V -> 0, beta or theta near 90 deg, alpha_t > 90 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import xarray as xr

from ..aero import AeroDescription
from ..dynamics import DYNAMIC_STATES, INITIAL_STATE_NAMES, STATES
from ..errors import IntegrationError
from . import codegen
from .flight import FlightCase

CHANNELS = ("hx", "hy", "hz")

STATUS_MESSAGES = {
    1: "non-finite state (the integration diverged)",
    2: "velocity fell below the lower limit (V -> 0)",
    3: "sideslip beta reached the 85 deg limit (beta -> 90 deg singularity)",
    4: "pitch angle theta reached the 85 deg limit (Euler-angle singularity at 90 deg)",
    5: "total angle of attack exceeded 90 deg (the model tumbles)",
}


@dataclass(frozen=True)
class RK4:
    """Classical fixed-step Runge-Kutta of order 4 with forward sensitivities.

    Parameters
    ----------
    step_s : float, optional
        Fixed step, s. When None the step is ``radians_per_step / omega_max`` with
        ``omega_max`` the fastest body-axis rate at launch (spin plus yaw frequency),
        capped at ``max_step_s``.
    radians_per_step : float
        Phase advance per step of the fastest motion.
    max_step_s : float
        Upper bound of the automatic step, s.
    error_fraction : float
        Allowed step-halving error estimate as a fraction of the measurement noise.
    min_speed_fraction : float
        The flight fails when V drops below this fraction of V0.
    """

    step_s: float | None = None
    radians_per_step: float = 0.15
    max_step_s: float = 2.5e-4
    error_fraction: float = 0.01
    min_speed_fraction: float = 0.05

    def step_for(self, case: FlightCase, x0: np.ndarray, aero: AeroDescription, values: np.ndarray | None = None) -> float:
        """Step for one flight, s."""
        if self.step_s is not None:
            return float(self.step_s)
        return min(self.max_step_s, self.radians_per_step / max(characteristic_rate(case, x0, aero, values), 1e-6))

    def calibrated_step(self, case: FlightCase, aero: AeroDescription, x0: np.ndarray, values: np.ndarray,
                        noise: tuple[float, float], *, max_step_s: float = 1e-3) -> tuple[float, dict]:
        """The largest step whose step-halving error estimate is within the guard, s.

        RK4's error scales as h^4, so one estimate at the rate-based step predicts the step
        that puts the error at 80 % of the tolerance (``error_fraction`` of the noise); that
        step is verified and halved until it passes. Returns the step and its estimate.
        """
        limits = self.limits(x0)
        tol = np.array(noise, float) * self.error_fraction
        h = self.step_for(case, x0, aero, values)

        def ratio(step: float) -> tuple[float, dict]:
            est = error_estimate(case, aero, x0, values, step, limits)
            return max(est["radar_m_s"] / tol[0], est["magnetometer"] / tol[1]), est

        r, est = ratio(h)
        if r <= 1.0:
            h = min(max_step_s, h * (0.8 / max(r, 1e-12)) ** 0.25)
            r, est = ratio(h)
        for _ in range(8):
            if r <= 1.0:
                return h, est
            h /= 2
            r, est = ratio(h)
        raise IntegrationError(case.id, est["time_s"], f"no step down to {h:.3g} s meets the accuracy guard")

    def limits(self, x0: np.ndarray) -> np.ndarray:
        return np.array([self.min_speed_fraction * x0[0], math.radians(85.0), math.radians(85.0), 0.0])


def characteristic_rate(case: FlightCase, x0: np.ndarray, aero: AeroDescription, values: np.ndarray | None = None) -> float:
    """Fastest angular rate of the body-axis states at launch, rad/s.

    In body axes alpha and beta of a rolling projectile oscillate at about ``|p| +
    omega_yaw``; ``omega_yaw = sqrt(-qbar S d Cma / Iy)`` (statically stable) or the
    growth rate (unstable). Pitch/yaw rates at launch are included for tumbling starts.
    The one rate rule of the package: it bounds the exact body-axis rates of the linear
    theory (:func:`bayesaero.stability.epicyclic_modes`, a higher layer), which
    tests/unit/test_stability.py checks on every built-in trial.
    """
    k = case.constants
    V = float(x0[0])
    mach = V / k.a
    at = math.acos(min(1.0, math.cos(x0[1]) * math.cos(x0[2])))
    CD, CLa, _, _, Cma, _ = aero.evaluate_all(mach, at, aero.weight_matrix(values))
    cma = Cma + (CD + CLa) * k.dx_over_d
    qsd = 0.5 * k.rho * V * V * k.S * k.d
    omega_yaw = math.sqrt(abs(qsd * cma / k.Iy))
    return abs(float(x0[3])) + omega_yaw + math.hypot(float(x0[4]), float(x0[5]))


@dataclass
class TrialSolution:
    """Outputs of one flight at its own time stamps (numpy; see :meth:`to_dataset`).

    Attributes
    ----------
    velocity : ndarray (n_radar,)
        Radar velocity, m/s.
    magnetometer : ndarray (n_mag, 3)
        Magnetometer in the trial's frame (body axes, or sensor volts for frame "raw").
    d_velocity, d_magnetometer : ndarray or None
        Derivatives w.r.t. :attr:`parameter_names` (last axis).
    states : ndarray (n_states, 12) or None
        States at :attr:`state_time`.
    step_s : float
        Integration step used, s.
    error_estimate : dict or None
        Step-halving estimate ``{"radar_m_s", "magnetometer", "time_s"}``.
    """

    case: FlightCase
    parameter_names: tuple[str, ...]
    step_s: float
    velocity: np.ndarray
    magnetometer: np.ndarray
    d_velocity: np.ndarray | None = None
    d_magnetometer: np.ndarray | None = None
    state_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    states: np.ndarray | None = None
    error_estimate: dict | None = None

    def to_dataset(self) -> xr.Dataset:
        """Named result: dims radar_time, magnetometer_time, channel, parameter (and time, state)."""
        c = self.case
        coords = {"radar_time": c.radar_time, "magnetometer_time": c.magnetometer_time, "channel": list(CHANNELS)}
        data = {
            "velocity": (("radar_time",), self.velocity, {"units": "m/s", "long_name": "radar velocity V"}),
            "magnetometer": (("magnetometer_time", "channel"), self.magnetometer,
                             {"frame": c.frame, "long_name": "magnetometer"}),
        }
        if self.d_velocity is not None:
            coords["parameter"] = list(self.parameter_names)
            data["d_velocity"] = (("radar_time", "parameter"), self.d_velocity, {"long_name": "dV/dp"})
            data["d_magnetometer"] = (("magnetometer_time", "channel", "parameter"), self.d_magnetometer, {"long_name": "dH/dp"})
        if self.states is not None:
            coords["time"] = self.state_time
            coords["state"] = list(STATES)
            data["states"] = (("time", "state"), self.states)
        ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()}, coords=coords)
        ds.attrs.update(trial=c.id, step_s=self.step_s, frame=c.frame, t0_s=c.t0)
        if self.error_estimate:
            ds.attrs.update({f"error_estimate_{k}": v for k, v in self.error_estimate.items()})
        return ds


@dataclass
class Solution:
    """Solutions of several trials; ``solution["case1"]`` is a :class:`TrialSolution`."""

    trials: dict[str, TrialSolution]

    def __getitem__(self, trial: str) -> TrialSolution:
        return self.trials[trial]

    def __iter__(self):
        return iter(self.trials.values())

    def to_datatree(self) -> xr.DataTree:
        """One node per trial, named by trial id."""
        return xr.DataTree.from_dict({t: s.to_dataset() for t, s in self.trials.items()})


@dataclass(frozen=True)
class _Prepared:
    x0: np.ndarray
    W: np.ndarray
    k: np.ndarray
    active: np.ndarray


def _prepare(case: FlightCase, aero: AeroDescription, x0: np.ndarray, values: np.ndarray) -> _Prepared:
    x = np.zeros(len(STATES))
    x[: len(DYNAMIC_STATES)] = x0
    return _Prepared(x, aero.weight_matrix(values), case.constants.vector(), aero.parameter_index)


def _run(case, aero, x0, values, h, limits, *, sens, state_time=None, mode=0, y_radar=None, y_mag=None,
         w_radar=0.0, w_mag=None, nu=0.0, dsig=None, active=None):
    """One integration by the compiled kernel (arguments of ``integrate``, see there).

    ``active``: rows of ``aero.parameter_index`` whose sensitivities are integrated (default
    all of them); the weights themselves are all used.
    """
    K = codegen.kernels()
    p = _prepare(case, aero, x0, values)
    if active is not None:
        p = replace(p, active=np.ascontiguousarray(active, np.int64).reshape(-1, 2))
    nr, nm = case.radar_time.size, case.magnetometer_time.size
    ts = np.zeros(0) if state_time is None else np.asarray(state_time, float)
    n_p = len(DYNAMIC_STATES) + p.active.shape[0] if sens else 1
    store = mode == 0
    v = np.empty(nr if store else 0)
    dv = np.empty((nr if store and sens else 0, n_p))
    m = np.empty((nm if store else 0, 3))
    dm = np.empty((nm if store and sens else 0, 3, n_p))
    xs = np.empty((ts.size, len(STATES)))
    grad = np.zeros(n_p)
    status = np.zeros(2)
    yr = np.zeros(nr) if y_radar is None else y_radar
    ym = np.zeros((nm, 3)) if y_mag is None else y_mag
    wm = np.ones(3) if w_mag is None else np.asarray(w_mag, float)
    ll = K.integrate(p.x0, p.W, p.k, aero.mach_ref, aero.alpha_bar, p.active, case.earth_field, case.calibration_matrix,
                     case.calibration_offset, case.t0, h, case.radar_time, case.magnetometer_time, ts, sens, limits,
                     mode, yr, ym, float(w_radar), wm, float(nu), v, dv, m, dm, xs, grad,
                     np.zeros(4) if dsig is None else dsig, status)
    if status[0] != 0:
        raise IntegrationError(case.id, status[1], STATUS_MESSAGES.get(int(status[0]), "integration failed"))
    return ll, grad, v, dv, m, dm, xs


def _check_inputs(case: FlightCase, aero: AeroDescription, x0, values):
    if x0 is None:
        raise ValueError(f"trial {case.id}: no initial state given (and no [truth] block)")
    x0 = np.asarray(x0, float)
    if x0.shape != (len(INITIAL_STATE_NAMES),):
        raise ValueError(f"trial {case.id}: x0 must have the 9 values {INITIAL_STATE_NAMES}, got shape {x0.shape}")
    values = aero.vector if values is None else np.asarray(values, float)
    if values.shape != (len(aero.parameter_names),):
        raise ValueError(f"expected {len(aero.parameter_names)} aerodynamic values {aero.parameter_names}, got {values.shape}")
    if case.radar_time.size and case.radar_time[0] < case.t0 or case.magnetometer_time.size and case.magnetometer_time[0] < case.t0:
        raise ValueError(f"trial {case.id}: output times before the start of free flight t0 = {case.t0} s")
    return x0, values


def error_estimate(case: FlightCase, aero: AeroDescription, x0, values, h: float, limits: np.ndarray) -> dict:
    """Step-halving estimate of the output error of step ``h`` (max over samples).

    Returns ``{"radar_m_s", "magnetometer", "time_s"}``: the largest estimated error of V
    and of any magnetometer channel, and where the latter occurs.
    """
    _, _, v1, _, m1, _, _ = _run(case, aero, x0, values, h, limits, sens=False)
    _, _, v2, _, m2, _, _ = _run(case, aero, x0, values, h / 2, limits, sens=False)
    ev = np.abs(v1 - v2) * (16.0 / 15.0)
    em = np.abs(m1 - m2).max(axis=1) * (16.0 / 15.0) if m1.size else np.zeros(0)
    t_worst = case.magnetometer_time[int(np.argmax(em))] if em.size else (case.radar_time[int(np.argmax(ev))] if ev.size else case.t0)
    return {"radar_m_s": float(ev.max(initial=0.0)), "magnetometer": float(em.max(initial=0.0)), "time_s": float(t_worst)}


def solve(
    cases: FlightCase | Sequence[FlightCase],
    aero: AeroDescription,
    values: np.ndarray | None = None,
    x0: dict[str, np.ndarray] | np.ndarray | None = None,
    *,
    solver: RK4 = RK4(),
    sensitivities: bool = False,
    state_time: dict[str, np.ndarray] | None = None,
    noise: dict[str, tuple[float, float]] | None = None,
    accuracy: str = "off",
) -> Solution:
    """Integrate flights and return outputs (and derivatives) at their time stamps.

    Parameters
    ----------
    cases : FlightCase or sequence
        The flights.
    aero : AeroDescription
        Which weights exist; ``values`` (order ``aero.parameter_names``) overrides its
        nominal weights.
    x0 : dict trial -> (9,), or (9,) for one case, optional
        Initial states; default each case's ``x0``.
    solver : RK4
    sensitivities : bool
        Also compute d(output)/d(x0, weights).
    state_time : dict trial -> times, optional
        Also return the 12 states at these times (s, >= t0).
    noise : dict trial -> (radar_sigma_m_s, magnetometer_sigma), optional
        Needed for ``accuracy != "off"``.
    accuracy : {"off", "check", "adapt", "calibrate"}
        "check": raise when the step-halving error estimate exceeds
        ``solver.error_fraction`` of the noise; "adapt": halve the step (up to 4 times)
        until it does not, then raise; "calibrate": use the largest step that meets the
        guard (:meth:`RK4.calibrated_step`), for repeated solves of the same flight.

    Raises
    ------
    IntegrationError
        Which trial, when and why.
    """
    if isinstance(cases, FlightCase):
        cases = [cases]
        if x0 is not None and not isinstance(x0, dict):
            x0 = {cases[0].id: x0}
    out: dict[str, TrialSolution] = {}
    names = tuple(INITIAL_STATE_NAMES) + tuple(aero.parameter_names)
    for case in cases:
        xc, vals = _check_inputs(case, aero, (x0 or {}).get(case.id, case.x0), values)
        h = solver.step_for(case, xc, aero, vals)
        limits = solver.limits(xc)
        est = None
        if accuracy == "calibrate":
            if not noise or case.id not in noise:
                raise ValueError(f"trial {case.id}: accuracy='calibrate' needs the noise levels")
            h, est = solver.calibrated_step(case, aero, xc, vals, noise[case.id])
        elif accuracy != "off":
            if not noise or case.id not in noise:
                raise ValueError(f"trial {case.id}: accuracy={accuracy!r} needs the noise levels")
            sr, sm = noise[case.id]
            for attempt in range(5):
                est = error_estimate(case, aero, xc, vals, h, limits)
                ok = est["radar_m_s"] <= solver.error_fraction * sr and est["magnetometer"] <= solver.error_fraction * sm
                if ok:
                    break
                if accuracy != "adapt" or attempt == 4:
                    raise IntegrationError(
                        case.id, est["time_s"],
                        f"step {h:.3g} s too coarse: step-halving error estimate V {est['radar_m_s']:.3g} m/s, "
                        f"magnetometer {est['magnetometer']:.3g} exceed {solver.error_fraction:.0%} of the noise "
                        f"({sr:.3g} m/s, {sm:.3g})",
                    )
                h /= 2
        st = None if state_time is None else state_time.get(case.id)
        _, _, v, dv, m, dm, xs = _run(case, aero, xc, vals, h, limits, sens=sensitivities, state_time=st)
        out[case.id] = TrialSolution(
            case, names if sensitivities else (), h, v, m, dv if sensitivities else None,
            dm if sensitivities else None, np.zeros(0) if st is None else np.asarray(st, float),
            xs if st is not None else None, est,
        )
    return Solution(out)


def loglik(
    case: FlightCase, aero: AeroDescription, values: np.ndarray, x0: np.ndarray, radar: np.ndarray,
    magnetometer: np.ndarray, sigma_radar: float, sigma_magnetometer: float | Sequence[float], *,
    nu: float = 0.0, solver: RK4 = RK4(), gradient: bool = True, step_s: float | None = None,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Log-likelihood of one trial's data and its gradients, fused in one pass.

    Parameters
    ----------
    radar : ndarray (n_radar,)
        Measured V at ``case.radar_time`` (nan = missing).
    magnetometer : ndarray (n_mag, 3)
        Measured field at ``case.magnetometer_time`` in the trial's frame (nan = missing).
    sigma_radar, sigma_magnetometer : float
        1-sigma noise scale (per channel for the magnetometer), m/s and field units.
    nu : float
        0 for a Gaussian likelihood, else the degrees of freedom of a Student-t (robust).
    step_s : float, optional
        Fixed step (else the solver's choice for this flight).

    Returns
    -------
    loglik : float
        Including the normalising constants.
    gradient : ndarray
        d loglik / d(x0 (9), weights), order ``INITIAL_STATE_NAMES + aero.parameter_names``.
    d_sigma : ndarray (4,)
        d loglik / d sigma for radar, hx, hy, hz.
    """
    x0 = np.asarray(x0, float)
    values = np.asarray(values, float)
    h = step_s if step_s is not None else solver.step_for(case, x0, aero, values)
    wm = 1.0 / np.broadcast_to(np.asarray(sigma_magnetometer, float), (3,))
    dsig = np.zeros(4)
    ll, grad, *_ = _run(case, aero, x0, values, h, solver.limits(x0), sens=gradient, mode=1,
                        y_radar=np.asarray(radar, float), y_mag=np.asarray(magnetometer, float),
                        w_radar=1.0 / sigma_radar, w_mag=wm, nu=nu, dsig=dsig)
    return ll, grad, dsig


def gaussian_loglik(
    case: FlightCase, aero: AeroDescription, values: np.ndarray, x0: np.ndarray, radar: np.ndarray,
    magnetometer: np.ndarray, sigma_radar: float, sigma_magnetometer: float | Sequence[float], *,
    solver: RK4 = RK4(), gradient: bool = True, step_s: float | None = None,
) -> tuple[float, np.ndarray]:
    """Gaussian log-likelihood and its gradient w.r.t. (x0, weights); see :func:`loglik`."""
    ll, grad, _ = loglik(case, aero, values, x0, radar, magnetometer, sigma_radar, sigma_magnetometer,
                         solver=solver, gradient=gradient, step_s=step_s)
    return ll, grad
