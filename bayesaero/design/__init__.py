"""Experiment design: which shots to fire next (thesis 3.2, admissible experiments).

A layer after :mod:`bayesaero.identifiability`: candidates (launch conditions a range can
produce, :mod:`.candidates`) are simulated at the current estimate and scored by the
Fisher information they add to the existing campaign, from the same engine sensitivities
as the identifiability analysis (:mod:`.information`, the only module that calls it);
D- and A-optimal criteria and predicted sds of targets (:mod:`.criteria`), averaged over
posterior draws; greedy selection and the existing trials' contributions
(:mod:`.run`, ``bayesaero design``); tables and the coverage figure (:mod:`.report`).
It reads a fit or a posterior from their files and never imports ``fit`` or ``bayes``.
"""

from .candidates import Candidate, CandidateSet, load_candidates
from .criteria import CRITERIA, Target, parse_targets
from .run import Estimate, estimate_from_fit, estimate_from_posterior, estimate_from_truth, run_design

__all__ = ["CRITERIA", "Candidate", "CandidateSet", "Estimate", "Target", "estimate_from_fit",
           "estimate_from_posterior", "estimate_from_truth", "load_candidates", "parse_targets", "run_design"]
