"""A design at each speed, and the ``[schedule]`` made of them: :func:`design_schedule`.

At each speed ``U`` the configuration is moved to its design model at ``U``
(:func:`~.speed.at_speed`) and designed there, one of two ways (``design``):

``"tune"``
    the tuner (:func:`depth_design.tuning.tune`) on that design model, under the margin
    requirements on every loop, with the structure's time-domain requirements;
``"lqr"``
    the LQI only: the configuration's weights, shaped reference and filter kept, and only
    what depends on the model redesigned — the gain ``K``, by ``dlqr`` on the filter's
    model at ``U``.

A speed at which the nonlinear vehicle cannot trim is an error before anything is
designed; a speed at which the tuner finds no candidate meeting the requirements is
skipped, its reason recorded (:class:`DesignPoint`), and the schedule is made of the
speeds that designed (an error when none did). The schedule's configuration is the
design frozen at the configuration's speed (:func:`~.frozen.frozen_config`).

Examples
--------
>>> from depth_design.config import Config
>>> cfg = Config().with_(controller={"structure": "lqi"})
>>> res = design_schedule(cfg, [8.0, 12.0], design="lqr")
>>> [p.status for p in res.points], res.config.schedule.speeds.tolist()
(['designed', 'designed'], [8.0, 12.0])
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.requirements import DEFAULT_MIN_GM_DB, DEFAULT_MIN_PM_DEG
from ..analysis.summary import design_margins
from ..config.config import Config
from ..config.schedule import INTERPOLATIONS, SCHEDULE_DESIGNS, Schedule, schedule_columns
from ..control.registry import structure as structure_of
from ..core.errors import ConfigError
from ..core.records import Record, json_number
from ..core.validation import InstanceOf, Interval, IntInterval, OneOf, Optional, checked
from ..system.models import build_models
from ..tuning.requirements import InfeasibleTuningError
from . import tables
from .frozen import frozen_config, scheduled_values
from .speed import at_speed

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..tuning.requirements import StepRequirements

__all__ = ["DesignPoint", "PointMargins", "ScheduleDesign", "design_schedule"]


@dataclass(frozen=True)
class PointMargins(Record):
    """One loop's margins at a design point (None: no such crossover, an infinite margin).

    Attributes
    ----------
    stable : bool
        Whether the closed loop is stable.
    gm_upper_db, gm_lower_db : float or None
        Gain margins up and down [dB].
    pm_deg : float or None
        Phase margin [deg].
    """

    stable: bool
    gm_upper_db: float | None
    gm_lower_db: float | None
    pm_deg: float | None


def _loop_summary(margins: dict[str, Any]) -> dict[str, PointMargins]:
    return {
        k: PointMargins(
            bool(m.stable),
            json_number(m.gm_upper_db),
            json_number(m.gm_lower_db),
            json_number(m.pm_deg),
        )
        for k, m in margins.items()
    }


@dataclass(frozen=True)
class DesignPoint:
    """One speed of the schedule's design.

    Attributes
    ----------
    speed : float
        [m/s].
    status : {"designed", "skipped"}
    values : dict of str to float
        The scheduled parameters designed there (empty when skipped).
    margins : dict of str to PointMargins
        Every loop's stability, gain margins up and down [dB] and phase margin [deg] on the
        design model at this speed (empty when skipped).
    wall_time_s : float
        Time the design took [s].
    reason : str
        Why it was skipped ("" when designed).
    vehicle : dict of str to float
        The design model at this speed (``u0, a1, a2, b1, tau_act``).
    """

    speed: float
    status: str
    values: dict[str, float]
    margins: dict[str, PointMargins]
    wall_time_s: float
    reason: str = ""
    vehicle: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "speed_m_s": self.speed,
            "status": self.status,
            "values": dict(self.values),
            "margins": {k: m.to_dict() for k, m in self.margins.items()},
            "wall_time_s": self.wall_time_s,
            "reason": self.reason,
            "vehicle": dict(self.vehicle),
        }


@dataclass(frozen=True, eq=False)
class ScheduleDesign:
    """The designs over speed and the schedule made of them (:func:`design_schedule`).

    Attributes
    ----------
    config : Config
        The schedule's configuration: ``[schedule]`` with the designed points, every other
        section the design frozen at the configuration's speed.
    points : tuple of DesignPoint
        Every speed asked for, designed or skipped.
    structure, design : str
        The structure and how the points were designed.
    wall_time_s : float
        Time of the whole design [s].
    """

    config: Config
    points: tuple[DesignPoint, ...]
    structure: str
    design: str
    wall_time_s: float

    @property
    def designed(self) -> tuple[DesignPoint, ...]:
        """The points that designed."""
        return tuple(p for p in self.points if p.status == "designed")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the structure, the design mode, the columns and every point."""
        return {
            "structure": self.structure,
            "design": self.design,
            "interpolation": self.config.schedule.interpolation,
            "columns": list(schedule_columns(self.structure)),
            "points": [p.to_dict() for p in self.points],
            "wall_time_s": self.wall_time_s,
        }

    def _repr_html_(self) -> str:
        return tables.schedule_design_html(self)

    def plot(self) -> Figure:
        """The scheduled parameters against speed, one panel each (the design points
        marked, the interpolation between them drawn on a fine grid)
        (:func:`~.figures.schedule_design_figure`)."""
        from .figures import schedule_design_figure

        return schedule_design_figure(self)


_SPEEDS = InstanceOf((list, tuple, np.ndarray), "a sequence of speeds")


@checked(
    config=InstanceOf(Config, "a Config"),
    speeds=_SPEEDS,
    structure=Optional(InstanceOf(str, "a str")),
    design=OneOf(SCHEDULE_DESIGNS),
    interpolation=OneOf(INTERPOLATIONS),
    min_gm_db=Interval(0.0, None, "left"),
    min_pm_deg=Interval(0.0, 90.0, "left"),
    seed=IntInterval(0, 2**32 - 1),
    maxiter=IntInterval(1, 100_000),
    popsize=Optional(IntInterval(2, 1000)),
)
def design_schedule(
    config: Config,
    speeds: Sequence[float] | np.ndarray,
    *,
    structure: str | None = None,
    design: str = "tune",
    interpolation: str = "linear",
    min_gm_db: float = DEFAULT_MIN_GM_DB,
    min_pm_deg: float = DEFAULT_MIN_PM_DEG,
    seed: int = 0,
    maxiter: int = 40,
    popsize: int | None = None,
    time_domain: StepRequirements | None = None,
    progress: Any = None,
) -> ScheduleDesign:
    """Design at each of ``speeds`` and tabulate the designs as a ``[schedule]``.

    Parameters
    ----------
    config : Config
        The vehicle, filter, sensors and scenario (and, for ``design = "lqr"``, the LQI's
        weights and reference); its own ``[schedule]`` is ignored.
    speeds : sequence of float
        The design points [m/s], increasing.
    structure : str, optional
        The structure (default ``[controller] structure``).
    design : {"tune", "lqr"}
        See the module.
    interpolation : {"linear", "nearest"}
        The schedule's interpolation.
    min_gm_db, min_pm_deg, seed, maxiter, popsize, time_domain
        The tuner's requirements and search (``design = "tune"``;
        :func:`depth_design.tuning.tune`).
    progress : callable, optional
        Called with one line after each speed.

    Returns
    -------
    ScheduleDesign

    Raises
    ------
    ConfigError
        On speeds that are not increasing and > 0, ``design = "lqr"`` for a structure
        other than the LQI, a speed at which the vehicle cannot trim, or no speed designed.
    """
    t_all = time.perf_counter()
    u = np.asarray(speeds, dtype=float).reshape(-1)
    if u.size == 0 or not np.all(np.isfinite(u)) or np.any(u <= 0) or np.any(np.diff(u) <= 0):
        raise ConfigError(f"design_schedule: speeds must be increasing and > 0; got {u.tolist()}")
    name = config.controller.structure if structure is None else structure
    structure_of(name, "design_schedule: structure")
    if design == "lqr" and name != "lqi":
        raise ConfigError(
            f"design_schedule: design 'lqr' keeps the weights and recomputes the LQI's gain: it "
            f"needs structure 'lqi'; got {name!r} (use design 'tune')"
        )
    base = replace(
        config, schedule=Schedule(), controller=replace(config.controller, structure=name)
    )
    if name == "lqi":
        base = replace(base, lqi=replace(base.lqi, K=None))  # the gain from the weights
    at = [at_speed(base, float(s)) for s in u]  # every trim first: fail before designing
    points: list[DesignPoint] = []
    for s, cfg in zip(u, at, strict=True):
        t0 = time.perf_counter()
        vehicle = {k: float(getattr(cfg.vehicle, k)) for k in ("u0", "a1", "a2", "b1", "tau_act")}
        try:
            designed, models = _design_at(
                cfg, name, design, min_gm_db, min_pm_deg, seed, maxiter, popsize, time_domain
            )
        except InfeasibleTuningError as exc:  # no candidate meets the requirements there
            points.append(
                DesignPoint(
                    float(s), "skipped", {}, {}, time.perf_counter() - t0, str(exc), vehicle
                )
            )
        else:
            values = scheduled_values(designed, models)
            margins = _loop_summary(design_margins(models))
            points.append(
                DesignPoint(
                    float(s), "designed", values, margins, time.perf_counter() - t0, "", vehicle
                )
            )
        if progress is not None:
            p = points[-1]
            progress(f"{p.speed:g} m/s: {p.status} in {p.wall_time_s:.2f} s {p.reason}".rstrip())
    done = [p for p in points if p.status == "designed"]
    if not done:
        raise ConfigError(
            "schedule: no speed designed; "
            + "; ".join(f"{p.speed:g} m/s: {p.reason}" for p in points)
        )
    columns = schedule_columns(name)
    rows = tuple((p.speed, *(p.values[c] for c in columns)) for p in done)
    sched = Schedule(points=rows, interpolation=interpolation, design=design)
    out = frozen_config(replace(base, schedule=sched))
    return ScheduleDesign(out, tuple(points), name, design, time.perf_counter() - t_all)


def _design_at(
    cfg: Config,
    name: str,
    design: str,
    min_gm_db: float,
    min_pm_deg: float,
    seed: int,
    maxiter: int,
    popsize: int | None,
    time_domain: Any,
) -> tuple[Config, Any]:
    """The design at one speed and its models."""
    if design == "lqr":
        return cfg, build_models(cfg)
    from ..tuning.search import tune

    res = tune(
        cfg,
        min_gm_db,
        min_pm_deg,
        seed=seed,
        structure=name,
        maxiter=maxiter,
        popsize=popsize,
        progress=False,
        time_domain=time_domain,
    )
    models = res.models if res.models is not None else build_models(res.config)
    return res.config, models
