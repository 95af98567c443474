"""The gain schedule's figures: the gains against speed, the frozen-speed margins, the ramp.

Each function takes a scheduling result and returns a
:class:`matplotlib.figure.Figure` (matplotlib is imported when a figure is drawn);
a margin that is infinite or undefined (an unstable speed) is left out of its curve,
and an unstable speed is marked by a cross.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..config.schedule import schedule_columns
from ..system.loops import LOOP_KEYS
from .frozen import DESIGNS

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .check import ScheduleCheck
    from .design import ScheduleDesign
    from .ramp import RampComparison

__all__ = ["ramp_figure", "schedule_check_figure", "schedule_design_figure"]


def schedule_check_figure(check: ScheduleCheck) -> Figure:
    """GM up, GM down and PM against speed, per loop, scheduled against fixed (the
    design points marked by vertical lines, unstable speeds by crosses)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 8), layout="constrained")
    ax = fig.subplots(3, len(LOOP_KEYS), sharex=True, squeeze=False)
    labels = (
        ("gm_upper_db", "GM up [dB]"),
        ("gm_lower_db", "GM down [dB]"),
        ("pm_deg", "PM [deg]"),
    )
    for j, key in enumerate(LOOP_KEYS):
        for i, (attr, label) in enumerate(labels):
            a = ax[i, j]
            for d, style in zip(DESIGNS, ("-", "--"), strict=True):
                m = check.margins[d][key]
                y = np.where(np.isfinite(getattr(m, attr)), getattr(m, attr), np.nan)
                a.plot(check.fine, y, style, label=d)
                bad = ~m.stable
                if bad.any():
                    a.plot(check.fine[bad], np.nan_to_num(y[bad]), "x", color="red")
            for s in check.speeds:
                a.axvline(s, color="0.85", lw=0.8, zorder=0)
            a.set_ylabel(label)
            if i == 0:
                a.set_title(key)
            if i == 2:
                a.set_xlabel("speed [m/s]")
    ax[0, 0].legend()
    fig.suptitle(
        f"Frozen-speed margins: scheduled vs fixed gains (design at {check.fixed_speed:g} m/s)"
    )
    return fig


def schedule_design_figure(design: ScheduleDesign) -> Figure:
    """The scheduled parameters against speed, one panel each (the design points
    marked, the interpolation between them drawn on a fine grid)."""
    from matplotlib.figure import Figure

    sched = design.config.schedule
    columns = schedule_columns(design.structure)
    s, table = sched.speeds, sched.table()
    fine = np.linspace(s[0], s[-1], 200) if s.size > 1 else s
    interp = np.array([list(sched.values(design.structure, u).values()) for u in fine])
    n = len(columns)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(3.2 * cols, 2.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).reshape(-1)
    for j, name in enumerate(columns):
        ax = axes[j]
        ax.plot(fine, interp[:, j], "-", color="C0")
        ax.plot(s, table[:, j], "o", color="C1")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("speed [m/s]", fontsize=8)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(
        f"{design.structure} gains against speed ({sched.interpolation} between design points)"
    )
    return fig


def ramp_figure(ramp: RampComparison) -> Figure:
    """Speed, depth and fin angle against time, both designs."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8), layout="constrained")
    ax = fig.subplots(4, 1, sharex=True)
    s = ramp.runs["scheduled"]
    ax[0].plot(s.t, s.speed, color="k")
    ax[0].set_ylabel("speed [m/s]")
    ax[1].plot(s.t, s.z_ref, color="0.5", label="reference")
    for d, style in zip(DESIGNS, ("-", "--"), strict=True):
        r = ramp.runs[d]
        ax[1].plot(r.t, r.z, style, label=d)
        ax[2].plot(r.t, r.z - r.z_ref, style, label=d)
        ax[3].plot(r.t, r.fin_deg, style, label=d)
    ax[1].invert_yaxis()
    ax[1].set_ylabel("depth [m]")
    ax[1].legend()
    ax[2].set_ylabel("depth error [m]")
    ax[3].set_ylabel("fin [deg]")
    ax[3].set_xlabel("t [s]")
    fig.suptitle(
        f"Speed ramp {ramp.speeds[0]:g} → {ramp.speeds[1]:g} m/s on {ramp.plant}: "
        f"scheduled vs fixed gains (design at {ramp.fixed_speed:g} m/s)"
    )
    return fig
