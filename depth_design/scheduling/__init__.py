"""Gain scheduling over forward speed.

* :mod:`.speed` — the design model at a speed (the nonlinear vehicle's linearisation, or
  the linear model scaled with speed), the speeds of ``--speeds`` and the finer grid;
* :mod:`.frozen` — a scheduled design frozen at one speed (:func:`frozen_config`), the
  schedule's speeds (:func:`schedule_speeds`), the fixed-gain design;
* :mod:`.design` — a design at each speed, and the ``[schedule]`` made of them;
* :mod:`.check` — the frozen-speed margins of the scheduled and the best fixed-gain design on
  a grid finer than the design points;
* :mod:`.ramp` — a speed ramp flown with the scheduled and the fixed-gain design.

The ``[schedule]`` section itself is :class:`depth_design.config.schedule.Schedule`.
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .check import ScheduleCheck, best_fixed_speed, check_schedule, frozen_grid
    from .design import DesignPoint, ScheduleDesign, design_schedule
    from .frozen import (
        fixed_schedule,
        frozen_config,
        schedule_speeds,
        scheduled_values,
        with_values,
    )
    from .ramp import RampComparison, RampRun, fly_ramp
    from .speed import (
        at_speed,
        config_speed,
        design_vehicle,
        parse_speeds,
        refine_speeds,
        scale_vehicle,
    )

__all__ = [
    "DesignPoint",
    "RampComparison",
    "RampRun",
    "ScheduleCheck",
    "ScheduleDesign",
    "at_speed",
    "best_fixed_speed",
    "check_schedule",
    "config_speed",
    "design_schedule",
    "design_vehicle",
    "fixed_schedule",
    "fly_ramp",
    "frozen_config",
    "frozen_grid",
    "parse_speeds",
    "refine_speeds",
    "scale_vehicle",
    "schedule_speeds",
    "scheduled_values",
    "with_values",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".check": ("ScheduleCheck", "best_fixed_speed", "check_schedule", "frozen_grid"),
        ".design": ("DesignPoint", "ScheduleDesign", "design_schedule"),
        ".frozen": (
            "fixed_schedule",
            "frozen_config",
            "schedule_speeds",
            "scheduled_values",
            "with_values",
        ),
        ".ramp": ("RampComparison", "RampRun", "fly_ramp"),
        ".speed": (
            "at_speed",
            "config_speed",
            "design_vehicle",
            "parse_speeds",
            "refine_speeds",
            "scale_vehicle",
        ),
    },
)
