"""Bayesian inference: the engine likelihood as a pytensor Op, the hierarchical PyMC model,
sampling to an ArviZ DataTree, and posterior identifiability.

The same shape as the fit: :func:`build_model` returns a :class:`CampaignModel` (the PyMC
model and what its draws need afterwards); everything after sampling is a function of
that object and the draws. Modules, in the order they depend on each other:

- :mod:`.priors`, :mod:`.op`: the priors, the engine likelihood Op;
- :mod:`.model`: :func:`build_model`, :class:`CampaignModel`, the hierarchy's formulas;
- :mod:`.draws`: per-draw quantities (weights per trial, log-likelihood, log-prior terms,
  pooling scales, prior draws, envelope pressure, the model's groups of ``posterior.nc``,
  the sampler geometry: how far the draws are from the Gaussian they were whitened for);
- :mod:`.summary`: ``estimates.json``, R-hat/ESS diagnostics and the convergence verdict,
  CNa, coefficient bands over Mach (what the report draws);
- :mod:`.predictive`, :mod:`.laplace`, :mod:`.posterior`: posterior predictive, the
  Laplace approximation, posterior identifiability;
- :mod:`.sample`: the orchestration of NUTS (checkpointed chains, resume, the files);
  :mod:`.sweep`: prior-sensitivity studies; :mod:`.loo`: leave-one-trial-out (each trial
  predicted from the posterior of the others, scored, the odd one named).
"""

from .draws import whitened_geometry
from .laplace import laplace
from .model import CampaignModel, build_model
from .op import CampaignLogLik
from .posterior import identifiability as posterior_identifiability
from .sample import sample

__all__ = ["CampaignLogLik", "CampaignModel", "build_model", "laplace", "posterior_identifiability", "sample",
           "whitened_geometry"]
