"""Sensor faults of a scenario: dropouts, outliers with NIS gating, a stuck sensor.

The ``[faults]`` section of the configuration (:class:`Faults`) describes what
goes wrong with the measurements ``y_k = [z, theta, q]``; its default is no
fault at all, so a configuration without the section runs exactly as before.
From it and the run's seed, :func:`fault_plan` computes a :class:`FaultPlan`
up front: which samples are missing, which repeat the last reading, and the
spikes added to the others. Any engine applies the same plan the same way with
:meth:`FaultPlan.measure` and
:func:`~depth_design.estimation.kalman.update_filter`:

1. a **dropout** sample (``dropout_probability`` per step, or inside a
   ``dropout_windows`` window) delivers no measurement: NaN in ``y_k``;
2. a **stuck** sample (inside a ``stuck_windows`` window) repeats the last
   reading the sensors delivered (the current reading if there was none yet);
3. otherwise an **outlier** spike ``±outlier_size[i]`` is added to channel ``i``
   with probability ``outlier_rate`` (each channel and sample independently;
   the sign is + or − with equal probability);
4. a measurement with a non-finite value (a dropout, or noise that is NaN or
   infinite) is **missing**: the filter only predicts, the paper's "if the
   measurement is available" (eq. 15); non-finite values never reach the
   filter or the controller;
5. with ``nis_gate`` set, a measurement whose normalised innovation squared
   ``rᵀ S⁻¹ r`` (eq. 15–16, 3 degrees of freedom) exceeds the gate is
   **rejected**: the filter only predicts. ``scipy.stats.chi2.ppf(0.999, 3)``
   ≈ 16.27 rejects one in a thousand good measurements;
6. with ``gate_max_rejections`` set as well, after that many consecutive
   rejections the next finite measurement is taken whatever its NIS (the gate
   re-acquires the sensors). Without it a filter whose prediction has drifted —
   an unmodelled disturbance, a stuck sensor that lets go — can reject every
   healthy measurement that follows (a gate lock-out).


The plan's random draws come from their own generator,
``default_rng(SeedSequence(seed).spawn(1)[0])``, in this order: the dropout
uniforms ``(n,)`` (only when ``dropout_probability > 0``), then the outlier
uniforms ``(n, 3)`` (only when ``outlier_rate > 0``; a uniform ``u < rate/2``
is a positive spike, ``rate/2 ≤ u < rate`` a negative one). The run's
measurement and process noise are therefore the same with faults and without.

Examples
--------
>>> import numpy as np
>>> from depth_design.model.scenario import Scenario
>>> faults = Faults(dropout_windows=((1.0, 1.5),), nis_gate=16.27)
>>> plan = fault_plan(faults, Scenario(ts=0.5, duration=3.0, steps=(), disturbance=()), seed=0)
>>> plan.dropout.tolist()
[False, False, True, False, False, False, False]
>>> plan.measure(2, np.array([1.0, 0.0, 0.0]), None).tolist()
[nan, nan, nan]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import ConfigError
from ..core.params import param
from ..core.validation import (
    InstanceOf,
    Interval,
    IntInterval,
    Optional,
    OptionalInterval,
    Vector,
    Windows,
    checked,
    validate_dataclass,
)
from .scenario import Scenario, event_index

__all__ = [
    "FAULT_COUNTS",
    "MISSING",
    "REJECTED",
    "UPDATED",
    "FaultLog",
    "FaultPlan",
    "Faults",
    "fault_counts",
    "fault_draws",
    "fault_generator",
    "fault_plan",
    "fault_spans",
    "fault_summary",
]

#: Filter status of a step: updated with ``y_k``.
UPDATED = 0
#: Filter status of a step: no finite measurement, prediction only.
MISSING = 1
#: Filter status of a step: measurement rejected by the NIS gate, prediction only.
REJECTED = 2


@dataclass(frozen=True)
class Faults:
    """Sensor faults of the run (the ``[faults]`` section); default: none.

    Attributes
    ----------
    dropout_probability : float
        Probability per step, in [0, 1), that the whole measurement is missing.
    dropout_windows : tuple of (t_start, t_end)
        Windows [s] in which every measurement is missing (``t_start ≤ t < t_end``).
    outlier_rate : float
        Probability per step and channel, in [0, 1], of a spike on the measurement.
    outlier_size : tuple of 3 floats
        Spike sizes on depth [m], pitch [rad] and pitch rate [rad/s], ≥ 0.
    nis_gate : float or None
        χ² threshold (3 degrees of freedom) on the normalised innovation squared
        above which a measurement is rejected; ``None``: no gating.
    stuck_windows : tuple of (t_start, t_end)
        Windows [s] in which the sensors repeat their last reading.
    gate_max_rejections : int or None
        With ``nis_gate``: after this many consecutive rejections the next finite
        measurement is taken whatever its NIS; ``None``: the gate never gives way.

    Examples
    --------
    >>> Faults().any
    False
    >>> Faults(outlier_rate=1.5)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: faults.outlier_rate must be ... [0, 1]; got 1.5
    """

    dropout_probability: float = param(
        0.0, Interval(0.0, 1.0, "left"), "probability per step that the measurement is missing"
    )
    dropout_windows: tuple[tuple[float, float], ...] = param(
        (), Windows(), "windows in which every measurement is missing", "s, s"
    )
    outlier_rate: float = param(
        0.0, Interval(0.0, 1.0, "both"), "probability per step and channel of a spike"
    )
    outlier_size: tuple[float, ...] = param(
        (1.0, 0.1, 0.1),
        Vector(3, Interval(0.0, None, "left")),
        "spike sizes on z, theta, q",
        "m, rad, rad/s",
    )
    nis_gate: float | None = param(
        None,
        OptionalInterval(0.0, None, "neither"),
        "chi-square threshold on the NIS above which a measurement is rejected",
    )
    stuck_windows: tuple[tuple[float, float], ...] = param(
        (), Windows(), "windows in which the sensors repeat their last reading", "s, s"
    )
    gate_max_rejections: int | None = param(
        None,
        Optional(IntInterval(1, None)),
        "consecutive NIS-gate rejections after which the next finite measurement is taken",
        "samples",
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "faults")
        if self.gate_max_rejections is not None and self.nis_gate is None:
            raise ConfigError(
                f"faults.gate_max_rejections needs faults.nis_gate; got "
                f"{self.gate_max_rejections!r} with nis_gate unset (allowed: unset it, or set "
                "nis_gate)"
            )

    @property
    def any(self) -> bool:
        """Whether any fault or the gate is configured."""
        return bool(
            self.dropout_probability > 0
            or self.dropout_windows
            or (self.outlier_rate > 0 and any(self.outlier_size))
            or self.stuck_windows
            or self.nis_gate is not None
        )

    def check_inside(self, duration: float) -> None:
        """Raise :class:`ConfigError` when a window starts after the run's end [s]."""
        for key in ("dropout_windows", "stuck_windows"):
            for t0, _t1 in getattr(self, key):
                if t0 > duration:
                    raise ConfigError(
                        f"faults.{key} must start inside the run [0, {duration:g}] s; "
                        f"got a window starting at t = {t0!r}"
                    )


@dataclass(frozen=True)
class FaultPlan:
    """The faults of one run, sample by sample, computed before it starts.

    Attributes
    ----------
    dropout : ndarray of bool, shape (n,)
        Samples whose measurement is missing.
    stuck : ndarray of bool, shape (n,)
        Samples at which the sensors repeat their last reading.
    spikes : ndarray, shape (n, 3)
        Added to the reading of each channel (0 where there is no outlier).
    nis_gate : float or None
        The χ² gate, or None.
    gate_max_rejections : int or None
        Consecutive rejections after which the gate gives way once (None: never).
    """

    dropout: np.ndarray
    stuck: np.ndarray
    spikes: np.ndarray
    nis_gate: float | None
    gate_max_rejections: int | None = None

    @property
    def has_spikes(self) -> bool:
        return bool(np.any(self.spikes))

    def measure(self, k: int, reading: np.ndarray, last: np.ndarray | None) -> np.ndarray:
        """The measurement delivered at step ``k``.

        Parameters
        ----------
        k : int
            Step index.
        reading : ndarray, shape (3,)
            ``C x_k + v_k``, what healthy sensors would read.
        last : ndarray or None
            The last finite measurement delivered before step ``k`` (None if none yet).

        Returns
        -------
        ndarray, shape (3,)
            NaN when missing; ``reading`` itself (the same array) when no fault applies.
        """
        if self.dropout[k]:
            return np.full(3, np.nan)
        if self.stuck[k] and last is not None:
            return last.copy()
        if self.spikes[k].any():
            return reading + self.spikes[k]
        return reading


def _window_mask(windows: tuple[tuple[float, float], ...], n: int, ts: float) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    for t0, t1 in windows:
        mask[event_index(t0, ts) : event_index(t1, ts)] = True
    return mask


@checked(seed=IntInterval(0, None))
def fault_generator(seed: int) -> np.random.Generator:
    """The generator of a run's fault draws: ``default_rng(SeedSequence(seed).spawn(1)[0])``."""
    return _generator(seed)


def _generator(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


@checked(
    faults=InstanceOf(Faults, "a Faults section"),
    n=IntInterval(1, None),
    ts=Interval(0.0, None, "neither"),
    seed=IntInterval(0, None),
)
def fault_draws(
    faults: Faults, n: int, ts: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-sample masks of a run's faults: dropout, stuck, and the outliers' signs.

    Returns ``dropout`` (bool, ``(n,)``), ``stuck`` (bool, ``(n,)``) and
    ``signs`` (int8, ``(n, 3)``: +1, −1 or 0 for each channel's spike), drawn
    from :func:`fault_generator` in the order of the module's description.
    :func:`fault_plan` scales the signs by ``outlier_size``; the batch engine
    keeps them as int8 (a twelfth of the memory of the spikes).
    """
    return _fault_draws(faults, n, ts, seed)


def _fault_draws(
    faults: Faults, n: int, ts: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fault_draws` without the argument checks (the batch engine calls it per run)."""
    rng = _generator(seed)
    dropout = _window_mask(faults.dropout_windows, n, ts)
    if faults.dropout_probability > 0:
        dropout |= rng.random(n) < faults.dropout_probability
    signs = np.zeros((n, 3), dtype=np.int8)
    if faults.outlier_rate > 0:
        u = rng.random((n, 3))
        rate = faults.outlier_rate
        signs = np.where(u < rate, np.where(u < rate / 2, 1, -1), 0).astype(np.int8)
    return dropout, _window_mask(faults.stuck_windows, n, ts), signs


@checked(
    faults=InstanceOf(Faults, "a Faults section"),
    scenario=InstanceOf(Scenario, "a Scenario"),
    seed=IntInterval(0, None),
)
def fault_plan(faults: Faults, scenario: Scenario, seed: int) -> FaultPlan:
    """The :class:`FaultPlan` of a run of ``scenario`` with ``faults`` and the seed ``seed``.

    Examples
    --------
    >>> plan = fault_plan(Faults(), Scenario(), 0)
    >>> bool(plan.dropout.any() or plan.stuck.any() or plan.has_spikes), plan.nis_gate
    (False, None)
    """
    dropout, stuck, signs = _fault_draws(faults, scenario.n_steps, scenario.ts, seed)
    return FaultPlan(
        dropout=dropout,
        stuck=stuck,
        spikes=signs * np.asarray(faults.outlier_size, dtype=float),
        nis_gate=faults.nis_gate,
        gate_max_rejections=faults.gate_max_rejections,
    )


@dataclass(frozen=True)
class FaultLog:
    """What the faults did in a run.

    Attributes
    ----------
    plan : FaultPlan
        The plan that was applied.
    status : ndarray of int8, shape (n,)
        :data:`UPDATED`, :data:`MISSING` or :data:`REJECTED` for each step.
    nonfinite : ndarray of bool, shape (n,)
        Steps whose sensors delivered a non-finite value that was not a dropout.
    reacquired : ndarray of bool, shape (n,) or None
        Steps whose measurement the gate would have rejected but took, after
        ``gate_max_rejections`` rejections in a row (None: all False).
    """

    plan: FaultPlan
    status: np.ndarray
    nonfinite: np.ndarray
    reacquired: np.ndarray | None = None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[start, end)`` of the runs of True in ``mask``."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


_LOG = InstanceOf(FaultLog, "a FaultLog")


@checked(
    log=Optional(_LOG), t=InstanceOf(np.ndarray, "an array"), ts=Interval(0.0, None, "neither")
)
def fault_spans(
    log: FaultLog | None, t: np.ndarray, ts: float
) -> dict[str, list[tuple[float, float]]]:
    """Time spans ``[t_start, t_end)`` [s] of the faults of a run, by kind.

    Kinds: ``"missing"`` (no finite measurement), ``"stuck"``, ``"rejected"``
    (by the NIS gate). ``t`` is the run's time grid. Used by the figures to shade them.
    """
    if log is None:
        return {"missing": [], "stuck": [], "rejected": []}

    def spans(mask: np.ndarray) -> list[tuple[float, float]]:
        return [(float(t[a]), float(t[b - 1] + ts)) for a, b in _runs(mask)]

    return {
        "missing": spans(log.status == MISSING),
        "stuck": spans(log.plan.stuck & (log.status != MISSING)),
        "rejected": spans(log.status == REJECTED),
    }


@checked(
    faults=InstanceOf(Faults, "a Faults section"),
    log=Optional(_LOG),
    ts=Interval(0.0, None, "neither"),
    n=IntInterval(1, None),
)
def fault_summary(faults: Faults, log: FaultLog | None, ts: float, n: int) -> dict[str, Any]:
    """The ``"faults"`` block of ``metrics.json``: counts and windows of every fault.

    ``faults`` is the run's ``[faults]`` section, ``log`` what the faults did
    (None from an engine that records nothing), ``n`` the run's number of steps.
    Sample counts are numbers of steps; ``longest_prediction_only_s`` is the
    longest stretch in which the filter only predicted. The gate's rejections
    are split into spikes (``outliers.rejected``), stuck readings
    (``rejected_stuck``) and healthy measurements (``rejected_healthy``: the
    gate's false alarms, about ``1 − confidence`` of them for a consistent filter).
    """
    cfg = faults
    if log is None:
        return {"recorded": False, "configured": cfg.any}
    plan = log.plan
    counts = fault_counts(
        plan.dropout[:, None],
        plan.stuck,
        np.any(plan.spikes != 0, axis=1)[:, None],
        log.status[:, None],
        log.nonfinite[:, None],
        ts,
        None if log.reacquired is None else log.reacquired[:, None],
    )
    c = {key: value[0].item() for key, value in counts.items()}
    return {
        "recorded": True,
        "configured": cfg.any,
        "samples": n,
        "dropout": {
            "probability": cfg.dropout_probability,
            "windows": [list(w) for w in cfg.dropout_windows],
            "samples": c["dropout.samples"],
        },
        "stuck": {"windows": [list(w) for w in cfg.stuck_windows], "samples": c["stuck.samples"]},
        "outliers": {
            "rate": cfg.outlier_rate,
            "size": list(cfg.outlier_size),
            "samples": c["outliers.samples"],
            "rejected": c["outliers.rejected"],
        },
        "nonfinite": {"samples": c["nonfinite.samples"]},
        "gate": {
            "threshold": cfg.nis_gate,
            "rejected": c["gate.rejected"],
            "rejected_stuck": c["gate.rejected_stuck"],
            "rejected_healthy": c["gate.rejected_healthy"],
            "max_rejections": cfg.gate_max_rejections,
            "reacquired": c["gate.reacquired"],
        },
        "filter": {
            "updates": c["filter.updates"],
            "prediction_only": c["filter.prediction_only"],
            "longest_prediction_only_s": c["filter.longest_prediction_only_s"],
        },
    }


#: The per-run counts of :func:`fault_summary` (names inside its ``"faults"`` block).
FAULT_COUNTS = (
    "dropout.samples", "stuck.samples", "outliers.samples", "outliers.rejected",
    "nonfinite.samples", "gate.rejected", "gate.rejected_stuck", "gate.rejected_healthy",
    "gate.reacquired", "filter.updates", "filter.prediction_only",
    "filter.longest_prediction_only_s",
)  # fmt: skip


def fault_counts(
    dropout: np.ndarray,
    stuck: np.ndarray,
    spiked: np.ndarray,
    status: np.ndarray,
    nonfinite: np.ndarray,
    ts: float,
    reacquired: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The counts of :data:`FAULT_COUNTS` for B runs, from ``(n, B)`` masks (``stuck``: ``(n,)``).

    ``spiked``: samples with an outlier drawn; ``status``: the filter's
    :data:`UPDATED` / :data:`MISSING` / :data:`REJECTED`. Shared by
    :func:`fault_summary` (one run) and the batch engine.
    """
    stuck = np.asarray(stuck, dtype=bool).reshape(-1, 1)
    delivered = ~dropout & ~(stuck & (status != MISSING))
    spiked_delivered = spiked & delivered
    stuck_delivered = stuck & ~dropout
    rejected = status == REJECTED
    predict_only = status != UPDATED
    # longest run of prediction-only steps: the distance to the last updated step before
    idx = np.arange(status.shape[0])[:, None]
    last_updated = np.maximum.accumulate(np.where(predict_only, -1, idx), axis=0)
    longest = (idx - last_updated).max(axis=0, initial=0)
    return {
        "dropout.samples": dropout.sum(axis=0),
        "stuck.samples": (stuck & ~dropout).sum(axis=0),
        "outliers.samples": spiked_delivered.sum(axis=0),
        "outliers.rejected": (spiked_delivered & rejected).sum(axis=0),
        "nonfinite.samples": nonfinite.sum(axis=0),
        "gate.rejected": rejected.sum(axis=0),
        "gate.rejected_stuck": (rejected & stuck_delivered).sum(axis=0),
        "gate.rejected_healthy": (rejected & ~spiked_delivered & ~stuck_delivered).sum(axis=0),
        "gate.reacquired": (
            np.zeros(status.shape[1], dtype=np.int64)
            if reacquired is None
            else reacquired.sum(axis=0)
        ),
        "filter.updates": (status == UPDATED).sum(axis=0),
        "filter.prediction_only": predict_only.sum(axis=0),
        "filter.longest_prediction_only_s": longest * ts,
    }
