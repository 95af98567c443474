"""The ``[controller]`` section: which structure runs, its command limit, what it is fed.

Every structure shares this section; its ``kp``, ``ki`` and ``kd`` are the
paper's PID's gains (:mod:`.pid`), the other structures keep their
parameters in sections of their own (:mod:`.registry`).

Examples
--------
>>> Controller().u_limit_deg, Controller().structure
(20.0, 'pid')
>>> Controller(structure="lqi", feedback="measurement")
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: controller.feedback must be 'estimate' or 'truth' ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.errors import ConfigError
from ..core.params import param
from ..core.validation import Interval, OneOf, validate_dataclass
from .base import FEEDBACKS
from .registry import STRUCTURES

__all__ = ["FEEDBACKS", "Controller"]

_REAL = Interval()


@dataclass(frozen=True)
class Controller:
    """The control structure, its command limit and feedback, and the PID's gains (eq. 11).

    Attributes
    ----------
    kp : float
        Proportional gain of the PID [rad/m].
    ki : float
        Integral gain of the PID [rad/(m·s)].
    kd : float
        Derivative gain of the PID [rad·s/m].
    u_limit_deg : float
        Symmetric limit on the rudder command ``delta_cmd`` [deg], in (0, 90).
    feedback : str
        Depth signal fed to the law: ``"estimate"`` (Kalman posterior, the
        paper's integrated scheme), ``"measurement"`` or ``"truth"``.
    structure : str
        The control structure the loop runs: ``"pid"`` (this section's gains),
        ``"cascade"`` (``[cascade]``) or ``"lqi"`` (``[lqi]``); the last two
        track the shaped state reference of ``[reference]``. The LQI feeds back
        the actuator angle, which no sensor measures: it needs ``feedback``
        ``"estimate"`` or ``"truth"``. See :mod:`depth_design.control.registry`.
    """

    kp: float = param(1.2, _REAL, "proportional gain", "rad/m")
    ki: float = param(0.4, _REAL, "integral gain", "rad/(m·s)")
    kd: float = param(0.35, _REAL, "derivative gain", "rad·s/m")
    u_limit_deg: float = param(
        20.0, Interval(0.0, 90.0, "neither"), "symmetric limit on delta_cmd", "deg"
    )
    feedback: str = param("estimate", OneOf(FEEDBACKS), "depth signal fed to the PID")
    structure: str = param("pid", OneOf(tuple(STRUCTURES)), "control structure the loop runs")

    def __post_init__(self) -> None:
        validate_dataclass(self, "controller")
        allowed = STRUCTURES[self.structure].feedbacks
        if self.feedback not in allowed:
            raise ConfigError(
                f"controller.feedback must be {' or '.join(map(repr, allowed))} with structure "
                f"{self.structure!r} (it feeds back the actuator angle, which is not measured); "
                f"got {self.feedback!r}"
            )

    @property
    def u_limit(self) -> float:
        """The command limit in radians."""
        return math.radians(self.u_limit_deg)
