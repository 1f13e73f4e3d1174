"""Posterior figures (report/posterior.py) and the hierarchy's parameterization (bayes/model.py)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from bayesaero.bayes.model import hierarchy_basis
from bayesaero.bayes.priors import EnvelopeGrid, coefficient_design
from bayesaero.bayes.summary import coefficient_bands
from bayesaero.report.posterior import (plot_cmq_bands, plot_contraction, plot_posterior_correlation,
                                        write_posterior_figures)
from bayesaero.vehicle import load_vehicle


@pytest.fixture(scope="module")
def probe():
    return load_vehicle("space_probe")


def _tree(aero, rng, n=200, sd_post=0.05, sd_prior=1.0):
    names = list(aero.parameter_names)
    v = aero.vector
    post = v + sd_post * np.abs(v + 1.0) * rng.standard_normal((2, n, len(v)))
    prior = v + sd_prior * np.abs(v + 1.0) * rng.standard_normal((1, n, len(v)))
    return xr.DataTree.from_dict({
        "posterior": xr.Dataset({"aero": (("chain", "draw", "parameter"), post)}, coords={"parameter": names}),
        "prior": xr.Dataset({"aero": (("chain", "draw", "parameter"), prior)}, coords={"parameter": names}),
    })


def test_correlation_heat_map_draws_the_matrix():
    C = np.array([[1.0, 0.9, -0.2], [0.9, 1.0, 0.1], [-0.2, 0.1, 1.0]])
    fig = plot_posterior_correlation(C, ["CD0", "CD2", "Cma0"])
    assert isinstance(fig, Figure)
    im = fig.axes[0].findobj(lambda a: a.get_gid() == "correlation")[0]
    np.testing.assert_allclose(im.get_array(), C)
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["CD0", "CD2", "Cma0"]
    with pytest.raises(ValueError):
        plot_posterior_correlation(C, ["a", "b"])


def test_contraction_bars_mark_prior_dominated():
    fig = plot_contraction({"CD0": 0.99, "CD4": 0.02, "Cmq0": 0.8}, threshold=0.1)
    bars = fig.axes[0].findobj(lambda a: a.get_gid() == "contraction-bars")
    heights = [p.get_height() for p in bars]
    np.testing.assert_allclose(heights, [0.99, 0.02, 0.8])
    colors = [p.get_facecolor() for p in bars]
    assert colors[1] != colors[0] and colors[0] == colors[2]
    assert fig.axes[0].findobj(lambda a: a.get_gid() == "contraction-threshold")


def test_cmq_bands_follow_the_draws_and_show_the_envelope(probe, tmp_path):
    aero = probe.aero
    tree = _tree(aero, np.random.default_rng(0))
    m = np.linspace(0.8, 3.0, 5)
    a = np.zeros_like(m)
    env = EnvelopeGrid("Cmq", m, a, coefficient_design(aero, "Cmq", m, a), np.full(5, -2.0), np.full(5, 2.0))
    data = coefficient_bands(tree, aero, envelope=env, truth=aero)
    G = coefficient_design(aero, "Cmq", data["mach"], 0.0)
    draws = tree["posterior"]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter").values @ G.T
    np.testing.assert_allclose(data["q50"], np.median(draws, axis=0))
    assert np.all(data["q05"] <= data["q25"]) and np.all(data["q75"] <= data["q95"])
    assert np.all(data["prior_q95"] - data["prior_q05"] > data["q95"] - data["q05"])
    np.testing.assert_allclose(data["truth"], G @ aero.vector)
    fig = plot_cmq_bands(data)
    gids = {a.get_gid() for a in fig.axes[0].get_children()}
    assert {"band-90", "band-50", "median", "prior-90", "truth", "envelope-lower", "envelope-upper"} <= gids
    lower = fig.axes[0].findobj(lambda x: x.get_gid() == "envelope-lower")[0]
    np.testing.assert_allclose(lower.get_ydata(), -2.0)
    from bayesaero.bayes.posterior import identifiability

    var = tree["posterior"]["aero"].var(("chain", "draw")).values
    names = [str(n) for n, v in zip(tree["posterior"]["parameter"].values, var) if v > 0]
    paths = write_posterior_figures(identifiability(tree, names), tmp_path, cmq_bands=data)
    assert {p.name for p in paths} == {"posterior_correlation.png", "posterior_contraction.png", "cmq_posterior.png"}
    assert all(p.stat().st_size > 1000 for p in paths) and not list(tmp_path.glob(".*tmp*"))


def _models(*xcg):
    return [SimpleNamespace(xcg_from_nose_m=x, diameter_m=0.028) for x in xcg]


def test_hierarchy_basis_zero_sum_and_orthogonal_to_cg():
    veh = load_vehicle("basic_finner")  # reference c.g. 0.16915 m
    models = _models(0.1827, 0.16818, 0.1827)  # B2, C2, D2 of the Basic Finner campaign
    B = hierarchy_basis(models, "Cmq0", veh)
    assert B.shape == (3, 2)
    np.testing.assert_allclose(B.T @ B, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(B.sum(axis=0), 0.0, atol=1e-12)
    # Cma0: the c.g. direction belongs to CNa, only the B2-D2 contrast remains.
    B = hierarchy_basis(models, "Cma0", veh)
    assert B.shape == (3, 1)
    np.testing.assert_allclose(np.abs(B[:, 0]), [math.sqrt(0.5), 0.0, math.sqrt(0.5)], atol=1e-12)
    # Two models at two c.g. positions: no Cma0 deviation, one Cmq0 contrast.
    assert hierarchy_basis(_models(0.16818, 0.1827), "Cma0", veh).shape == (2, 0)
    assert hierarchy_basis(_models(0.16818, 0.1827), "Cmq0", veh).shape == (2, 1)
    # Models flown at different Mach numbers: deviations that follow the models' mean Mach
    # are the Mach slope's (B2 at 2.6, C2 at 2.6, 2.6, 1.8, D2 at 1.8).
    mach = np.array([[2.6], [(2.6 + 2.6 + 1.8) / 3.0], [1.8]])
    B = hierarchy_basis(models, "Cmq0", veh, mach)
    assert B.shape == (3, 1)
    np.testing.assert_allclose(B[:, 0] @ mach[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(B.sum(axis=0), 0.0, atol=1e-12)
    assert hierarchy_basis(models, "Cma0", veh, mach).shape == (3, 0)


def test_cmq_band_truth_may_list_fewer_terms_than_the_vehicle(probe):
    """A campaign's truth.toml may give fewer terms than the vehicle (DATA_FORMAT.md: a term left
    out is zero); the truth curve is its own table evaluated, never a vector laid over the vehicle's."""
    from dataclasses import replace

    from bayesaero.aero import AeroDescription

    aero = probe.aero
    cmq = aero.tables["Cmq"]
    short = dict(list(cmq.weights.items())[:2])  # e.g. only Cmq0, Cmq1
    truth = AeroDescription({"Cmq": replace(cmq, weights=short)})
    assert len(truth.parameter_names) < len(aero.parameter_names)
    m = np.linspace(0.8, 3.0, 7)
    data = coefficient_bands(_tree(aero, np.random.default_rng(1)), aero, mach=m, truth=truth)
    np.testing.assert_allclose(data["truth"], truth.evaluate("Cmq", m, np.zeros_like(m)))
    with pytest.raises(ValueError, match="pass the truth as an AeroDescription"):
        coefficient_bands(_tree(aero, np.random.default_rng(1)), aero, mach=m, truth=truth.vector)


def test_a_figure_that_fails_is_reported_and_the_others_are_written(tmp_path):
    ident = {"correlation": np.eye(2).tolist(), "names": ["CD0", "Cma0"], "contraction": {"CD0": 0.9, "Cma0": 0.5}}
    bad_bands = {"mach": np.linspace(1, 2, 3)}  # no quantiles: plot_cmq_bands cannot draw it
    failed = []
    paths = write_posterior_figures(ident, tmp_path, cmq_bands=bad_bands, on_error=lambda n, e: failed.append(n))
    assert [p.name for p in paths] == ["posterior_correlation.png", "posterior_contraction.png"]
    assert failed == ["cmq_posterior.png"] and not (tmp_path / "cmq_posterior.png").exists()
    with pytest.raises(KeyError):
        write_posterior_figures(ident, tmp_path, cmq_bands=bad_bands)
