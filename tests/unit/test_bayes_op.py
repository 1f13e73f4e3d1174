"""The campaign log-likelihood Op: gradient vs finite differences, numba compilation
without object mode, rejection outside the model's domain."""

import dataclasses
import warnings

import numpy as np
import pytensor
import pytensor.tensor as pt
import pytest

from bayesaero.bayes import build_model
from bayesaero.bayes.op import CampaignLogLik
from bayesaero.problem import TrialData
from bayesaero.engine import RK4, loglik
from bayesaero.simulate import builtin_plan_path, load_plan, simulate


@pytest.fixture(scope="module")
def campaign():
    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = tuple(dataclasses.replace(tp, duration_s=0.05, magnetometer_rate_hz=1000.0) for tp in plan.trials[:2])
    return simulate(dataclasses.replace(plan, trials=trials), seed=1)


@pytest.fixture(scope="module")
def op_inputs(campaign):
    aero = campaign.truth
    tds = [TrialData.of_trial(t, campaign.vehicle, sigma_radar=t.noise.radar_m_s, sigma_magnetometer=t.noise.magnetometer,
                              x0=t.truth_x0).with_calibrated_step(aero, t.truth_x0, aero.vector)
           for t in campaign.trials.values()]
    V = np.tile(aero.vector, (len(tds), 1))
    X = np.array([t.truth_x0 for t in campaign.trials.values()])
    S = np.array([[t.noise.radar_m_s] + [t.noise.magnetometer] * 3 for t in campaign.trials.values()])
    return CampaignLogLik(tds, aero), tds, V, X, S


def test_kernel_matches_engine_loglik(campaign, op_inputs):
    op, tds, V, X, S = op_inputs
    ll, gv, gx, gs = op.kernel(V, X, S)
    for i, td in enumerate(tds):
        ref, g, ds = loglik(td.case, campaign.truth, V[i], X[i], td.radar, td.magnetometer, S[i, 0], S[i, 1:],
                            solver=RK4(step_s=td.step_s))
        assert ll[i] == pytest.approx(ref, rel=1e-10)
        # Same kernel, but compiled into another function: FMA contraction may differ slightly.
        np.testing.assert_allclose(np.r_[gx[i], gv[i]], g, rtol=1e-7, atol=1e-9 * np.abs(g).max())
        np.testing.assert_allclose(gs[i], ds, rtol=1e-7)


def test_value_only_loglik_equals_the_kernels(op_inputs):
    """op.loglik integrates without sensitivities; the states' arithmetic is the same."""
    op, _, V, X, S = op_inputs
    ll = op.kernel(V, X, S)[0]
    # Same kernel with the sensitivity branches off: equal up to FMA contraction.
    np.testing.assert_allclose(op.loglik(V, X, S), ll, rtol=1e-12)
    X = X.copy()
    X[0, 1] = np.radians(89.0)
    out = op.loglik(V, X, S)
    assert out[0] == -np.inf and out[1] == pytest.approx(ll[1], rel=1e-12)


def test_gradient_matches_finite_differences_through_pytensor(op_inputs):
    op, _, V, X, S = op_inputs
    v, x, s = pt.dmatrix("v"), pt.dmatrix("x"), pt.dmatrix("s")
    total = op(v, x, s)[0].sum()
    f = pytensor.function([v, x, s], total)
    g = pytensor.function([v, x, s], pt.grad(total, [v, x, s]))
    gv, gx, gs = g(V, X, S)
    rng = np.random.default_rng(0)
    for arr, grad, which in ((V, gv, 0), (X, gx, 1), (S, gs, 2)):
        for _ in range(6):
            i, j = rng.integers(arr.shape[0]), rng.integers(arr.shape[1])
            h = 1e-6 * max(abs(arr[i, j]), {0: 1.0, 1: 1e-3, 2: 0.0}[which])
            args_p = [V.copy(), X.copy(), S.copy()]
            args_m = [V.copy(), X.copy(), S.copy()]
            args_p[which][i, j] += h
            args_m[which][i, j] -= h
            fp = f(*args_p)
            fd = (fp - f(*args_m)) / (2 * h)
            # Round-off of the central difference: ~ eps |f| / h.
            assert grad[i, j] == pytest.approx(fd, rel=2e-4, abs=100 * np.finfo(float).eps * abs(fp) / h), (which, i, j)


def test_outside_domain_gives_minus_inf_and_zero_gradient(op_inputs):
    op, _, V, X, S = op_inputs
    X = X.copy()
    X[0, 1] = np.radians(89.0)  # alpha0 beyond the tumbling limit
    ll, gv, gx, gs = op.kernel(V, X, S)
    assert ll[0] == -np.inf and not gv[0].any() and not gx[0].any()
    assert np.isfinite(ll[1])


def test_model_compiles_in_numba_mode_without_object_mode_warning(campaign):
    pymc_model = build_model(campaign, free=["CD0", "Cma0", "Cmq0"], hierarchical=True).pymc_model
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        logp = pymc_model.compile_logp(mode="NUMBA")
        dlogp = pymc_model.compile_dlogp(mode="NUMBA")
        ip = pymc_model.initial_point()
        assert np.isfinite(logp(ip))
        assert np.all(np.isfinite(dlogp(ip)))
    assert {"trial", "parameter", "state", "channel"} <= set(pymc_model.coords)


def test_laplace_value_only_density_equals_the_models_logp(campaign):
    """The importance check's density (bayes.laplace._value_logp: the Op's value-only kernel
    in place of its output) is the model's log density, at the initial point and at points
    moved in every unconstrained direction (same steps and arithmetic: 1e-9 relative)."""
    from bayesaero.bayes.laplace import _ravel, _value_logp

    pymc_model = build_model(campaign, free=["CD0", "Cma0", "Cmq0"], hierarchical=True).pymc_model
    log_p = _value_logp(pymc_model, {"mode": "FAST_COMPILE"})
    full = pymc_model.compile_logp(mode="FAST_COMPILE")
    point, ravel, unravel = _ravel(pymc_model)
    rng = np.random.default_rng(0)
    for scale in (0.0, 0.01, 0.1):
        p = unravel(ravel(point) + scale * rng.standard_normal(ravel(point).size))
        want = full(p)
        assert np.isfinite(want) and log_p(p) == pytest.approx(want, rel=1e-9)


def test_by_default_every_weight_is_sampled_and_a_list_holds_the_others(campaign):
    """Issue 12, item 2: the sampler carries every term of the vehicle's tables by default."""
    names = campaign.vehicle.aero.parameter_names
    for free in (None, "all"):
        cm = build_model(campaign, free=free, hierarchical=False)
        assert cm.free == names and not cm.fixed
    mach_terms = [n for n in names if n[-1] in "012"]
    cm = build_model(campaign, free=mach_terms, hierarchical=False)
    assert list(cm.free) == mach_terms
    assert set(cm.fixed) == set(names) - set(mach_terms)


def test_the_fits_sds_scale_the_chains_only_when_it_estimated_every_sampled_weight(campaign):
    """Where the sampler frees a weight the start fit held, the fit's sds of the others are
    conditional on the held value: mixed with the Laplace correlations of the larger set
    they are no covariance, and NUTS ran at tree depth 10 (issue 12). The whitening is
    then the Laplace covariance alone."""
    tiny = {"parameters": {"CD0": {"estimate": 1.3, "sd": 1e-9}}}
    without_sd = {"parameters": {"CD0": {"estimate": 1.3}}}
    kw = dict(hierarchical=False, free=["CD0", "Cma0"])
    np.testing.assert_allclose(build_model(campaign, init=tiny, **kw).scale_aero,
                               build_model(campaign, init=without_sd, **kw).scale_aero)
    assert build_model(campaign, init=tiny, hierarchical=False, free=["CD0"]).scale_aero[0] == pytest.approx(1e-9)


def test_every_held_weight_says_where_its_value_comes_from(campaign):
    """Issue 12, item 1: a weight the sampler does not sample is listed with its source."""
    vehicle = campaign.vehicle
    init = {"parameters": {"CD0": {"estimate": 1.31, "sd": 0.01}},
            "held": {"CD1": {"value": -0.4, "source": "nominal value, the vehicle file"}}}
    cm = build_model(campaign, hierarchical=False, free=["CD0", "Cma0"], fixed={"CD2": 0.05}, init=init)
    src = cm.held_sources
    assert set(src) == set(vehicle.aero.parameter_names) - {"CD0", "Cma0"}
    assert src["CD2"] == "given (fixed)"
    assert src["CD1"] == "held by the start fit: nominal value, the vehicle file"
    assert src["Cmq0"] == f"nominal value, {vehicle.path or vehicle.name}"


@pytest.mark.parametrize("noise", ["auto", "estimate"])
def test_whitening_at_the_mode_keeps_the_density_and_makes_z_unit_normal_there(campaign, noise):
    """``map_whitening`` (the chains' default start, bayes.sample.start_model) moves the
    centre of ``z`` to the posterior mode and whitens it by the mode's curvature: the
    re-built model with the first build's steps is the same density (1e-9 relative, the
    same arithmetic up to the affine map), its mode is z = 0 and the marginal covariance
    of z there is the identity (0.05: the central differences of the Hessian)."""
    from bayesaero.bayes.laplace import map_whitening, posterior_mode

    kw = dict(free=["CD0", "Cma0", "Cmq0"], hierarchical=True, noise=noise)
    first = build_model(campaign, **kw)
    whitening, found = map_whitening(first)
    again = build_model(campaign, whitening=whitening, step_s={td.case.id: td.step_s for td in first.trials}, **kw)
    assert again.whitening is not None and again.start_source.startswith("posterior mode")
    logp0 = first.pymc_model.compile_logp(mode="FAST_COMPILE")
    logp1 = again.pymc_model.compile_logp(mode="FAST_COMPILE")
    sz = found.slices["z"]
    R = np.linalg.solve(first.whitening.L, whitening.L)  # z_first = z_mode + R z_again
    rng = np.random.default_rng(2)
    for scale in (0.0, 0.3):
        z1 = scale * rng.standard_normal(sz.stop - sz.start)
        p0 = {"z": found.x[sz] + R @ z1}
        p1 = {"z": z1}
        for name, s in found.slices.items():
            if name != "z":
                p0[name] = p1[name] = found.x[s]
        assert logp1(p1) == pytest.approx(logp0(p0), rel=1e-9)
    mode = posterior_mode(again.pymc_model, mode="FAST_COMPILE")
    assert np.max(np.abs(mode.x[sz])) < 1e-3
    cov = (mode.axes / mode.curvatures) @ mode.axes.T
    np.testing.assert_allclose(cov[sz, sz], np.eye(sz.stop - sz.start), atol=0.05)
