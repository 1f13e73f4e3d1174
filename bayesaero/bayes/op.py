"""The campaign log-likelihood as a pytensor Op around the compiled engine.

One Op evaluates every trial of a campaign in one call: for trial ``i`` it integrates the
flight from ``x0[i]`` with the aerodynamic weights ``values[i]`` (per trial, so that a
hierarchy can give each mass-property set its own Cma/Cmq deviation) and returns the
log-likelihood of that trial's radar and magnetometer samples, together with its exact
gradient from the engine's forward sensitivities (mode 1 of the integrator: the
sensitivities are contracted with the residuals on the fly, nothing is stored).

Outputs: ``ll (n_trial,)``, ``d ll/d values (n_trial, n_a)``, ``d ll/d x0 (n_trial, 9)``,
``d ll/d sigma (n_trial, 4)``. :meth:`CampaignLogLik.pullback` multiplies the stored
gradient outputs with the cotangent of ``ll``, so a gradient evaluation costs one
integration (no second pass). Second derivatives are not implemented.

The trials are :class:`~bayesaero.problem.data.TrialData` (the samples the fit uses too)
with their integration step fixed before the Op is built
(:meth:`~bayesaero.problem.data.TrialData.with_calibrated_step`), so that the
log-likelihood is a smooth function of the parameters; re-choosing the step per
evaluation would make it piecewise.

The same ``numba.njit`` kernel serves :meth:`perform` (Python mode) and pytensor's numba
backend (registered with a cache key, :func:`numba_cache_key`), so PyMC's ``compile_logp``
and nutpie compile the model without an object-mode fallback, and PyTensor can cache the
whole logp graph on disk. A flight that leaves the model's
domain (tumbling, V -> 0, non-finite state) returns ``-inf`` and a zero gradient so that
the sampler rejects the proposal instead of crashing.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, Sequence

import numba
import numpy as np
import pytensor.tensor as pt
from pytensor.gradient import DisconnectedType, grad_not_implemented
from pytensor.graph.basic import Apply
from pytensor.graph.op import Op
from pytensor.link.numba.dispatch.basic import register_funcify_and_cache_key

from ..aero import AeroDescription
from ..engine import RK4, codegen
from ..names import DYNAMIC_STATES, STATES
from ..problem import TrialData

N_X0 = len(DYNAMIC_STATES)
#: Noise-scale columns of the ``sigma`` input: radar (m/s), then hx, hy, hz.
SIGMA_COLUMNS: tuple[str, ...] = ("radar", "hx", "hy", "hz")


def _c(a, dtype=float) -> np.ndarray:
    """Writable C-contiguous copy, so the kernel sees the same array types as the engine."""
    return np.ascontiguousarray(np.array(a, dtype=dtype))


#: The kernel body, compiled once per process (:func:`_generic_kernel`).
_GENERIC: dict[str, Any] = {}


def _generic_kernel():
    """The log-likelihood kernel with the packed trial data as arguments, compiled once per process.

    Every campaign (every calibration replicate, every sweep variant) calls this one
    compiled function; only :func:`make_kernel`'s thin closure for pytensor's numba
    backend is compiled per campaign. Before, the whole body closed over each campaign's
    data and was compiled anew for each (about 38 s per model on this machine), which
    dominated a Laplace replicate of ``bayesaero calibrate``.
    """
    if "kernel" in _GENERIC:
        return _GENERIC["kernel"]
    integrate = codegen.kernels().integrate
    n_state = len(STATES)

    @numba.njit(cache=False)
    def generic(values, x0, sigma, active, mref, abar, kc, H, A, off, t0, h, r_off, m_off, tr, yr, tm, ym,
                min_speed, max_angle, nu, gradient):
        n = x0.shape[0]
        n_a = active.shape[0]
        n_p = N_X0 + n_a if gradient else 0
        ll = np.empty(n)
        gv = np.zeros((n, n_a))
        gx = np.zeros((n, N_X0))
        gs = np.zeros((n, 4))
        for i in range(n):
            W = np.zeros((6, 7))
            for q in range(n_a):
                W[active[q, 0], active[q, 1]] = values[i, q]
            x = np.zeros(n_state)
            for j in range(N_X0):
                x[j] = x0[i, j]
            limits = np.array([min_speed * x0[i, 0], max_angle, max_angle, 0.0])
            wm = np.empty(3)
            for c in range(3):
                wm[c] = 1.0 / sigma[i, 1 + c]
            grad = np.zeros(max(n_p, 1))
            dsig = np.zeros(4)
            status = np.zeros(2)
            y_r = yr[r_off[i]:r_off[i + 1]].copy()
            y_m = ym[m_off[i]:m_off[i + 1]].copy()
            l = integrate(x, W, kc[i].copy(), mref.copy(), abar.copy(), active.copy(), H[i].copy(), A[i].copy(),
                          off[i].copy(), t0[i], h[i], tr[r_off[i]:r_off[i + 1]].copy(),
                          tm[m_off[i]:m_off[i + 1]].copy(), np.zeros(0), gradient, limits, 1, y_r, y_m,
                          1.0 / sigma[i, 0], wm, nu, np.empty(0), np.empty((0, n_p)), np.empty((0, 3)),
                          np.empty((0, 3, n_p)), np.empty((0, n_state)), grad, dsig, status)
            ok = status[0] == 0 and math.isfinite(l)
            for j in range(n_p):
                if not math.isfinite(grad[j]):
                    ok = False
            if not ok:
                # Outside the model's domain: reject the proposal (zero gradient).
                ll[i] = -np.inf
                continue
            ll[i] = l
            if not gradient:
                continue
            for j in range(N_X0):
                gx[i, j] = grad[j]
            for q in range(n_a):
                gv[i, q] = grad[N_X0 + q]
            for c in range(4):
                gs[i, c] = dsig[c]
        return ll, gv, gx, gs

    _GENERIC["kernel"] = generic
    return generic


def pack(trials: Sequence[TrialData], aero: AeroDescription, *, nu: float = 0.0) -> tuple:
    """The trial data as the flat arrays (with offsets) and scalars the kernel takes after ``(values, x0, sigma)``.

    Copies are writable and C-contiguous, so the kernel sees the same array types as the engine.
    """
    active = _c(aero.parameter_index, np.int64)
    return (
        active, _c(aero.mach_ref), _c(aero.alpha_bar), _c([t.case.constants.vector() for t in trials]),
        _c([t.case.earth_field for t in trials]), _c([t.case.calibration_matrix for t in trials]),
        _c([t.case.calibration_offset for t in trials]), _c([t.case.t0 for t in trials]),
        _c([t.step_s for t in trials]),
        _c(np.cumsum([0] + [t.case.radar_time.size for t in trials]), np.int64),
        _c(np.cumsum([0] + [t.case.magnetometer_time.size for t in trials]), np.int64),
        _c(np.concatenate([t.case.radar_time for t in trials])), _c(np.concatenate([t.radar for t in trials])),
        _c(np.concatenate([t.case.magnetometer_time for t in trials])),
        _c(np.concatenate([t.magnetometer.reshape(-1, 3) for t in trials]).reshape(-1, 3)),
        # Same domain limits as RK4.limits (V_min, beta_max, theta_max, cos(alpha_t max)).
        float(RK4().min_speed_fraction), float(math.radians(85.0)), float(nu),
    )


def python_kernel(packed: tuple, gradient: bool = True):
    """``(values (n, n_a), x0 (n, 9), sigma (n, 4)) -> (ll, g_values, g_x0, g_sigma)`` from Python.

    Calls the once-compiled :func:`_generic_kernel` with a campaign's packed data
    (:func:`pack`): no compilation per campaign. With ``gradient=False`` the flights are
    integrated without sensitivities (about a third of the cost) and the gradient
    outputs are zeros: the kernel for log-likelihoods of many draws.
    """
    generic = _generic_kernel()

    def kernel(values, x0, sigma):
        return generic(values, x0, sigma, *packed, gradient)

    return kernel


def make_kernel(packed: tuple):
    """Compile-able kernel ``(values (n, n_a), x0 (n, 9), sigma (n, 4)) -> (ll, g_values, g_x0, g_sigma)``.

    For pytensor's numba backend (nutpie), which calls a jitted function of the three
    inputs: a closure over a campaign's packed data (:func:`pack`; numba freezes them as
    constants) that calls the once-compiled :func:`_generic_kernel`.
    """
    generic = _generic_kernel()
    active, mref, abar, kc, H, A, off, t0, h, r_off, m_off, tr, yr, tm, ym, min_speed, max_angle, nu_ = packed

    @numba.njit(cache=False)
    def kernel(values, x0, sigma):
        # numba freezes the closure's arrays as read-only constants; the copies give the
        # kernel the writable array types it was already compiled for in this process,
        # instead of compiling it again for read-only ones (about 5 s, measured).
        return generic(values, x0, sigma, active.copy(), mref.copy(), abar.copy(), kc.copy(), H.copy(), A.copy(),
                       off.copy(), t0.copy(), h.copy(), r_off.copy(), m_off.copy(), tr.copy(), yr.copy(), tm.copy(),
                       ym.copy(), min_speed, max_angle, nu_, True)

    return kernel


def data_key(packed: tuple, parameter_names: Sequence[str]) -> str:
    """Hash of a campaign's packed kernel data (every array and scalar) and its weight names.

    Equal keys mean interchangeable Ops: the same samples, time stamps, constants, fields,
    calibration, steps, ``mach_ref``/``alpha_bar`` of the tables and likelihood.
    """
    h = hashlib.sha256(repr(tuple(parameter_names)).encode())
    for item in packed:
        if isinstance(item, np.ndarray):
            h.update(repr((item.dtype.str, item.shape)).encode())
            h.update(item.tobytes())
        else:
            h.update(repr(item).encode())
    return h.hexdigest()


class CampaignLogLik(Op):
    """Per-trial log-likelihood of a campaign and its gradients (see the module docstring).

    Parameters
    ----------
    trials : sequence of TrialData
        With their fixed ``step_s``.
    aero : AeroDescription
        Which weights ``values`` holds (order ``aero.parameter_names``).
    nu : float
        0 for Gaussian noise, else the degrees of freedom of a Student-t likelihood.

    Examples
    --------
    >>> op = CampaignLogLik(trials, aero)                       # doctest: +SKIP
    >>> ll, *_ = op(values, x0, sigma)                          # doctest: +SKIP
    """

    __props__ = ("key",)

    def __init__(self, trials: Sequence[TrialData], aero: AeroDescription, *, nu: float = 0.0):
        unfixed = [t.trial_id for t in trials if t.step_s is None]
        if unfixed:
            raise ValueError(f"CampaignLogLik needs a fixed integration step for every trial (TrialData.with_calibrated_step); "
                             f"none for {', '.join(unfixed)}")
        self.trials = tuple(trials)
        self.aero = aero
        self.nu = float(nu)
        self.n_trials = len(self.trials)
        self.n_a = len(aero.parameter_names)
        #: The kernel's data arguments (:func:`pack`), packed once for both kernels and the key.
        self.packed = pack(self.trials, aero, nu=self.nu)
        # The key identifies the data and settings: equal keys mean interchangeable Ops.
        self.key = data_key(self.packed, aero.parameter_names)
        self._kernel = None
        self._value_kernel = None
        self._numba_kernel = None

    @property
    def kernel(self):
        """The kernel, called from Python (:func:`python_kernel`; built on first use)."""
        if self._kernel is None:
            self._kernel = python_kernel(self.packed)
        return self._kernel

    def loglik(self, values: np.ndarray, x0: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """Per-trial log-likelihood ``(n_trial,)`` without its gradient (no sensitivities integrated).

        The same numbers as the first output of :attr:`kernel` (same steps, same
        arithmetic of the states), at about a third of the cost: for the log-likelihood
        of many draws (pointwise log-likelihood, calibration ranks).
        """
        if self._value_kernel is None:
            self._value_kernel = python_kernel(self.packed, gradient=False)
        return self._value_kernel(np.ascontiguousarray(values, float), np.ascontiguousarray(x0, float),
                                  np.ascontiguousarray(sigma, float))[0]

    @property
    def numba_kernel(self):
        """The jitted kernel of pytensor's numba backend (:func:`make_kernel`; built on first use)."""
        if self._numba_kernel is None:
            self._numba_kernel = make_kernel(self.packed)
        return self._numba_kernel

    def make_node(self, values, x0, sigma) -> Apply:
        values = pt.as_tensor_variable(values, dtype="float64")
        x0 = pt.as_tensor_variable(x0, dtype="float64")
        sigma = pt.as_tensor_variable(sigma, dtype="float64")
        if values.ndim != 2 or x0.ndim != 2 or sigma.ndim != 2:
            raise TypeError("values, x0 and sigma must be matrices (n_trial, n_a), (n_trial, 9), (n_trial, 4)")
        outputs = [pt.dvector(), pt.dmatrix(), pt.dmatrix(), pt.dmatrix()]
        return Apply(self, [values, x0, sigma], outputs)

    def perform(self, node, inputs, output_storage) -> None:
        values, x0, sigma = (np.ascontiguousarray(a, float) for a in inputs)
        self._check_shapes(values, x0, sigma)
        for store, out in zip(output_storage, self.kernel(values, x0, sigma)):
            store[0] = out

    def _check_shapes(self, values, x0, sigma) -> None:
        want = ((self.n_trials, self.n_a), (self.n_trials, N_X0), (self.n_trials, 4))
        got = (values.shape, x0.shape, sigma.shape)
        if got != want:
            raise ValueError(f"CampaignLogLik expects shapes {want}, got {got}")

    def infer_shape(self, node, input_shapes):
        n = self.n_trials
        return [(n,), (n, self.n_a), (n, N_X0), (n, 4)]

    def pullback(self, inputs, outputs, cotangents):
        g_ll = cotangents[0]
        for i, ct in enumerate(cotangents[1:], start=1):
            if not isinstance(ct.type, DisconnectedType):
                return [grad_not_implemented(self, k, inputs[k], "second derivatives of the log-likelihood")
                        for k in range(3)]
        if isinstance(g_ll.type, DisconnectedType):
            return [DisconnectedType()() for _ in inputs]
        g = g_ll[:, None]
        return [g * outputs[1], g * outputs[2], g * outputs[3]]

    def connection_pattern(self, node):
        return [[True] * 4 for _ in range(3)]


def numba_cache_key(op: CampaignLogLik) -> str:
    """Key of the Op's compiled kernel in PyTensor's on-disk numba cache.

    The Op's data key (:func:`data_key`: everything the jitted closure freezes) and the
    code the machine code was built from: this module and the engine's generated
    integrator (:func:`~bayesaero.engine.codegen.kernels`, named by its source digest). A
    new process, a chain or a worker that builds the same model then loads the compiled
    log-likelihood instead of compiling it again (about 10-25 s per model, measured).
    """
    h = hashlib.sha256(b"CampaignLogLik")
    h.update(Path(__file__).read_bytes())
    h.update(codegen.kernels().__name__.encode())
    h.update(op.key.encode())
    return h.hexdigest()


@register_funcify_and_cache_key(CampaignLogLik)
def _numba_funcify_campaign_loglik(op, node=None, **kwargs):
    """The Op's own njit kernel: pytensor's numba graph calls it directly (no object mode).

    With its cache key (:func:`numba_cache_key`) the whole logp graph that holds the Op can
    be cached by PyTensor; without one no graph containing it would be.
    """
    return op.numba_kernel, numba_cache_key(op)
