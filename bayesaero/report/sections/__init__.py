"""The sections of ``bayesaero report`` (registered on import; see :mod:`bayesaero.report.document`).

Page order (``order``): campaign 10, flights 20, coefficients 30, estimates table 40,
identifiability 50, fit 60, posterior 70, sensitivity 80, leave-one-out 82, design 85,
provenance 100. A new kind of results folder is one function decorated with
:func:`~bayesaero.report.document.folder_section` in a module imported here.
"""

from . import campaign, coefficients, results  # noqa: F401

__all__ = ["campaign", "coefficients", "results"]
