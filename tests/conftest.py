"""Shared fixtures: built-in plans, their seed-0 campaigns and the space probe's multiple fit,
each built once per session (campaign arrays are read-only, so sharing them is safe), and
engine cases. Compiled kernels are cached on disk (``BAYESAERO_CACHE``).

Under pytest-xdist (``make test`` runs two workers): the engine's numba cache is built once,
by a process the controller starts, and the workers wait for it before their first test (two
processes writing the same cache entries can crash, as with Dask workers:
:func:`bayesaero.parallel.locked_warm_engine_cache`), and every test
module is one scheduling group, so a module-scoped fixture (a posterior, a fit) is computed
once; the modules that read the demo's output share one group with the demo.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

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


#: The controller's cache-building process.
WARMING = pytest.StashKey[subprocess.Popen]()

#: Modules that read the ``demo_run`` fixture (tests/end_to_end/conftest.py): one xdist group.
DEMO_READERS = {"test_demo.py", "test_report_sources.py", "test_report_browser.py"}


def pytest_configure(config):
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        # The controller builds the engine's numba cache in a process of its own while the
        # workers start and collect (about 15 s of the 30 s compile overlap); each worker
        # waits on the same lock before its first test (pytest_collection_finish).
        config.stash[WARMING] = subprocess.Popen(
            [sys.executable, "-c", "from bayesaero.parallel import locked_warm_engine_cache as w; w()"])


def pytest_collection_finish(session):
    if hasattr(session.config, "workerinput"):
        from bayesaero.parallel import locked_warm_engine_cache

        locked_warm_engine_cache()


def pytest_unconfigure(config):
    warming = config.stash.get(WARMING, None)
    if warming is not None and warming.wait() != 0:
        raise RuntimeError(f"building the engine's numba cache failed (exit {warming.returncode})")


#: The order the groups are handed out in (``make test`` passes ``--no-loadscope-reorder``:
#: xdist's default hands out the groups with the most tests first, which left the demo, a
#: group of few tests and the longest set-up, to the end). The first worker takes the demo
#: and its readers; the other takes the rest in this order: first least-squares and engine
#: work, while the demo's posterior fills PyTensor's numba cache (cold, about 90 s of
#: compiling), then the posteriors, which load what the demo compiled instead of compiling
#: it a second time at the same moment (measured: 133 s and 80 s for the two modules below
#: when they started with the demo).
FIRST = ("demo", "test_fit_campaign.py", "test_fit_messy_data.py", "test_engine_vs_dop853.py", "test_parallel.py",
         "test_bayes_sample.py", "test_bayes_progress.py", "test_bayes_op.py")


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


@pytest.fixture(scope="session")
def replicate_trial(basic_finner_plan):
    """``make(weights, trial_id, x0, seed=3, magnetometer_rate_hz=2000.0)``: one Basic Finner
    trial of the built-in plan (0.3 s) flown with a calibration replicate's truth."""
    def make(weights, tid, x0, seed=3, magnetometer_rate_hz=2000.0):
        plan = basic_finner_plan
        tp = next(t for t in plan.trials if t.id == tid)
        tp = dataclasses.replace(tp, x0=np.asarray(x0, float), duration_s=0.3, magnetometer_rate_hz=magnetometer_rate_hz)
        c = simulate(dataclasses.replace(plan, truth=plan.truth.with_values(weights), trials=(tp,)), seed=seed)
        return c, c.trials[tid]

    return make


@pytest.fixture(scope="session")
def replicate_15_case2(replicate_trial):
    """Calibration replicate 15 of the Basic Finner (``--prior-scale 0.4 --seed 0``), trial
    case2 at the plan's 10 kHz magnetometer: Clp = -29.2 + 11.8 M and Cld = 16.6 - 4.8 M
    (Mach slopes far from the vehicle's), q0 = -23.9 rad/s. Its first guess and single fit
    failed (p0 962 rad/s for 985; reduced chi-square 3.4e4)."""
    weights = {"CD0": 1.53, "CD1": -0.293, "CD2": 0.036, "CLa0": 19.798, "CLa1": -9.449, "Clp0": -29.24,
               "Clp1": 11.815, "Cld0": 16.6, "Cld1": -4.797, "Cma0": -92.577, "Cma1": 44.162, "Cma2": -7.16,
               "Cmq0": -492.206, "Cmq1": 63.036}
    x0 = [883.98, -0.0183, 0.0128, 985.17, -23.854, -0.5729, 0.0268, -0.0089, 0.2042]
    return replicate_trial(weights, "case2", x0, magnetometer_rate_hz=10000.0)
