"""What a fit puts in ``estimates.json``, and :func:`fit_campaign`, the fit of ``bayesaero fit``.

The schema, its reader and writer are :mod:`bayesaero.problem.estimates` (shared with
the Bayesian results and ``--init``). In a fit's document ``sd`` is ``null`` (and
``status`` "not determined", with a ``reason``) for what the data do not determine;
``correlation`` entries of such parameters are ``null``. Single fits: ``parameters`` is empty and each trial holds
``"coefficients": {"Cma": {"estimate", "sd", "status"}, ..., "Cma_cg": {...}}`` at its
mean Mach number (the correlation is block-diagonal over ``<trial>.<name>``).
``cost`` per trial: ``radar_per_sample`` is the thesis's ``J_i / N_i`` (tables 4.1-4.2,
(m/s)^2), ``magnetometer_per_sample`` the same on the magnetometer ((unit)^2), and the
``*_chi2_per_sample`` values the same in sigma units. Further keys: ``fixed`` (weights
not fitted, at their values), ``held`` (each of them with its value, where that value
came from, why it was held and the prior sd its bounds consider), ``determined`` (the
data-determined selection of ``--parameters determined``), ``envelope``, ``derived`` (CNa), ``notes``, ``iterations``
and ``provenance`` (command, package versions, seed, time: :mod:`bayesaero.provenance`).

Beside it :func:`fit_campaign` writes ``predictions/`` (a campaign folder of the fitted
signals at the measured time stamps, readable by ``bayesaero check``);
:func:`bayesaero.pipeline.run_fit` adds ``residuals/`` (per-trial measured/predicted/
residual figures, ``summary.json``, ``index.html``) and, for the multiple fit,
``coefficients.png`` and ``correlation.png`` (the report layer comes after this one).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from ..campaign import Campaign, load_campaign
from ..errors import InputError, IntegrationError, Problem
from ..names import INITIAL_STATE_NAMES
from ..problem import x0_parameter
from ..problem.estimates import ESTIMATES_FILE, SCHEMA, clean_json, write_estimates
from ..provenance import provenance
from .derived import cna_from_cg_pairs, stability_along
from .uncertainty import Uncertainty

#: The fits of ``bayesaero fit --strategy``.
STRATEGIES = ("single", "multiple")


def _correlation(unc: Uncertainty, names: Sequence[str] | None = None) -> dict:
    sub = unc if names is None else unc.subset(names)
    return {"names": list(sub.names), "matrix": sub.correlation}


def _provenance(command: str | None) -> dict:
    """The shared :func:`bayesaero.provenance.provenance`; ``seed`` is None (the fits draw no random numbers)."""
    return provenance(command, seed=None)


def _noise(data) -> dict:
    return {"radar_m_s": data.sigma_radar, "magnetometer": data.sigma_magnetometer,
            "radar_estimated": data.radar_noise_estimated, "magnetometer_estimated": data.magnetometer_noise_estimated}


def single_document(fit, campaign: Campaign, command: str | None = None) -> dict:
    """The ``estimates.json`` content of a fitted :class:`~bayesaero.fit.single.SingleFit`."""
    trials, noise, cost = {}, {}, {}
    names, blocks = [], []
    notes = []
    for tid, r in fit.results_.items():
        entry: dict[str, Any] = {"mach_mean": r.mach_mean, "alpha_t_mean_deg": r.alpha_t_mean_deg}
        for n in INITIAL_STATE_NAMES:
            entry[n] = r.uncertainty.entry(x0_parameter(tid, n))
        entry["coefficients"] = r.coefficients
        entry["converged"] = r.converged
        entry["n_iterations"] = r.n_iterations
        entry["stability"] = stability_along(r.solution, r.aero, campaign.trials[tid].model,
                                             campaign.trials[tid].atmosphere.density_kg_m3).summary()
        entry["first_guess"] = r.first_guess.as_dict()
        entry["envelope"] = r.envelope
        if r.uncertainty.note:
            entry["note"] = r.uncertainty.note
        trials[tid] = entry
        noise[tid] = _noise(r.data)
        cost[tid] = fit.cost_[tid]
        names += [x0_parameter(tid, n) if "." not in n else n for n in r.uncertainty.names]
        blocks.append(r.uncertainty.correlation)
        notes += [f"{tid}: {n}" for n in r.notes]
    corr = np.full((len(names), len(names)), 0.0)
    i = 0
    for b in blocks:
        k = b.shape[0]
        corr[i:i + k, i:i + k] = b
        i += k
    v = campaign.vehicle
    pairs = cna_from_cg_pairs(fit, v.diameter_m, shape=v.aero, xcg_ref_m=v.xcg_ref_from_nose_m)
    return clean_json({
        "schema": SCHEMA, "strategy": "single", "campaign": campaign.name, "vehicle": campaign.vehicle.name,
        "parameters": {}, "trials": trials, "correlation": {"names": names, "matrix": corr},
        "noise": noise, "cost": cost, "JN": sum(c["radar_per_sample"] for c in cost.values()),
        "converged": fit.converged_, "iterations": sum(fit.n_iterations_.values()),
        "shape": fit.shape,
        "derived": {"CNa": {"method": "thesis eq. 4.3 from pairs of single fits at two c.g. positions, moved to "
                                      "the pair's mean Mach number along the vehicle's nominal Cma",
                            "pairs": [p.as_dict() for p in pairs]}},
        "notes": notes, "provenance": _provenance(command),
    })


def multiple_document(fit, campaign: Campaign, command: str | None = None) -> dict:
    """The ``estimates.json`` content of a fitted :class:`~bayesaero.fit.multiple.MultipleFit`."""
    trials = {}
    for tid, s in fit.solutions_.items():
        x = s.states
        entry: dict[str, Any] = {"mach_mean": float(np.mean(x[:, 0])) / s.case.constants.a,
                                 "alpha_t_mean_deg": float(np.degrees(np.mean(
                                     np.arccos(np.clip(np.cos(x[:, 1]) * np.cos(x[:, 2]), -1, 1)))))}
        for n in INITIAL_STATE_NAMES:
            entry[n] = fit.entry(x0_parameter(tid, n))
        entry["stability"] = fit.stability_[tid]
        trials[tid] = entry
    fixed = {n: v for n, v in fit.values_.items() if n not in fit.parameters_}
    pairs = cna_from_cg_pairs(fit.single_, campaign.vehicle.diameter_m, shape=fit.aero_,
                              xcg_ref_m=campaign.vehicle.xcg_ref_from_nose_m)
    derived = {"CNa": {"curve": fit.cna_, "method_curve": "CD + CLa of the multiple fit (MODEL.md), delta method",
                       "pairs": [p.as_dict() for p in pairs],
                       "method_pairs": "thesis eq. 4.3 from pairs of single fits at two c.g. positions, moved to the "
                                       "pair's mean Mach number along the multiple fit's Cma"}}
    return clean_json({
        "schema": SCHEMA, "strategy": "multiple", "campaign": campaign.name, "vehicle": campaign.vehicle.name,
        "parameters": {n: fit.entry(n) for n in fit.parameters_}, "fixed": fixed, "held": fit.held_,
        "determined": fit.determined_.to_dict() if fit.determined_ is not None else None, "trials": trials,
        "correlation": _correlation(fit.uncertainty_),
        "noise": {t: _noise(d) for t, d in fit.data_.items()}, "cost": fit.cost_, "JN": fit.JN_,
        "converged": fit.converged_, "message": fit.message_, "iterations": fit.n_iterations_, "nfev": fit.nfev_,
        "rejected_proposals": fit.n_rejected_, "collinearity_index": fit.uncertainty_.collinearity_index,
        "reduced_chi2": fit.uncertainty_.reduced_chi2, "note": fit.uncertainty_.note,
        "envelope": fit.envelope_, "derived": derived, "notes": fit.notes_, "provenance": _provenance(command),
    })


def _parameter_list(parameters: str | Sequence[str] | None) -> list[str] | str | None:
    if parameters is None or parameters == "determined":
        return parameters
    if isinstance(parameters, str):
        return [p.strip() for p in parameters.split(",") if p.strip()]
    return list(parameters)


def fit_campaign(campaign_path_or_campaign: str | os.PathLike | Campaign, strategy: str, out_dir: str | os.PathLike,
                 parameters: str | Sequence[str] | None = None, *, solver=None, options: Mapping[str, Any] | None = None,
                 command: str | None = None) -> tuple[Any, dict, dict]:
    """Fit a campaign and write ``estimates.json`` and the predictions (no figures).

    Returns ``(fit, document, solutions)``; :func:`bayesaero.pipeline.run_fit` adds the
    figures (the report layer comes after this one).

    This is the job of ``bayesaero fit CAMPAIGN --strategy single|multiple --out DIR
    [--parameters ...]``; the caller decides whether ``out_dir`` may already hold files.

    Parameters
    ----------
    campaign_path_or_campaign : path or Campaign
    strategy : {"single", "multiple"}
    out_dir : path
        Created when missing.
    parameters : str or sequence, optional
        Multiple fit: weights (``"CD0,CD1,Cma0"``) or ``"determined"`` (the weights the
        data determine against their prior, the others held with their prior sd in the
        bounds); single fit: coefficients (``"CD,Cma,Cmq"``). Default: see :class:`~bayesaero.fit.multiple.MultipleFit`
        and :class:`~bayesaero.fit.single.SingleFit`.
    solver : RK4, optional
    options : mapping, optional
        Further keyword arguments of the fit class (``bounds``, ``x0``, ``start``, ...).
    command : str, optional
        Recorded in ``provenance``.

    Returns
    -------
    fit, document, solutions
        The fitted object, the ``estimates.json`` document, the solutions per trial.

    Raises
    ------
    InputError
        Unknown strategy or parameters, unusable trials, bounds that exclude the start.
    IntegrationError
        When even the start of a fit cannot be integrated.
    """
    from ..engine import RK4, Solution
    from ..predict import predicted_campaign
    from ..campaign import write_campaign
    from .multiple import MultipleFit
    from .single import SingleFit

    if strategy not in STRATEGIES:
        raise InputError(Problem("--strategy", f"must be one of {', '.join(STRATEGIES)}, got {strategy!r}", key="strategy"))
    campaign = campaign_path_or_campaign if isinstance(campaign_path_or_campaign, Campaign) else load_campaign(campaign_path_or_campaign)
    kw = dict(options or {})
    kw["solver"] = solver if solver is not None else RK4()
    names = _parameter_list(parameters)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if strategy == "single":
        if names == "determined":
            raise InputError(Problem("--parameters", "'determined' selects weights of the multiple fit; the single "
                                     "fit takes coefficients (CD,Cma,...)", key="parameters"))
        fit = SingleFit(names, **kw).fit(campaign)
        doc = single_document(fit, campaign, command)
        solutions = {t: r.solution for t, r in fit.results_.items()}
    else:
        fit = MultipleFit(names, **kw).fit(campaign)
        doc = multiple_document(fit, campaign, command)
        solutions = fit.solutions_
    write_estimates(out / ESTIMATES_FILE, doc)
    write_campaign(predicted_campaign(campaign, Solution(dict(solutions))), out / "predictions", overwrite=True)
    return fit, doc, solutions


class PosteriorStart(NamedTuple):
    """What the multiple fit gives the posterior (:func:`posterior_start`).

    Attributes
    ----------
    estimates : mapping or None
        The fit's ``estimates.json`` document when it starts (and scales) the posterior:
        its optimum, or its last iterate when it did not converge; None when the posterior
        starts from the vehicle's nominal weights.
    reason : str or None
        Why it does not start the posterior from a converged fit.
    fit : mapping
        The fit's document whenever the fit ran to its end, converged or not (empty when
        it raised).
    """

    estimates: Mapping[str, Any] | None
    reason: str | None
    fit: Mapping[str, Any]

    @property
    def origin(self) -> str:
        """Where the posterior starts: ``"least-squares fit"``, its last iterate, or the nominal weights."""
        if self.reason is None:
            return "least-squares fit"
        if self.estimates is not None:
            return f"last iterate of the least-squares fit ({self.reason})"
        return f"nominal weights ({self.reason})"

    @property
    def note(self) -> str | None:
        """The note of a job that does not start from a converged fit, or None."""
        if self.reason is None:
            return None
        where = "its last iterate" if self.estimates is not None else "the nominal weights"
        return f"{self.reason}: sampling started from {where}"


def posterior_start(fit: Callable[[], Mapping[str, Any]]) -> PosteriorStart:
    """Run the multiple fit that starts (and scales) a posterior, and say where it starts.

    The fit is only a start. A converged fit starts the posterior at its optimum. A fit
    that did not converge (its iteration limit, or a misfit above ``MISFIT_CHI2``) starts
    it at its last iterate, which is much nearer the posterior than the nominal weights
    (calibration replicates of the built-in Basic Finner at ``--prior-scale 0.4``: from
    the nominal weights, at log density about -2e9, the Laplace mode search stops within 2
    iterations). Calibration replicates do not go on from such a start
    (:class:`bayesaero.calibrate.replicate.FitNotConverged`). A fit whose start could not be integrated (a
    trial that tumbles from the automatic first guess) leaves the posterior to start from
    the vehicle's nominal weights (``bayesaero sample``; calibration replicates fail there too).

    Parameters
    ----------
    fit : callable
        Runs the fit and returns its ``estimates.json`` document.
    """
    try:
        doc = fit()
    except IntegrationError as exc:
        return PosteriorStart(None, f"the least-squares fit could not be integrated ({exc})", {})
    if not doc.get("converged"):
        return PosteriorStart(doc, "the least-squares fit did not converge", doc)
    return PosteriorStart(doc, None, doc)


__all__ = ["STRATEGIES", "fit_campaign", "multiple_document", "PosteriorStart", "posterior_start",
           "single_document"]
