"""Bayesian inference: the engine likelihood as a pytensor Op, the hierarchical PyMC model,
sampling to an ArviZ DataTree, and posterior identifiability."""

from .model import build_model, model_info
from .op import CampaignLogLik
from .posterior import identifiability as posterior_identifiability
from .sample import sample

__all__ = ["CampaignLogLik", "build_model", "model_info", "posterior_identifiability", "sample"]
