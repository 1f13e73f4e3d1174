"""Laplace approximation of the campaign posterior: the fast method of prior-sensitivity studies.

The maximum a posteriori point is found in the sampler's unconstrained space (the whitened
``z`` and the log-transformed scales) by L-BFGS-B on the model's log density and its
gradient (the engine's sensitivities); the Hessian there comes from central differences
of that gradient (the engine gives no second derivatives). Draws of ``N(map, -H^-1)`` are
pushed through the model's deterministics, so the result has the posterior group layout
of NUTS (``aero``, ``x0``, hierarchy and noise variables, one chain) and every summary of
:mod:`.draws`, :mod:`.summary` and :mod:`.posterior` applies.

It costs about ``2 n + 100`` gradient evaluations (n unconstrained dimensions: ~3 s for
the built-in Basic Finner campaign) instead of thousands of NUTS steps, and is exact for a
Gaussian posterior; where the posterior is not Gaussian (a scale near zero, an envelope
the posterior presses against) use NUTS.

Moves. A flight's outputs are curved functions of the weights and initial states, so the
log-likelihood falls faster than its quadratic away from the mode, and the Gaussian puts
draws where the posterior has less mass (on the built-in Basic Finner calibration
replicates the whole difference is in the log-likelihood term, a mean log ratio of -1.2 to
-1.4 nats; the prior terms are quadratic to 1e-3). ``moves=K`` corrects the draws with K
steps of preconditioned Crank-Nicolson Metropolis each (Cotter et al. 2013): in the
Gaussian's standard coordinates ``u`` a step proposes ``rho u + sqrt(1 - rho^2) xi``,
reversible with respect to the Gaussian, and accepts with the ratio of the posterior's
density to the Gaussian's, so each step leaves the posterior invariant and the draws move
from the Gaussian towards it. Each step costs one value-only evaluation per draw (no
gradient). Measured on calibration replicate 0: the draws' log-likelihood mean was 1.7
nats (0.3 of its sd) below a long chain's, and within 0.2 nats of it after 1-3 moves.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pymc as pm
import xarray as xr

from .draws import prior_group, with_pooling_scales
from .model import CampaignModel, Whitening
from .op import CampaignLogLik


#: L-BFGS-B is started again from where it stopped while the largest |d logp / d z| exceeds
#: this (whitened units: a mode found to 1e-3 sd moves a draw by nothing visible) ...
RESTART_GRADIENT = 1e-2
#: ... at most this many times.
MAX_RESTARTS = 20
#: The ``importance`` options of :func:`laplace_pymc` (None: neither).
IMPORTANCE_MODES = ("diagnose", "resample")
#: Gaussian proposals per returned draw with ``importance="resample"``: the importance
#: ESS of calibration replicates is about a third of the proposals (k-hat 0.4-0.6), so
#: four per draw leave more distinct draws than are returned.
RESAMPLE_PROPOSALS = 4
#: Persistence ``rho`` of the preconditioned Crank-Nicolson moves (see the module
#: docstring): 0 proposes independent Gaussian draws (acceptance near 0 on the calibration
#: replicates), 0.5 moves a draw by 0.87 of the Gaussian's sd per step with 60-68 %
#: accepted (measured on replicate 0 of the Basic Finner calibration).
MOVE_PERSISTENCE = 0.5


class LaplaceError(RuntimeError):
    """The posterior mode could not be found or its Hessian is not negative definite."""


def _ravel(pymc_model: pm.Model):
    """Value variables of the model and (ravel, unravel) between point dicts and vectors."""
    point = pymc_model.initial_point()
    names = [v.name for v in pymc_model.value_vars]
    shapes = [np.shape(point[n]) for n in names]
    sizes = [int(np.prod(s)) for s in shapes]

    def ravel(p):
        return np.concatenate([np.asarray(p[n], float).ravel() for n in names])

    def unravel(x):
        out, i = {}, 0
        for n, s, k in zip(names, shapes, sizes):
            out[n] = np.asarray(x[i:i + k]).reshape(s)
            i += k
        return out

    return point, ravel, unravel


@dataclass(frozen=True)
class PosteriorMode:
    """The maximum a posteriori point of a PyMC model in its unconstrained space.

    Attributes
    ----------
    x : ndarray (n,)
        The mode, value variables raveled in ``pymc_model.value_vars`` order (whitened
        ``z``, then log-transformed scales).
    logp : float
        Log density there.
    hessian : ndarray (n, n)
        Of the log density (central differences of its gradient).
    curvatures, axes : ndarray
        Eigenvalues (all positive) and eigenvectors of ``-hessian``.
    slices : dict
        Value variable name -> its slice of ``x``.
    n_gradient, restarts : int
    message : str
        scipy's L-BFGS-B message.
    """

    x: np.ndarray
    logp: float
    hessian: np.ndarray
    curvatures: np.ndarray
    axes: np.ndarray
    slices: dict[str, slice]
    n_gradient: int
    restarts: int
    message: str


def posterior_mode(pymc_model: pm.Model, *, fd_step: float = 1e-4, max_iter: int = 500,
                   mode: str | None = None) -> PosteriorMode:
    """The posterior mode and the Hessian there (L-BFGS-B from the model's initial point).

    Parameters as :func:`laplace_pymc`.

    Raises
    ------
    LaplaceError
        When the optimizer finds no finite density or the Hessian is not negative definite.
    """
    from scipy.optimize import minimize

    point, ravel, unravel = _ravel(pymc_model)
    compile_kw = {} if mode is None else {"mode": mode}
    # One graph for the density and its gradient: the engine Op is evaluated once per point
    # (two compiled functions would integrate every flight twice).
    logp_dlogp = pymc_model.compile_fn([pymc_model.logp(), pymc_model.dlogp()], inputs=pymc_model.value_vars,
                                       on_unused_input="ignore", **compile_kw)
    n_grad = 0
    # Minimized relative to the first finite density (the start's): L-BFGS-B stops when an
    # iteration lowers the objective by less than 2.2e-9 of its size, and a campaign's log
    # density (~1e6, and 1e9 far from the mode) would make that a large absolute decrease.
    shift = None

    def f(x):
        nonlocal n_grad, shift
        n_grad += 1
        v, g = logp_dlogp(unravel(x))
        v, g = float(v), np.asarray(g, float)
        if not np.isfinite(v) or not np.all(np.isfinite(g)):
            return 1e30, np.zeros_like(x)
        if shift is None:
            shift = v
        return -(v - shift), -g

    res = minimize(f, ravel(point), jac=True, method="L-BFGS-B", options={"maxiter": max_iter, "gtol": 1e-6})
    restarts = 0
    # The relative-reduction test is relative to the distance from the first density: from
    # a far start (a fit that did not converge, logp ~ -1e9) L-BFGS-B stops after two
    # iterations with gradients of 1e5 (calibration replicates 15, 23, 28, ...). A restart
    # from where it stopped measures the reduction from there, and drops the curvature
    # pairs of the far region.
    while (restarts < MAX_RESTARTS and res.nit < max_iter and np.isfinite(res.fun) and res.fun < 1e29
           and np.max(np.abs(res.jac)) > RESTART_GRADIENT):
        res_shift, shift = shift, None
        nxt = minimize(f, res.x, jac=True, method="L-BFGS-B", options={"maxiter": max_iter, "gtol": 1e-6})
        restarts += 1
        # -logp = fun - shift, each result relative to the shift of its own run
        if not (np.isfinite(nxt.fun) and nxt.fun - shift < res.fun - res_shift):
            shift = res_shift
            break
        res = nxt
    if not np.isfinite(res.fun) or res.fun >= 1e29:
        raise LaplaceError(f"no finite posterior mode found ({res.message})")
    res.fun -= shift
    x = res.x
    n = x.size
    H = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = fd_step
        H[:, j] = -(f(x + e)[1] - f(x - e)[1]) / (2 * fd_step)  # Hessian of logp
    H = 0.5 * (H + H.T)
    w, V = np.linalg.eigh(-H)
    if w.min() <= 1e-12 * max(w.max(), 0.0):  # flat (unidentified) or saddle directions
        raise LaplaceError(f"the Hessian at the mode is not negative definite (smallest curvature {w.min():.3g}; "
                           f"optimizer: {res.message}, {res.nit} iterations, largest |gradient| "
                           f"{np.max(np.abs(res.jac)):.3g}): the posterior is not Gaussian there; use NUTS")
    slices, k = {}, 0
    for v in pymc_model.value_vars:
        size = int(np.prod(np.shape(point[v.name])))
        slices[v.name] = slice(k, k + size)
        k += size
    return PosteriorMode(x=x, logp=float(-res.fun), hessian=H, curvatures=w, axes=V, slices=slices,
                         n_gradient=n_grad, restarts=restarts, message=str(res.message))


def map_whitening(campaign_model: CampaignModel, *, mode: str | None = "FAST_COMPILE", fd_step: float = 1e-4,
                  max_iter: int = 500) -> tuple[Whitening, PosteriorMode]:
    """The whitening of ``campaign_model``'s sampled vector at its posterior mode.

    The chains of :func:`~bayesaero.bayes.sample.sample` start where the least-squares fit
    ended, whitened by the Gauss-Newton covariance there; but the fit has no priors, and
    on short flights the priors move the posterior several of its sds away (an initial
    angle of attack 7 posterior sds away on a 0.15 s calibration replicate, measured
    2026-12-22), and the fit's sds and the Gauss-Newton correlations give a ``z`` whose
    posterior covariance has eigenvalues up to 200. Here ``center`` is the mode and ``L``
    the old factor times the Cholesky factor of the mode's marginal covariance of ``z``
    (``-H^-1``, the z block): the posterior is then nearly ``N(0, I)`` in the new ``z``,
    where NUTS needs neither a long warm-up nor a long trajectory.

    Returns
    -------
    (Whitening, PosteriorMode)
        Pass the whitening to :func:`~bayesaero.bayes.model.build_model` (``whitening=``,
        with ``step_s`` of ``campaign_model``'s trials) for the same density re-whitened.
    """
    cm = campaign_model
    w0 = cm.whitening
    found = posterior_mode(cm.pymc_model, fd_step=fd_step, max_iter=max_iter, mode=mode)
    sz = found.slices["z"]
    cov = (found.axes / found.curvatures) @ found.axes.T
    cz = 0.5 * (cov[sz, sz] + cov[sz, sz].T)
    L = w0.L @ np.linalg.cholesky(cz)
    center = w0.center + w0.L @ found.x[sz]
    sigma = None
    if "sigma_radar_log__" in found.slices:
        sigma = np.column_stack([np.exp(found.x[found.slices["sigma_radar_log__"]]),
                                 np.exp(found.x[found.slices["sigma_magnetometer_log__"]])])
    return Whitening(center=center, L=L, sigma_start=sigma,
                     source=f"posterior mode (from {w0.source}), whitened by its curvature"), found


def laplace_pymc(pymc_model: pm.Model, *, draws: int = 2000, seed: int = 0, fd_step: float = 1e-4,
                 max_iter: int = 500, mode: str | None = None, importance: str | None = None,
                 proposals: int | None = None, moves: int = 0,
                 persistence: float = MOVE_PERSISTENCE) -> xr.DataTree:
    """Laplace approximation of any PyMC model: its free variables and deterministics.

    Parameters
    ----------
    pymc_model : pm.Model
    draws : int
        Draws from the Gaussian approximation (one chain).
    seed : int
    fd_step : float
        Step of the central differences of the gradient, in the unconstrained space
        (whitened: unit scale).
    max_iter : int
        L-BFGS-B iterations.
    mode : str, optional
        PyTensor compilation mode of the density, its gradient and the deterministics
        (default PyTensor's, which compiles them with numba: tens of seconds per model).
        ``"FAST_COMPILE"`` compiles nothing and evaluates the graph in Python (the engine
        Op runs its once-compiled kernel either way): the mode for many small models,
        such as calibration replicates, where compiling would cost more than evaluating.
    importance : {None, "diagnose", "resample"}
        Also evaluate the model's log density at Gaussian draws and compare it with the
        Gaussian's: ``"diagnose"`` reports the Pareto k-hat of the importance ratios of the
        returned draws (PSIS, ``arviz_stats``; below 0.7 the Gaussian is a usable proposal
        for the posterior), their effective sample size and the mean log ratio;
        ``"resample"`` draws ``proposals`` Gaussian draws and returns ``draws`` of them
        drawn with their smoothed importance weights (sampling-importance resampling:
        draws of the posterior, not of its Gaussian approximation, as far as k-hat
        allows). The campaign log-likelihood is evaluated without its gradient (the
        engine's value-only kernel, about a third of a gradient evaluation).
    proposals : int, optional
        Gaussian proposals of ``"resample"`` (default ``RESAMPLE_PROPOSALS * draws``);
        ``"diagnose"`` uses the returned draws.
    moves : int
        Preconditioned Crank-Nicolson Metropolis steps applied to every draw after the
        Gaussian (and after the resampling of ``"resample"``), each leaving the posterior
        invariant (module docstring). 0: the Gaussian's draws.
    persistence : float
        ``rho`` of the moves, in [0, 1).

    Returns
    -------
    xarray.DataTree
        Groups ``posterior`` (chain 0, ``draws`` draws) and ``sample_stats`` (``lp``);
        attrs ``method="laplace"``, ``map_logp``, ``n_gradient``, ``wall_time_s``,
        ``optimizer`` (scipy's message), ``restarts``, ``smallest_curvature``; with
        ``importance``: ``pareto_k``, ``importance_ess``, ``mean_log_ratio``, ``importance``,
        ``proposals``, ``distinct_draws``; with ``moves``: ``moves``, ``persistence``,
        ``move_acceptance`` (fraction of proposals accepted), ``mean_log_ratio_before`` and
        ``mean_log_ratio_after`` (mean log density ratio of the posterior to the Gaussian
        over the draws, both relative to the mode: it rises as the draws reach the
        posterior), ``outside_domain_after`` (draws where the density is not finite).

    Raises
    ------
    LaplaceError
        When the optimizer fails or the Hessian at the mode is not negative definite.
    """
    t0 = time.perf_counter()
    unravel = _ravel(pymc_model)[2]
    compile_kw = {} if mode is None else {"mode": mode}
    found = posterior_mode(pymc_model, fd_step=fd_step, max_iter=max_iter, mode=mode)
    x, w, V, n = found.x, found.curvatures, found.axes, found.x.size
    if importance is not None and importance not in IMPORTANCE_MODES:
        raise ValueError(f"importance must be None or one of {IMPORTANCE_MODES}, got {importance!r}")
    n_proposal = draws
    if importance == "resample":
        n_proposal = RESAMPLE_PROPOSALS * draws if proposals is None else int(proposals)
        if n_proposal < draws:
            raise ValueError(f"proposals ({n_proposal}) must be at least draws ({draws})")
    if not (isinstance(moves, (int, np.integer)) and moves >= 0):
        raise ValueError(f"moves must be a whole number >= 0, got {moves!r}")
    if not 0.0 <= persistence < 1.0:
        raise ValueError(f"persistence must be in [0, 1), got {persistence!r}")
    rng = np.random.default_rng(seed)
    S = V / np.sqrt(w)  # u -> x - mode: u ~ N(0, I) is the Gaussian
    eps = rng.standard_normal((n, n_proposal))
    psis = {}
    if importance is not None or moves:
        log_p = _value_logp(pymc_model, compile_kw)

        def log_ratio(u: np.ndarray) -> float:
            """log (posterior / Gaussian) at ``mode + S u``, both relative to the mode."""
            v = log_p(unravel(x + S @ u)) - found.logp
            return v + 0.5 * float(u @ u) if np.isfinite(v) else -np.inf

        log_r = np.array([log_ratio(e) for e in eps.T])
        u = eps.T
        if importance is not None:
            pick, psis = _importance(log_r, rng, draws, importance == "resample")
            u, log_r = u[pick], log_r[pick]
        if moves:
            u, psis["move_acceptance"], before, after = _pcn_moves(u, log_r, log_ratio, rng, int(moves), persistence)
            psis |= {"moves": int(moves), "persistence": float(persistence), "mean_log_ratio_before": before,
                     "mean_log_ratio_after": after["mean"], "outside_domain_after": after["outside"]}
        samples = x[None, :] + u @ S.T
    else:
        samples = x[None, :] + (S @ eps).T
    names = [v.name for v in pymc_model.value_vars]
    outs = list(pymc_model.free_RVs) + list(pymc_model.deterministics)
    seen, keep = set(), []
    for v in outs:
        if v.name not in seen:
            seen.add(v.name)
            keep.append(v)
    import pytensor

    fn = pytensor.function(pymc_model.value_vars, pymc_model.replace_rvs_by_values(keep), on_unused_input="ignore",
                           **compile_kw)
    vals = []
    for s in samples:
        draw = unravel(s)
        vals.append(fn(*[draw[k] for k in names]))
    coords = {k: list(v) for k, v in pymc_model.coords.items()}
    data = {}
    for j, v in enumerate(keep):
        arr = np.stack([np.asarray(r[j]) for r in vals])[None]
        dims = ("chain", "draw") + tuple(pymc_model.named_vars_to_dims.get(v.name, ()))
        if len(dims) != arr.ndim:
            dims = ("chain", "draw") + tuple(f"{v.name}_dim_{i}" for i in range(arr.ndim - 2))
        data[v.name] = (dims, arr)
    post = xr.Dataset(data, coords={"chain": [0], "draw": np.arange(draws),
                                    **{k: c for k, c in coords.items() if c is not None}})
    stats = xr.Dataset({"lp": (("chain", "draw"), np.full((1, draws), found.logp))}, coords={"chain": [0],
                                                                                          "draw": np.arange(draws)})
    tree = xr.DataTree.from_dict({"posterior": post, "sample_stats": stats})
    tree.attrs.update(method="laplace", map_logp=float(found.logp), n_gradient=found.n_gradient,
                      optimizer=found.message, restarts=found.restarts, wall_time_s=time.perf_counter() - t0,
                      smallest_curvature=float(w.min()), **psis)
    return tree


def _value_logp(pymc_model: pm.Model, compile_kw: dict):
    """``point -> log density`` of the model, its campaign log-likelihood without gradient.

    Each :class:`~.op.CampaignLogLik` output in the density's graph is replaced by an input
    that its value-only kernel (:meth:`~.op.CampaignLogLik.loglik`) fills: the Op's
    ``perform`` always integrates the sensitivities, which the density alone does not need.
    """
    import pytensor
    from pytensor.graph.replace import clone_replace
    from pytensor.graph.traversal import io_toposort

    logp = pymc_model.logp()
    names = [v.name for v in pymc_model.value_vars]
    nodes = [a for a in io_toposort(pymc_model.value_vars, [logp]) if isinstance(a.op, CampaignLogLik)]
    holders = [a.outputs[0].type() for a in nodes]
    rest = clone_replace(logp, dict(zip((a.outputs[0] for a in nodes), holders)))
    op_inputs = pytensor.function(pymc_model.value_vars, [i for a in nodes for i in a.inputs],
                                  on_unused_input="ignore", **compile_kw)
    density = pytensor.function(pymc_model.value_vars + holders, rest, on_unused_input="ignore", **compile_kw)

    def log_p(point: dict) -> float:
        args = [point[k] for k in names]
        flat = op_inputs(*args) if nodes else []
        lls = [a.op.loglik(*flat[3 * j:3 * j + 3]) for j, a in enumerate(nodes)]
        return float(density(*args, *lls))

    return log_p


def _mean_finite(a: np.ndarray) -> float:
    """Mean of the finite entries (-inf when none is)."""
    f = np.isfinite(a)
    return float(np.mean(a[f])) if f.any() else -np.inf


def _importance(log_r: np.ndarray, rng: np.random.Generator, draws: int,
                resample: bool) -> tuple[np.ndarray, dict]:
    """PSIS of the Gaussian draws against the model's density (see :func:`laplace_pymc`'s ``importance``).

    ``log_r``: log (posterior / Gaussian) of each Gaussian draw. Returns the indices of
    the draws kept (all of them, or ``draws`` drawn by their smoothed weights) and the facts.
    """
    from arviz_stats.base import array_stats

    finite = np.isfinite(log_r)
    floor = np.min(log_r[finite]) - 1e3 if finite.any() else 0.0
    # psislw smooths the weights exp(-ary) (its use is leave-one-out, ary = log-likelihood)
    lw, khat = array_stats.psislw(-np.where(finite, log_r, floor))
    lw = np.where(finite, np.asarray(lw, float), -np.inf)
    wts = np.exp(lw - np.max(lw))
    wts /= wts.sum()
    out = {"importance": "resample" if resample else "diagnose", "pareto_k": float(khat),
           "importance_ess": float(1.0 / np.sum(wts**2)), "mean_log_ratio": _mean_finite(log_r),
           "outside_domain": int((~finite).sum()), "proposals": int(log_r.size)}
    pick = np.arange(log_r.size)
    if resample:
        pick = rng.choice(log_r.size, size=draws, p=wts)
        out["distinct_draws"] = int(np.unique(pick).size)
    return pick, out


def _pcn_moves(u: np.ndarray, log_r: np.ndarray, log_ratio, rng: np.random.Generator, moves: int,
               rho: float) -> tuple[np.ndarray, float, float, dict]:
    """``moves`` preconditioned Crank-Nicolson Metropolis steps of every row of ``u`` (draws, n).

    The proposal ``rho u + sqrt(1 - rho^2) xi`` is reversible with respect to N(0, I), the
    Gaussian, so accepting it with ``exp(log_ratio(u') - log_ratio(u))`` leaves the
    posterior invariant. Returns the moved ``u``, the fraction accepted and the mean log
    ratio before and after (finite draws) with the number outside the domain after.
    """
    u, log_r = u.copy(), log_r.copy()
    before = _mean_finite(log_r)
    accepted = 0
    c = np.sqrt(1.0 - rho**2)
    for _ in range(moves):
        for j in range(u.shape[0]):
            prop = rho * u[j] + c * rng.standard_normal(u.shape[1])
            lr = log_ratio(prop)
            # a draw outside the domain (-inf) takes any finite proposal
            if np.isfinite(lr) and np.log(rng.uniform()) < lr - log_r[j]:
                u[j], log_r[j] = prop, lr
                accepted += 1
    return u, accepted / (moves * u.shape[0]), before, {"mean": _mean_finite(log_r),
                                                         "outside": int((~np.isfinite(log_r)).sum())}


def laplace(campaign_model: CampaignModel, *, draws: int = 2000, seed: int = 0, fd_step: float = 1e-4,
            max_iter: int = 500, prior_draws: int = 0, mode: str | None = None,
            importance: str | None = None, proposals: int | None = None, moves: int = 0,
            persistence: float = MOVE_PERSISTENCE) -> xr.DataTree:
    """Laplace approximation of a campaign model built by :func:`~bayesaero.bayes.build_model`.

    :func:`laplace_pymc` of its PyMC model, with the pooling scales drawn from their
    conditional (``tau_<p>``, :func:`.draws.with_pooling_scales`), so every summary of
    :mod:`.summary` applies as to a NUTS posterior.

    Parameters
    ----------
    campaign_model : CampaignModel
    draws, seed, fd_step, max_iter, mode, importance, proposals, moves, persistence
        As :func:`laplace_pymc`.
    prior_draws : int
        Also this many draws of the weights and initial states from their priors (group
        ``prior``, for the posterior contraction).

    Returns
    -------
    xarray.DataTree
        :func:`laplace_pymc`'s tree, the posterior with ``tau_<p>``, and ``prior`` when asked.
    """
    tree = laplace_pymc(campaign_model.pymc_model, draws=draws, seed=seed, fd_step=fd_step, max_iter=max_iter,
                        mode=mode, importance=importance, proposals=proposals, moves=moves,
                        persistence=persistence)
    groups = {name: tree[name].to_dataset() for name in tree.children}
    groups["posterior"] = with_pooling_scales(campaign_model, groups["posterior"], seed)
    if prior_draws:
        groups["prior"] = prior_group(campaign_model, prior_draws, seed)
    out = xr.DataTree.from_dict(groups)
    out.attrs.update(tree.attrs)
    return out


__all__ = ["IMPORTANCE_MODES", "MOVE_PERSISTENCE", "RESAMPLE_PROPOSALS", "LaplaceError", "PosteriorMode", "laplace", "laplace_pymc",
           "map_whitening", "posterior_mode"]
