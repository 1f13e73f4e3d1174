"""The estimation problem shared by the identifiability analysis, the fit and the sampler.

Layer: after the engine, before :mod:`bayesaero.identifiability`, :mod:`bayesaero.fit`
and :mod:`bayesaero.bayes`, which never import each other and take from here what they
must agree on:

* :mod:`.data` — :class:`TrialData`, one trial's samples after free flight (the
  selection of :func:`bayesaero.engine.free_flight_samples`), masks and noise;
* :mod:`.launch` — the launch-direction pseudo-measurement and its one sd,
  :data:`LAUNCH_DIRECTION_SD_DEG`;
* :mod:`.layout` — :class:`ParameterLayout`, the vector of shared weights and per-trial
  initial states;
* :mod:`.estimates` — ``estimates.json``, its one reader and writer;
* :mod:`.transfer` — the c.g. transfer and calibre applied to each trial, stated
  (:func:`cg_transfer`, in ``check`` and every ``estimates.json``).

The Cmq envelope is typed and checked in the vehicle layer
(:class:`bayesaero.vehicle.Envelope`, ``vehicle.envelopes``), the c.g. offset there too
(:meth:`bayesaero.vehicle.Vehicle.cg_offset`, used with
:func:`bayesaero.stability.cma_at_cg`).
"""

from .data import MIN_MAGNETOMETER_SAMPLES, MIN_RADAR_SAMPLES, TrialData, difference_noise, trial_data
from .estimates import (ESTIMATES_FILE, SCHEMA, check_estimates, clean_json, initial_state_estimates,
                        parameter_estimates, parameter_sds, read_estimates, read_init, write_estimates)
from .launch import (LAUNCH_DIRECTION_SD, LAUNCH_DIRECTION_SD_DEG, LaunchDirection, flight_path_angles,
                     launch_deviation, launch_direction_logp)
from .layout import ParameterLayout, split_x0_parameter, x0_parameter
from .transfer import cg_transfer, cg_transfer_notes

__all__ = ["ESTIMATES_FILE", "LAUNCH_DIRECTION_SD", "LAUNCH_DIRECTION_SD_DEG", "MIN_MAGNETOMETER_SAMPLES",
           "MIN_RADAR_SAMPLES", "SCHEMA", "LaunchDirection", "ParameterLayout", "TrialData", "check_estimates",
           "clean_json", "difference_noise", "flight_path_angles", "initial_state_estimates", "launch_deviation",
           "launch_direction_logp", "cg_transfer", "cg_transfer_notes", "parameter_estimates", "parameter_sds", "read_estimates", "read_init",
           "split_x0_parameter", "trial_data", "write_estimates", "x0_parameter"]
