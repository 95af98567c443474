"""depth_design: control design for the depth loop of an underwater vehicle.

A linear 4-state plant (depth, pitch, pitch rate, rudder actuator), a saturated
PID with anti-windup and a Kalman filter, after the paper "Research and
Synthesis of Tracking Controllers for Dynamic Systems Using an Integrated PID
and Kalman Filter Approach", with the tools to check it.

Examples
--------
>>> import depth_design as dd
>>> cfg = dd.Config()
>>> cfg.vehicle.u0, cfg.controller.kp, cfg.scenario.discretization
(10.0, 1.2, 'euler')
"""

from .config import Config, Controller, Faults, Kalman, Scenario, Sensor, Vehicle
from .configio import config_from_toml, config_to_toml, load_config, save_config
from .errors import ConfigError, OutputExistsError
from .loop import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "Config",
    "ConfigError",
    "Controller",
    "Faults",
    "Kalman",
    "OutputExistsError",
    "Scenario",
    "Sensor",
    "SimulationResult",
    "Vehicle",
    "config_from_toml",
    "config_to_toml",
    "load_config",
    "save_config",
    "simulate",
]
