"""The schedule checked at its design points and between them: :func:`check_schedule`.

On a grid ``refine`` times finer than the design points (:func:`~.frozen.schedule_speeds`),
each speed's design model carries, frozen there, the **scheduled** design (its parameters
interpolated at that speed) and the **fixed-gain** design (the design point nearest the
configuration's speed, :func:`~.frozen.fixed_schedule`, held at every speed). Both fly the
filter and the shaped reference on the design model at that speed: they differ in their
gains alone. Every loop of both (continuous, discrete, estimator_loop) has its stability,
gain margins both ways and phase margin computed at once for the whole grid
(:func:`~depth_design.analysis.stacked_margins.stacked_design_margins`, defined as
:func:`~depth_design.analysis.margins.loop_margins` defines them).

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.scheduling.design import design_schedule
>>> cfg = Config().with_(controller={"structure": "lqi"})
>>> sched = design_schedule(cfg, [8.0, 12.0], design="lqr").config
>>> chk = check_schedule(sched, refine=2)
>>> chk.fine.tolist(), sorted(chk.worst()["scheduled"])
([8.0, 10.0, 12.0], ['continuous', 'discrete', 'estimator_loop'])
>>> best_fixed_speed(sched, refine=2) in (8.0, 12.0)
True
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.gate import CriterionResult, GateResult, GateThresholds
from ..analysis.requirements import MarginRequirements, margin_shortfalls
from ..analysis.stacked_margins import StackedMargins, stacked_design_margins
from ..config.config import Config
from ..config.schedule import Schedule
from ..core.records import json_number
from ..core.validation import InstanceOf, Interval, IntInterval, Optional, checked
from ..system.models import LoopModels, build_models
from . import tables
from .frozen import DESIGNS, fixed_schedule, frozen_config, schedule_speeds
from .speed import config_speed

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ScheduleCheck", "best_fixed_speed", "check_schedule", "frozen_grid"]

_CONFIG = InstanceOf(Config, "a Config")


def frozen_grid(
    config: Config, speeds: Sequence[float] | np.ndarray, schedule: Schedule | None = None
) -> list[LoopModels]:
    """The models of the design frozen at each of ``speeds`` (``schedule``: interpolate this
    table instead of the configuration's, e.g. the fixed-gain one)."""
    out: list[LoopModels] = []
    for u in np.asarray(speeds, dtype=float):
        cfg = frozen_config(config, float(u), schedule=schedule)
        out.append(build_models(cfg, out[-1] if out else None))
    return out


@dataclass(frozen=True, eq=False)
class ScheduleCheck:
    """Frozen-speed margins of the scheduled and the fixed-gain design (:func:`check_schedule`).

    Attributes
    ----------
    speeds : ndarray
        The design points [m/s].
    fine : ndarray
        The grid the margins are computed on [m/s].
    fixed_speed : float
        The design point whose design is held as the fixed-gain one [m/s].
    margins : dict
        ``{"scheduled" | "fixed": {loop: StackedMargins}}``, entry ``i`` at ``fine[i]``.
    wall_time_s : float
        Time the check took [s].
    """

    speeds: np.ndarray
    fine: np.ndarray
    fixed_speed: float
    margins: dict[str, dict[str, StackedMargins]]
    wall_time_s: float

    def worst(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Per design and loop: whether it is stable at every speed, the lowest upper gain
        margin, the lower gain margin nearest 0 dB, the lowest phase margin, each with the
        speed where it occurs (``None``: no such crossover at any speed)."""
        out: dict[str, dict[str, dict[str, Any]]] = {}
        for design, loops in self.margins.items():
            out[design] = {}
            for key, m in loops.items():
                row: dict[str, Any] = {
                    "stable_everywhere": bool(np.all(m.stable)),
                    "unstable_speeds": [float(u) for u in self.fine[~m.stable]],
                }
                for label, values, pick in (
                    ("gm_upper_db", m.gm_upper_db, np.argmin),
                    ("gm_lower_db", m.gm_lower_db, np.argmax),
                    ("pm_deg", m.pm_deg, np.argmin),
                ):
                    finite = np.isfinite(values)
                    if not finite.any():
                        row[label] = {"value": None, "speed_m_s": None}
                        continue
                    idx = np.flatnonzero(finite)
                    i = int(idx[pick(values[finite])])
                    row[label] = {"value": float(values[i]), "speed_m_s": float(self.fine[i])}
                out[design][key] = row
        return out

    def gate(self, thresholds: MarginRequirements | None = None) -> GateResult:
        """The requirements applied to the scheduled design over the whole fine grid, loop
        by loop (``schedule.<loop>``): stable at every speed, the lowest upper and the
        nearest lower gain margin, the lowest phase margin, each with its speed (judged by
        :func:`~depth_design.analysis.requirements.margin_shortfalls`)."""
        t = thresholds or GateThresholds()
        checks: list[CriterionResult] = []
        for key, row in self.worst()["scheduled"].items():
            name = f"schedule.{key}"
            ok = row["stable_everywhere"]
            where = ", ".join(f"{u:g}" for u in row["unstable_speeds"][:5])
            checks.append(CriterionResult(
                name, "stable", ok, None, None, 0.0 if ok else math.inf,
                f"{name}: stable {'ok' if ok else 'FAILED'}: "
                + ("at every speed of the grid" if ok else f"unstable at {where} m/s"),
            ))  # fmt: skip
            gms = [(abs(row[k]["value"]), row[k]["speed_m_s"]) for k in ("gm_upper_db",
                   "gm_lower_db") if row[k]["value"] is not None]  # fmt: skip
            size = {k: math.inf if row[k]["value"] is None else abs(row[k]["value"])
                    for k in ("gm_upper_db", "gm_lower_db", "pm_deg")}  # fmt: skip
            short = margin_shortfalls(  # stability: whether every speed is stable, not by how much
                t, stability_excess=-math.inf if ok else math.inf, gm_upper_db=size["gm_upper_db"],
                gm_lower_db=-size["gm_lower_db"], pm_deg=size["pm_deg"],
            )  # fmt: skip
            for criterion, (value, speed), shortfall, threshold, unit in (
                ("gain_margin", min(gms) if gms else (math.inf, None), float(short.gain),
                 t.min_gm_db, " dB"),
                ("phase_margin", (abs(row["pm_deg"]["value"]), row["pm_deg"]["speed_m_s"])
                 if row["pm_deg"]["value"] is not None else (math.inf, None), short.pm,
                 t.min_pm_deg, "°"),
            ):  # fmt: skip
                passed = ok and shortfall <= 0
                at = "" if speed is None else f" at {speed:g} m/s"
                checks.append(CriterionResult(
                    name, criterion, passed, value, threshold,
                    0.0 if passed else (math.inf if not ok else shortfall),
                    f"{name}: {criterion} {'ok' if passed else 'FAILED'}: worst "
                    f"{value:.4g}{unit}{at} over the grid, needs ≥ {threshold:g}{unit}",
                ))  # fmt: skip
        return GateResult(tuple(checks), t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the grids, the worst figures, and every margin at every speed."""
        per = {
            d: {
                k: {
                    "stable": [bool(s) for s in m.stable],
                    "gm_upper_db": [json_number(v) for v in m.gm_upper_db],
                    "gm_lower_db": [json_number(v) for v in m.gm_lower_db],
                    "pm_deg": [json_number(v) for v in m.pm_deg],
                    "stability_index": [json_number(v) for v in m.stability_index],
                }
                for k, m in loops.items()
            }
            for d, loops in self.margins.items()
        }
        return {
            "design_speeds_m_s": self.speeds.tolist(),
            "fine_speeds_m_s": self.fine.tolist(),
            "fixed_speed_m_s": self.fixed_speed,
            "worst": self.worst(),
            "margins": per,
            "wall_time_s": self.wall_time_s,
        }

    def _repr_html_(self) -> str:
        return tables.schedule_check_html(self)

    def plot(self) -> Figure:
        """GM up, GM down and PM against speed, per loop, scheduled against fixed (the
        design points marked by vertical lines, unstable speeds by crosses)
        (:func:`~.figures.schedule_check_figure`)."""
        from .figures import schedule_check_figure

        return schedule_check_figure(self)


@checked(
    config=_CONFIG,
    refine=IntInterval(1, 1000),
    fixed_speed=Optional(Interval(0.0, None, "neither")),
    points_per_decade=Optional(IntInterval(1, 10_000)),
)
def check_schedule(
    config: Config,
    refine: int = 10,
    fixed_speed: float | None = None,
    *,
    points_per_decade: int | None = None,
    grids: dict[str, list[LoopModels]] | None = None,
) -> ScheduleCheck:
    """Frozen-speed margins of the scheduled design and of the fixed-gain one, on the grid
    ``refine`` times finer than the design points (see the module).

    Parameters
    ----------
    config : Config
        A configuration with a ``[schedule]``.
    refine : int
        How much finer than the design points the grid is.
    fixed_speed : float, optional
        The fixed-gain design is the design point nearest this speed (default the
        configuration's speed).
    points_per_decade : int, optional
        The margins' frequency grid (default the analysis layer's).
    grids : dict, optional
        ``{"scheduled": models, "fixed": models}`` on the fine grid, when already built
        (:func:`frozen_grid`).

    Returns
    -------
    ScheduleCheck

    Raises
    ------
    ConfigError
        Without a schedule, or when the vehicle cannot trim at a speed of the grid.
    """
    t0 = time.perf_counter()
    speeds, fine = schedule_speeds(config, refine)
    fixed = fixed_schedule(config, fixed_speed)
    u_fixed = float((fixed.points or ((config_speed(config),),))[0][0])
    if grids is None:
        grids = {"scheduled": frozen_grid(config, fine), "fixed": frozen_grid(config, fine, fixed)}
    margins = {d: stacked_design_margins(grids[d], points_per_decade) for d in DESIGNS}
    return ScheduleCheck(speeds, fine, u_fixed, margins, time.perf_counter() - t0)


@checked(config=_CONFIG, refine=IntInterval(1, 1000))
def best_fixed_speed(
    config: Config, refine: int = 10, *, points_per_decade: int | None = None
) -> float:
    """The design point whose gains, held at every speed of the fine grid, keep the best
    worst case: the best fixed-gain design of the schedule.

    Each design point's design is frozen at every speed of the grid (as the fixed-gain
    design of :func:`check_schedule`) and ranked by, in order: stable at every speed on
    every loop; the largest lowest ``|PM|`` over the loops and speeds; the largest lowest
    upper gain margin. Ties go to the slower design point. The module's example, on the
    schedule it checks, finds it.
    """
    speeds, fine = schedule_speeds(config, refine)
    best, best_key = float(speeds[0]), None
    for u in speeds:
        grid = frozen_grid(config, fine, fixed_schedule(config, float(u)))
        margins = stacked_design_margins(grid, points_per_decade)
        key = (
            all(bool(np.all(m.stable)) for m in margins.values()),
            min(float(np.min(np.abs(m.pm_deg))) for m in margins.values()),
            min(float(np.min(m.gm_upper_db)) for m in margins.values()),
        )
        if best_key is None or key > best_key:
            best, best_key = float(u), key
    return best
