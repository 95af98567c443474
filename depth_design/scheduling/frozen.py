"""A scheduled design frozen at one speed: :func:`frozen_config`, :func:`schedule_speeds`.

A configuration with a ``[schedule]`` is a design at every speed of its table's range.
Frozen at speed ``U`` it is an ordinary configuration: the design model at ``U``
(:func:`~.speed.at_speed`) and every scheduled parameter interpolated at ``U``
(:meth:`~depth_design.config.schedule.Schedule.values`; the LQI's gain ``lqi.K`` among
them, so the frozen LQI flies the interpolated gain). The written schedule's own
sections are the design frozen at the configuration's speed (:func:`~.speed.config_speed`),
so a command that reads the sections alone flies that design.

Examples
--------
>>> from depth_design.config import Config
>>> cfg = Config().with_(schedule={"points": ((8.0, 1.0, 0.3, 0.3), (12.0, 2.0, 0.5, 0.3))})
>>> f = frozen_config(cfg, 9.0)
>>> f.vehicle.u0, f.controller.kp, round(f.controller.ki, 12)
(9.0, 1.25, 0.35)
>>> frozen_config(cfg).controller.kp  # at the configuration's speed, vehicle.u0 = 10 m/s
1.5
>>> [s.tolist() for s in schedule_speeds(cfg, refine=2)]
[[8.0, 12.0], [8.0, 10.0, 12.0]]
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..config.schedule import Schedule, schedule_columns
from ..core.errors import ConfigError
from ..core.validation import InstanceOf, Interval, IntInterval, Optional, checked
from .speed import at_speed, config_speed, refine_speeds

if TYPE_CHECKING:
    from ..system.models import LoopModels

__all__ = ["fixed_schedule", "frozen_config", "schedule_speeds", "scheduled_values", "with_values"]

_CONFIG = InstanceOf(Config, "a Config")
_NAME = re.compile(r"^(\w+)\.(\w+)(?:\[(\d+)\])?$")
#: The two designs a check or a ramp compares: the schedule, and the fixed gains of one speed.
DESIGNS = ("scheduled", "fixed")


def _split(name: str) -> tuple[str, str, int | None]:
    m = _NAME.match(name)
    if m is None:  # pragma: no cover - the names come from schedule_columns
        raise ConfigError(f"not a scheduled parameter name: {name!r}")
    return m.group(1), m.group(2), None if m.group(3) is None else int(m.group(3))


@checked(config=_CONFIG)
def with_values(config: Config, values: Mapping[str, float]) -> Config:
    """``config`` with each ``section.key`` (or ``section.key[i]``) of ``values`` set.

    A vector key that is unset (the LQI's ``K``) is made from its elements, which must then
    all be given.

    Examples
    --------
    >>> with_values(Config(), {"controller.kp": 2.0, "kalman.q_diag[3]": 1e-3}).kalman.q_diag
    (0.0001, 1e-05, 1e-05, 0.001)
    """
    changes: dict[str, dict[str, Any]] = defaultdict(dict)
    vectors: dict[tuple[str, str], dict[int, float]] = defaultdict(dict)
    for name, value in values.items():
        section, key, index = _split(name)
        if index is None:
            changes[section][key] = float(value)
        else:
            vectors[(section, key)][index] = float(value)
    for (section, key), elements in vectors.items():
        current = getattr(config.section(section), key)
        vec = list(current) if current is not None else [None] * (max(elements) + 1)
        for i, v in elements.items():
            vec[i] = v
        if any(v is None for v in vec):
            raise ConfigError(f"{section}.{key} is unset: every element must be scheduled")
        changes[section][key] = tuple(vec)
    return config.with_(**changes)


def scheduled_values(config: Config, models: LoopModels | None = None) -> dict[str, float]:
    """The values of the scheduled parameters (:func:`schedule_columns`) of a design, the
    LQI's gain as its law flies it (``models``: the design's, built here when not given).

    Examples
    --------
    >>> scheduled_values(Config())
    {'controller.kp': 1.2, 'controller.ki': 0.4, 'controller.kd': 0.35}
    """
    name = config.controller.structure
    out: dict[str, float] = {}
    law_gain: np.ndarray | None = None
    for column in schedule_columns(name):
        section, key, index = _split(column)
        value = getattr(config.section(section), key)
        if index is not None:
            if value is None:  # the LQI's gain, from the weights: as the law computes it
                if law_gain is None:
                    from ..system.models import build_models

                    m = build_models(config) if models is None else models
                    law_gain = np.asarray(m.law.K, dtype=float)  # type: ignore[attr-defined]
                value = law_gain
            value = value[index]
        out[column] = float(value)
    return out


@checked(config=_CONFIG, speed=Optional(Interval(0.0, None, "neither")))
def fixed_schedule(config: Config, speed: float | None = None) -> Schedule:
    """The fixed-gain design of a schedule: its design point nearest ``speed`` (default the
    configuration's speed), held at every speed (a table of that one row).

    Raises
    ------
    ConfigError
        When ``config`` has no schedule.
    """
    sched = _require(config)
    u = config_speed(config) if speed is None else float(speed)
    points = sched.points or ()
    row = points[int(np.argmin(np.abs(sched.speeds - u)))]
    return replace(sched, points=(row,))


@checked(
    config=_CONFIG,
    speed=Optional(Interval(0.0, None, "neither")),
    schedule=Optional(InstanceOf(Schedule, "a Schedule")),
)
def frozen_config(
    config: Config, speed: float | None = None, *, schedule: Schedule | None = None
) -> Config:
    """The scheduled design frozen at ``speed`` [m/s] (default the configuration's speed,
    :func:`~.speed.config_speed`): the design model at that speed and the scheduled
    parameters interpolated there.

    Parameters
    ----------
    config : Config
        A configuration with a ``[schedule]`` (without one, the design model alone is
        moved to ``speed``).
    speed : float, optional
        The frozen speed [m/s].
    schedule : Schedule, optional
        Interpolate this table instead of ``config.schedule`` (e.g. :func:`fixed_schedule`);
        the result keeps ``config``'s own ``[schedule]``.

    Returns
    -------
    Config
        A configuration every command accepts; its ``[schedule]`` is kept, so freezing it
        again at the same speed gives it back.

    Raises
    ------
    ConfigError
        When the nonlinear vehicle cannot trim at ``speed``.
    """
    sched = config.schedule if schedule is None else schedule
    sched.check_structure(config.controller.structure)
    u = config_speed(config) if speed is None else float(speed)
    out = at_speed(config, u)
    if sched.active:
        out = with_values(out, sched.values(config.controller.structure, u))
    return out


@checked(config=_CONFIG, refine=IntInterval(1, 1000))
def schedule_speeds(config: Config, refine: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The design points' speeds and the grid ``refine`` times finer [m/s] (the design
    points among its speeds, :func:`~.speed.refine_speeds`).

    Raises
    ------
    ConfigError
        When ``config`` has no schedule.
    """
    speeds = _require(config).speeds
    return speeds, refine_speeds(speeds, refine)


def _require(config: Config) -> Schedule:
    config.schedule.check_structure(config.controller.structure)
    if not config.schedule.active:
        raise ConfigError(
            "the configuration has no [schedule] (schedule.points is empty); "
            "write one with depth-design schedule"
        )
    return config.schedule
