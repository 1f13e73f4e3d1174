"""The stated line of fire as a pseudo-measurement of the launch direction.

A three-axis magnetometer cannot see a rotation about the Earth field and the radar sees
only the speed, so one combination of ``phi0, theta0, psi0`` (the line of flight turned
about ``H_E``) is fixed by gravity alone, and barely. The trial file states the gun's
direction (``[launch] elevation_deg, azimuth_deg``); the velocity's elevation ``gamma``
and azimuth ``chi`` at the start of free flight are measured by it with sd
:data:`LAUNCH_DIRECTION_SD_DEG`, independently per angle:

    gamma(x0) - elevation ~ N(0, sd^2),    wrap(chi(x0) - azimuth) ~ N(0, sd^2)

With alpha0 and beta0 seen in the yaw motion this ties the attitude and makes the
problem well posed, without affecting anything the sensors determine. The least-squares
fit adds the two as residual rows (:class:`LaunchDirection`), the posterior as a prior
term (:func:`launch_direction_logp`), the Laplace start of the sampler as a precision
(:meth:`LaunchDirection.precision`): one term, one sd.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..dynamics import body_velocity, euler_to_dcm_EB
from ..names import INITIAL_STATE_NAMES

#: 1-sigma of the flight-path elevation and azimuth at the start of free flight about the
#: gun's stated elevation and azimuth, deg. Why 0.5: the departure of the flight path
#: from the bore line (aerodynamic jump plus the gun's pointing error) of a
#: fin-stabilized range projectile is a fraction of a degree, so 0.5 deg states what the
#: range knows without claiming more; it is the value the posterior benchmarks
#: (benchmarks/bayes.json) were measured with, and the fit that starts and scales the
#: chains now has the same likelihood (it used 1 deg before; see docs/BAYES.md).
LAUNCH_DIRECTION_SD_DEG = 0.5
#: :data:`LAUNCH_DIRECTION_SD_DEG` in rad.
LAUNCH_DIRECTION_SD = math.radians(LAUNCH_DIRECTION_SD_DEG)

#: Components of x0 the launch direction depends on (alpha0, beta0, phi0, theta0, psi0).
_ANGLE_INDEX = tuple(INITIAL_STATE_NAMES.index(n) for n in ("alpha0", "beta0", "phi0", "theta0", "psi0"))


def flight_path_angles(x0: Sequence[Any], xp: Any = np) -> tuple[Any, Any]:
    """Elevation (up positive) and azimuth of the velocity of an initial state, rad.

    Parameters
    ----------
    x0 : sequence of 9
        Initial state in the order of :data:`~bayesaero.names.INITIAL_STATE_NAMES`;
        each entry may be an array (a batch of states) or a tensor.
    xp : module
        numpy or pytensor.tensor.
    """
    a, b, phi, th, psi = x0[1], x0[2], x0[6], x0[7], x0[8]
    u = body_velocity(1.0, a, b, xp)
    T = euler_to_dcm_EB(phi, th, psi, xp)
    v = [T[i][0] * u[0] + T[i][1] * u[1] + T[i][2] * u[2] for i in range(3)]
    return xp.arcsin(xp.clip(-v[2], -1.0, 1.0)), xp.arctan2(v[1], v[0])


def launch_deviation(x0: Sequence[Any], elevation: Any, azimuth: Any, xp: Any = np) -> tuple[Any, Any]:
    """Flight-path elevation and azimuth minus the gun's, rad; the azimuth wrapped to (-pi, pi]."""
    gamma, chi = flight_path_angles(x0, xp)
    d = chi - azimuth
    return gamma - elevation, xp.arctan2(xp.sin(d), xp.cos(d))


def launch_direction_logp(x0: Sequence[Any], elevation: Any, azimuth: Any, xp: Any = np,
                          sd: float = LAUNCH_DIRECTION_SD) -> Any:
    """Log density of the launch-direction term (both angles), elementwise over a batch.

    ``x0`` as in :func:`flight_path_angles`; ``elevation``, ``azimuth`` (rad) broadcast
    against its entries (one per trial).
    """
    de, da = launch_deviation(x0, elevation, azimuth, xp)
    return -0.5 * ((de / sd) ** 2 + (da / sd) ** 2) - 2.0 * math.log(sd) - math.log(2.0 * math.pi)


@dataclass(frozen=True)
class LaunchDirection:
    """The stated line of fire of one trial as two pseudo-measurements.

    Residuals ``launch_deviation(x0) / sd``: the least-squares form of
    :func:`launch_direction_logp` (``sum r^2 = -2 logp + const``).

    Attributes
    ----------
    elevation, azimuth : float
        Gun direction, rad.
    sd : float
        rad.
    """

    elevation: float
    azimuth: float
    sd: float = LAUNCH_DIRECTION_SD

    @classmethod
    def of_trial(cls, trial: Any, sd_deg: float = LAUNCH_DIRECTION_SD_DEG) -> "LaunchDirection":
        """The trial's ``[launch] elevation_deg, azimuth_deg`` with sd ``sd_deg`` (deg)."""
        return cls(math.radians(trial.launch.elevation_deg), math.radians(trial.launch.azimuth_deg), math.radians(sd_deg))

    def residual(self, x0: np.ndarray) -> np.ndarray:
        de, da = launch_deviation(np.asarray(x0, float), self.elevation, self.azimuth)
        return np.array([de, da]) / self.sd

    def residual_and_jacobian(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (2,) and d/dx0 (2, 9), the latter by central differences (a closed form of 5 angles)."""
        r = self.residual(x0)
        J = np.zeros((2, len(INITIAL_STATE_NAMES)))
        h = 1e-6
        for i in _ANGLE_INDEX:
            xp, xm = np.array(x0, float), np.array(x0, float)
            xp[i] += h
            xm[i] -= h
            J[:, i] = (self.residual(xp) - self.residual(xm)) / (2 * h)
        return r, J

    def precision(self, x0: np.ndarray) -> np.ndarray:
        """Gauss-Newton precision (9, 9) of the term at ``x0``: ``J^T J`` of the residuals."""
        _, J = self.residual_and_jacobian(x0)
        return J.T @ J


__all__ = ["LAUNCH_DIRECTION_SD", "LAUNCH_DIRECTION_SD_DEG", "LaunchDirection", "flight_path_angles",
           "launch_deviation", "launch_direction_logp"]
