"""bayesaero: aerodynamic coefficients with honest uncertainty from free-flight range data.

The public API below re-exports the lower layers (vehicle and aero descriptions,
campaigns, dynamics, engine, simulate, predict). The layers, what each owns and the import
rule that CI checks are in docs/ARCHITECTURE.md.

>>> import bayesaero as ba
>>> plan = ba.load_plan(ba.builtin_plan_path("basic-finner"))
>>> campaign = ba.simulate(plan, seed=0)
>>> cases = [ba.FlightCase.from_trial(t, campaign.vehicle) for t in campaign.trials.values()]
>>> solution = ba.solve(cases, campaign.truth, sensitivities=True)
"""

from .aero import COEFFICIENTS, AeroDescription, CoefficientTable
from .atmosphere import Atmosphere
from .campaign import Campaign, Trial, load_campaign, validate_campaign, write_campaign
from .dynamics import INITIAL_STATE_NAMES, STATES, FlightConstants
from .engine import RK4, FlightCase, Solution, TrialSolution, gaussian_loglik, solve
from .errors import BayesaeroError, InputError, IntegrationError, Problem
from .predict import load_coefficients, predict, truth_states
from .simulate import Plan, builtin_plan_path, load_plan, simulate, simulate_to
from .vehicle import MassProperties, Vehicle, available_vehicles, load_vehicle

__version__ = "0.1.0"

__all__ = [
    "COEFFICIENTS", "INITIAL_STATE_NAMES", "RK4", "STATES", "AeroDescription", "Atmosphere", "BayesaeroError",
    "Campaign", "CoefficientTable", "FlightCase", "FlightConstants", "InputError", "IntegrationError",
    "MassProperties", "Plan", "Problem", "Solution", "Trial", "TrialSolution", "Vehicle", "available_vehicles",
    "builtin_plan_path", "gaussian_loglik", "load_campaign", "load_coefficients", "load_plan", "load_vehicle",
    "predict", "simulate", "simulate_to", "solve", "truth_states", "validate_campaign", "write_campaign",
]
