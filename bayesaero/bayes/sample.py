"""Sample the campaign posterior and write ``posterior.nc``, ``estimates.json`` and
``diagnostics.json``.

``posterior.nc`` is an ArviZ DataTree with the groups posterior, sample_stats,
log_likelihood (``loglik`` per draw and trial, evaluated with the engine after sampling),
log_prior (every prior term per draw, :func:`log_prior_terms`), observed_data (radar and magnetometer per trial), prior (draws of the weights and initial
states from their priors — the prior predictive of the parameters) and constant_data
(standardization and fixed weights). ``estimates.json`` has the layout of the
least-squares fit (``estimate`` = posterior mean, ``sd``) plus ``mean`` and ``hdi_90``
(the highest-density 90 % interval; ArviZ's default would be the 89 % ETI), and under
``hierarchy`` per pooled weight the pooling scale ``tau``, the per-model ``deviation`` and
``per_model`` value (shared + deviation). ``diagnostics.json`` adds ``envelope_pressure``
(:func:`envelope_pressures`). Every file is
written to a temporary name and moved into place with ``os.replace``, so an interrupted
run leaves no half file.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..dynamics import INITIAL_STATE_NAMES
from ..problem.estimates import ESTIMATES_FILE, write_estimates
from ..tomlfile import write_atomic
from .model import build_model, model_info, pooling_logp, pooling_scale_draws


def hdi(x: np.ndarray, prob: float = 0.9) -> tuple[float, float]:
    """Shortest interval holding ``prob`` of the samples ``x`` (1-D)."""
    s = np.sort(np.asarray(x, float).ravel())
    n = s.size
    k = max(1, int(math.ceil(prob * n)))
    if k >= n:
        return float(s[0]), float(s[-1])
    widths = s[k - 1:] - s[: n - k + 1]
    i = int(np.argmin(widths))
    return float(s[i]), float(s[i + k - 1])


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write JSON atomically."""
    write_atomic(path, lambda p: p.write_text(json.dumps(data, indent=2, default=float)))


def write_datatree(path: str | Path, tree: xr.DataTree) -> None:
    """Write a DataTree to netCDF (h5netcdf) atomically."""
    write_atomic(path, lambda p: tree.to_netcdf(p, engine="h5netcdf"))


def _per_trial_values(model, post: xr.Dataset) -> np.ndarray:
    """Weights per draw and trial, shape (chain, draw, trial, parameter), hierarchy included."""
    info = model_info(model)
    v = post["aero"].values
    out = np.repeat(v[:, :, None, :], len(info.trial_ids), axis=2)
    for n, idx in info.hierarchy.items():
        j = info.parameter_names.index(n)
        out[:, :, :, j] += post[f"dev_{n}"].values[:, :, np.array(idx)]
    return out


def pointwise_loglik(model, post: xr.Dataset) -> xr.DataArray:
    """Log-likelihood of every trial at every draw, dims (chain, draw, trial)."""
    info = model_info(model)
    vals = _per_trial_values(model, post)
    x0 = post["x0"].values
    nc, nd = x0.shape[:2]
    if info.sigma is None:
        sr, sm = post["sigma_radar"].values, post["sigma_magnetometer"].values
        sig = np.stack([sr, sm, sm, sm], axis=-1)
    else:
        sig = np.broadcast_to(info.sigma, (nc, nd) + info.sigma.shape)
    ll = np.empty((nc, nd, len(info.trial_ids)))
    k = info.op.kernel
    for c in range(nc):
        for d in range(nd):
            ll[c, d] = k(np.ascontiguousarray(vals[c, d]), np.ascontiguousarray(x0[c, d]), np.ascontiguousarray(sig[c, d]))[0]
    return xr.DataArray(ll, dims=("chain", "draw", "trial"), coords={"chain": post.chain, "draw": post.draw,
                                                                  "trial": list(info.trial_ids)})


def _observed(model) -> xr.Dataset:
    info = model_info(model)
    data = {}
    for td in info.trials:
        t = td.case.id
        data[f"radar_{t}"] = xr.DataArray(td.radar, dims=(f"radar_time_{t}",), coords={f"radar_time_{t}": td.case.radar_time},
                                          attrs={"units": "m/s"})
        data[f"magnetometer_{t}"] = xr.DataArray(
            td.magnetometer, dims=(f"magnetometer_time_{t}", "axis"),
            coords={f"magnetometer_time_{t}": td.case.magnetometer_time, "axis": ["hx", "hy", "hz"]},
            attrs={"frame": td.case.frame})
    return xr.Dataset(data)


def _prior_group(model, n: int, seed: int) -> xr.Dataset:
    info = model_info(model)
    rng = np.random.default_rng(seed)
    full = np.tile(np.array([info.fixed.get(p, 0.0) for p in info.parameter_names]), (n, 1))
    free_idx = [info.parameter_names.index(p) for p in info.free]
    full[:, free_idx] = info.aero_prior.draw(n, rng)
    x0 = np.stack([p.mean + p.sd * rng.standard_normal((n, 9)) for p in info.x0_priors], axis=1)
    taus = {f"tau_{p}": (("chain", "draw"), pooling_scale_draws(np.zeros((1, n, 0)), info.tau_scale[p], rng))
            for p in info.hierarchy}
    return xr.Dataset({
        "aero": (("chain", "draw", "parameter"), full[None]),
        "x0": (("chain", "draw", "trial", "state"), x0[None]),
        **taus,
    }, coords={"chain": [0], "draw": np.arange(n), "parameter": list(info.parameter_names),
               "trial": list(info.trial_ids), "state": list(INITIAL_STATE_NAMES)})


def with_pooling_scales(model, post: xr.Dataset, seed: int) -> xr.Dataset:
    """``post`` with ``tau_<p>`` (chain, draw) for every pooled weight p.

    The model integrates each pooling scale out; one draw of its exact conditional given
    that draw's deviations (:func:`.model.pooling_scale_draws`) makes the pairs draws of the
    joint posterior. Seeded by ``seed``: the same posterior gives the same taus.
    """
    try:
        info = model_info(model)
    except KeyError:  # a model not built by build_model (Laplace of any PyMC model) pools nothing
        return post
    rng = np.random.default_rng([seed, 0x7a0])
    add = {f"tau_{n}": (("chain", "draw"), pooling_scale_draws(post[f"dev_{n}"].values @ B, info.tau_scale[n], rng))
           for n, B in info.hierarchy_basis.items()}
    return post.assign(add) if add else post


def envelope_pressures(model, post: xr.Dataset, *, press_threshold: float = 0.05) -> dict[str, Any]:
    """How hard the posterior presses against each imposed envelope (:func:`priors.envelope_pressure`).

    Per coefficient the fractions of draws near the lower / upper bound (within one
    softness at some grid point) and outside it, and ``pressed`` when a fraction near a
    bound exceeds ``press_threshold`` for the shared curve or, with the hierarchy, for any
    model's curve (``per_model``).
    """
    from .priors import envelope_pressure

    info = model_info(model)
    if not info.envelopes:
        return {}
    shared = post["aero"].values.reshape(-1, post["aero"].shape[-1])
    per_model = {}
    if info.hierarchy:
        vals = _per_trial_values(model, post)
        idx = next(iter(info.hierarchy.values()))
        for k, m in enumerate(info.model_names):
            i = idx.index(k)  # any trial of that model carries its values
            per_model[m] = vals[:, :, i, :].reshape(-1, vals.shape[-1])
    out = {}
    for e in info.envelopes:
        p = envelope_pressure(e, shared)
        if per_model:
            p["per_model"] = {m: envelope_pressure(e, d) for m, d in per_model.items()}
        worst = [p] + list(p.get("per_model", {}).values())
        p["pressed"] = bool(max(max(q["near_lower"], q["near_upper"]) for q in worst) > press_threshold)
        out[e.coefficient] = p
    return out


def _normal_logpdf(x, mu, sd):
    return -0.5 * ((x - mu) / sd) ** 2 - np.log(sd) - 0.5 * math.log(2.0 * math.pi)


def _log_sigmoid(x):
    return -np.logaddexp(0.0, -x)


def log_prior_terms(model, post: xr.Dataset) -> xr.Dataset:
    """Log prior density of every prior term at every draw, dims (chain, draw[, ...]).

    The ``log_prior`` group: ``aero`` (Gaussian prior of the free weights), ``x0`` and
    ``launch_direction`` per trial, ``hierarchy_<p>`` (the per-model deviation coordinates,
    their pooling scale integrated out as in the model), ``envelope_<coefficient>`` (the smooth envelope
    constraint, unnormalized like the model's potential), ``sigma_radar`` /
    ``sigma_magnetometer`` per trial when the noise is estimated. Evaluated from the
    physical draws with the model's own formulas.
    """
    from ..problem import launch_direction_logp

    info = model_info(model)
    a = post["aero"].values
    nc, nd = a.shape[:2]
    dims = ("chain", "draw")
    free_idx = [info.parameter_names.index(p) for p in info.free]
    pr = info.aero_prior
    d = a[..., free_idx] - pr.mean
    prec = np.linalg.inv(pr.cov)
    _, logdet = np.linalg.slogdet(pr.cov)
    out = {"aero": (dims, -0.5 * np.einsum("...i,ij,...j->...", d, prec, d)
                    - 0.5 * (logdet + len(free_idx) * math.log(2.0 * math.pi)))}
    x0 = post["x0"].values
    mu = np.array([p.mean for p in info.x0_priors])
    sd = np.array([p.sd for p in info.x0_priors])
    out["x0"] = (dims + ("trial",), _normal_logpdf(x0, mu, sd).sum(-1))
    gun = np.asarray(info.launch_direction)
    out["launch_direction"] = (dims + ("trial",), launch_direction_logp([x0[..., j] for j in range(9)], gun[:, 0], gun[:, 1]))
    for n, B in info.hierarchy_basis.items():
        c = post[f"dev_{n}"].values @ B
        out[f"hierarchy_{n}"] = (dims, pooling_logp(c, info.tau_scale[n], B.shape[1]))
    for e in info.envelopes:
        C = a @ e.design.T
        out[f"envelope_{e.coefficient}"] = (dims, (_log_sigmoid((C - e.lower) / e.softness)
                                                  + _log_sigmoid((e.upper - C) / e.softness)).sum(-1))
    if info.sigma is None:
        for k, j in (("sigma_radar", 0), ("sigma_magnetometer", 1)):
            scale = 2.0 * info.nominal_sigma[:, j]
            out[k] = (dims + ("trial",), _normal_logpdf(post[k].values, 0.0, scale) + math.log(2.0))
    return xr.Dataset(out, coords={"chain": post.chain, "draw": post.draw, "trial": list(info.trial_ids)})


def _summary(x: np.ndarray) -> dict[str, Any]:
    m, s = float(np.mean(x)), float(np.std(x, ddof=1))
    return {"estimate": m, "mean": m, "sd": s, "hdi_90": list(hdi(x, 0.9))}


def truth_coverage(estimates: Mapping[str, Any], truth: Mapping[str, float]) -> dict[str, bool]:
    """Per sampled weight of an ``estimates.json``: does its ``hdi_90`` hold the known value?

    For simulated campaigns (``campaign.truth.values``); held weights are left out.
    """
    return {n: bool(e["hdi_90"][0] <= truth[n] <= e["hdi_90"][1])
            for n, e in estimates["parameters"].items() if not e.get("fixed")}


def normal_force_slope(aero, a: np.ndarray, machs: Sequence[float]) -> dict[str, dict[str, Any]]:
    """Posterior of CNa = CD + CLa (per rad, alpha_t = 0) at each Mach number.

    ``a`` (parameter, sample): draws of all weights. CNa is what the two c.g. positions
    determine (eq. 4.3, ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d``); keys ``"M<mach>"``.
    """
    return {f"M{m:g}": {"mach": float(m)} | _summary(aero.normal_force_design(m)[0] @ a) for m in machs}


def estimates(model, tree: xr.DataTree, *, diagnostics: Mapping[str, Any] | None = None,
              aero=None) -> dict[str, Any]:
    """``estimates.json`` content in the layout of the least-squares fit.

    With ``aero`` (the vehicle's :class:`~bayesaero.aero.AeroDescription`) also ``CNa``,
    the normal-force slope's posterior at each launch Mach number of the campaign
    (rounded to 0.1, :func:`normal_force_slope`).
    """
    info = model_info(model)
    post = tree["posterior"].to_dataset()
    a = post["aero"].stack(sample=("chain", "draw")).transpose("parameter", "sample").values
    params = {}
    for j, n in enumerate(info.parameter_names):
        params[n] = _summary(a[j]) if n in info.free else {"estimate": info.fixed[n], "mean": info.fixed[n], "sd": 0.0,
                                                           "hdi_90": [info.fixed[n]] * 2, "fixed": True}
    x = post["x0"].stack(sample=("chain", "draw")).transpose("trial", "state", "sample").values
    trials = {}
    for i, t in enumerate(info.trial_ids):
        td = info.trials[i]
        v_mean = float(np.mean(x[i, 0]))
        trials[t] = {"mach_mean": v_mean / td.case.constants.a}
        trials[t].update({s: _summary(x[i, j]) for j, s in enumerate(INITIAL_STATE_NAMES)})
    free_idx = [info.parameter_names.index(p) for p in info.free]
    corr = np.corrcoef(a[free_idx]) if len(free_idx) > 1 else np.ones((1, 1))
    if info.sigma is None:
        noise = {t: {"radar_m_s": float(post["sigma_radar"].sel(trial=t).mean()),
                     "magnetometer": float(post["sigma_magnetometer"].sel(trial=t).mean())} for t in info.trial_ids}
    else:
        noise = {t: {"radar_m_s": float(info.sigma[i, 0]), "magnetometer": float(info.sigma[i, 1])}
                 for i, t in enumerate(info.trial_ids)}
    hierarchy = {}
    for n, idx in info.hierarchy.items():
        j = info.parameter_names.index(n)
        dev = post[f"dev_{n}"].stack(sample=("chain", "draw")).transpose("model", "sample").values
        hierarchy[n] = {
            "tau": _summary(post[f"tau_{n}"].values.ravel()),
            "deviation": {m: _summary(dev[k]) for k, m in enumerate(info.model_names)},
            "per_model": {m: _summary(a[j] + dev[k]) for k, m in enumerate(info.model_names)},
            "trials_per_model": {m: int(sum(1 for i in idx if i == k)) for k, m in enumerate(info.model_names)},
        }
    derived = {}
    if aero is not None:
        machs = sorted({round(tr["mach_mean"], 1) for tr in trials.values()})
        derived["CNa"] = normal_force_slope(aero, a, machs)
    out = {"strategy": "bayes", "parameters": params, "trials": trials, "hierarchy": hierarchy, **derived,
           "correlation": {"names": list(info.free), "matrix": np.round(corr, 6).tolist()},
           "noise": noise, "start": info.start_source, "likelihood": info.likelihood}
    if diagnostics is not None:
        out["converged"] = bool(diagnostics.get("converged", diagnostics["max_rhat"] <= RHAT_MAX))
        out["problems"] = list(diagnostics.get("problems", []))
    return out


def diagnostics(tree: xr.DataTree, wall_time_s: float, free: list[str] | None = None,
                var_names=("aero", "x0", "sigma_radar", "sigma_magnetometer")) -> dict[str, Any]:
    """R-hat, ESS bulk/tail per sampled quantity, divergences, tree depth, wall time.

    Only the sampled weights ``free`` enter (fixed ones have no variance).
    """
    import arviz as az

    post = tree["posterior"].to_dataset()
    names = [v for v in var_names if v in post]
    sub = post[names]
    if free is not None:
        sub = sub.sel(parameter=list(free))
    sub_tree = xr.DataTree.from_dict({"posterior": sub})
    rhat = az.rhat(sub_tree)
    bulk = az.ess(sub_tree, method="bulk")
    tail = az.ess(sub_tree, method="tail")

    def flat(ds: xr.Dataset, var: str) -> dict[str, float]:
        da = ds[var]
        if da.ndim == 0:
            return {var: float(da)}
        st = da.stack(k=da.dims)
        return {"[".join([var, ",".join(str(c) for c in np.atleast_1d(key))]) + "]": float(v)
                for key, v in zip(st["k"].values, st.values)}

    rh, eb, et = {}, {}, {}
    for v in names:
        rh.update(flat(rhat, v))
        eb.update(flat(bulk, v))
        et.update(flat(tail, v))
    # Fixed weights have zero variance (R-hat nan): leave them out of the extremes.
    finite = lambda d: [x for x in d.values() if np.isfinite(x)]  # noqa: E731
    stats = tree["sample_stats"].to_dataset()
    div = int(stats["diverging"].sum()) if "diverging" in stats else 0
    depth = stats["tree_depth"] if "tree_depth" in stats else stats.get("depth")
    n_samples = int(stats.sizes.get("chain", 1) * stats.sizes.get("draw", 1))
    return {
        "max_rhat": max(finite(rh), default=float("nan")), "min_ess_bulk": min(finite(eb), default=float("nan")),
        "min_ess_tail": min(finite(et), default=float("nan")), "divergences": div,
        "divergence_fraction": div / max(n_samples, 1),
        "tree_depth": {"mean": float(depth.mean()), "max": int(depth.max())} if depth is not None else None,
        "wall_time_s": wall_time_s, "rhat": rh, "ess_bulk": eb, "ess_tail": et,
    }


def _as_tree(res) -> xr.DataTree:
    if isinstance(res, xr.DataTree):
        return res
    return res.to_datatree() if hasattr(res, "to_datatree") else xr.DataTree.from_dict(dict(res.items()))


_FORKED: dict[str, Any] = {}

#: Settings a chain checkpoint must share with the run that reuses it.
CHAIN_KEYS = ("draws", "tune", "seed", "sampler", "adaptation", "target_accept", "fingerprint")


def chain_path(chain_dir: str | Path, chain: int) -> Path:
    """File of one finished chain: ``chain_dir/chain_<k>.nc``."""
    return Path(chain_dir) / f"chain_{chain}.nc"


@contextlib.contextmanager
def _interrupt_guard(what: str):
    """Make sure a Ctrl-C during the block stops the run.

    Python drops an exception raised while a finalizer or weakref callback runs, and the
    compilers under pm.sample run many (numba's type-context disposal): measured here, a
    SIGINT that lands there was lost and the chain sampled to the end. The handler notes
    every SIGINT; if the block then ends without a KeyboardInterrupt, one is raised, and
    the chain that was running is not kept. Main thread only (signal handlers live there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []

    def handler(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt(f"{what} interrupted")


def _run_chain(model, kwargs: Mapping[str, Any], seed: int, chain: int, chain_dir: Path | None,
               tags: Mapping[str, Any]) -> dict[str, xr.Dataset]:
    """Sample one chain (seed ``seed + 7919 * chain``); write its checkpoint when asked."""
    import pymc as pm

    kw = dict(kwargs)
    if kw.get("nuts_sampler") == "pymc":
        kw.update(cores=1, init="adapt_diag")
    with model, _interrupt_guard(f"chain {chain}"):
        tree = _as_tree(pm.sample(chains=1, random_seed=seed + 7919 * chain, **kw))
    groups = {name: tree[name].to_dataset().load() for name in tree.children}
    got = groups["posterior"].sizes.get("draw", 0)
    if got != kwargs["draws"]:  # the sampler stopped early (interrupted): never keep it as a finished chain
        raise KeyboardInterrupt(f"chain {chain} stopped after {got} of {kwargs['draws']} draws")
    if chain_dir is not None:
        out = xr.DataTree.from_dict(groups)
        out.attrs.update({k: str(v) for k, v in tags.items()}, chain=str(chain))
        write_datatree(chain_path(chain_dir, chain), out)
    return groups


def _one_chain(chain: int) -> dict[str, xr.Dataset]:
    """Child process: one chain of the model set up before the fork."""
    f = _FORKED
    return _run_chain(f["model"], f["kwargs"], f["seed"], chain, f["chain_dir"], f["tags"])


def read_chain(chain_dir: str | Path, chain: int, tags: Mapping[str, Any]) -> dict[str, xr.Dataset] | None:
    """A finished chain's groups, or None when absent or sampled with other settings."""
    p = chain_path(chain_dir, chain)
    if not p.is_file():
        return None
    try:
        tree = xr.open_datatree(p, engine="h5netcdf")
    except (OSError, ValueError):  # unreadable: sample it again
        return None
    with tree:
        if any(tree.attrs.get(k) != str(tags[k]) for k in CHAIN_KEYS):
            return None
        return {name: tree[name].to_dataset().load() for name in tree.children}


def _sample_chains(model, kwargs: Mapping[str, Any], chains: int, seed: int, cores: int, *,
                   processes: bool, chain_dir: Path | None, tags: Mapping[str, Any]) -> tuple[xr.DataTree, list[int]]:
    """Every chain (reusing finished checkpoints), merged along ``chain``; also the resumed chains.

    With ``processes`` the missing chains run in forked processes, at most ``cores`` at a
    time: nutpie 0.16 runs the chains of this model on one worker thread here (measured:
    the second worker accumulates ~1 s of CPU over a whole run), so on two cores the
    chains are sampled in separate processes. The model (and its compiled engine) is
    inherited by ``fork``; each child compiles its own logp. Each finished chain is
    written to ``chain_dir`` at once, so an interrupted run keeps it and a re-run with
    the same settings only samples the others.
    """
    parts: dict[int, dict[str, xr.Dataset]] = {}
    if chain_dir is not None:
        Path(chain_dir).mkdir(parents=True, exist_ok=True)
        for c in range(chains):
            got = read_chain(chain_dir, c, tags)
            if got is not None:
                parts[c] = got
    resumed = sorted(parts)
    todo = [c for c in range(chains) if c not in parts]
    if todo and processes and min(cores, len(todo)) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        _FORKED.update(model=model, kwargs=dict(kwargs), seed=int(seed), chain_dir=chain_dir, tags=dict(tags))
        try:
            with ProcessPoolExecutor(max_workers=min(cores, len(todo)), mp_context=mp.get_context("fork")) as ex:
                parts.update(zip(todo, ex.map(_one_chain, todo)))
        finally:
            _FORKED.clear()
    else:
        for c in todo:
            parts[c] = _run_chain(model, kwargs, seed, c, chain_dir, tags)
    ordered = [parts[c] for c in range(chains)]
    groups = {}
    for name in ordered[0]:
        ds = [p[name] for p in ordered if name in p]
        if "chain" in ds[0].dims and len(ds) == len(ordered):
            groups[name] = xr.concat([d.assign_coords(chain=[c]) for c, d in enumerate(ds)], dim="chain")
        else:
            groups[name] = ds[0]
    return xr.DataTree.from_dict(groups), resumed


#: Convergence criteria of a posterior (Vehtari et al. 2021, "Rank-normalization ...").
RHAT_MAX = 1.01
ESS_PER_CHAIN_MIN = 100
DIVERGENCE_FRACTION_MAX = 0.005


def convergence(diag: Mapping[str, Any], chains: int) -> tuple[bool, list[str], list[str]]:
    """Whether a posterior can be used, why not, and what to look at.

    ``problems`` (not converged): R-hat above :data:`RHAT_MAX`, bulk or tail ESS below
    :data:`ESS_PER_CHAIN_MIN` per chain, divergences above :data:`DIVERGENCE_FRACTION_MAX`
    of the draws. ``warnings``: any divergence below that, trees at the maximum depth.
    R-hat needs two chains: a single chain is reported, never called converged.
    """
    problems, warnings_ = [], []
    ess_min = ESS_PER_CHAIN_MIN * chains
    if chains < 2:
        problems.append("one chain: R-hat cannot be assessed (sample at least 2 chains)")
    bad = sorted((v, k) for k, v in diag["rhat"].items() if np.isfinite(v) and v > RHAT_MAX)
    if bad:
        problems.append(f"R-hat above {RHAT_MAX} for {len(bad)} quantit{'y' if len(bad) == 1 else 'ies'} "
                        f"(worst {bad[-1][1]} = {bad[-1][0]:.3f})")
    for kind in ("bulk", "tail"):
        low = sorted((v, k) for k, v in diag[f"ess_{kind}"].items() if np.isfinite(v) and v < ess_min)
        if low:
            problems.append(f"ESS {kind} below {ess_min} ({ESS_PER_CHAIN_MIN} per chain) for {len(low)} "
                            f"quantit{'y' if len(low) == 1 else 'ies'} (lowest {low[0][1]} = {low[0][0]:.0f})")
    if diag["divergence_fraction"] > DIVERGENCE_FRACTION_MAX:
        problems.append(f"{diag['divergences']} divergent transitions ({diag['divergence_fraction']:.2%} of the "
                        f"draws, limit {DIVERGENCE_FRACTION_MAX:.1%}): the sampler could not explore the posterior")
    elif diag["divergences"]:
        warnings_.append(f"{diag['divergences']} divergent transitions ({diag['divergence_fraction']:.2%})")
    depth = diag.get("tree_depth") or {}
    if depth.get("max", 0) >= 10:
        warnings_.append(f"trees reached depth {depth['max']} (the sampler's limit): check the mass matrix")
    return not problems, problems, warnings_


def sample(campaign, out_dir: str | Path | None = None, *, draws: int = 1000, tune: int = 1000, chains: int = 2,
           seed: int = 0, sampler: str = "nutpie", init: str | Path | Mapping[str, Any] | None = None,
           cores: int | None = None, progressbar: bool = False, prior_draws: int = 500,
           chain_processes: bool | None = None, chain_dir: str | Path | None = None, predictive: int = 0,
           provenance: Mapping[str, Any] | None = None, adaptation: str = "diag", target_accept: float | None = None,
           **model_kwargs: Any) -> xr.DataTree:
    """Sample the posterior of a campaign.

    Parameters
    ----------
    campaign : Campaign
    out_dir : path, optional
        Folder for ``posterior.nc``, ``estimates.json``, ``diagnostics.json`` and
        ``posterior_identifiability.json``.
    draws, tune, chains : int
        NUTS draws and tuning steps per chain.
    seed : int
        Chain k is seeded ``seed + 7919 * k``; the same seed gives the same draws.
    sampler : {"nutpie", "pymc"}
    init : path or dict, optional
        Least-squares ``estimates.json``: start point and scale (see :func:`build_model`).
    cores : int, optional
        Chains run at the same time (default ``min(chains, cpu_count)``).
    chain_processes : bool, optional
        One forked process per chain (default: with several chains and cores, see
        :func:`_sample_chains`).
    chain_dir : path, optional
        Checkpoints of finished chains (default ``out_dir/chains`` when ``out_dir`` is
        given): reused by a re-run with the same settings.
    predictive : int
        Number of posterior predictive draws (0: none), group ``posterior_predictive``
        and the check in ``diagnostics.json`` (:mod:`.predictive`).
    provenance : mapping, optional
        Recorded in every file (command, versions, seed).
    adaptation : {"diag", "low_rank"}
        nutpie's mass-matrix adaptation: diagonal, or diagonal plus a low-rank part learned
        from the draws' gradients (for correlations the whitening leaves).
    target_accept : float, optional
        NUTS target acceptance (default the sampler's, 0.8); higher means smaller steps
        and fewer divergences.
    **model_kwargs
        Passed to :func:`build_model` (``free``, ``fixed``, ``likelihood``, ``hierarchical`` ...).

    Returns
    -------
    xarray.DataTree
    """
    if sampler not in ("nutpie", "pymc"):
        raise ValueError(f"sampler must be 'nutpie' or 'pymc', got {sampler!r}")
    model = build_model(campaign, init=init, **model_kwargs)
    info = model_info(model)
    n_cores = cores or min(chains, os.cpu_count() or 1)
    if chain_processes is None:
        chain_processes = chains > 1 and n_cores > 1
    if chain_dir is None and out_dir is not None:
        chain_dir = Path(out_dir) / "chains"
    if adaptation not in ("diag", "low_rank"):
        raise ValueError(f"adaptation must be 'diag' or 'low_rank', got {adaptation!r}")
    tags = {"draws": draws, "tune": tune, "seed": seed, "sampler": sampler, "adaptation": adaptation,
            "target_accept": target_accept,
            "fingerprint": fingerprint(campaign, info, model_kwargs)}
    t_start = time.perf_counter()
    kwargs = dict(draws=draws, tune=tune, nuts_sampler=sampler, progressbar=progressbar,
                  compute_convergence_checks=False)
    nuts = ({"adaptation": adaptation} if sampler == "nutpie" and adaptation != "diag" else {}) | (
        {"target_accept": float(target_accept)} if target_accept is not None else {})
    if nuts:
        kwargs["nuts"] = nuts
    tree, resumed = _sample_chains(model, kwargs, chains, seed, n_cores, processes=chain_processes,
                                   chain_dir=None if chain_dir is None else Path(chain_dir), tags=tags)
    wall = time.perf_counter() - t_start
    groups = {name: tree[name].to_dataset() for name in tree.children}
    post = groups["posterior"] = with_pooling_scales(model, groups["posterior"], seed)
    groups["log_likelihood"] = xr.Dataset({"loglik": pointwise_loglik(model, post)})
    groups["observed_data"] = _observed(model)
    groups["prior"] = _prior_group(model, prior_draws, seed)
    groups["log_prior"] = log_prior_terms(model, post)
    groups["constant_data"] = xr.Dataset({
        "center_aero": (("free_parameter",), info.center_aero), "scale_aero": (("free_parameter",), info.scale_aero),
        "center_x0": (("trial", "state"), info.center_x0), "scale_x0": (("trial", "state"), info.scale_x0),
        "step_s": (("trial",), np.array([t.step_s for t in info.trials])),
    }, coords={"free_parameter": list(info.free), "trial": list(info.trial_ids), "state": list(INITIAL_STATE_NAMES)})
    check = None
    if predictive:
        from .predictive import posterior_predictive, predictive_check

        groups["posterior_predictive"] = posterior_predictive(model, post, campaign.vehicle.aero, draws=predictive,
                                                              seed=seed)
        check = predictive_check(groups["posterior_predictive"], groups["observed_data"])
    tree = xr.DataTree.from_dict(groups)
    prov = dict(provenance or {})
    tree.attrs.update(campaign=str(campaign.name), sampler=sampler, start=info.start_source, likelihood=info.likelihood,
                      wall_time_s=wall, seed=seed, provenance=json.dumps(prov, default=str))
    hier_vars = tuple(f"{k}_{n}" for n in info.hierarchy for k in ("tau", "dev"))
    diag = diagnostics(tree, wall, list(info.free), var_names=("aero", "x0", "sigma_radar", "sigma_magnetometer")
                       + hier_vars)
    diag["envelope_pressure"] = envelope_pressures(model, post)
    diag["converged"], diag["problems"], diag["warnings"] = convergence(diag, chains)
    diag["resumed_chains"] = resumed
    diag["settings"] = {k: (v if k != "fingerprint" else str(v)) for k, v in tags.items()} | {"chains": chains}
    if check is not None:
        diag["predictive_coverage_90"] = check["coverage"]
    diag["provenance"] = prov
    est = estimates(model, tree, diagnostics=diag, aero=campaign.vehicle.aero)
    est["provenance"] = prov
    from .posterior import identifiability

    ident = identifiability(tree, list(info.free))
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_datatree(out / "posterior.nc", tree)
        write_estimates(out / ESTIMATES_FILE, est)
        write_json(out / "diagnostics.json", diag)
        write_json(out / "posterior_identifiability.json", ident | {"provenance": prov})
    tree.attrs["_estimates"] = json.dumps(est, default=float)
    return tree


def fingerprint(campaign, info, model_kwargs: Mapping[str, Any]) -> str:
    """Short hash of what a chain depends on besides the sampler settings (data and model).

    The data, the start and whitening, and the model's content: the priors as built (so
    an edited prior file does not reuse chains of the old one), the hierarchy, the
    envelopes, the noise, and :data:`.model.MODEL_REVISION` for changes of the formulas.
    """
    import hashlib

    from .model import MODEL_REVISION

    h = hashlib.sha256()
    h.update(repr((MODEL_REVISION, campaign.name, info.parameter_names, info.free, info.trial_ids, info.likelihood,
                   info.fixed, sorted(info.tau_scale.items()), sorted((k, repr(v)) for k, v in model_kwargs.items()))
                  ).encode())
    arrays = [info.center_aero, info.center_x0, info.scale_aero, info.scale_x0, info.aero_prior.mean,
              info.aero_prior.cov, info.nominal_sigma if info.nominal_sigma is not None else np.zeros(0)]
    arrays += [a for p in info.x0_priors for a in (p.mean, p.sd)]
    arrays += list(info.hierarchy_basis.values())
    arrays += [a for e in info.envelopes for a in (e.design, e.lower, e.upper)]
    for td in info.trials:
        arrays += [td.radar, td.magnetometer]
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:16]
