"""Hand-written campaign folders for the campaign tests.

The files are written as text, not with :mod:`bayesaero.campaign.writer`, so that reader
tests do not depend on the writer. The data are physically consistent (the magnetometer
sees the Earth field rotated by a spinning, slightly pitched body; the radar speed starts
near ``mach0 * a``) so that the reader's plausibility checks pass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bayesaero.dynamics import magnetometer_body

EARTH_FIELD = (2.10e-5, 0.05e-5, 4.30e-5)
SPEED_OF_SOUND = 340.3
MACH0 = 1.8

CAMPAIGN_TOML = """\
name = "test-campaign"
vehicle = "{vehicle}"
[atmosphere]
density_kg_m3 = 1.225
speed_of_sound_m_s = {a}
[earth_field]
north = {n!r}
east = {e!r}
down = {d!r}
"""

TRIAL_TOML = """\
id = "{id}"
model = "{model}"
[launch]
mach0 = {mach0}
alpha0_deg = 4.0
cant_deg = 2.0
elevation_deg = 0.0
azimuth_deg = 0.0
free_flight_from_s = {t0}
[magnetometer]
frame = "body"
gain = [1.0, 1.0, 1.0]
misalignment = [[1,0,0],[0,1,0],[0,0,1]]
offset = [0.0, 0.0, 0.0]
[noise]
radar_m_s = 0.3
magnetometer = 1.0e-7
"""


def radar_rows(n: int = 50, dt: float = 0.002) -> list[tuple[float, float]]:
    """``(time_s, velocity_m_s)`` of a decelerating flight starting near ``mach0 * a``."""
    t = np.arange(n) * dt
    v = MACH0 * SPEED_OF_SOUND / (1.0 + 0.2 * t)
    return list(zip(t.tolist(), v.tolist()))


def magnetometer_rows(n: int = 200, dt: float = 0.0005, spin_hz: float = 20.0) -> list[tuple[float, float, float, float]]:
    """``(time_s, hx, hy, hz)`` of a body spinning at ``spin_hz`` with 3 deg pitch."""
    t = np.arange(n) * dt
    h = magnetometer_body(2 * np.pi * spin_hz * t, np.radians(3.0) + 0 * t, 0 * t, EARTH_FIELD)
    return list(zip(t.tolist(), *(np.asarray(c).tolist() for c in h)))


def csv_text(header: str, rows: list[tuple[float, ...]], newline: str = "\n", fmt=lambda v: f"{v:.10g}") -> str:
    """CSV text of ``rows`` under ``header``; ``fmt`` formats one cell."""
    lines = [header] + [",".join(fmt(v) for v in row) for row in rows]
    return newline.join(lines) + newline


def write_minimal_campaign(
    root: Path,
    *,
    trials: tuple[str, ...] = ("case1", "case2"),
    vehicle: str = "basic_finner",
    model: str = "C2",
    n_radar: int = 50,
    n_magnetometer: int = 200,
    free_flight_from_s: float = 0.01,
) -> Path:
    """Write a valid campaign folder under ``root`` and return it.

    Files: ``campaign.toml``, ``trials/<id>/{trial.toml, radar.csv, magnetometer.csv}``.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    n, e, d = EARTH_FIELD
    (root / "campaign.toml").write_text(CAMPAIGN_TOML.format(vehicle=vehicle, a=SPEED_OF_SOUND, n=n, e=e, d=d))
    for tid in trials:
        folder = root / "trials" / tid
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "trial.toml").write_text(TRIAL_TOML.format(id=tid, model=model, mach0=MACH0, t0=free_flight_from_s))
        (folder / "radar.csv").write_text(csv_text("time_s,velocity_m_s", radar_rows(n_radar)))
        (folder / "magnetometer.csv").write_text(csv_text("time_s,hx,hy,hz", magnetometer_rows(n_magnetometer)))
    return root


def replace_in(path: Path, old: str, new: str, count: int = 1) -> None:
    """Replace text in a file, failing when ``old`` is not there (a test must change something)."""
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, count))


def set_line(path: Path, line: int, text: str) -> None:
    """Replace 1-based line ``line`` of a file."""
    lines = path.read_text().split("\n")
    lines[line - 1] = text
    path.write_text("\n".join(lines))


def with_mag(trial, t=None, values=None):
    """The trial with its magnetometer time stamps and/or values replaced."""
    import dataclasses

    from bayesaero.campaign import MagnetometerSeries

    m = trial.magnetometer
    return dataclasses.replace(trial, magnetometer=MagnetometerSeries(m.time_s if t is None else t,
                                                                      m.values if values is None else values))


def with_radar(trial, t=None, v=None):
    """The trial with its radar time stamps and/or velocities replaced."""
    import dataclasses

    from bayesaero.campaign import RadarSeries

    r = trial.radar
    return dataclasses.replace(trial, radar=RadarSeries(r.time_s if t is None else t, r.velocity_m_s if v is None else v))


#: Header of a tiny simulation plan (ISL-like air, the thesis's Earth field); add trials with :func:`plan_trial`.
PLAN_HEADER = """\
name = "tiny"
vehicle = "basic_finner"
[atmosphere]
density_kg_m3 = 1.225
speed_of_sound_m_s = 340.3
[earth_field]
north = 2.1e-5
east = 0.5e-6
down = 4.3e-5
"""


def plan_trial(id: str, model: str, mach0: float, **keys) -> str:
    """A ``[[trials]]`` table of a plan: noise 0.3 m/s and 1e-7, plus ``keys`` in order."""
    keys = {"noise_radar_m_s": 0.3, "noise_magnetometer": 1.0e-7} | keys
    lines = ["[[trials]]", f'id = "{id}"', f'model = "{model}"', f"mach0 = {mach0}"]
    lines += [f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"' for k, v in keys.items()]
    return "\n".join(lines).replace("'", '"') + "\n"



def spiky_channel() -> tuple[np.ndarray, np.ndarray, list[int]]:
    """One magnetometer channel of 10 000 samples at 10 kHz (150 Hz spin, 1e-7 noise) with
    single-sample spikes next to both ends and in the middle, a huge two-sample spike and a
    nan run: ``(t, x, spike_indices)``. Shared by the spike test and the timing benchmark."""
    rng = np.random.default_rng(1)
    t = np.arange(10000) * 1e-4
    x = 3e-5 * np.sin(2 * np.pi * 150 * t) + 1e-7 * rng.normal(size=t.size)
    x[[1, 5000, 9998]] += 3e-6  # next to both ends and in the middle
    x[7000:7002] += 1e-3  # a huge two-sample spike: its neighbours are not flagged
    x[3000:3010] = np.nan
    return t, x, [1, 5000, 7000, 7001, 9998]


def sweep_text(draws: int, seed: int, *extra_variants: str) -> str:
    """A Laplace sweep over three weights (CD0, Cma0, Cmq0): the baseline, priors ten times
    wider, and ``extra_variants`` (TOML ``[[variant]]`` tables)."""
    head = f'method = "laplace"\ndraws = {draws}\nseed = {seed}\n'
    base = ('[[variant]]\nname = "baseline"\nparameters = ["CD0", "Cma0", "Cmq0"]\n'
            '[[variant]]\nname = "wide"\nparameters = ["CD0", "Cma0", "Cmq0"]\nprior_width_scale = 10.0\n')
    return head + base + "".join(v if v.endswith("\n") else v + "\n" for v in extra_variants)


def one_trial_sweep_folder(tmp_path_factory, name: str, files: dict[str, str]) -> Path:
    """A folder with ``campaign/`` (Basic Finner trial case1 cut to 0.08 s at 2 kHz, seed 0)
    and the given text files (the sweep and its prior files)."""
    import dataclasses

    from bayesaero.campaign import write_campaign
    from bayesaero.simulate import builtin_plan_path, load_plan, simulate

    plan = load_plan(builtin_plan_path("basic-finner"))
    trials = (dataclasses.replace(plan.trials[0], duration_s=0.08, magnetometer_rate_hz=2000.0),)
    root = tmp_path_factory.mktemp(name)
    write_campaign(simulate(dataclasses.replace(plan, trials=trials), seed=0), root / "campaign")
    for file, text in files.items():
        (root / file).write_text(text)
    return root
