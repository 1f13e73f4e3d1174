"""Simulation-based calibration of the Bayesian multiple fit (``bayesaero calibrate``).

Does a 90 % interval of the posterior hold the truth 90 % of the time on flights like a
plan's? Many replicates answer it (Talts et al. 2018; Modrák et al. 2023): each draws a
truth from the priors the model samples from, simulates the plan's trials with it,
estimates the campaign exactly as a user would (data check, least-squares start, Laplace
or NUTS) and records where the truth falls among the posterior draws. For a calibrated
method every rank is uniform and every interval covers at its level.

- :mod:`.truth`: the model's prior as arrays, exact draws from it, campaigns flown with them;
- :mod:`.replicate`: one replicate (the task of :func:`bayesaero.parallel.run_many`);
- :mod:`.run`: the run over replicates on Dask or serially, and ``calibration.json``.

It sits beside :mod:`bayesaero.design`, above the analyses, because a replicate chains
the fit and the posterior; the statistics that need ArviZ are in :mod:`bayesaero.bayes.sbc`,
the figures and the page in :mod:`bayesaero.report.calibration`.
"""

from .replicate import LOGLIK, METHODS, Quantity, ReplicateSpec, quantity_rows, run_replicate
from .run import CALIBRATION_FILE, run_calibration, summarize
from .truth import ReferencePrior, Truth, plan_truth, reference_prior, simulate_truth

__all__ = ["CALIBRATION_FILE", "LOGLIK", "METHODS", "Quantity", "ReferencePrior", "ReplicateSpec", "Truth",
           "plan_truth", "quantity_rows", "reference_prior", "run_calibration", "run_replicate", "simulate_truth",
           "summarize"]
