"""One run of a design, measured, as named fields: :class:`HoldReport`, :class:`ScenarioReport`.

:func:`hold_report` measures the hold run (the reference at rest and a persistent
vertical velocity: :func:`~depth_design.tuning.evaluation.hold_config`): its largest
depth error, its mean over the last :data:`HOLD_TAIL_S` (the offset a loop without
integral action keeps) and its end error, the largest over the last :data:`HOLD_END_S`.

:func:`scenario_report` measures the paper scenario (the design's own
``[scenario]``): the blocks of ``metrics.json``
(:class:`~depth_design.simulation.metrics.RunMetrics`: tracking, estimation, control,
filter, faults, steps), each as a record with named fields, and ``rmse_z_30_40``: the
RMSE of the true depth error ``z_ref − z`` over ``30 s ≤ t < 40 s`` (:func:`rmse_window`),
after the first step has settled and the 15–17 s disturbance has been rejected, and
before the step at 40 s (a window ending *at* 40 s would include that step's first
sample, a 5 m error).

Each record's ``to_dict()`` is the JSON ``depth-design tune --json`` and
``depth-design compare --json`` print (the keys of ``metrics.json``).

Examples
--------
>>> from depth_design.config import Config, Controller
>>> from depth_design.simulation.loop import simulate
>>> run = simulate(Config(controller=Controller(kp=0.015, ki=0.001, kd=0.03)))
>>> rep = scenario_report(run)
>>> round(rep.tracking.z.rmse, 3), rep.control.saturated_fraction < 0.5, len(rep.steps)
(2.307, True, 2)
>>> list(rep.to_dict())
['tracking', 'estimation', 'control', 'filter', 'faults', 'steps', 'rmse_z_30_40']
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..core.records import Record
from ..simulation.metrics import RunMetrics, run_metrics
from ..simulation.result import SimulationResult
from .time_scale import RMSE_WINDOW_S, rmse_window_s

__all__ = [
    "HOLD_END_S",
    "HOLD_TAIL_S",
    "HoldReport",
    "ScenarioReport",
    "hold_report",
    "rmse_window",
    "scenario_report",
]

#: The final stretch of the hold run over which the remaining error is measured [s].
HOLD_TAIL_S = 10.0
#: The final stretch of the hold run whose largest error is its end error [s].
HOLD_END_S = 1.0


@dataclass(frozen=True)
class HoldReport(Record):
    """The hold run's depth error ``z_ref − z`` [m] (:func:`hold_report`).

    Attributes
    ----------
    max_abs_error_m : float
        Its largest magnitude over the run.
    final_error_m : float
        Its mean over the last :data:`HOLD_TAIL_S` (the offset a loop without integral
        action keeps).
    end_error_m : float
        Its largest magnitude over the last :data:`HOLD_END_S`.
    """

    max_abs_error_m: float
    final_error_m: float
    end_error_m: float


def hold_report(result: SimulationResult) -> HoldReport:
    """The hold run's depth error [m]: its largest magnitude, its mean over the last
    :data:`HOLD_TAIL_S` and its end error, the largest magnitude over the last
    :data:`HOLD_END_S`."""
    e = result.z_ref - result.x[:, 0]
    return HoldReport(
        max_abs_error_m=float(np.max(np.abs(e))),
        final_error_m=float(np.mean(e[result.t >= result.t[-1] - HOLD_TAIL_S])),
        end_error_m=float(np.max(np.abs(e[result.t >= result.t[-1] - HOLD_END_S]))),
    )


@dataclass(frozen=True)
class ScenarioReport(RunMetrics):
    """The metrics of a scenario run (:func:`scenario_report`): its
    :class:`~depth_design.simulation.metrics.RunMetrics`, block by block, and the RMSE of
    the settled stretch.

    Attributes
    ----------
    rmse_z_30_40 : float or None
        RMSE of ``z_ref − z`` over the window of :func:`~.time_scale.rmse_window_s` [m]
        (30–40 s for the paper's vehicle); None when the run has no sample in it.
    """

    rmse_z_30_40: float | None

    def to_dict(self) -> dict[str, Any]:
        """``metrics.json``'s blocks and ``rmse_z_30_40``, as ``tune --json`` prints them."""
        return {**super().to_dict(), "rmse_z_30_40": self.rmse_z_30_40}


def rmse_window(
    t: np.ndarray, error: np.ndarray, window: tuple[float, float] = RMSE_WINDOW_S
) -> float:
    """RMS of ``error`` over the samples with ``window[0] ≤ t < window[1]`` (axis 0).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(6) * 10.0  # 0, 10, ..., 50 s
    >>> rmse_window(t, np.array([9.0, 9.0, 9.0, 3.0, 4.0, 9.0]))  # t = 30 s only
    3.0
    """
    t = np.asarray(t, dtype=float)
    tol = 1e-9 * (t[1] - t[0] if t.size > 1 else 1.0)
    mask = (t >= window[0] - tol) & (t < window[1] - tol)
    e = np.asarray(error, dtype=float)[mask]
    return float(np.sqrt(np.mean(e**2, axis=0)))


def scenario_report(result: SimulationResult) -> ScenarioReport:
    """The metrics of a scenario run (:func:`~depth_design.simulation.metrics.run_metrics`),
    with ``rmse_z_30_40``.

    ``rmse_z_30_40`` is ``None`` when the run has no sample in the window (30–40 s for the
    paper's vehicle, stretched for a slower one:
    :func:`~depth_design.tuning.time_scale.rmse_window_s`).
    """
    m = run_metrics(result)
    t = result.t
    window = rmse_window_s(result.config)
    inside = (t >= window[0]) & (t < window[1])
    err = result.z_ref - result.x[:, 0]
    return ScenarioReport(
        **{f.name: getattr(m, f.name) for f in fields(m)},
        rmse_z_30_40=rmse_window(t, err, window) if np.any(inside) else None,
    )
