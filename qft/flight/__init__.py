"""Nonlinear flight simulation of the QFT attitude design (thesis chapter 3 and section 5).

A flight spec (``specs/quadrotor.yaml``) names a QFT design spec; its controller
and prefilter are exported and the *exported discrete* filters fly a 6-DOF
nonlinear model for every case of the uncertainty family at once.

Modules, one concept each:

- :mod:`~qft.flight.model`: rigid body, motors, mixer, RK4, the per-case family arrays;
- :mod:`~qft.flight.controllers`: SOS filter bank, QFT attitude loop, ArduCopter-style cascade,
  position controllers;
- :mod:`~qft.flight.fuzzy`: the fuzzy PD controller of section 4.2;
- :mod:`~qft.flight.scenarios`: step, pendulum disturbance, square, wind;
- :mod:`~qft.flight.metrics`: MSE (eq. 22a), error average deviation (eq. 22b), step envelope;
- :mod:`~qft.flight.spec`: reading and validating a flight spec;
- :mod:`~qft.flight.run`: :func:`fly`, :func:`run_simulation`, :func:`render_simulation`.

Example
-------
>>> from qft.flight import run_simulation                       # doctest: +SKIP
>>> result = run_simulation("specs/quadrotor.yaml", "step")     # doctest: +SKIP
>>> result.passed, result.metrics["summary"]["worst_excursion"]  # doctest: +SKIP
(False, 0.0036...)
"""

from .controllers import FirmwareAttitude, SOSBank, cascade_position, fuzzy_position
from .fuzzy import RULES, FuzzyPD, memberships
from .metrics import STEP_TOLERANCE, StepEnvelope, error_average_deviation, mse, step_envelope
from .model import Vehicle6DOF, derivatives, family, rotation
from .run import (
           ATTITUDE_RATE_HZ,
           POSITION_RATE_HZ,
           RK4_STEP_S,
           SimulationResult,
           fly,
           render_simulation,
           run_scenario,
           run_simulation,
)
from .scenarios import SCENARIOS, disturbance_scenario, pendulum_torque, square_scenario, step_scenario, wind_force
from .spec import load_flight_spec, parse_flight_spec

__all__ = ["fly", "load_flight_spec", "parse_flight_spec", "step_envelope", "StepEnvelope", "SCENARIOS",
           "run_simulation", "render_simulation", "SimulationResult", "run_scenario", "RK4_STEP_S",
           "ATTITUDE_RATE_HZ", "POSITION_RATE_HZ", "STEP_TOLERANCE", "Vehicle6DOF", "family", "rotation",
           "derivatives", "SOSBank", "FirmwareAttitude", "fuzzy_position", "cascade_position", "FuzzyPD", "RULES",
           "memberships", "mse", "error_average_deviation", "pendulum_torque", "wind_force", "step_scenario",
           "disturbance_scenario", "square_scenario"]
