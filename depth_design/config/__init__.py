"""A whole design as parameters, and its TOML file.

* :mod:`.config` — :class:`Config`: one frozen, validated section per TOML table
  (each section defined beside what it parametrises; the control structures'
  sections from their registry);
* :mod:`.toml` — reading and writing the file, one to one, unknown keys refused.

The sections are re-exported here, so that ``from depth_design.config import
Vehicle`` finds them where a configuration is written.
"""

from ..control.cascade import Cascade
from ..control.lqi import Lqi
from ..control.reference import ReferenceModel
from ..control.settings import FEEDBACKS, Controller
from ..estimation.kalman import Kalman
from ..model.faults import Faults
from ..model.scenario import DISCRETIZATIONS, Scenario
from ..model.sensors import Sensor
from ..model.vehicle import Vehicle
from .config import CORE_SECTIONS, SECTIONS, Config
from .toml import (
    config_from_dict,
    config_from_toml,
    config_to_dict,
    config_to_toml,
    load_config,
    save_config,
)

__all__ = [
    "CORE_SECTIONS",
    "DISCRETIZATIONS",
    "FEEDBACKS",
    "SECTIONS",
    "Cascade",
    "Config",
    "Controller",
    "Faults",
    "Kalman",
    "Lqi",
    "ReferenceModel",
    "Scenario",
    "Sensor",
    "Vehicle",
    "config_from_dict",
    "config_from_toml",
    "config_to_dict",
    "config_to_toml",
    "load_config",
    "save_config",
]
