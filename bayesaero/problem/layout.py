"""The parameter vector of an estimation: shared aerodynamic parameters, then each trial's initial state.

Layout of ``theta``::

    [ aerodynamic parameters (shared by all trials) | free x0 of trial 1 | trial 2 | ... ]

An aerodynamic parameter is either a weight of the description (``"Cma0"``) or a linear
combination of weights given as ``{"dCma/dM": {"Cma1": 1.0, "Cma0": -0.4}}``, whose value
is a correction to the description (zero at the start): ``values = base + A (theta_aero -
theta_base)``. Initial states are named ``<trial>.<state>`` (:func:`x0_parameter`), the
names every results file, bound and identifiability column uses.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..aero import AeroDescription
from ..names import INITIAL_STATE_NAMES


def x0_parameter(trial_id: str, state: str) -> str:
    """Name of a trial's initial state in a parameter vector: ``"case1.V0"``."""
    return f"{trial_id}.{state}"


def split_x0_parameter(name: str) -> tuple[str, str] | None:
    """``(trial id, state)`` of an initial-state name, None for an aerodynamic parameter."""
    if "." not in name:
        return None
    tid, state = name.split(".", 1)
    return tid, state


class ParameterLayout:
    """Packing and unpacking of ``theta`` (module docstring).

    Parameters
    ----------
    aero : AeroDescription
        Its weights are the values of every weight that is not free (and the start).
    aero_free : sequence of str, or mapping name -> mapping
        Weight names, or linear combinations of weights (module docstring).
    trial_ids : sequence of str
    x0 : mapping trial id -> (9,)
        Start (and fixed values) of the initial states.
    x0_free : sequence of str or mapping trial id -> sequence
        Names of :data:`~bayesaero.names.INITIAL_STATE_NAMES` estimated (per trial).

    Attributes
    ----------
    A : ndarray (n_weights, n_aero)
        d values / d theta_aero.
    offsets : dict trial id -> int
        Column of each trial's first free initial state.
    x0_index : dict trial id -> ndarray of int
        Positions in x0 of each trial's free initial states.
    """

    def __init__(self, aero: AeroDescription, aero_free: Sequence[str] | Mapping[str, Mapping[str, float]],
                 trial_ids: Sequence[str], x0: Mapping[str, np.ndarray],
                 x0_free: Sequence[str] | Mapping[str, Sequence[str]] = INITIAL_STATE_NAMES):
        names = aero.parameter_names
        self.trial_ids = list(trial_ids)
        self.aero_free = list(aero_free)
        self.base_values = aero.vector.copy()
        self.A = np.zeros((len(names), len(self.aero_free)))
        if isinstance(aero_free, Mapping):
            for j, combo in enumerate(aero_free.values()):
                for w, factor in combo.items():
                    self.A[names.index(w), j] = float(factor)
            self.theta_base = np.zeros(len(self.aero_free))
        else:
            for j, n in enumerate(self.aero_free):
                self.A[names.index(n), j] = 1.0
            self.theta_base = self.base_values @ self.A
        self.base_x0 = {t: np.asarray(x0[t], float).copy() for t in self.trial_ids}
        if not isinstance(x0_free, Mapping):
            x0_free = {t: tuple(x0_free) for t in self.trial_ids}
        self.x0_free = {t: [n for n in INITIAL_STATE_NAMES if n in x0_free[t]] for t in self.trial_ids}
        self.x0_index = {t: np.array([INITIAL_STATE_NAMES.index(n) for n in v], dtype=int) for t, v in self.x0_free.items()}
        self.offsets: dict[str, int] = {}
        col = len(self.aero_free)
        for t in self.trial_ids:
            self.offsets[t] = col
            col += len(self.x0_free[t])
        self.n_parameters = col

    @property
    def n_aero(self) -> int:
        """Number of aerodynamic parameters (the shared columns)."""
        return len(self.aero_free)

    @property
    def names(self) -> list[str]:
        """Names of ``theta``: aerodynamic parameters, then ``<trial>.<x0 name>``."""
        out = list(self.aero_free)
        for t in self.trial_ids:
            out += [x0_parameter(t, n) for n in self.x0_free[t]]
        return out

    def pack(self, x0: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """``theta`` with the aerodynamic parameters at the start and the initial states ``x0`` (default the start)."""
        x0 = self.base_x0 if x0 is None else x0
        parts = [self.theta_base.copy()]
        for t in self.trial_ids:
            parts.append(np.asarray(x0[t], float)[self.x0_index[t]])
        return np.concatenate(parts)

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Full weight vector (order ``aero.parameter_names``) and every trial's initial state from ``theta``."""
        theta = np.asarray(theta, float)
        values = self.base_values + self.A @ (theta[: self.n_aero] - self.theta_base)
        x0 = {}
        for t in self.trial_ids:
            x = self.base_x0[t].copy()
            o = self.offsets[t]
            x[self.x0_index[t]] = theta[o: o + len(self.x0_index[t])]
            x0[t] = x
        return values, x0


__all__ = ["ParameterLayout", "split_x0_parameter", "x0_parameter"]
