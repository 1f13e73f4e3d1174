"""Vehicles: reference geometry, mass-property sets and coefficient tables, from TOML.

A vehicle description is the file ``vehicle.toml`` of a vehicle folder (``models/<name>/``,
see :data:`MODELS_DIR`) or any ``.toml`` path::

    name = "basic_finner"
    [reference]
    diameter_m = 0.028            # reference length d; S = pi d^2 / 4
    length_m = 0.2803
    xcg_from_nose_m = 0.16915     # c.g. at which the moment coefficients are given
    [models.A2]                   # one table per mass-property set
    mass_kg = 0.3456
    xcg_from_nose_m = 0.16915
    Ix = 4.14e-5                  # kg m^2, body axes at the c.g.
    Iy = 1.76e-3
    Iz = 1.76e-3
    cant_deg = 0.0                # fin cant delta
    [coefficients.CD]             # DATA_FORMAT.md coefficient tables
    CD0 = 1.3

Adding a vehicle means adding such a folder, not code. Two more tables are checked here:
``[envelope.<C>]`` (``lower``/``upper`` bounds of a coefficient, numbers or lists over
``mach``), parsed once into :class:`Envelope` (:attr:`Vehicle.envelopes`) for the fit's
penalty and the posterior's constraint alike, and ``[fit] parameters`` (the weights
estimated by default, kept in :attr:`Vehicle.extra`). Any other key is refused (a typo
must not be ignored silently).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .aero import AeroDescription, split_parameter_name
from .errors import InputError, Problem, ProblemCollector
from .tomlfile import TomlDocument, get_number

#: Folder of the built-in vehicles (``<repo>/models``); ``BAYESAERO_MODELS`` (a path list
#: of folders laid out alike) is searched first. One folder per vehicle, named as the
#: vehicle (snake_case), holding everything about it::
#:
#:     models/<vehicle>/vehicle.toml                  the description (this module)
#:     models/<vehicle>/priors.toml                   its aerodynamic priors (optional; bayes.priors)
#:     models/<vehicle>/plans/<plan>.toml             simulation plans (simulate); thesis.toml = thesis test matrix
#:     models/<vehicle>/sweeps/<study>.toml           prior-sensitivity sweeps (bayes.sweep)
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
#: File names inside a vehicle folder (see :data:`MODELS_DIR`).
VEHICLE_FILE = "vehicle.toml"
PRIORS_FILE = "priors.toml"
PLANS_FOLDER = "plans"
SWEEPS_FOLDER = "sweeps"
#: The plan that a bare vehicle name in ``--builtin`` means (``basic-finner`` =
#: ``basic_finner/thesis``).
DEFAULT_PLAN = "thesis"

# Plausibility limits (SI). They catch unit slips (mm for m, g for kg) without limiting
# real free-flight models, from sub-calibre darts to 155 mm shells.
_LIMITS = {
    "diameter_m": (0.002, 1.0, " m (a diameter in millimetres?)"),
    "length_m": (0.002, 10.0, " m (a length in millimetres?)"),
    "mass_kg": (1e-4, 1000.0, " kg (a mass in grams?)"),
    "Ix": (1e-12, 1e3, " kg m^2"),
    "Iy": (1e-12, 1e3, " kg m^2"),
    "Iz": (1e-12, 1e3, " kg m^2"),
    "cant_deg": (-45.0, 45.0, " deg"),
}


@dataclass(frozen=True)
class MassProperties:
    """One mass-property set (a physical model of the vehicle).

    Parameters
    ----------
    name : str
        Model id (``"C2"``).
    mass_kg : float
    xcg_from_nose_m : float
        c.g. position from the nose along the body axis, m.
    Ix, Iy, Iz : float
        Principal moments of inertia at the c.g., body axes, kg m^2.
    diameter_m, length_m : float
        Reference diameter and length of this model, m.
    cant_deg : float
        Fin cant delta, deg (0 when the vehicle has no fins).
    """

    name: str
    mass_kg: float
    xcg_from_nose_m: float
    Ix: float
    Iy: float
    Iz: float
    diameter_m: float
    length_m: float
    cant_deg: float = 0.0

    @property
    def reference_area_m2(self) -> float:
        """``S = pi d^2 / 4``, m^2."""
        return math.pi * self.diameter_m**2 / 4.0

    def replace(self, **changes: float) -> "MassProperties":
        from dataclasses import replace

        return replace(self, **changes)


@dataclass(frozen=True)
class Envelope:
    """Lower and upper bound of one coefficient over Mach (``[envelope.<C>]``), checked.

    The bounds hold at every total angle of attack. Either both are constants (``mach``
    empty) or they are given at the increasing Mach numbers ``mach`` and interpolated
    linearly between them (held constant beyond the ends, as :func:`numpy.interp`).

    Attributes
    ----------
    coefficient : str
        ``"Cmq"``, ...
    lower, upper : tuple of float
        One value each (constant bounds) or one per ``mach`` point; ``lower < upper``
        everywhere. Unit of the coefficient.
    mach : tuple of float
        Empty for constant bounds.
    """

    coefficient: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    mach: tuple[float, ...] = ()

    @property
    def is_constant(self) -> bool:
        """Both bounds are single numbers."""
        return not self.mach

    def bounds(self, mach: Any) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bound at the Mach numbers ``mach`` (array of the same shape)."""
        m = np.asarray(mach, float)
        if self.is_constant:
            return np.full(m.shape, self.lower[0]), np.full(m.shape, self.upper[0])
        xs = np.asarray(self.mach, float)
        return np.interp(m, xs, np.asarray(self.lower, float)), np.interp(m, xs, np.asarray(self.upper, float))

    def as_dict(self) -> dict[str, Any]:
        """JSON form as in the vehicle file: numbers for constant bounds, else lists with ``mach``."""
        if self.is_constant:
            return {"lower": self.lower[0], "upper": self.upper[0]}
        return {"lower": list(self.lower), "upper": list(self.upper), "mach": list(self.mach)}

    def describe(self) -> str:
        """``[lower, upper]`` for messages (ranges over Mach for per-Mach bounds)."""
        if self.is_constant:
            return f"[{self.lower[0]:g}, {self.upper[0]:g}]"
        return (f"[{min(self.lower):g} ... {max(self.lower):g}, {min(self.upper):g} ... {max(self.upper):g}] "
                f"over Mach {self.mach[0]:g}-{self.mach[-1]:g}")


@dataclass(frozen=True)
class Vehicle:
    """A vehicle description.

    Attributes
    ----------
    name : str
    diameter_m, length_m : float
        Reference geometry, m.
    xcg_ref_from_nose_m : float
        c.g. position at which the moment coefficient tables hold, m from the nose.
        For a model with another c.g. the static moments are moved with the model's own
        normal and side force (MODEL.md, ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d``).
    models : dict of MassProperties
    aero : AeroDescription
        Nominal coefficient tables.
    envelopes : dict of Envelope
        Coefficient -> its ``[envelope.<C>]`` bounds (checked against ``aero``).
    extra : dict
        Every other table of the file (``[fit]``), untouched.
    path : Path or None
    """

    name: str
    diameter_m: float
    length_m: float
    xcg_ref_from_nose_m: float
    models: Mapping[str, MassProperties]
    aero: AeroDescription
    description: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)
    envelopes: Mapping[str, Envelope] = field(default_factory=dict)

    @property
    def reference_area_m2(self) -> float:
        return math.pi * self.diameter_m**2 / 4.0

    def cg_offset(self, model: MassProperties) -> float:
        """``(Xcg_model - Xcg_ref) / d``: calibres the model's c.g. lies aft of the reference c.g.

        The one c.g. transfer of the package: the engine moves the static moments with it
        (``Cma(cg) = Cma(ref) + CNa (Xcg - Xref)/d``, MODEL.md and
        :func:`bayesaero.stability.cma_at_cg`), and every analysis that reports or pools
        moments about a model's own c.g. takes the offset from here.
        """
        return (model.xcg_from_nose_m - self.xcg_ref_from_nose_m) / model.diameter_m

    def model(self, name: str) -> MassProperties:
        try:
            return self.models[name]
        except KeyError:
            raise InputError(
                Problem(str(self.path or self.name), f"unknown model {name!r}; this vehicle has {', '.join(self.models)}", key="models")
            ) from None


def _search_path() -> list[Path]:
    env = os.environ.get("BAYESAERO_MODELS", "")
    return [Path(p) for p in env.split(os.pathsep) if p] + [MODELS_DIR]


def _is_path(text: str) -> bool:
    return text.endswith(".toml") or os.sep in text or "/" in text


def resolve_vehicle_path(name_or_path: str | os.PathLike, relative_to: Path | None = None) -> Path | None:
    """File of a vehicle given by name or path; None when not found.

    Parameters
    ----------
    name_or_path : str or path
        A vehicle name (``"basic_finner"``): the folder ``<name>/`` with its ``vehicle.toml``
        beside ``relative_to``, then in each folder of the search path (``BAYESAERO_MODELS``,
        then :data:`MODELS_DIR`); a ``<name>.toml`` file beside ``relative_to`` is also
        accepted (a description kept next to a campaign). Or a path: a ``.toml`` file, or a
        vehicle folder (its ``vehicle.toml``); relative paths are tried against
        ``relative_to`` first.
    relative_to : Path, optional
        Folder of the file that names the vehicle (campaign.toml, a plan).
    """
    text = str(name_or_path)
    candidates: list[Path] = []
    if _is_path(text):
        p = Path(text)
        for base in ([p] if p.is_absolute() or relative_to is None else [relative_to / p, p]):
            candidates += [base, base / VEHICLE_FILE]
    else:
        if relative_to is not None:
            candidates += [relative_to / text / VEHICLE_FILE, relative_to / f"{text}.toml"]
        candidates += [d / text / VEHICLE_FILE for d in _search_path()]
    for c in candidates:
        if c.is_file():
            return c
    return None


def vehicle_not_found(name_or_path: str | os.PathLike, relative_to: Path | None = None, beside: str = "") -> str:
    """Why :func:`resolve_vehicle_path` found nothing: the message of the error.

    A folder that exists but holds no ``vehicle.toml`` is named as such (the commonest slip
    when adding a vehicle: a misspelt or missing description file).
    """
    text = str(name_or_path)
    if _is_path(text):
        p = Path(text)
        folders = [p] if p.is_absolute() or relative_to is None else [relative_to / p, p]
    else:
        folders = ([relative_to / text] if relative_to is not None else []) + [d / text for d in _search_path()]
    for f in folders:
        if f.is_dir():
            return (f"vehicle folder {f} has no {VEHICLE_FILE} (a vehicle folder holds {VEHICLE_FILE}, "
                    f"optionally {PRIORS_FILE}, {PLANS_FOLDER}/ and {SWEEPS_FOLDER}/)")
    where = f"beside {beside} nor in" if beside else "in"
    return (f"vehicle description {text!r} not found {where} {' or '.join(str(d) for d in _search_path())} "
            f"(a folder <name>/ with {VEHICLE_FILE}; known: {', '.join(available_vehicles())})")


def available_vehicles() -> list[str]:
    """Names of the vehicle folders on the search path (those holding a ``vehicle.toml``)."""
    return sorted({p.parent.name for d in _search_path() if d.is_dir() for p in d.glob(f"*/{VEHICLE_FILE}")})


def vehicle_folder(vehicle: Vehicle) -> Path | None:
    """Folder that holds the vehicle's priors, plans and sweeps.

    The folder of its ``vehicle.toml``; for a description read from another file (a copy
    beside a campaign, an in-memory vehicle) the folder of that name on the search path.
    None when there is none.
    """
    if vehicle.path is not None and Path(vehicle.path).name == VEHICLE_FILE:
        return Path(vehicle.path).parent
    return next((d / vehicle.name for d in _search_path() if (d / vehicle.name / VEHICLE_FILE).is_file()), None)


def builtin_plans() -> dict[str, Path]:
    """The built-in plans: ``<vehicle>/<plan>`` for every ``<vehicle>/plans/<plan>.toml`` on
    the search path, and the vehicle's name with ``-`` for ``_`` (``basic-finner``) for its
    :data:`DEFAULT_PLAN`. The first folder of the search path wins."""
    plans: dict[str, Path] = {}
    for d in reversed(_search_path()):
        if not d.is_dir():
            continue
        for p in sorted(d.glob(f"*/{PLANS_FOLDER}/*.toml")):
            vehicle = p.parent.parent.name
            if not (p.parent.parent / VEHICLE_FILE).is_file():
                continue
            plans[f"{vehicle}/{p.stem}"] = p
            if p.stem == DEFAULT_PLAN:
                plans[vehicle.replace("_", "-")] = p
    return dict(sorted(plans.items()))


def parse_mass_properties(
    doc: TomlDocument, table: Mapping[str, Any], prefix: str, name: str, problems: ProblemCollector,
    defaults: MassProperties | None = None,
) -> MassProperties | None:
    """Read a mass-property table (``[models.X]`` or a trial's ``[mass]``), checking every field.

    With ``defaults`` the table may give only some fields (a trial's override).
    """
    if not isinstance(table, Mapping):
        problems.add(doc.path, "must be a table", doc.line_of(prefix), prefix)
        return None
    n_before = len(problems.problems)
    values: dict[str, float | None] = {}
    for key in ("mass_kg", "xcg_from_nose_m", "Ix", "Iy", "Iz", "diameter_m", "length_m", "cant_deg"):
        low, high, hint = _LIMITS.get(key, (None, None, ""))
        fallback = getattr(defaults, key) if defaults is not None else (0.0 if key == "cant_deg" else None)
        required = defaults is None and key not in ("cant_deg", "diameter_m", "length_m")
        values[key] = get_number(
            doc, table, key, prefix, problems, required=required,
            positive=key not in ("cant_deg", "xcg_from_nose_m"), default=fallback, low=low, high=high, unit_hint=hint,
        )
    known = {"mass_kg", "xcg_from_nose_m", "Ix", "Iy", "Iz", "diameter_m", "length_m", "cant_deg"}
    doc.check_keys(problems, table, sorted(known), prefix)
    if len(problems.problems) > n_before:
        return None
    if values["diameter_m"] is None or values["length_m"] is None:
        return None
    # Bulk density and radius of gyration catch unit slips between fields that each pass
    # their own range (a mass in grams, an inertia in g cm^2).
    m, d, length = values["mass_kg"], values["diameter_m"], values["length_m"]
    density = m / (math.pi * d * d / 4.0 * length)
    if not 50.0 <= density <= 25000.0:
        problems.add(doc.path, f"mass {m:g} kg in a {d:g} m x {length:g} m body is a bulk density of {density:.3g} kg/m^3, "
                     "outside 50-25000 (a mass in grams or a length in millimetres?)", doc.line_of(f"{prefix}.mass_kg"), f"{prefix}.mass_kg")
        return None
    for key, ref, what in (("Ix", m * d * d, "m d^2"), ("Iy", m * max(d, length) ** 2, "m max(d, L)^2"),
                           ("Iz", m * max(d, length) ** 2, "m max(d, L)^2")):
        ratio = values[key] / ref
        if not 1e-3 <= ratio <= 1.0:
            problems.add(doc.path, f"{key} = {values[key]:g} kg m^2 is {ratio:.3g} x {what}, outside 0.001-1 "
                         "(an inertia in g cm^2 or kg mm^2?)", doc.line_of(f"{prefix}.{key}"), f"{prefix}.{key}")
            return None
    ix, iy, iz = values["Ix"], values["Iy"], values["Iz"]
    # Triangle inequality of a rigid body's principal moments.
    if ix > iy + iz or iy > ix + iz or iz > ix + iy:
        problems.add(doc.path, "moments of inertia violate the triangle inequality (Ix <= Iy + Iz, ...)", doc.line_of(prefix), prefix)
        return None
    if not 0.0 <= values["xcg_from_nose_m"] <= values["length_m"] * 1.5:
        problems.add(doc.path, "c.g. must lie on the body (0 <= xcg_from_nose_m <= length)", doc.line_of(f"{prefix}.xcg_from_nose_m"), f"{prefix}.xcg_from_nose_m")
        return None
    return MassProperties(name=name, **values)  # type: ignore[arg-type]


def load_vehicle(name_or_path: str | os.PathLike, relative_to: Path | None = None) -> Vehicle:
    """Read and check a vehicle description.

    Parameters
    ----------
    name_or_path : str or path
        A vehicle name (``"space_probe"``: the folder ``models/space_probe/``) or a path to a
        ``.toml`` file or a vehicle folder (:func:`resolve_vehicle_path`).
    relative_to : Path, optional
        Folder that relative paths (and local vehicle files) are looked up in first.

    Raises
    ------
    InputError
        Listing every problem with file, line, key and rule.
    """
    path = resolve_vehicle_path(name_or_path, relative_to)
    if path is None:
        raise InputError(Problem(str(name_or_path), vehicle_not_found(name_or_path, relative_to), key="vehicle"))
    doc = TomlDocument(path)
    data = doc.data
    problems = ProblemCollector()
    ref = data.get("reference")
    if not isinstance(ref, Mapping):
        problems.add(path, "required table [reference] is missing", None, "reference")
        ref = {}
    d = get_number(doc, ref, "diameter_m", "reference", problems, positive=True, low=_LIMITS["diameter_m"][0], high=_LIMITS["diameter_m"][1], unit_hint=_LIMITS["diameter_m"][2])
    length = get_number(doc, ref, "length_m", "reference", problems, positive=True, low=_LIMITS["length_m"][0], high=_LIMITS["length_m"][1], unit_hint=_LIMITS["length_m"][2])
    xcg_ref = get_number(doc, ref, "xcg_from_nose_m", "reference", problems, positive=True)
    models: dict[str, MassProperties] = {}
    raw_models = data.get("models")
    if not isinstance(raw_models, Mapping) or not raw_models:
        problems.add(path, "at least one mass-property set [models.<id>] is required", None, "models")
        raw_models = {}
    for mname, table in raw_models.items():
        if isinstance(table, Mapping) and d is not None and length is not None:
            table = {"diameter_m": d, "length_m": length, **table}
        mp = parse_mass_properties(doc, table, f"models.{mname}", mname, problems)
        if mp is not None:
            models[mname] = mp
    if "coefficients" not in data:
        problems.add(path, "required coefficient tables [coefficients.<C>] are missing", None, "coefficients")
        aero = AeroDescription({})
    else:
        aero, probs = AeroDescription.from_toml(data["coefficients"], str(path), doc.line_of)
        problems.extend(probs)
    # A folder's vehicle.toml is named by its folder (models/basic_finner/vehicle.toml).
    name = data.get("name", path.parent.name if path.name == VEHICLE_FILE else path.stem)
    if not isinstance(name, str) or not name.strip():
        problems.add(path, "must be a non-empty string", doc.line_of("name"), "name")
    if not isinstance(data.get("description", ""), str):
        problems.add(path, "must be a string", doc.line_of("description"), "description")
    envelopes = _check_other_tables(doc, data, aero, problems)
    problems.raise_if_any()
    extra = {k: v for k, v in data.items()
             if k not in ("name", "description", "reference", "models", "coefficients", "envelope")}
    return Vehicle(
        name=name, diameter_m=d, length_m=length, xcg_ref_from_nose_m=xcg_ref, models=models, aero=aero,
        description=str(data.get("description", "")), extra=extra, path=path, envelopes=envelopes,
    )


#: Top-level keys of a vehicle description.
_VEHICLE_KEYS = ("name", "description", "reference", "models", "coefficients", "envelope", "fit")


def _finite_list(value: Any) -> list[float] | None:
    if not isinstance(value, list) or not value:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return None
    try:
        out = [float(v) for v in value]
    except OverflowError:
        return None
    return out if all(math.isfinite(v) for v in out) else None


def _check_other_tables(doc: TomlDocument, data: Mapping[str, Any], aero: AeroDescription,
                        problems: ProblemCollector) -> dict[str, Envelope]:
    """Unknown top-level keys, ``[envelope.<C>]`` bounds and ``[fit] parameters``, with their lines.

    An envelope gives ``lower`` and ``upper`` as numbers, or as lists over an increasing
    ``mach`` list of the same length, with ``lower < upper`` everywhere. Returns the
    envelopes that pass.
    """
    out: dict[str, Envelope] = {}
    doc.check_keys(problems, data, _VEHICLE_KEYS)
    envelope = data.get("envelope")
    if envelope is not None and not isinstance(envelope, Mapping):
        problems.add(doc.path, "must be a table of [envelope.<coefficient>] tables", doc.line_of("envelope"), "envelope")
    elif envelope is not None:
        for c, table in envelope.items():
            key = f"envelope.{c}"
            if c not in aero.tables:
                problems.add(doc.path, f"no coefficient table {c} in this vehicle description", doc.line_of(key), key)
                continue
            if not isinstance(table, Mapping):
                problems.add(doc.path, "must be a table with lower and upper", doc.line_of(key), key)
                continue
            doc.check_keys(problems, table, ("lower", "upper", "mach"), key)
            mach = _finite_list(table["mach"]) if "mach" in table else None
            if "mach" in table and (mach is None or any(b <= a for a, b in zip(mach, mach[1:]))):
                problems.add(doc.path, "must be a list of increasing finite Mach numbers", doc.line_of(f"{key}.mach"), f"{key}.mach")
                continue
            bounds = []
            for k in ("lower", "upper"):
                v = table.get(k)
                if isinstance(v, (int, float)) and not isinstance(v, bool) and _finite_list([v]) is not None:
                    bounds.append(float(v))
                elif isinstance(v, list) and mach is not None and _finite_list(v) is not None and len(v) == len(mach):
                    bounds.append(_finite_list(v))
                else:
                    rule = "required key is missing" if v is None else (
                        "must be a finite number, or a list of finite numbers as long as mach")
                    problems.add(doc.path, rule, doc.line_of(f"{key}.{k}"), f"{key}.{k}")
            if len(bounds) == 2:
                lo, hi = (b if isinstance(b, list) else [b] * len(mach or [0]) for b in bounds)
                if not all(a < b for a, b in zip(lo, hi)):
                    problems.add(doc.path, "needs lower < upper", doc.line_of(key), key)
                elif mach is None:
                    out[c] = Envelope(c, (float(lo[0]),), (float(hi[0]),))
                else:
                    out[c] = Envelope(c, tuple(map(float, lo)), tuple(map(float, hi)), tuple(mach))
    fit = data.get("fit")
    if fit is not None and not isinstance(fit, Mapping):
        problems.add(doc.path, "must be a table", doc.line_of("fit"), "fit")
    elif fit is not None:
        doc.check_keys(problems, fit, ("parameters",), "fit")
        names = fit.get("parameters")
        if names is not None:
            if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
                problems.add(doc.path, "must be a non-empty list of parameter names", doc.line_of("fit.parameters"), "fit.parameters")
            else:
                have = aero.parameter_names
                for n in sorted(set(names) - set(have)):
                    problems.add(doc.path, f"parameter {n!r} is not a weight of this vehicle (it has {', '.join(have)})",
                                 doc.line_of("fit.parameters"), "fit.parameters")
                if len(set(names)) != len(names):
                    problems.add(doc.path, "a parameter is given twice", doc.line_of("fit.parameters"), "fit.parameters")
    return out


#: Term keys fitted by default: the Mach polynomial.
DEFAULT_TERMS: tuple[str, ...] = ("0", "1", "2")


def stated_parameters(vehicle: Vehicle) -> list[str] | None:
    """The weights the vehicle file says to estimate (its ``[fit] parameters`` list), or None."""
    fit = vehicle.extra.get("fit") if isinstance(vehicle.extra, Mapping) else None
    if not (isinstance(fit, Mapping) and "parameters" in fit):
        return None
    names = fit["parameters"]
    where = str(vehicle.path or vehicle.name)
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise InputError(Problem(where, "must be a list of parameter names", key="fit.parameters"))
    check_parameters(names, vehicle, origin=where)
    return list(names)


def default_parameters(vehicle: Vehicle) -> list[str]:
    """A fixed set of weights, the same for every campaign of a vehicle.

    The vehicle's ``[fit] parameters`` list, else its Mach terms (:data:`DEFAULT_TERMS`).
    The fit's default is the weights a campaign's data determine
    (:mod:`bayesaero.problem.determined`) unless the vehicle states a list; this set is
    what needs one fixed before any data are seen (the experiment design's estimate).
    """
    stated = stated_parameters(vehicle)
    if stated is not None:
        return stated
    return [n for n in vehicle.aero.parameter_names if split_parameter_name(n)[1] in DEFAULT_TERMS]


def check_parameters(names: Sequence[str], vehicle: Vehicle, origin: str = "--parameters") -> list[str]:
    """Check that every name is a weight of the vehicle description (clear error otherwise)."""
    have = vehicle.aero.parameter_names
    where = str(vehicle.path or vehicle.name)
    problems = [Problem(origin, f"parameter {n!r} is not in the vehicle description {where} (it has "
                                f"{', '.join(have)})", key=n) for n in names if n not in have]
    seen = set()
    for n in names:
        if n in seen:
            problems.append(Problem(origin, "parameter given twice", key=n))
        seen.add(n)
    if not names:
        problems.append(Problem(origin, "no parameters to fit"))
    if problems:
        raise InputError(problems)
    return list(names)
