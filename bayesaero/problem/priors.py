"""The aerodynamic prior: weakly informative defaults and curves over Mach -> weight priors.

Shared by the three analyses (layer :mod:`bayesaero.problem`): the sampler samples from it,
the multiple fit propagates the prior sds of the weights it holds into its own sds (a
consider covariance) and the identifiability analysis compares what the data determine
with it. The Cmq envelope on a grid and the initial-state priors live in
:mod:`bayesaero.bayes.priors`.

Aerodynamic priors are Gaussian on the polynomial weights, ``N(mean, cov)`` over
``aero.parameter_names``. What a user states is a *curve* (CFD or PRODAS: a coefficient
over Mach at some alpha_t, with a 1-sigma width); :func:`curve_prior` turns it into a
prior on the weights by generalized least squares, with the default prior as the
regularizer of the directions the curve does not inform.

Default widths (:func:`default_aero_prior`): each weight may on its own move its
coefficient by ``relative_width`` (50 %) of the coefficient's largest nominal magnitude
over the flight envelope, at the envelope point where its term is largest:
``sd_k = relative_width * max|C| / max|phi_k|``; the ``sin^4`` term, the second order
of the series in ``sin^2(alpha_t)``, gets a quarter of that (:data:`TERM_WIDTH_FACTOR`).
Terms that the envelope hardly excites (``sin^4`` at small alpha_t) still get wide
priors — weakly informative, and reported as prior-dominated by
:mod:`bayesaero.bayes.posterior` when the data do not constrain them.

c.g. transfer: the engine moves the static moment of every trial to its own c.g. with
that trial's CN = CD + CLa (MODEL.md, ``Cma(cg2) = Cma(cg1) + CNa (Xcg2 - Xcg1)/d``), so
priors are stated at the vehicle's reference c.g. and the two c.g. positions of a
campaign inform CNa through the likelihood. A curve given at another c.g.
(``xcg_from_nose_m`` in its table) is moved to the reference c.g. by
:func:`transfer_cma_to_reference` with the nominal CNa.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..aero import COEFFICIENTS, AeroDescription, split_parameter_name
from ..vehicle import PRIORS_FILE, Vehicle, vehicle_folder


@dataclass(frozen=True)
class FlightEnvelope:
    """Mach range and largest total angle of attack of a campaign (for priors and the envelope grid).

    Parameters
    ----------
    mach_min, mach_max : float
    alpha_t_max : float
        rad.
    """

    mach_min: float
    mach_max: float
    alpha_t_max: float = math.radians(15.0)

    @classmethod
    def of_campaign(cls, campaign, *, mach_drop: float = 0.3, alpha_t_max_deg: float = 15.0) -> "FlightEnvelope":
        """Launch Mach numbers of the trials, extended downwards by ``mach_drop`` (drag)."""
        machs = [t.launch.mach0 for t in campaign.trials.values()]
        return cls(max(0.05, min(machs) - mach_drop), max(machs) + 0.05, math.radians(alpha_t_max_deg))

    def grid(self, n_mach: int = 9, n_alpha: int = 6) -> tuple[np.ndarray, np.ndarray]:
        """Flattened (Mach, alpha_t (rad)) grid points."""
        m, a = np.meshgrid(np.linspace(self.mach_min, self.mach_max, n_mach), np.linspace(0.0, self.alpha_t_max, n_alpha))
        return m.ravel(), a.ravel()


@dataclass(frozen=True)
class AeroPrior:
    """Gaussian prior on the aerodynamic weights.

    Attributes
    ----------
    names : tuple of str
        Order of ``mean`` and ``cov`` (``aero.parameter_names``).
    mean : ndarray (n,)
    cov : ndarray (n, n)
    sources : dict
        Name -> where its prior comes from (for the report).
    """

    names: tuple[str, ...]
    mean: np.ndarray
    cov: np.ndarray
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    def subset(self, names: tuple[str, ...]) -> "AeroPrior":
        """Marginal prior of some parameters."""
        idx = [self.names.index(n) for n in names]
        return AeroPrior(tuple(names), self.mean[idx], self.cov[np.ix_(idx, idx)], {n: self.sources.get(n, "") for n in names})

    def scaled(self, factor: float, why: str) -> "AeroPrior":
        """The same prior with every sd times ``factor``; ``why`` is added to every source."""
        return AeroPrior(self.names, self.mean, self.cov * factor**2,
                         {n: f"{s}; {why}" for n, s in self.sources.items()})

    def moved(self, names: Sequence[str], sds: float, why: str) -> "AeroPrior":
        """The prior with the means of ``names`` moved by ``sds`` of their own sds (the
        covariance kept); ``why`` is added to their sources."""
        idx = [self.names.index(n) for n in names]
        mean = self.mean.copy()
        mean[idx] += sds * self.sd[idx]
        return AeroPrior(self.names, mean, self.cov,
                         {n: f"{s}; {why}" if n in names else s for n, s in self.sources.items()})

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` draws, shape (n, len(names))."""
        return rng.multivariate_normal(self.mean, self.cov, size=n, method="eigh")


def coefficient_design(aero: AeroDescription, coefficient: str, mach: Any, alpha_t: Any) -> np.ndarray:
    """Linear map from all weights to one coefficient on points (:meth:`AeroDescription.design`)."""
    return aero.design(coefficient, mach, alpha_t)


#: Width of a term's default prior relative to ``relative_width``, by term (others 1).
#: The ``sin^4`` term is the correction to the ``sin^2`` one in the series in
#: ``sin^2(alpha_t)``, so it may move its coefficient by a quarter of what the first order
#: may. Why (issue 12, measured): with the full width (``CD4`` sd 108, ``Cmq4`` 4.6e4 on a
#: 20 mm finner), the four sin^4 weights are prior-dominated along ridges whose curvature
#: in the trials' yaw states changes several-fold along them (top Hessian eigenvalue 137 to
#: 894 from draw to draw, in the draws' own whitened coordinates), so NUTS needs small
#: steps and deep trees. On that campaign (finner20, two chains; the full width 300 + 200
#: draws, the others 200 + 200) the quarter width took tree depth 4.9 -> 4.2, step
#: 0.17 -> 0.23 and divergences 5 -> 0 in 400, as holding the four weights did (4.0, 0.27,
#: 1). Every truth of the benchmark campaigns lies within 0.2 sd of its nominal sin^4
#: weight at this width.
TERM_WIDTH_FACTOR: Mapping[str, float] = {"4": 0.25}


def _default_source(width: float) -> str:
    """Where a default prior comes from, as the report shows it ("nominal, 12.5% of max|C| ...")."""
    return f"nominal, {100 * width:g}% of max|C| over the envelope"


def default_aero_prior(aero: AeroDescription, envelope: FlightEnvelope, *, relative_width: float = 0.5,
                       floor: float = 1e-3, term_width_factor: Mapping[str, float] = TERM_WIDTH_FACTOR) -> AeroPrior:
    """Independent normal priors around the nominal weights (widths: module docstring).

    Parameters
    ----------
    relative_width : float
        Fraction of the coefficient's largest nominal magnitude one weight may shift it by.
    floor : float
        Smallest coefficient magnitude used (coefficients that are nominally zero).
    term_width_factor : mapping
        Term (``"4"``) -> factor on ``relative_width`` (:data:`TERM_WIDTH_FACTOR`).
    """
    m, a = envelope.grid()
    names = aero.parameter_names
    sd = np.zeros(len(names))
    sources = {n: _default_source(relative_width) for n in names}
    for c in COEFFICIENTS:
        if c not in aero.tables:
            continue
        G = coefficient_design(aero, c, m, a)
        scale = max(np.abs(G @ aero.vector).max(), floor)
        for j, n in enumerate(names):
            if G[:, j].any():
                width = relative_width * term_width_factor.get(split_parameter_name(n)[1], 1.0)
                sd[j] = width * scale / max(np.abs(G[:, j]).max(), 1e-6)
                sources[n] = _default_source(width)
    return AeroPrior(names, aero.vector.copy(), np.diag(sd**2), sources)


def transfer_cma_to_reference(value: np.ndarray, mach: np.ndarray, aero: AeroDescription, xcg_m: float,
                              vehicle: Vehicle) -> np.ndarray:
    """A Cma curve stated at c.g. ``xcg_m`` moved to the vehicle's reference c.g.

    ``Cma(ref) = Cma(xcg) - CNa (xcg - xref) / d`` with the nominal ``CNa = CD + CLa``
    at alpha_t = 0 (MODEL.md).
    """
    cna = aero.evaluate("CD", mach, 0.0) + aero.evaluate("CLa", mach, 0.0)
    return np.asarray(value, float) - cna * (xcg_m - vehicle.xcg_ref_from_nose_m) / vehicle.diameter_m


#: Smallest 1-sigma width of a curve point, relative to its value. The spread between two
#: CFD methods (the width of the Basic Finner prior file) measures how much the methods
#: disagree, not how far CFD is from flight: pitch damping from CFD and from range data
#: commonly differ by 10-30 %. With the stated widths (5 % floor) the projected Cmq prior
#: sat 4-6 sd from the Basic Finner truth at the campaign's Mach numbers and dragged the
#: posterior there (Cmq0 -542 +- 4 vs true -474.5 on a short campaign, -552 +- 3 on the full
#: one). Override per table with ``min_relative_width``.
CURVE_MIN_RELATIVE_WIDTH = 0.2

#: Part of a curve point's variance that is uncorrelated over Mach (the rest is the
#: squared-exponential over ``correlation_mach``). Without it (a 1e-6 nugget, the first
#: version) a smooth correlation made the generalized least squares treat the curve's
#: *shape* as almost exact, and the projected weights came out narrower than any point's
#: width (Cmq at Mach 1.8: sd 7.8 from widths >= 22). Override with ``uncorrelated_fraction``.
CURVE_UNCORRELATED_FRACTION = 0.1


def curve_prior(base: AeroPrior, aero: AeroDescription, vehicle: Vehicle, coefficient: str, table: Mapping[str, Any],
                envelope: FlightEnvelope) -> AeroPrior:
    """Update ``base`` with a coefficient curve over Mach (generalized least squares).

    ``table`` holds ``mach``, ``value``, ``width`` (1-sigma, same length or scalar),
    optionally ``alpha_t_deg`` (default 0), ``xcg_from_nose_m`` (Cma only),
    ``correlation_mach`` (default 0.5), ``min_relative_width`` (default
    :data:`CURVE_MIN_RELATIVE_WIDTH`), ``uncorrelated_fraction`` (default
    :data:`CURVE_UNCORRELATED_FRACTION`) and ``source``. The curve's errors are taken as
    correlated over Mach (squared-exponential, length ``correlation_mach``): a CFD method
    is wrong smoothly, so thirteen points do not make it thirteen times more certain.
    Only points inside the campaign's Mach range (widened by half a Mach number) are
    used: the polynomials are local fits.
    """
    mach = np.asarray(table["mach"], float)
    value = np.asarray(table["value"], float)
    width = np.broadcast_to(np.asarray(table["width"], float), mach.shape)
    if coefficient == "Cma" and "xcg_from_nose_m" in table:
        value = transfer_cma_to_reference(value, mach, aero, float(table["xcg_from_nose_m"]), vehicle)
    keep = (mach >= envelope.mach_min - 0.5) & (mach <= envelope.mach_max + 0.5)
    if not keep.any():
        return base
    mach, value, width = mach[keep], value[keep], width[keep]
    at = np.full(mach.shape, math.radians(float(table.get("alpha_t_deg", 0.0))))
    G = coefficient_design(aero, coefficient, mach, at)
    width = np.maximum(width, float(table.get("min_relative_width", CURVE_MIN_RELATIVE_WIDTH)) * np.abs(value))
    ell = float(table.get("correlation_mach", 0.5))
    nug = float(table.get("uncorrelated_fraction", CURVE_UNCORRELATED_FRACTION))
    R = (1.0 - nug) * np.exp(-0.5 * ((mach[:, None] - mach[None, :]) / ell) ** 2) + nug * np.eye(mach.size)
    Sigma = width[:, None] * width[None, :] * R
    P0 = np.linalg.inv(base.cov)
    Si = np.linalg.inv(Sigma)
    P = P0 + G.T @ Si @ G
    cov = np.linalg.inv(P)
    cov = 0.5 * (cov + cov.T)
    mean = cov @ (P0 @ base.mean + G.T @ Si @ value)
    # The polynomial cannot follow the curve within its widths (chi^2 per degree of
    # freedom > 1): the curve's errors are larger than stated, widen (Birge ratio).
    r = value - G @ mean
    dof = max(1, mach.size - int(np.count_nonzero(G.any(axis=0))))
    cov = cov * max(1.0, float(r @ Si @ r) / dof)
    src = dict(base.sources)
    for j, n in enumerate(base.names):
        if G[:, j].any():
            src[n] = str(table.get("source", f"{coefficient} curve"))
    return AeroPrior(base.names, mean, cov, src)


def prior_file(vehicle: Vehicle) -> Path | None:
    """The vehicle's prior file ``models/<vehicle>/priors.toml`` (beside its ``vehicle.toml``;
    :func:`bayesaero.vehicle.vehicle_folder`) when it exists."""
    folder = vehicle_folder(vehicle)
    p = None if folder is None else folder / PRIORS_FILE
    return p if p is not None and p.is_file() else None


#: Keys of a ``[curves.<coefficient>]`` table and the plausibility limits (low, high, unit
#: hint) of its numbers. Coefficients (per rad) and their widths beyond 1e5 are unit slips.
CURVE_KEYS = ("source", "mach", "value", "width", "alpha_t_deg", "xcg_from_nose_m", "correlation_mach",
              "min_relative_width", "uncorrelated_fraction")
_CURVE_LIMITS = {
    "mach": (0.0, 30.0, " (a Mach number)"), "value": (-1e5, 1e5, " (a coefficient per rad)"),
    "width": (0.0, 1e5, " (a 1-sigma width, > 0)"), "alpha_t_deg": (0.0, 89.0, " deg"),
    "xcg_from_nose_m": (0.0, 10.0, " m (a c.g. in millimetres?)"), "correlation_mach": (1e-3, 100.0, " (a Mach interval)"),
    "min_relative_width": (0.0, 100.0, ""), "uncorrelated_fraction": (1e-6, 1.0, " (a fraction, > 0)"),
}


def _curve_numbers(doc, table: Mapping[str, Any], key: str, prefix: str, problems, *, length: int | None,
                   scalar: bool, positive: bool = False) -> list[float] | None:
    """A list of finite numbers within the limits of ``key`` (or one number when ``scalar``)."""
    from ..tomlfile import get_number

    full = f"{prefix}.{key}"
    low, high, hint = _CURVE_LIMITS[key]
    raw = table[key]
    if scalar and not isinstance(raw, list):
        v = get_number(doc, table, key, prefix, problems, positive=positive, low=low, high=high, unit_hint=hint)
        return None if v is None else [v] * (length or 1)
    ok = isinstance(raw, list) and len(raw) > 0 and (length is None or len(raw) == length)
    out: list[float] = []
    for v in raw if ok else ():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or abs(v) > 1e300 or not math.isfinite(v):
            ok = False  # (abs first: math.isfinite overflows on an integer beyond the float range)
        elif not low <= v <= high or (positive and v <= 0):
            problems.add(doc.path, f"value {v:g} is implausible: expected {'above' if positive else 'at least'} {low:g} and at "
                         f"most {high:g}{hint}", doc.line_of(full), full)
            return None
        else:
            out.append(float(v))
    if not ok:
        what = f"a list of {length} finite numbers (as many as mach)" if length else "a non-empty list of finite numbers"
        problems.add(doc.path, f"must be {what}{' or one number' if scalar else ''}, got {raw!r}"[:200], doc.line_of(full), full)
        return None
    return out


def load_prior_tables(path: str | Path | None) -> dict[str, Any]:
    """The ``[curves.<coefficient>]`` tables of a prior file (empty without a file), checked.

    Each table needs ``mach`` and ``value`` (lists of the same length) and ``width`` (a
    positive number or a list as long); the optional keys are those of :func:`curve_prior`.

    Raises
    ------
    InputError
        Listing every problem with file, line, key and rule.
    """
    from ..errors import ProblemCollector
    from ..tomlfile import TomlDocument, get_number

    if path is None:
        return {}
    doc = TomlDocument(path)
    problems = ProblemCollector()
    for key in doc.data:
        if key != "curves":
            problems.add(doc.path, "unknown key; a prior file holds [curves.<coefficient>] tables", doc.line_of(key), key)
    curves = doc.data.get("curves", {})
    if not isinstance(curves, Mapping):
        problems.add(doc.path, "must be a table of [curves.<coefficient>] tables", doc.line_of("curves"), "curves")
        curves = {}
    for c, table in curves.items():
        pre = f"curves.{c}"
        if c not in COEFFICIENTS:
            problems.add(doc.path, f"unknown coefficient; known: {', '.join(COEFFICIENTS)}", doc.line_of(pre), pre)
            continue
        if not isinstance(table, Mapping):
            problems.add(doc.path, "must be a table with mach, value and width", doc.line_of(pre), pre)
            continue
        doc.check_keys(problems, table, CURVE_KEYS, pre)
        for key in ("mach", "value", "width"):
            if key not in table:
                problems.add(doc.path, "required key is missing", doc.line_of(pre), f"{pre}.{key}")
        if "source" in table and not isinstance(table["source"], str):
            problems.add(doc.path, "must be a string", doc.line_of(f"{pre}.source"), f"{pre}.source")
        if "xcg_from_nose_m" in table and c != "Cma":
            problems.add(doc.path, "applies to Cma curves only (the static moment is moved to the reference c.g.)",
                         doc.line_of(f"{pre}.xcg_from_nose_m"), f"{pre}.xcg_from_nose_m")
        mach = _curve_numbers(doc, table, "mach", pre, problems, length=None, scalar=False) if "mach" in table else None
        if mach is not None:
            if "value" in table:
                _curve_numbers(doc, table, "value", pre, problems, length=len(mach), scalar=False)
            if "width" in table:
                _curve_numbers(doc, table, "width", pre, problems, length=len(mach), scalar=True, positive=True)
        for key in ("alpha_t_deg", "xcg_from_nose_m", "correlation_mach", "min_relative_width", "uncorrelated_fraction"):
            if key in table:
                low, high, hint = _CURVE_LIMITS[key]
                get_number(doc, table, key, pre, problems, positive=key == "xcg_from_nose_m", low=low, high=high, unit_hint=hint)
    problems.raise_if_any()
    return dict(curves)


def aero_prior(campaign, *, priors: str | Path | Mapping[str, Any] | None = "auto",
               envelope: FlightEnvelope | None = None) -> AeroPrior:
    """The aerodynamic prior of a campaign: defaults, then every curve of the prior file.

    Parameters
    ----------
    priors : "auto", path, mapping of curve tables, or None
        "auto" reads :func:`prior_file` of the vehicle (if any); None uses the defaults only.
    """
    vehicle = campaign.vehicle
    aero = vehicle.aero
    env = envelope or FlightEnvelope.of_campaign(campaign)
    prior = default_aero_prior(aero, env)
    if priors is None:
        return prior
    tables = load_prior_tables(prior_file(vehicle)) if priors == "auto" else (
        dict(priors) if isinstance(priors, Mapping) else load_prior_tables(priors))
    for coefficient, table in tables.items():
        prior = curve_prior(prior, aero, vehicle, coefficient, table, env)
    return prior


__all__ = ["CURVE_KEYS", "CURVE_MIN_RELATIVE_WIDTH", "CURVE_UNCORRELATED_FRACTION", "TERM_WIDTH_FACTOR", "AeroPrior",
           "FlightEnvelope", "aero_prior", "coefficient_design", "curve_prior", "default_aero_prior", "load_prior_tables",
           "prior_file", "transfer_cma_to_reference"]
