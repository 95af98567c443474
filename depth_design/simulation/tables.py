"""A run's, its metrics' and a batch's results as notebook HTML and text.

:func:`run_html` is the table a notebook shows for a
:class:`~depth_design.simulation.result.SimulationResult` (its errors, steps and
saturation), :func:`metrics_html` and :func:`metrics_text` those of its
:class:`~depth_design.simulation.metrics.RunMetrics` (with the filter's health),
:func:`batch_html` the one of a
:class:`~depth_design.simulation.batch_result.BatchResult` (the runs' metrics, the
diverged runs counted); :func:`run_caption` titles both the table and the run's
figure. Nothing is computed here: every number is the result's, a metric a diverged
run leaves undefined or infinite shown as ``—`` or ``∞``.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.simulation.loop import simulate
>>> short = {"duration": 2.0, "steps": [[0.5, 1.0]], "disturbance": []}
>>> r = simulate(Config().with_(scenario=short))
>>> run_caption(r)
'Closed-loop run: pid (kp 1.2, ki 0.4, kd 0.35), 2 s at ts = 0.02 s (euler), seed 0'
>>> run_html(r).count("<table")
3
>>> str(r.metrics()).splitlines()[0].split()
['error', 'MAE', 'RMSE', 'max', '|e|']
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.html import Mark, fmt_number, html_table

if TYPE_CHECKING:  # pragma: no cover
    from .batch_result import BatchResult
    from .metrics import RunMetrics
    from .result import SimulationResult

__all__ = [
    "BATCH_METRICS",
    "SIGNAL_UNITS",
    "batch_html",
    "metrics_html",
    "metrics_text",
    "run_caption",
    "run_html",
]

#: The units of the measured signals as tables and figures label them.
SIGNAL_UNITS = {"z": "m", "theta": "rad", "q": "rad/s"}

#: The metrics of :func:`batch_html`, in its order.
BATCH_METRICS = (
    "tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
    "control.saturated_fraction", "filter.mean_nees", "filter.mean_nis",
)  # fmt: skip


def run_caption(r: SimulationResult) -> str:
    """What the run is: the law and its gains, the duration, the sampling, the seed."""
    sc = r.config.scenario
    law = r.models.law.summary() if r.models is not None else ""
    return (
        f"Closed-loop run: {r.config.controller.structure} ({law}), {sc.duration:g} s at "
        f"ts = {sc.ts:g} s ({sc.discretization}), seed {r.config.sensor.seed}"
    )


def run_html(r: SimulationResult) -> str:
    """The run's tracking and estimation errors, its steps and its saturation
    (``SimulationResult._repr_html_``)."""
    m = r.metrics()
    return _metrics_tables(m, run_caption(r)) + html_table(["control"], [[_saturation(m)]])


def metrics_html(m: RunMetrics) -> str:
    """A run's metrics: the errors, the steps, the rudder's use and the filter's health
    (``RunMetrics._repr_html_``)."""
    health = Mark(_filter_line(m), not m.filter.diverging)
    return _metrics_tables(m) + html_table(["control", "filter"], [[_saturation(m), health]])


def metrics_text(m: RunMetrics) -> str:
    """A run's metrics as text: the errors, the steps, the rudder's use and the filter's
    health (``str(RunMetrics)``)."""
    parts = [_text_table(_ERROR_HEAD, _error_rows(m))]
    if m.steps:
        parts.append(_text_table(_STEP_HEAD, _step_rows(m)))
    parts.append(f"{_saturation(m).text}\n{_filter_line(m)}")
    return "\n\n".join(parts)


_ERROR_HEAD = ("error", "MAE", "RMSE", "max |e|")
_STEP_HEAD = ("step at", "size [m]", "rise 10–90 % [s]", "settling [s]", "overshoot [%]")


def _error_rows(m: RunMetrics) -> list[list[Any]]:
    return [
        [f"{block} {name} [{SIGNAL_UNITS[name]}]", s.mae, s.rmse, s.max_abs]
        for block, errors in (("tracking", m.tracking), ("estimation", m.estimation))
        for name, s in errors.items()
    ]


def _step_rows(m: RunMetrics) -> list[list[Any]]:
    return [
        [f"{s.t_step:g} s", s.size, s.rise_time, s.settling_time, s.overshoot_pct] for s in m.steps
    ]


def _metrics_tables(m: RunMetrics, caption: str = "") -> str:
    table = html_table(_ERROR_HEAD, _error_rows(m), caption=caption)
    return table + (html_table(_STEP_HEAD, _step_rows(m)) if m.steps else "")


def _saturation(m: RunMetrics) -> Mark:
    co = m.control
    return Mark(
        f"command saturated {100 * co.saturated_fraction:.1f} % of the run (longest "
        f"{co.longest_saturation_s:.2f} s)",
        co.saturated_fraction < 0.05,
    )


def _filter_line(m: RunMetrics) -> str:
    f = m.filter
    mean = "none" if f.mean_nis is None else f"{f.mean_nis:.2f}"
    return (
        f"filter mean NIS {mean} ({m.nis_dof} dof); {100 * f.above_fraction:.0f} % of "
        f"{f.window_s:g} s windows above the {100 * f.confidence:g} % bound; diverging: "
        f"{'YES' if f.diverging else 'no'}"
    )


def _text_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Columns padded to their widest cell: the first left-aligned, numbers right-aligned."""
    cells = [list(header), *([fmt_number(v) for v in row] for row in rows)]
    widths = [max(len(row[j]) for row in cells) for j in range(len(header))]
    return "\n".join(
        "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in cells
    )


def batch_html(b: BatchResult) -> str:
    """Mean, min and max of six metrics over the runs, the diverged runs counted in the
    caption (``BatchResult._repr_html_``); a metric no run defines is ``—``."""
    rows = []
    for name in BATCH_METRICS:
        v = b.metrics[name]
        with warnings.catch_warnings():  # a metric no run defines: NaN, shown as such
            warnings.simplefilter("ignore", RuntimeWarning)
            rows.append([name, float(np.nanmean(v)), float(np.nanmin(v)), float(np.nanmax(v))])
    return html_table(
        ["metric", "mean", "min", "max"], rows,
        caption=f"{len(b)} runs ({int(b.diverged.sum())} diverged)",
    )  # fmt: skip
