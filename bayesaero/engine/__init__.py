"""Compiled forward model: generated numba kernels, the RK4 solver, named solutions."""

from .flight import FlightCase, free_flight_samples
from .solver import CHANNELS, RK4, Solution, TrialSolution, characteristic_rate, error_estimate, gaussian_loglik, loglik, solve

__all__ = ["CHANNELS", "RK4", "FlightCase", "Solution", "TrialSolution", "characteristic_rate", "error_estimate",
           "free_flight_samples", "gaussian_loglik", "loglik", "solve"]
