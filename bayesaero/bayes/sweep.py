"""Prior-sensitivity studies: a sweep file of model variants, each re-estimated, compared.

A sweep file (TOML) lists variants of the campaign model; each changes the prior or the
likelihood, and the study reports how far every weight's posterior moves::

    # models/basic_finner/sweeps/prior_sensitivity.toml
    method = "laplace"        # or "nuts" (full sampling of every variant)
    seed = 0
    draws = 1000              # nuts: draws and tuning steps per chain, chains
    tune = 1000
    chains = 2
    baseline = "baseline"     # the variant the others are compared with (default: the first)

    [[variant]]
    name = "baseline"         # the defaults: vehicle prior file, envelope, hierarchy

    [[variant]]
    name = "cfd-wide"
    prior_width_scale = 2.0   # every aerodynamic prior sd times 2

    [[variant]]
    name = "no-cfd"
    priors = "none"           # default weakly informative priors only ("auto": the vehicle's file,
                              # or a path relative to the sweep file)

Variant keys (a fixed vocabulary, nothing is evaluated): ``name`` (letters, digits, ``-``,
``_``), ``priors``, ``prior_width_scale`` (> 0), ``likelihood`` ("normal", "student_t"),
``nu`` (> 0), ``hierarchical`` and ``envelope`` (booleans), ``noise`` ("auto", "fixed",
"estimate"), ``parameters`` (list of weight names).

:func:`compare` turns the variants' estimates into the study's result: per weight and
variant the shift of the posterior mean in baseline sds and the ratio of sds; a weight is
**prior-sensitive** when some variant moves it by more than :data:`SHIFT_LIMIT` baseline
sds or changes its sd by more than a factor :data:`SD_RATIO_LIMIT`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError, ProblemCollector
from ..tomlfile import TomlDocument

if TYPE_CHECKING:
    from ..campaign import Campaign

METHODS = ("laplace", "nuts")
TOP_KEYS = ("method", "seed", "draws", "tune", "chains", "baseline", "variant")
VARIANT_KEYS = ("name", "priors", "prior_width_scale", "likelihood", "nu", "hierarchical", "envelope", "noise",
                "parameters")
_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
#: A weight is prior-sensitive when a variant moves its mean by more than this many baseline sds ...
SHIFT_LIMIT = 0.5
#: ... or scales its sd by more than this factor (either way).
SD_RATIO_LIMIT = 1.5


@dataclass(frozen=True)
class Variant:
    """One model variant of a sweep: its name and the options it changes."""

    name: str
    priors: str | Path = "auto"
    prior_width_scale: float = 1.0
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    path: Path
    variants: tuple[Variant, ...]
    method: str = "laplace"
    seed: int = 0
    draws: int = 1000
    tune: int = 1000
    chains: int = 2
    baseline: str = ""

    def settings(self) -> dict[str, Any]:
        """Everything that determines the study's numbers (for resuming)."""
        return {"method": self.method, "seed": self.seed, "draws": self.draws, "tune": self.tune,
                "chains": self.chains, "baseline": self.baseline,
                "variants": [{"name": v.name, "priors": str(v.priors), "prior_width_scale": v.prior_width_scale,
                              **{k: v.options[k] for k in sorted(v.options)}} for v in self.variants]}


def _int(doc: TomlDocument, problems: ProblemCollector, data: Mapping[str, Any], key: str, default: int,
         low: int) -> int:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        problems.add(doc.path, f"must be an integer >= {low}", doc.line_of(key), key)
        return default
    return v


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file.

    Raises
    ------
    InputError
        Listing every problem with file, line, key and rule (unknown keys, wrong types,
        duplicate or missing names, non-positive scales, unknown methods).
    """
    doc = TomlDocument(path)
    data = doc.data
    problems = ProblemCollector()
    doc.check_keys(problems, data, TOP_KEYS)
    method = data.get("method", "laplace")
    if method not in METHODS:
        problems.add(doc.path, f"must be one of {', '.join(METHODS)}", doc.line_of("method"), "method")
        method = "laplace"
    seed = _int(doc, problems, data, "seed", 0, 0)
    draws = _int(doc, problems, data, "draws", 1000, 1)
    tune = _int(doc, problems, data, "tune", 1000, 0)
    chains = _int(doc, problems, data, "chains", 2, 1)
    raw = data.get("variant", [])
    if not isinstance(raw, list) or not raw or not all(isinstance(v, Mapping) for v in raw):
        problems.add(doc.path, "needs at least one [[variant]] table", doc.line_of("variant"), "variant")
        raw = []
    variants, names = [], set()
    for i, v in enumerate(raw):
        pre = f"variant.{i}"
        line = doc.line_of(f"variant.{i}") or doc.line_of("variant")

        def ln(key: str, i: int = i, line: int | None = line) -> int | None:
            return doc.line_of(f"variant.{i}.{key}") or line
        doc.check_keys(problems, v, VARIANT_KEYS, pre)
        name = v.get("name")
        if not isinstance(name, str) or not _NAME.match(name):
            problems.add(doc.path, "needs a name of letters, digits, '-' or '_' (it names the result folder)",
                         ln("name"), f"{pre}.name")
            continue
        if name in names:
            problems.add(doc.path, f"duplicate variant name {name!r}", ln("name"), f"{pre}.name")
        names.add(name)
        priors: str | Path = v.get("priors", "auto")
        if not isinstance(priors, str) or not priors:
            problems.add(doc.path, "must be 'auto', 'none' or a prior file path", ln("priors"), f"{pre}.priors")
            priors = "auto"
        elif priors not in ("auto", "none"):
            p = Path(priors)
            priors = p if p.is_absolute() else (Path(doc.path).parent / p)
            if not Path(priors).is_file():
                problems.add(doc.path, f"prior file {priors} does not exist", ln("priors"), f"{pre}.priors")
        scale = v.get("prior_width_scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0 < scale < 1e6):
            problems.add(doc.path, "must be a number > 0 (it multiplies every aerodynamic prior sd)", ln("prior_width_scale"),
                         f"{pre}.prior_width_scale")
            scale = 1.0
        options: dict[str, Any] = {}
        choices = {"likelihood": ("normal", "student_t"), "noise": ("auto", "fixed", "estimate")}
        for key, allowed in choices.items():
            if key in v:
                if v[key] not in allowed:
                    problems.add(doc.path, f"must be one of {', '.join(allowed)}", ln(key), f"{pre}.{key}")
                else:
                    options[key] = v[key]
        for key in ("hierarchical", "envelope"):
            if key in v:
                if not isinstance(v[key], bool):
                    problems.add(doc.path, "must be true or false", ln(key), f"{pre}.{key}")
                else:
                    options[key] = v[key]
        if "nu" in v:
            nu = v["nu"]
            if isinstance(nu, bool) or not isinstance(nu, (int, float)) or not (0 < nu < 1e6):
                problems.add(doc.path, "must be a number > 0 (Student-t degrees of freedom)", ln("nu"), f"{pre}.nu")
            else:
                options["nu"] = float(nu)
        if "parameters" in v:
            ps = v["parameters"]
            if not isinstance(ps, list) or not ps or not all(isinstance(x, str) for x in ps):
                problems.add(doc.path, "must be a list of weight names", ln("parameters"), f"{pre}.parameters")
            else:
                options["free"] = tuple(ps)
        variants.append(Variant(name, priors, float(scale), options))
    baseline = data.get("baseline", variants[0].name if variants else "")
    if variants and (not isinstance(baseline, str) or baseline not in names):
        problems.add(doc.path, f"must name one of the variants ({', '.join(sorted(names))})", doc.line_of("baseline"),
                     "baseline")
    problems.raise_if_any()
    return Sweep(Path(doc.path), tuple(variants), method, seed, draws, tune, chains, baseline)


def model_options(variant: Variant, campaign: Campaign) -> dict[str, Any]:
    """Keyword arguments of :func:`~bayesaero.bayes.build_model` for one variant.

    Raises
    ------
    InputError
        When ``parameters`` names weights the vehicle description does not have.
    """
    from ..errors import Problem
    from .priors import AeroPrior, aero_prior

    opts = dict(variant.options)
    free = opts.get("free")
    if free is not None:
        unknown = sorted(set(free) - set(campaign.vehicle.aero.parameter_names))
        if unknown:
            raise InputError(Problem(f"variant {variant.name}", f"unknown weights {', '.join(unknown)}; the vehicle "
                                                                f"has {', '.join(campaign.vehicle.aero.parameter_names)}",
                                     key="parameters"))
    priors = None if variant.priors == "none" else variant.priors
    if variant.prior_width_scale != 1.0:
        p = aero_prior(campaign, priors=priors)
        priors = AeroPrior(p.names, p.mean, p.cov * variant.prior_width_scale**2,
                           {n: f"{s} (sd x {variant.prior_width_scale:g})" for n, s in p.sources.items()})
    opts["priors"] = priors
    return opts


def _quantities(est: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """Sampled weights, then per pooled weight its pooling scale and per-model values."""
    out = {n: e for n, e in est["parameters"].items() if not e.get("fixed")}
    for n, h in (est.get("hierarchy") or {}).items():
        out[f"tau_{n}"] = h["tau"]
        out.update({f"{n}[{m}]": e for m, e in h["per_model"].items()})
    return out


def compare(estimates: Mapping[str, Mapping[str, Any]], baseline: str) -> dict[str, Any]:
    """Shifts of every sampled weight between variants, in baseline posterior sds.

    Besides the weights, the hierarchy's pooling scales (``tau_<p>``) and per-model
    values (``<p>[<model>]``) are compared, where the baseline has them.

    Parameters
    ----------
    estimates : mapping variant -> estimates.json content
    baseline : str

    Returns
    -------
    dict
        ``{"baseline", "parameters", "variants", "shift_sd": {variant: {weight}}, "sd_ratio":
        {...}, "prior_sensitive": [weights], "limits": {...}}``.
    """
    base = _quantities(estimates[baseline])
    names = [n for n, e in base.items() if e.get("sd")]
    shift, ratio = {}, {}
    for v, est in estimates.items():
        p = _quantities(est)
        shift[v] = {n: (p[n]["mean"] - base[n]["mean"]) / base[n]["sd"] for n in names if n in p}
        ratio[v] = {n: (p[n]["sd"] / base[n]["sd"]) if p[n].get("sd") else None for n in names if n in p}
    sensitive = sorted({n for v in estimates for n in names
                        if abs(shift[v].get(n, 0.0)) > SHIFT_LIMIT
                        or (ratio[v].get(n) is not None and not (1 / SD_RATIO_LIMIT <= ratio[v][n] <= SD_RATIO_LIMIT))})
    return {"baseline": baseline, "parameters": names, "variants": list(estimates), "shift_sd": shift,
            "sd_ratio": ratio, "prior_sensitive": [n for n in names if n in sensitive],
            "limits": {"shift_sd": SHIFT_LIMIT, "sd_ratio": SD_RATIO_LIMIT}}




def variant_task(args: Mapping[str, Any]) -> dict:
    """One variant of a sweep, as a task of :func:`bayesaero.parallel.run_many`.

    ``args``: ``campaign``, ``options`` (:func:`model_options` of the variant), ``init``
    (the start fit's ``estimates.json`` document of its free set, or None), ``method``,
    ``draws``, ``tune``, ``chains``, ``seed``, ``cores``, ``out_dir`` (the variant's
    folder: NUTS writes its sampling output and chain checkpoints there, so a worker
    needs that folder on a shared file system), ``provenance``.

    Returns the variant's ``estimates.json`` document. Inside a Dask worker (a daemonic
    process, which may not fork) NUTS samples its chains one after the other.
    """
    from .estimate import estimate_posterior

    _, _, est = estimate_posterior(args["campaign"], args["method"], init=args.get("init"), options=args["options"],
                                   draws=args["draws"], tune=args["tune"], chains=args["chains"], seed=args["seed"],
                                   cores=args.get("cores"), out_dir=args["out_dir"],
                                   provenance=args.get("provenance"))
    return est


__all__ = ["Sweep", "Variant", "compare", "load_sweep", "model_options", "variant_task"]
