"""Output-error estimation: the single fit and the multiple fit of thesis 3.5.

::

    from bayesaero.fit import SingleFit, MultipleFit
    from bayesaero.pipeline import run_fit
    single = SingleFit().fit(campaign)            # per trial: x0 + tabular coefficients
    multiple = MultipleFit(single=single).fit(campaign)
    multiple.estimates_, multiple.sd_, multiple.status_, multiple.correlation_
    run_fit("campaigns/bf", "multiple", "results/bf")   # estimates.json + predictions + figures

Modules: :mod:`.residuals` (weighted residuals, analytic block Jacobian, envelope
penalty, the least-squares driver; the trial data, launch direction, parameter layout and
``estimates.json`` schema come from :mod:`bayesaero.problem`), :mod:`.first_guess`
(starts from the raw signals), :mod:`.single`, :mod:`.multiple`, :mod:`.uncertainty`
(Cramer-Rao bounds, "not determined"), :mod:`.derived` (CNa eq. 4.3, stability, costs),
:mod:`.results` (``estimates.json``, :func:`fit_campaign`).
"""

from .derived import CNaPair, TrialStability, cna_curve, cna_from_cg_pairs, stability_along, trial_costs
from .first_guess import FirstGuess, first_guess
from .multiple import MultipleFit, default_parameters, project_tabular
from .residuals import EnvelopePenalty, OutputError
from .results import fit_campaign
from .single import SingleFit, TrialFit
from .uncertainty import DETERMINED, NOT_DETERMINED, Uncertainty, cramer_rao

__all__ = [
    "CNaPair", "DETERMINED", "EnvelopePenalty", "FirstGuess", "MultipleFit", "NOT_DETERMINED",
    "OutputError", "SingleFit", "TrialFit", "TrialStability", "Uncertainty", "cna_curve",
    "cna_from_cg_pairs", "cramer_rao", "default_parameters", "first_guess", "project_tabular",
    "fit_campaign", "stability_along", "trial_costs",
]
