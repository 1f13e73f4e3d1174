"""Names of the model's states, below every layer that needs them.

The campaign reader checks a trial's ``[truth]`` block against
:data:`INITIAL_STATE_NAMES` and the dynamics integrates :data:`STATES`; keeping the names
here lets the campaign layer (which comes before the dynamics) use them without importing
the state equations.
"""

from __future__ import annotations

#: The 12 states, in order.
STATES: tuple[str, ...] = ("V", "alpha", "beta", "p", "q", "r", "phi", "theta", "psi", "xE", "yE", "zE")
#: States whose initial values are estimated (positions do not affect the outputs).
DYNAMIC_STATES: tuple[str, ...] = STATES[:9]
#: Names of the estimated initial conditions x0 (SI, rad), in the order of every x0 vector.
INITIAL_STATE_NAMES: tuple[str, ...] = tuple(f"{s}0" for s in DYNAMIC_STATES)
#: Units of the states, for labels and files.
STATE_UNITS = {"V": "m/s", "alpha": "rad", "beta": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s",
               "phi": "rad", "theta": "rad", "psi": "rad", "xE": "m", "yE": "m", "zE": "m"}

__all__ = ["DYNAMIC_STATES", "INITIAL_STATE_NAMES", "STATES", "STATE_UNITS"]
