"""The ``[schedule]`` section: a design's gains tabulated over forward speed, and their
interpolation.

A gain schedule is a table of design points, one row per speed: the speed [m/s], then
the value of every scheduled parameter of the configuration's structure
(``[controller] structure``), in the order of :func:`schedule_columns`. The scheduled
parameters are those the tuner designs for the structure (its search space, in linear
values, not log10) and, for the LQI, its command weight and its gain ``lqi.K`` (the
explicit gain of :class:`~depth_design.control.lqi.Lqi`), so that a design frozen at one
speed flies the interpolated gain rather than one recomputed from interpolated weights.

Between design points every parameter is interpolated on its own, linearly in speed
(``interpolation = "linear"``) or taken from the nearest design point (``"nearest"``);
outside the table the end rows are held. The machinery that designs the table and
checks it is :mod:`depth_design.scheduling`; this module is the section only.

Examples
--------
>>> schedule_columns("pid")
('controller.kp', 'controller.ki', 'controller.kd')
>>> s = Schedule(points=((1.0, 1.0, 0.1, 0.2), (2.0, 3.0, 0.3, 0.2)))
>>> s.active, s.speeds.tolist()
(True, [1.0, 2.0])
>>> s.values("pid", 1.25)
{'controller.kp': 1.5, 'controller.ki': 0.15, 'controller.kd': 0.2}
>>> Schedule(points=((2.0, 1.0), (1.0, 2.0)))
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: schedule.points must be None or a list of [speed, ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.registry import structure
from ..core.errors import ConfigError
from ..core.params import param
from ..core.validation import Events, OneOf, Optional, validate_dataclass

__all__ = ["INTERPOLATIONS", "SCHEDULE_DESIGNS", "Schedule", "SpeedTable", "schedule_columns"]

#: How a parameter is read between design points.
INTERPOLATIONS = ("linear", "nearest")
#: How the design points were made: the tuner at each speed, or (the LQI) the
#: configuration's weights kept and the gain recomputed by ``dlqr`` at each speed.
SCHEDULE_DESIGNS = ("tune", "lqr")

#: Parameters scheduled besides the tuner's search space, by structure: derived from it
#: (the cascade's pitch-command limit) or what the law is flown with (the LQI's gain).
_EXTRA_COLUMNS: dict[str, tuple[str, ...]] = {
    "cascade": ("cascade.theta_limit_deg",),
    "lqi": ("lqi.r", *(f"lqi.K[{i}]" for i in range(5))),
}


def schedule_columns(name: str) -> tuple[str, ...]:
    """The scheduled parameters of structure ``name`` (``section.key`` or ``key[i]``), in
    the order of a row of ``schedule.points`` after its speed.

    Raises
    ------
    ConfigError
        On a structure the registry does not list.

    Examples
    --------
    >>> schedule_columns("lqi")[-6:]
    ('lqi.r', 'lqi.K[0]', 'lqi.K[1]', 'lqi.K[2]', 'lqi.K[3]', 'lqi.K[4]')
    """
    space = structure(name).search_space()
    names = tuple(n.removeprefix("log10:") for n in space.names)
    return names + _EXTRA_COLUMNS.get(name, ())


@dataclass(frozen=True)
class SpeedTable(Events):
    """A table of rows ``[speed, value, …]``: speeds > 0 and strictly increasing, every row
    of one width (at least :attr:`min_columns`), every entry a finite float.

    Rows of ordered events like :class:`~depth_design.core.validation.Events`' (the first
    column orders them), but of any one width: ``width`` is not a row width here.
    """

    width: int = 0
    column_names: tuple[str, ...] = ("speed", "value", "...")
    min_columns: int = 2  # a speed and one value

    def describe(self) -> str:
        return (
            "a list of [speed, value, ...] rows of finite floats, one width (≥ 2), "
            "speeds > 0 and strictly increasing"
        )

    def check(self, name: str, value: Any) -> tuple[tuple[float, ...], ...]:
        rows = self.float_rows(name, value, lambda n: n >= self.min_columns)
        if len({len(r) for r in rows}) > 1:
            raise self.fail(name, rows)
        for i, row in enumerate(rows):
            if row[0] <= 0.0 or (i and row[0] <= rows[i - 1][0]):
                raise self.fail(name, rows)
        return rows

    def invalid_examples(self) -> list[Any]:
        return [
            1.0, "x", [1.0, 2.0], [[1.0]], [[1.0, 2.0], [2.0, 1.0, 3.0]], [[math.nan, 1.0]],
            [[1.0, math.inf]], [[0.0, 1.0]], [[-1.0, 1.0]], [[2.0, 1.0], [1.0, 1.0]],
            [[1.0, 1.0], [1.0, 2.0]], [["1", 2.0]],
        ]  # fmt: skip


@dataclass(frozen=True)
class Schedule:
    """A gain schedule over forward speed (``[schedule]``).

    Attributes
    ----------
    points : tuple of rows, or None
        The design points: each row the speed [m/s] and the value of every parameter of
        :func:`schedule_columns` for ``[controller] structure`` (checked against the
        structure where the schedule is used: :meth:`check_structure`); ``None`` or empty:
        no schedule.
        The speed is ``[plant] speed`` for a nonlinear truth plant and ``[vehicle] u0``
        for the linear one.
    interpolation : {"linear", "nearest"}
        Between design points: linear in speed on each parameter, or the nearest design
        point's values. Outside the table the end rows are held.
    design : {"tune", "lqr"}
        How the points were designed: by the tuner at each speed, or (the LQI) with the
        configuration's weights and reference kept and the gain recomputed by ``dlqr`` at
        each speed (a label: it says what the table means, it changes no value).
    """

    points: tuple[tuple[float, ...], ...] | None = param(
        None, Optional(SpeedTable()), "design points: [speed, scheduled values...] rows", "m/s, …"
    )
    interpolation: str = param("linear", OneOf(INTERPOLATIONS), "between design points")
    design: str = param("tune", OneOf(SCHEDULE_DESIGNS), "how the design points were made")

    def __post_init__(self) -> None:
        validate_dataclass(self, "schedule")

    @property
    def active(self) -> bool:
        """Whether there is a schedule (at least one design point)."""
        return bool(self.points)

    @property
    def speeds(self) -> np.ndarray:
        """The design points' speeds [m/s] (empty without a schedule)."""
        return np.array([r[0] for r in self.points or ()], dtype=float)

    def check_structure(self, name: str) -> None:
        """Raise :class:`ConfigError` when the rows do not have a column for each of
        structure ``name``'s scheduled parameters (nothing to check without a schedule)."""
        if not self.points:
            return
        columns = schedule_columns(name)
        width = len(self.points[0])
        if width != len(columns) + 1:
            raise ConfigError(
                f"schedule.points must have {len(columns) + 1} columns for controller.structure "
                f"= {name!r} (speed, {', '.join(columns)}); got rows of {width}"
            )

    def table(self) -> np.ndarray:
        """The values, ``(n_points, n_columns)`` (the speeds left out)."""
        return np.array([r[1:] for r in self.points or ()], dtype=float)

    def values(self, name: str, speed: float) -> dict[str, float]:
        """Every scheduled parameter of structure ``name`` at ``speed`` [m/s], by the
        interpolation of :attr:`interpolation`.

        Raises
        ------
        ConfigError
            Without a schedule, or when the rows do not fit the structure.
        """
        if not self.points:
            raise ConfigError("schedule.points is empty: there is no schedule to interpolate")
        self.check_structure(name)
        s, table = self.speeds, self.table()
        u = float(speed)
        if self.interpolation == "nearest":
            row = table[int(np.argmin(np.abs(s - u)))]
        else:
            row = np.array([np.interp(u, s, table[:, j]) for j in range(table.shape[1])])
        return {c: float(v) for c, v in zip(schedule_columns(name), row, strict=True)}
