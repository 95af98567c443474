"""A run's and a batch's results as notebook HTML.

:func:`run_html` is the table a notebook shows for a
:class:`~depth_design.simulation.result.SimulationResult` (its errors, steps and
saturation), :func:`batch_html` the one of a
:class:`~depth_design.simulation.batch_result.BatchResult` (the runs' metrics, the
diverged runs counted); :func:`run_caption` titles both the table and the run's
figure. Nothing is computed here: every number is the result's, a metric a diverged
run leaves undefined or infinite shown as ``—`` or ``∞``.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design.config import Config
>>> from depth_design.simulation.loop import simulate
>>> cfg = Config()
>>> short = replace(cfg.scenario, duration=2.0, steps=((0.5, 1.0),), disturbance=())
>>> r = simulate(replace(cfg, scenario=short))
>>> run_caption(r)
'Closed-loop run: pid (kp 1.2, ki 0.4, kd 0.35), 2 s at ts = 0.02 s (euler), seed 0'
>>> run_html(r).count("<table")
3
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.html import Mark, html_table

if TYPE_CHECKING:  # pragma: no cover
    from .batch_result import BatchResult
    from .result import SimulationResult

__all__ = ["BATCH_METRICS", "batch_html", "run_caption", "run_html"]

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
    tr, es, co = m["tracking"], m["estimation"], m["control"]
    units = {"z": "m", "theta": "rad", "q": "rad/s"}
    rows: list[list[Any]] = [
        [f"tracking {k} [{units[k]}]", s["mae"], s["rmse"], s["max_abs"]] for k, s in tr.items()
    ]
    rows += [
        [f"estimation {k} [{units[k]}]", s["mae"], s["rmse"], s["max_abs"]] for k, s in es.items()
    ]
    table = html_table(["error", "MAE", "RMSE", "max |e|"], rows, caption=run_caption(r))
    steps = [
        [f"{s['t_step']:g} s", s["size"], s["rise_time"], s["settling_time"],
         s["overshoot_pct"]]
        for s in m["steps"]
    ]  # fmt: skip
    step_table = html_table(
        ["step at", "size [m]", "rise 10–90 % [s]", "settling [s]", "overshoot [%]"], steps
    )
    sat = Mark(
        f"command saturated {100 * co['saturated_fraction']:.1f} % of the run (longest "
        f"{co['longest_saturation_s']:.2f} s)",
        co["saturated_fraction"] < 0.05,
    )
    return table + (step_table if steps else "") + html_table(["control"], [[sat]])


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
