"""Air at the range: density and speed of sound, from TOML.

A campaign's (or a trial's) ``[atmosphere]`` table gives the two numbers the model needs
either directly or through the temperature and pressure of the day (DATA_FORMAT.md)::

    [atmosphere]
    density_kg_m3 = 1.225          # or temperature_K + pressure_Pa (ideal gas)
    speed_of_sound_m_s = 340.3     # or temperature_K (a = sqrt(gamma R T))

A value given explicitly wins over the derived one; when both are given they must agree
(within :data:`CONSISTENCY_TOLERANCE`), so that a stale line does not pass unnoticed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .errors import ProblemCollector
from .tomlfile import TomlDocument, get_number

#: Specific gas constant of dry air, J/(kg K).
GAS_CONSTANT_J_KG_K = 287.05
#: Ratio of specific heats of air.
GAMMA = 1.4
#: Relative disagreement allowed between a given and a derived value.
CONSISTENCY_TOLERANCE = 0.10

#: Plausibility limits ``(low, high, hint)``: wide enough for any range on Earth (and a
#: pressurised or partly evacuated tube), narrow enough to name a unit slip. The pressure
#: floor is 2 kPa, not 1 kPa, so that a sea-level pressure in hPa (~1013) is caught.
LIMITS: dict[str, tuple[float, float, str]] = {
    "density_kg_m3": (0.01, 5.0, " kg/m^3 (a density in g/m^3 or g/cm^3?)"),
    "speed_of_sound_m_s": (150.0, 500.0, " m/s (a speed in ft/s or km/h?)"),
    "temperature_K": (150.0, 400.0, " K (a temperature in deg C or deg F?)"),
    "pressure_Pa": (2e3, 2e5, " Pa (a pressure in hPa, kPa or bar?)"),
}
KEYS: tuple[str, ...] = tuple(LIMITS)


@dataclass(frozen=True)
class Atmosphere:
    """The air a flight goes through (uniform along the trajectory).

    Parameters
    ----------
    density_kg_m3 : float
        Air density rho, kg/m^3.
    speed_of_sound_m_s : float
        Speed of sound a, m/s.
    """

    density_kg_m3: float
    speed_of_sound_m_s: float

    def __post_init__(self) -> None:
        for name in ("density_kg_m3", "speed_of_sound_m_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def from_temperature_pressure(cls, temperature_K: float, pressure_Pa: float) -> "Atmosphere":
        """Ideal-gas air: ``rho = p / (R T)``, ``a = sqrt(gamma R T)``.

        Parameters
        ----------
        temperature_K : float
            Static temperature, K.
        pressure_Pa : float
            Static pressure, Pa.
        """
        return cls(density_from(temperature_K, pressure_Pa), speed_of_sound_from(temperature_K))

    def mach(self, speed_m_s: Any) -> Any:
        """Mach number of a speed (m/s, scalar or array)."""
        return speed_m_s / self.speed_of_sound_m_s

    def to_toml(self) -> dict[str, float]:
        """The ``[atmosphere]`` table that reads back to this object."""
        return {"density_kg_m3": self.density_kg_m3, "speed_of_sound_m_s": self.speed_of_sound_m_s}


def density_from(temperature_K: float, pressure_Pa: float) -> float:
    """Ideal-gas density ``p / (R T)``, kg/m^3 (temperature in K, pressure in Pa)."""
    return float(pressure_Pa) / (GAS_CONSTANT_J_KG_K * float(temperature_K))


def speed_of_sound_from(temperature_K: float) -> float:
    """Speed of sound of air ``sqrt(gamma R T)``, m/s (temperature in K)."""
    return math.sqrt(GAMMA * GAS_CONSTANT_J_KG_K * float(temperature_K))


def parse_atmosphere(
    doc: TomlDocument,
    table: Any,
    prefix: str,
    problems: ProblemCollector,
    defaults: Atmosphere | None = None,
) -> Atmosphere | None:
    """Read an ``[atmosphere]`` table, recording every problem (file, line, key, rule).

    Parameters
    ----------
    doc : TomlDocument
        The file the table comes from (for lines in messages).
    table : mapping
        The table's content.
    prefix : str
        Its dotted key (``"atmosphere"``).
    problems : ProblemCollector
        Where problems are recorded.
    defaults : Atmosphere, optional
        Values for what the table does not give (a trial's table overrides the
        campaign's): density and speed of sound are each taken from the table when it
        gives or implies them, else from ``defaults``.

    Returns
    -------
    Atmosphere or None
        None when the table has a problem (already recorded).
    """
    if not isinstance(table, Mapping):
        problems.add(doc.path, "must be a table", doc.line_of(prefix), prefix)
        return None
    n_before = len(problems.problems)
    doc.check_keys(problems, table, KEYS, prefix)
    v: dict[str, float | None] = {}
    for key, (low, high, hint) in LIMITS.items():
        v[key] = get_number(doc, table, key, prefix, problems, required=False, positive=True, low=low, high=high, unit_hint=hint)
    if len(problems.problems) > n_before:
        return None

    rho, a, T, p = v["density_kg_m3"], v["speed_of_sound_m_s"], v["temperature_K"], v["pressure_Pa"]
    rho_derived = density_from(T, p) if T is not None and p is not None else None
    a_derived = speed_of_sound_from(T) if T is not None else None

    def agree(key: str, given: float | None, derived: float | None, unit: str) -> None:
        if given is not None and derived is not None and abs(given - derived) > CONSISTENCY_TOLERANCE * derived:
            problems.add(
                doc.path,
                f"{given:g} {unit} disagrees with {derived:.4g} {unit} from temperature_K and pressure_Pa; give one or the other",
                doc.line_of(f"{prefix}.{key}"),
                f"{prefix}.{key}",
            )

    agree("density_kg_m3", rho, rho_derived, "kg/m^3")
    agree("speed_of_sound_m_s", a, a_derived, "m/s")
    if p is not None and T is None:
        problems.add(doc.path, "pressure_Pa needs temperature_K to give a density", doc.line_of(f"{prefix}.pressure_Pa"), f"{prefix}.pressure_Pa")
    rho = rho if rho is not None else rho_derived
    a = a if a is not None else a_derived
    if defaults is not None:
        rho = rho if rho is not None else defaults.density_kg_m3
        a = a if a is not None else defaults.speed_of_sound_m_s
    if rho is None:
        problems.add(doc.path, "give density_kg_m3, or temperature_K and pressure_Pa", doc.line_of(prefix), f"{prefix}.density_kg_m3")
    if a is None:
        problems.add(doc.path, "give speed_of_sound_m_s or temperature_K", doc.line_of(prefix), f"{prefix}.speed_of_sound_m_s")
    if len(problems.problems) > n_before:
        return None
    return Atmosphere(rho, a)
