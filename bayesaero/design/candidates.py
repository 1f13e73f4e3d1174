"""Candidate files: the launch conditions a range can produce, as single shots or grids.

A candidate file (TOML, a fixed vocabulary; never evaluated) lists shots with the keys of
a simulation plan's ``[[trials]]`` table (:mod:`bayesaero.simulate`: ``model``, ``mach0``,
``alpha0_deg``, ``beta0_deg``, ``sabot_alpha_deg``, ``spin_fraction`` or ``p0_rad_s``,
``duration_s``, ``radar_rate_hz``, ``noise_radar_m_s`` ...)::

    name = "basic-finner-next-shots"
    [defaults]                 # keys every candidate starts from
    model = "C2"
    alpha0_deg = 4.0
    duration_s = 0.3
    ...
    [[candidates]]
    id = "mach"                # a grid: one candidate per value, ids mach[mach0=1.3] ...
    mach0 = [1.3, 1.5, 2.2]
    [[candidates]]
    id = "sabot"
    combine = "zip"            # lists advance together (default "product": every combination)
    sabot_alpha_deg = [3.0, 6.0, 10.0]
    alpha0_deg = [2.5, 5.0, 8.0]
    beta0_deg = [2.0, 4.0, 6.5]
    [envelope]                 # optional: where the coefficient description is trusted
    mach_min = 1.1
    mach_max = 3.0
    alpha_t_max_deg = 20.0

A list-valued key is a grid axis, except the keys whose value is a list anyway
(``magnetometer_dropouts_s``, ``radar_dropouts_s``, ``gain``, ``offset``, ``misalignment``).
The range (air, Earth field) is the campaign's. The sabot angle acts on the flight through
the initial incidence at free flight (``alpha0_deg``, ``beta0_deg``); ``sabot_alpha_deg`` is
recorded as the launch's sabot angle, as in a plan. Every problem names the file, the line
and the key.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..aero import AeroDescription
from ..atmosphere import Atmosphere
from ..campaign import Campaign
from ..errors import ProblemCollector
from ..simulate import TRIAL_KEYS, TrialPlan, trial_plan
from ..stability import fin_cant_spin
from ..tomlfile import TomlDocument, get_number

_TOP_KEYS = ("name", "description", "defaults", "candidates", "envelope")
_LIST_VALUED = {"magnetometer_dropouts_s", "radar_dropouts_s", "gain", "offset", "misalignment"}
_COMBINE = ("product", "zip")
_ENVELOPE_KEYS = ("mach_min", "mach_max", "alpha_t_max_deg")


@dataclass(frozen=True)
class Candidate:
    """One shot that could be fired.

    Attributes
    ----------
    id : str
        Unique (``mach[mach0=1.3]`` for a grid point).
    plan : TrialPlan
        The planned trial at the nominal estimate (x0 in SI units, rad).
    settings : dict
        The keys of the shot (after defaults and grid expansion), as in the file.
    spin_fraction : float or None
        When the spin is a fraction of the fin-cant equilibrium spin: it depends on the
        estimate, so it is recomputed for every posterior draw.
    line : int or None
        Line of its ``[[candidates]]`` table.
    """

    id: str
    plan: TrialPlan
    settings: dict
    spin_fraction: float | None
    line: int | None

    def x0_for(self, aero: AeroDescription, model, speed_of_sound_m_s: float) -> np.ndarray:
        """Initial state at an estimate (the spin follows the fin-cant equilibrium)."""
        x0 = np.array(self.plan.x0, float)
        if self.spin_fraction is not None:
            x0[3] = self.spin_fraction * fin_cant_spin(aero, model, float(x0[0]), speed_of_sound_m_s)
        return x0


@dataclass(frozen=True)
class CandidateSet:
    """The candidates of one file and its flight envelope.

    Attributes
    ----------
    name : str
    candidates : tuple of Candidate
    envelope : dict
        ``mach_min``, ``mach_max``, ``alpha_t_max_deg`` given in the file (others absent).
    path : Path
    """

    name: str
    candidates: tuple[Candidate, ...]
    envelope: dict
    path: Path


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _expand(doc: TomlDocument, table: Mapping[str, Any], pre: str, problems: ProblemCollector) -> list[tuple[str, dict]]:
    """Grid points of one ``[[candidates]]`` table: ``[(id, settings)]``."""
    combine = table.get("combine", "product")
    if combine not in _COMBINE:
        problems.add(doc.path, f"combine must be one of {', '.join(_COMBINE)}, got {combine!r}",
                     doc.line_of(f"{pre}.combine"), f"{pre}.combine")
        return []
    base = {k: v for k, v in table.items() if k != "combine"}
    axes = [(k, v) for k, v in base.items() if isinstance(v, list) and k not in _LIST_VALUED]
    for k, v in axes:
        if not v:
            problems.add(doc.path, "a grid needs at least one value", doc.line_of(f"{pre}.{k}"), f"{pre}.{k}")
        elif any(isinstance(x, (list, dict)) for x in v):
            problems.add(doc.path, "grid values must be numbers or strings", doc.line_of(f"{pre}.{k}"), f"{pre}.{k}")
    if problems.problems and any(p.key and p.key.startswith(pre + ".") for p in problems.problems):
        return []
    if not axes:
        return [(base.get("id"), base)]
    if combine == "zip":
        lengths = {len(v) for _, v in axes}
        if len(lengths) > 1:
            k = axes[0][0]
            problems.add(doc.path, "combine = \"zip\" needs grid lists of one length; got "
                         + ", ".join(f"{k} {len(v)}" for k, v in axes), doc.line_of(f"{pre}.{k}"), f"{pre}.{k}")
            return []
        points = list(zip(*(v for _, v in axes)))
    else:
        points = list(itertools.product(*(v for _, v in axes)))
    out = []
    for values in points:
        settings = dict(base)
        settings.update(zip((k for k, _ in axes), values))
        label = ",".join(f"{k}={_fmt(v)}" for (k, _), v in zip(axes, values))
        out.append((f"{base.get('id')}[{label}]", settings))
    return out


def load_candidates(path: str | Path, campaign: Campaign, aero: AeroDescription | None = None) -> CandidateSet:
    """Read and check a candidate file against a campaign (its vehicle, range and trial ids).

    Parameters
    ----------
    path : path
    campaign : Campaign
        The existing campaign: candidates fly its vehicle in its range, and may not reuse
        one of its trial ids.
    aero : AeroDescription, optional
        The current estimate (spin from ``spin_fraction``); default the vehicle's nominal.

    Raises
    ------
    InputError
        Every problem of the file, with line and key.
    """
    doc = TomlDocument(path)
    data = doc.data
    problems = ProblemCollector()
    doc.check_keys(problems, data, _TOP_KEYS)
    for key in ("name", "description"):
        if key in data and (not isinstance(data[key], str) or not data[key].strip()):
            problems.add(doc.path, f"must be a non-empty string, got {data[key]!r}", doc.line_of(key), key)
    defaults = data.get("defaults", {})
    if not isinstance(defaults, Mapping):
        problems.add(doc.path, "must be a table", doc.line_of("defaults"), "defaults")
        defaults = {}
    doc.check_keys(problems, defaults, sorted(TRIAL_KEYS - {"id"}), "defaults")
    for k, v in defaults.items():
        if isinstance(v, list) and k not in _LIST_VALUED:
            problems.add(doc.path, "defaults are single values (put grids in a [[candidates]] table)",
                         doc.line_of(f"defaults.{k}"), f"defaults.{k}")
    envelope = {}
    env = data.get("envelope", {})
    if not isinstance(env, Mapping):
        problems.add(doc.path, "must be a table", doc.line_of("envelope"), "envelope")
    else:
        doc.check_keys(problems, env, _ENVELOPE_KEYS, "envelope")
        for key, kw in (("mach_min", dict(positive=True)), ("mach_max", dict(positive=True)),
                        ("alpha_t_max_deg", dict(low=0.0, high=180.0))):
            v = get_number(doc, env, key, "envelope", problems, required=False, **kw)
            if v is not None:
                envelope[key] = v
        if envelope.get("mach_min", 0.0) >= envelope.get("mach_max", math.inf):
            problems.add(doc.path, "mach_min must be below mach_max", doc.line_of("envelope.mach_min"), "envelope.mach_min")
    raw = data.get("candidates")
    if not isinstance(raw, list) or not raw:
        problems.add(doc.path, "at least one [[candidates]] table is required", doc.line_of("candidates"), "candidates")
        raw = []
    vehicle = campaign.vehicle
    truth = aero or vehicle.aero
    atmosphere = campaign.atmosphere or next(iter(campaign.trials.values())).atmosphere
    if not isinstance(atmosphere, Atmosphere):
        atmosphere = None
    seen = set(campaign.trials)
    out: list[Candidate] = []
    for i, table in enumerate(raw):
        pre = f"candidates.{i}"
        if not isinstance(table, Mapping):
            problems.add(doc.path, "must be a table", doc.line_of(pre), pre)
            continue
        doc.check_keys(problems, table, sorted(TRIAL_KEYS | {"combine"}), pre)
        if not isinstance(table.get("id"), str) or not table.get("id"):
            problems.add(doc.path, "required key 'id' (a name for the candidate or its grid) is missing",
                         doc.line_of(pre), f"{pre}.id")
            continue
        for cid, settings in _expand(doc, table, pre, problems):
            merged = {**defaults, **settings, "id": cid}
            if isinstance(cid, str) and cid in seen:
                what = "a trial of the campaign" if cid in campaign.trials else "another candidate"
                problems.add(doc.path, f"candidate id {cid!r} is already {what}", doc.line_of(f"{pre}.id"), f"{pre}.id")
                continue
            tp = trial_plan(doc, merged, pre, vehicle, truth, atmosphere, problems, seen)
            if tp is None:
                continue
            spin = None
            if "p0_rad_s" not in merged:
                spin = float(merged.get("spin_fraction", 1.0))
            out.append(Candidate(cid, tp, {k: merged[k] for k in merged if k != "id"}, spin, doc.line_of(pre)))
    problems.raise_if_any()
    return CandidateSet(str(data.get("name", doc.path.stem)), tuple(out), envelope, doc.path)
