"""A campaign's figures: the metrics' histograms, the fan of depth responses, the margins.

Each function takes a :class:`~depth_design.campaigns.results.MonteCarloResult` and
returns a :class:`matplotlib.figure.Figure` (matplotlib is imported when a figure is
drawn, not with this module). A run's number no axis can draw (not finite, or beyond
:data:`~depth_design.core.drawable.DRAW_LIMIT`: a diverged run) is left out and
counted in the label or title.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..analysis.batch_margins import gain_margin_db, margins_figure
from ..core.drawable import drawable, off_scale_note, off_scale_reason, with_note

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .results import MonteCarloResult

__all__ = [
    "HISTOGRAM_METRICS",
    "campaign_margins_figure",
    "fan_figure",
    "histograms_figure",
    "montecarlo_figures",
]

#: The metrics of :func:`histograms_figure`, in its order.
HISTOGRAM_METRICS = (
    "tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
    "estimation.theta.rmse", "control.saturated_fraction", "filter.mean_nis",
)  # fmt: skip


def montecarlo_figures(result: MonteCarloResult) -> dict[str, Figure]:
    """The campaign's figures by file stem: histograms, the fan of depth responses,
    margins (the PID's), NEES/NIS (``MonteCarloResult.plot``)."""
    figs = {"histograms": histograms_figure(result), "fan": fan_figure(result)}
    if result.margin_summary is not None:
        figs["margins"] = campaign_margins_figure(result)
    for name, test in result.consistency.items():
        figs[f"consistency_{name}"] = test.plot(result.signals.t)
    return figs


def campaign_margins_figure(result: MonteCarloResult) -> Figure:
    """:meth:`MarginsBatch.plot` of the runs' loops, from the three columns it draws."""
    runs = result.runs
    return margins_figure(
        "continuous", gain_margin_db(runs.column("margin:gm")),
        runs.column("margin:pm_deg"), runs.column("margin:stable"),
    )  # fmt: skip


def histograms_figure(result: MonteCarloResult) -> Figure:
    """A histogram of six metrics over the runs; each counts in its label the runs
    it does not draw (a metric not finite or beyond
    :data:`~depth_design.core.drawable.DRAW_LIMIT`: a diverged run)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    dropped = False
    for ax, name in zip(axes, HISTOGRAM_METRICS, strict=True):
        shown, off = drawable(result.per_run.get(name, np.zeros(0)))
        v = shown[~off]
        if v.size:
            ax.hist(v, bins=min(50, max(5, v.size // 10)), color="C0")
            ax.axvline(float(np.mean(v)), color="C3", lw=1.0)
        note = off_scale_note(off, "runs", reason=False)
        dropped |= bool(note)
        ax.set(xlabel=with_note(name, note), ylabel="runs")
        ax.grid(True, alpha=0.3)
    vary = ", ".join(i.describe() for i in result.vary) or "noise seeds only"
    why = f"not drawn: {off_scale_reason()}" if dropped else ""
    fig.suptitle(with_note(f"{result.n} runs ({vary})", why))
    return fig


def fan_figure(result: MonteCarloResult) -> Figure:
    """Percentiles of the sampled runs' depth; the steps at which a run's depth is not
    drawable (a diverged run) leave it out of the percentiles, counted in the title."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4), layout="constrained")
    ax = fig.subplots()
    signals = result.signals
    t = signals.t[result.sample_index]
    z, off = drawable(result.depth_samples)
    with warnings.catch_warnings():  # a step at which no run is drawable: a gap
        warnings.simplefilter("ignore", RuntimeWarning)
        q = np.nanpercentile(z, [5, 25, 50, 75, 95], axis=0)
    ax.fill_between(t, q[0], q[4], color="C0", alpha=0.2, label="5–95 %")
    ax.fill_between(t, q[1], q[3], color="C0", alpha=0.4, label="25–75 %")
    ax.plot(t, q[2], color="C0", lw=1.0, label="median")
    ax.plot(signals.t, signals.z_ref, "k--", lw=1.0, label="z reference")
    shown = "" if len(z) == result.n else f" (the first {len(z)})"
    note = off_scale_note(off, "samples of the runs' depth")
    title = with_note(f"Depth of {result.n} runs{shown}", note)
    ax.set(xlabel="time [s]", ylabel="z [m]", title=title)
    ax.invert_yaxis()
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig
