"""The vehicle, its sampling, the scenario it flies and its sensors.

* :mod:`.vehicle` — the ``[vehicle]`` section and the linear 4-state model as a
  python-control state space;
* :mod:`.discretization` — its discretisation with :func:`control.c2d`;
* :mod:`.plant` — the truth plant the engines step (the linear model is its first
  implementation);
* :mod:`.stacked` — the same model over a stack of parameter sets, vectorised;
* :mod:`.scenario` — the ``[scenario]`` section and its sampled reference and disturbance;
* :mod:`.sensors` — the ``[sensor]`` section and a run's noise;
* :mod:`.faults` — the ``[faults]`` section and a run's fault plan.
"""

from .discretization import METHODS, DiscreteModel, discretize
from .faults import FaultLog, FaultPlan, Faults, fault_plan
from .plant import LinearPlant, Plant
from .scenario import Scenario, ScenarioSignals, scenario_signals
from .sensors import Sensor, draw_noise
from .vehicle import Vehicle, depth_tf, vehicle_ss

__all__ = [
    "METHODS",
    "DiscreteModel",
    "FaultLog",
    "FaultPlan",
    "Faults",
    "LinearPlant",
    "Plant",
    "Scenario",
    "ScenarioSignals",
    "Sensor",
    "Vehicle",
    "depth_tf",
    "discretize",
    "draw_noise",
    "fault_plan",
    "scenario_signals",
    "vehicle_ss",
]
