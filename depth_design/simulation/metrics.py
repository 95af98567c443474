"""Performance indices of a run: the paper's MAE, RMSE, bias and STD, and step figures.

Tracking errors are ``z_ref − z``, ``−theta`` and ``−q`` (the pitch and rate
references are 0); estimation errors are ``z − ẑ``, ``theta − θ̂`` and
``q − q̂``. Running curves are the indices over ``[0, t_k]`` (the paper's Fig. 6).

:func:`run_metrics` measures a run as a :class:`RunMetrics`, one record per block of
``metrics.json`` (its :meth:`~RunMetrics.to_dict` is that file);
:func:`metrics_dict` is that JSON form.

Examples
--------
>>> import numpy as np
>>> s = error_stats(np.array([1.0, -1.0, 3.0]))
>>> s.mae, s.bias, s.max_abs
(1.6666666666666667, 1.0, 3.0)
>>> round(s.rmse, 6)
1.914854
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.records import Record
from ..core.validation import Array, HasAttributes, InstanceOf, Interval, checked
from ..estimation.nis import FilterHealth, filter_divergence
from ..model.faults import REJECTED, fault_spans, fault_summary
from . import tables

if TYPE_CHECKING:  # pragma: no cover
    from .result import SimulationResult

__all__ = [
    "SETTLING_BAND_FRACTION",
    "ControlUse",
    "ErrorStats",
    "RunMetrics",
    "SignalErrors",
    "StepFigures",
    "error_stats",
    "estimation_errors",
    "fault_metrics",
    "filter_health",
    "metrics_dict",
    "result_fault_spans",
    "run_metrics",
    "running_stats",
    "step_figures",
    "tracking_errors",
]

_SIGNAL = Array((None,))
_RESULT = HasAttributes(
    ("config", "signals", "x", "x_hat", "nis", "fault_log"), "a SimulationResult"
)

#: Settling band as a fraction of the step size (2 %).
SETTLING_BAND_FRACTION = 0.02


@dataclass(frozen=True)
class ErrorStats:
    """Summary of an error signal.

    Attributes
    ----------
    mae, rmse, bias, std, max_abs : float
        Mean absolute error, root mean square, mean, population standard
        deviation and largest absolute value.
    """

    mae: float
    rmse: float
    bias: float
    std: float
    max_abs: float


@checked(e=_SIGNAL)
def error_stats(e: np.ndarray) -> ErrorStats:
    """MAE, RMSE, bias, STD and max |e| of an error signal."""
    e = np.asarray(e, dtype=float)
    return ErrorStats(
        mae=float(np.mean(np.abs(e))),
        rmse=float(np.sqrt(np.mean(e**2))),
        bias=float(np.mean(e)),
        std=float(np.std(e)),
        max_abs=float(np.max(np.abs(e))),
    )


@checked(e=_SIGNAL)
def running_stats(e: np.ndarray) -> dict[str, np.ndarray]:
    """MAE, RMSE, bias and STD over ``[0, t_k]`` for every k (cumulative).

    Examples
    --------
    >>> r = running_stats(np.array([1.0, -1.0]))
    >>> r["bias"].tolist(), r["std"].tolist()
    ([1.0, 0.0], [0.0, 1.0])
    """
    e = np.asarray(e, dtype=float)
    count = np.arange(1, e.size + 1)
    mean = np.cumsum(e) / count
    mean_sq = np.cumsum(e**2) / count
    return {
        "mae": np.cumsum(np.abs(e)) / count,
        "rmse": np.sqrt(mean_sq),
        "bias": mean,
        "std": np.sqrt(np.maximum(mean_sq - mean**2, 0.0)),
    }


@dataclass(frozen=True)
class StepFigures:
    """Response to one reference step, measured up to the next step or the end of the run.

    Attributes
    ----------
    t_step : float
        When the step took effect [s].
    size : float
        Change of the base level [m].
    band : float
        Settling band [m]: ``SETTLING_BAND_FRACTION·|size|`` around the reference.
    rise_time : float or None
        10 % → 90 % of the step [s]; None if 90 % is never reached or the
        response was already past 10 % when the step took effect.
    settling_time : float or None
        From the step until ``|z_ref − z|`` stays within ``band`` [s]; None if it never does.
    overshoot_pct : float
        Largest excursion beyond the new level, in % of ``|size|``.
    """

    t_step: float
    size: float
    band: float
    rise_time: float | None
    settling_time: float | None
    overshoot_pct: float


@checked(
    t=_SIGNAL,
    z=_SIGNAL,
    z_ref=_SIGNAL,
    z_base=_SIGNAL,
    step_indices=InstanceOf((tuple, list), "a tuple of sample indices"),
    band_fraction=Interval(0.0, 1.0, "neither"),
)
def step_figures(
    t: np.ndarray,
    z: np.ndarray,
    z_ref: np.ndarray,
    z_base: np.ndarray,
    step_indices: tuple[int, ...],
    band_fraction: float = SETTLING_BAND_FRACTION,
) -> list[StepFigures]:
    """Rise time, settling time and overshoot of each reference step."""
    out: list[StepFigures] = []
    bounds = [*step_indices, len(t)]
    for i, k0 in enumerate(step_indices):
        k1 = bounds[i + 1]
        if k1 <= k0:
            continue
        before = z_base[k0 - 1] if k0 > 0 else 0.0
        level = z_base[k0]
        size = float(level - before)
        if size == 0.0:
            continue
        tt, zz = t[k0:k1] - t[k0], z[k0:k1]
        with np.errstate(over="ignore"):  # a step of a few ulps: the ratio overflows to ±inf
            progress = (zz - before) / size
        k10 = np.flatnonzero(progress >= 0.1)
        k90 = np.flatnonzero(progress >= 0.9)
        # undefined when the response never reaches 90 %, or was already past 10 % at the step
        rise_defined = k90.size and k10.size and progress[0] < 0.1
        rise = float(tt[k90[0]] - tt[k10[0]]) if rise_defined else None
        band = band_fraction * abs(size)
        outside = np.flatnonzero(np.abs(z_ref[k0:k1] - zz) > band)
        if outside.size == 0:
            settling: float | None = 0.0
        elif outside[-1] == k1 - k0 - 1:
            settling = None
        else:
            settling = float(tt[outside[-1] + 1])
        overshoot = max(0.0, float(np.max((zz - level) * np.sign(size)))) / abs(size) * 100
        out.append(StepFigures(float(t[k0]), size, band, rise, settling, overshoot))
    return out


@dataclass(frozen=True)
class SignalErrors:
    """The :class:`ErrorStats` of the depth, pitch and pitch-rate errors of a run
    (``metrics.json``'s ``tracking`` or ``estimation``).

    Attributes
    ----------
    z, theta, q : ErrorStats
        Depth [m], pitch [rad] and pitch rate [rad/s].

    Examples
    --------
    >>> e = SignalErrors.of({name: np.array([1.0, -1.0]) for name in ("z", "theta", "q")})
    >>> e.z.rmse, [name for name, _ in e.items()]
    (1.0, ['z', 'theta', 'q'])
    """

    z: ErrorStats
    theta: ErrorStats
    q: ErrorStats

    @classmethod
    def of(cls, errors: dict[str, np.ndarray]) -> SignalErrors:
        """The statistics of each error signal of ``errors`` (keyed ``z``, ``theta``, ``q``)."""
        return cls(**{f.name: error_stats(errors[f.name]) for f in fields(cls)})

    def items(self) -> list[tuple[str, ErrorStats]]:
        """``(name, stats)`` of depth, pitch and pitch rate, in that order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)]

    def to_dict(self) -> dict[str, dict[str, float]]:
        return {name: asdict(stats) for name, stats in self.items()}


@dataclass(frozen=True)
class ControlUse(Record):
    """How a run used the rudder (``metrics.json``'s ``control``).

    Attributes
    ----------
    saturated_fraction : float
        Fraction of the samples at which the command was clipped.
    longest_saturation_s : float
        Longest stretch of consecutive clipped samples [s].
    max_abs_delta_cmd : float
        Largest ``|delta_cmd|`` [rad].
    u_limit : float
        The command limit [rad].
    """

    saturated_fraction: float
    longest_saturation_s: float
    max_abs_delta_cmd: float
    u_limit: float


@dataclass(frozen=True)
class RunMetrics:
    """Every metric of a run (:func:`run_metrics`), block by block as in ``metrics.json``.

    ``str()`` is a readable table of the errors, the steps, the rudder's use and the
    filter's health; a notebook shows it as HTML (:mod:`~depth_design.simulation.tables`).

    Attributes
    ----------
    tracking : SignalErrors
        ``z_ref − z``, ``−theta``, ``−q``.
    estimation : SignalErrors
        ``z − ẑ``, ``theta − θ̂``, ``q − q̂``.
    control : ControlUse
        The rudder's use.
    filter : FilterHealth
        The windowed NIS test of the filter (:func:`filter_health`).
    nis_dof : int
        Degrees of freedom of the NIS (the measurements).
    faults : dict
        The counts and windows of the sensor faults (:func:`fault_metrics`; JSON values).
    steps : tuple of StepFigures
        Each reference step's rise time, settling time and overshoot.
    """

    tracking: SignalErrors
    estimation: SignalErrors
    control: ControlUse
    filter: FilterHealth
    nis_dof: int
    faults: dict[str, Any]
    steps: tuple[StepFigures, ...]

    def to_dict(self) -> dict[str, Any]:
        """``metrics.json``: tracking, estimation, control, filter (with ``nis_dof``), faults,
        steps."""
        return {
            "tracking": self.tracking.to_dict(),
            "estimation": self.estimation.to_dict(),
            "control": self.control.to_dict(),
            "filter": {"nis_dof": self.nis_dof, **self.filter.to_dict()},
            "faults": self.faults,
            "steps": [asdict(s) for s in self.steps],
        }

    def __str__(self) -> str:
        return tables.metrics_text(self)

    def _repr_html_(self) -> str:
        return tables.metrics_html(self)


@checked(result=_RESULT)
def tracking_errors(result: SimulationResult) -> dict[str, np.ndarray]:
    """``z_ref − z``, ``−theta``, ``−q``."""
    return {"z": result.z_ref - result.x[:, 0], "theta": -result.x[:, 1], "q": -result.x[:, 2]}


@checked(result=_RESULT)
def estimation_errors(result: SimulationResult) -> dict[str, np.ndarray]:
    """``z − ẑ``, ``theta − θ̂``, ``q − q̂``."""
    e = result.x[:, :3] - result.x_hat[:, :3]
    return {"z": e[:, 0], "theta": e[:, 1], "q": e[:, 2]}


def _longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for flag in mask:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best


@checked(result=_RESULT)
def filter_health(result: SimulationResult) -> FilterHealth:
    """:func:`~depth_design.estimation.nis.filter_divergence` of a run's NIS (and of its
    gate's rejections)."""
    log = result.fault_log
    rejected = None if log is None else log.status == REJECTED
    return filter_divergence(result.nis, result.config.scenario.ts, rejected)


@checked(result=_RESULT)
def fault_metrics(result: SimulationResult) -> dict[str, Any]:
    """The ``"faults"`` block of ``metrics.json`` for a run
    (:func:`~depth_design.model.faults.fault_summary` of its fault log)."""
    return fault_summary(
        result.config.faults, result.fault_log, result.config.scenario.ts, result.t.size
    )


@checked(result=_RESULT)
def result_fault_spans(result: SimulationResult) -> dict[str, list[tuple[float, float]]]:
    """The spans of a run's faults by kind (:func:`~depth_design.model.faults.fault_spans`)."""
    return fault_spans(result.fault_log, result.t, result.config.scenario.ts)


@checked(result=_RESULT)
def run_metrics(result: SimulationResult) -> RunMetrics:
    """Everything of ``metrics.json``: tracking, estimation, control, filter, faults, steps.

    ``filter`` holds the windowed NIS test (:func:`filter_health`); ``faults`` the
    counts and windows of the sensor faults (:func:`fault_metrics`).
    """
    ts = result.config.scenario.ts
    s = result.signals
    return RunMetrics(
        tracking=SignalErrors.of(tracking_errors(result)),
        estimation=SignalErrors.of(estimation_errors(result)),
        control=ControlUse(
            saturated_fraction=float(np.mean(result.saturated)),
            longest_saturation_s=_longest_run(result.saturated) * ts,
            max_abs_delta_cmd=float(np.max(np.abs(result.delta_cmd))),
            u_limit=result.config.controller.u_limit,
        ),
        filter=filter_health(result),
        nis_dof=3,
        faults=fault_metrics(result),
        steps=tuple(step_figures(s.t, result.x[:, 0], s.z_ref, s.z_base, s.step_indices)),
    )


@checked(result=_RESULT)
def metrics_dict(result: SimulationResult) -> dict[str, Any]:
    """``metrics.json`` of a run: :func:`run_metrics` as JSON (``RunMetrics.to_dict``)."""
    return run_metrics(result).to_dict()
