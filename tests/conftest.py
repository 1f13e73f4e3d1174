"""Shared fixtures: built-in plans, their seed-0 campaigns and the space probe's multiple fit,
each built once per session (campaign arrays are read-only, so sharing them is safe), and
engine cases. Compiled kernels are cached on disk (``BAYESAERO_CACHE``).

Under pytest-xdist (``make test`` runs two workers): the engine's numba cache is built by
the controller before the workers start (two processes writing the same cache entries can
crash, as with Dask workers: :func:`bayesaero.parallel.warm_engine_cache`), and every test
module is one scheduling group, so a module-scoped fixture (a posterior, a fit) is computed
once; the modules that read the demo's output share one group with the demo.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesaero.simulate import builtin_plan_path, load_plan, simulate


@pytest.fixture(scope="session")
def basic_finner_plan():
    return load_plan(builtin_plan_path("basic-finner"))


@pytest.fixture(scope="session")
def space_probe_plan():
    return load_plan(builtin_plan_path("space-probe"))


@pytest.fixture(scope="session")
def basic_finner_campaign(basic_finner_plan):
    """``simulate(load_plan(builtin_plan_path("basic-finner")), seed=0)``, simulated once."""
    return simulate(basic_finner_plan, seed=0)


@pytest.fixture(scope="session")
def space_probe_campaign(space_probe_plan):
    """``simulate(load_plan(builtin_plan_path("space-probe")), seed=0)``, simulated once."""
    return simulate(space_probe_plan, seed=0)


@pytest.fixture(scope="session")
def space_probe_fit(space_probe_campaign, tmp_path_factory):
    """The ``estimates.json`` document of the space probe's default multiple fit (run once:
    the posterior tests of the space probe all start from it)."""
    from bayesaero.fit import fit_campaign

    _, doc, _ = fit_campaign(space_probe_campaign, "multiple", tmp_path_factory.mktemp("space_probe_fit"), None)
    return doc


#: Modules that read the ``demo_run`` fixture (tests/end_to_end/conftest.py): one xdist group.
DEMO_READERS = {"test_demo.py", "test_report_sources.py", "test_report_browser.py"}


def pytest_configure(config):
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        from bayesaero.parallel import warm_engine_cache

        warm_engine_cache()


#: Modules with the longest set-up, started first so that no worker is left with one at the end.
FIRST = ("demo", "test_bayes_sample.py", "test_bayes_progress.py", "test_fit_campaign.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("demo" if name in DEMO_READERS else str(item.path)))

    def rank(item):
        name = "demo" if item.path.name in DEMO_READERS else item.path.name
        return FIRST.index(name) if name in FIRST else len(FIRST)

    items.sort(key=rank)  # stable: the order inside a module is kept


def plan_case(plan, trial, duration_s=None, radar_hz=None, mag_hz=None):
    """Engine case of a planned trial on a (possibly shorter or coarser) time grid."""
    t0 = trial.launch.free_flight_from_s
    dur = trial.duration_s if duration_s is None else duration_s
    rt = t0 + np.arange(int(dur * (radar_hz or trial.radar_rate_hz)) + 1) / (radar_hz or trial.radar_rate_hz)
    mt = t0 + np.arange(int(dur * (mag_hz or trial.magnetometer_rate_hz)) + 1) / (mag_hz or trial.magnetometer_rate_hz)
    return plan.flight_case(trial, rt, mt)


@pytest.fixture(scope="module")
def short_finner_campaign(basic_finner_plan):
    """Basic Finner trials case1 and case5 cut to 0.08 s with a 2 kHz magnetometer and a
    2 ms telemetry dropout, simulated with the plan's noise (seed 1): fast, with gaps."""
    import dataclasses

    from bayesaero.simulate import simulate

    trials = tuple(dataclasses.replace(t, duration_s=0.08, magnetometer_rate_hz=2000.0, magnetometer_dropouts_s=((0.05, 0.052),))
                   for t in basic_finner_plan.trials if t.id in ("case1", "case5"))
    return simulate(dataclasses.replace(basic_finner_plan, trials=trials), seed=1)
