"""The gain schedule's results as notebook HTML.

The tables a notebook shows for a schedule's design over speed
(:class:`~depth_design.scheduling.design.ScheduleDesign`), its frozen-speed check
(:class:`~depth_design.scheduling.check.ScheduleCheck`) and the speed ramp
(:class:`~depth_design.scheduling.ramp.RampComparison`). They read the results'
fields and compute nothing; a margin that is infinite or undefined (an unstable
loop) is shown as such (``∞``, ``—``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from ..core.html import html_table
from ..system.loops import LOOP_KEYS
from .frozen import DESIGNS

if TYPE_CHECKING:  # pragma: no cover
    from .check import ScheduleCheck
    from .design import ScheduleDesign
    from .ramp import RampComparison

__all__ = ["ramp_html", "schedule_check_html", "schedule_design_html"]


def schedule_check_html(check: ScheduleCheck) -> str:
    """The worst margins over the fine speed grid, each loop, both designs
    (``ScheduleCheck._repr_html_``)."""
    rows = []
    worst = check.worst()
    for key in LOOP_KEYS:
        for d in DESIGNS:
            w = worst[d][key]
            rows.append(
                [
                    key,
                    d,
                    "yes" if w["stable_everywhere"] else "NO",
                    *(w[c]["value"] for c in ("gm_upper_db", "gm_lower_db", "pm_deg")),
                    w["pm_deg"]["speed_m_s"],
                ]
            )
    return html_table(
        [
            "loop",
            "design",
            "stable",
            "worst GM up dB",
            "worst GM down dB",
            "worst PM °",
            "at m/s",
        ],
        rows,
        caption=f"Frozen-speed margins over {check.fine[0]:g}–{check.fine[-1]:g} m/s "
        f"({check.fine.size} speeds); fixed-gain design: {check.fixed_speed:g} m/s",
    )


def schedule_design_html(design: ScheduleDesign) -> str:
    """Each design point: its status, time, worst phase margin and why it failed
    (``ScheduleDesign._repr_html_``)."""
    rows = [
        [
            p.speed,
            p.status,
            p.wall_time_s,
            min((m.pm_deg or math.inf) for m in p.margins.values()) if p.margins else "",
            p.reason,
        ]
        for p in design.points
    ]
    return html_table(
        ["speed m/s", "status", "time s", "worst PM °", "reason"],
        rows,
        caption=f"{design.structure} designed over speed ({design.design})",
    )


def ramp_html(ramp: RampComparison) -> str:
    """The ramp's figures, both designs side by side (``RampComparison._repr_html_``)."""
    figures = [ramp.runs[d].metrics for d in DESIGNS]
    rows: list[list[Any]] = [
        ["rmse_m", *(f.rmse_m for f in figures)],
        ["hold_rmse_m", *(f.hold_rmse_m for f in figures)],
        ["max_overshoot_pct", *(f.max_overshoot_pct for f in figures)],
        ["fin_rms_deg", *(f.fin_rms_deg for f in figures)],
        ["fin_travel_deg", *(f.fin_travel_deg for f in figures)],
        ["saturated_fraction", *(f.saturated_fraction for f in figures)],
    ]
    return html_table(
        ["", *DESIGNS],
        rows,
        caption=(f"Speed ramp {ramp.speeds[0]:g} → {ramp.speeds[1]:g} m/s on {ramp.plant}"),
    )
