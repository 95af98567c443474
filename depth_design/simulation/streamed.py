"""The metrics of a batch's runs, accumulated step by step as the runs stream.

:class:`StreamedMetrics` keeps running per-run sums of everything
:func:`~.metrics.metrics_dict` reports (plus NEES): sums, Welford's running
mean and variance, running maxima, the longest saturated stretch, first and
last crossings for the step figures, and the windowed NIS test's per-window
sums (:func:`~depth_design.estimation.nis.window_verdicts`), so that memory does
not grow with the length of the run. :func:`accumulate_step` adds one step of
one run; the batch engine's compiled loop calls it at every step. :func:`metric_names`
lists the dotted names, :func:`flatten_metrics` turns ``metrics.json`` into the
same names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, get_args

import numpy as np

from ..core.compiled import compiled_helper
from ..estimation.nis import NIS_CONFIDENCE, nis_window_edges, window_verdicts
from ..model.faults import FAULT_COUNTS, REJECTED, UPDATED
from ..model.scenario import ScenarioSignals
from .metrics import SETTLING_BAND_FRACTION

__all__ = [
    "SATURATED_FRACTION",
    "Accumulators",
    "StepFigureName",
    "StreamedMetrics",
    "accumulate_step",
    "flatten_metrics",
    "metric_names",
    "step_metric",
]

_ERROR_NAMES = ("tracking.z", "tracking.theta", "tracking.q")
_ESTIMATE_NAMES = ("estimation.z", "estimation.theta", "estimation.q")
_STAT_NAMES = ("mae", "rmse", "bias", "std", "max_abs")
_HEALTH_NAMES = (
    "window_s", "confidence", "windows", "above_fraction", "below_fraction", "longest_above_s",
    "diverging",
)  # fmt: skip
#: The metric of the fraction of a run's samples at which the command was clipped.
SATURATED_FRACTION = "control.saturated_fraction"
#: The figures of each reference step (:class:`~.metrics.StepFigures`' fields), as named in
#: the step's metrics (:func:`step_metric`).
StepFigureName = Literal["t_step", "size", "band", "rise_time", "settling_time", "overshoot_pct"]
_STEP_NAMES: tuple[StepFigureName, ...] = get_args(StepFigureName)


def step_metric(index: int, figure: StepFigureName) -> str:
    """The metric name of reference step ``index``'s ``figure``.

    Examples
    --------
    >>> step_metric(0, "settling_time")
    'steps.0.settling_time'
    """
    return f"steps.{index}.{figure}"


def metric_names(signals: ScenarioSignals) -> list[str]:
    """The dotted metric names of a scenario, in the order of ``metrics.json``.

    ``tracking.{z,theta,q}.{mae,rmse,bias,std,max_abs}``, the same for
    ``estimation``, ``control.*``, ``filter.mean_nis``, ``filter.nis_dof``,
    ``filter.mean_nees``, ``filter.nees_dof``, the windowed NIS test
    ``filter.{window_s,confidence,windows,above_fraction,below_fraction,
    longest_above_s,diverging}``, the fault counts ``faults.*`` of
    :data:`~depth_design.model.faults.FAULT_COUNTS`, and ``steps.{i}.*`` for each
    reference step with a response window.
    """
    names = [f"{g}.{s}" for g in (*_ERROR_NAMES, *_ESTIMATE_NAMES) for s in _STAT_NAMES]
    names += [
        SATURATED_FRACTION, "control.longest_saturation_s",
        "control.max_abs_delta_cmd", "control.u_limit",
        "filter.mean_nis", "filter.nis_dof", "filter.mean_nees", "filter.nees_dof",
        *(f"filter.{key}" for key in _HEALTH_NAMES),
        *(f"faults.{key}" for key in FAULT_COUNTS),
    ]  # fmt: skip
    for j in range(len(_step_windows(signals))):
        names += [step_metric(j, s) for s in _STEP_NAMES]
    return names


def flatten_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """``metrics_dict`` output as dotted names → floats.

    Nested tables join their keys with dots, list items add their index;
    ``None`` becomes NaN, booleans 0/1; text values are left out.

    Examples
    --------
    >>> flatten_metrics({"a": {"b": 1, "c": None}, "steps": [{"t": 2.0}], "s": "x"})
    {'a.b': 1.0, 'a.c': nan, 'steps.0.t': 2.0}
    """
    out: dict[str, float] = {}
    for key, value in metrics.items():
        _flatten_into(out, f"{prefix}{key}", value)
    return out


def _flatten_into(out: dict[str, float], name: str, value: Any) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten_into(out, f"{name}.{key}", item)
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            _flatten_into(out, f"{name}.{i}", item)
    elif value is None:
        out[name] = math.nan
    elif isinstance(value, bool | int | float | np.number):
        out[name] = float(value)


@dataclass(frozen=True)
class _Window:
    k0: int
    k1: int
    before: float
    level: float
    size: float
    band: float
    tt: np.ndarray  # t[k0:k1] - t[k0]
    t_step: float


def _step_windows(signals: ScenarioSignals, band_fraction: float | None = None) -> list[_Window]:
    """The response windows of :func:`~.metrics.step_figures`, with its skips."""
    frac = SETTLING_BAND_FRACTION if band_fraction is None else band_fraction
    t, zb = signals.t, signals.z_base
    out = []
    bounds = [*signals.step_indices, len(t)]
    for i, k0 in enumerate(signals.step_indices):
        k1 = bounds[i + 1]
        if k1 <= k0:
            continue
        before = float(zb[k0 - 1]) if k0 > 0 else 0.0
        level = float(zb[k0])
        size = float(level - before)
        if size == 0.0:
            continue
        out.append(
            _Window(k0, k1, before, level, size, frac * abs(size), t[k0:k1] - t[k0], float(t[k0]))
        )
    return out


#: Rows of :attr:`Accumulators.F`, each ``(B,)``: the six errors' sums, sums of absolute
#: values, running means and M2 (Welford) and largest absolute values, then the rest.
SUM, SUMABS, MEAN, M2, MAXABS = 0, 6, 12, 18, 24
SAT_COUNT, MAX_CMD, NIS_COUNT, NIS_SUM, NEES_SUM, TAIL_MAX = 30, 31, 32, 33, 34, 35
#: Rows of :attr:`Accumulators.I`: the current and the longest saturated run [steps].
SAT_RUN, SAT_BEST = 0, 1


class Accumulators(NamedTuple):
    """The running sums of :class:`StreamedMetrics`, as :func:`accumulate_step` updates them.

    Arrays, runs last: ``F`` (36, B) and ``I`` (2, B), the per-run sums by the rows
    :data:`SUM` … :data:`TAIL_MAX` and :data:`SAT_RUN`, :data:`SAT_BEST`; ``parts``
    (2, n_chunks, n) the NIS and the NEES of each step summed over each chunk of runs;
    ``win_total`` (W, B) and ``win_counts`` (2, W, B) the windowed NIS test's sums,
    counts of measurements used and of those the gate rejected; ``step_f`` (2, n_w, B)
    each response window's largest excursion and first progress, ``step_i`` (3, n_w, B)
    its first crossings of 10 % and 90 % and last sample outside the band. The rest
    describes the scenario and is only read: each step's NIS window and response
    window (−1: none), the response windows' first step, level before, level, size and
    band (``windows`` (5, n_w)), and the first step of the tail.
    """

    F: np.ndarray
    I: np.ndarray  # noqa: E741
    parts: np.ndarray
    win_total: np.ndarray
    win_counts: np.ndarray
    step_f: np.ndarray
    step_i: np.ndarray
    win_of_step: np.ndarray
    step_win: np.ndarray
    windows: np.ndarray
    tail_start: int


@compiled_helper
def _sticky_max(m: float, a: float) -> float:
    """``max(m, a)`` with NaN sticking once it appears, as :func:`numpy.maximum` over a run."""
    if a > m or a != a:
        return a
    return m


@compiled_helper
def _add_error(F: np.ndarray, i: int, b: int, e: float, inv: float) -> None:
    """Error ``i`` of run ``b``: its sums, largest absolute value, and Welford's running mean
    and M2 (``inv`` = 1 / the count so far)."""
    F[SUM + i, b] += e
    a = abs(e)
    F[SUMABS + i, b] += a
    F[MAXABS + i, b] = _sticky_max(F[MAXABS + i, b], a)
    delta = e - F[MEAN + i, b]
    F[MEAN + i, b] += delta * inv
    F[M2 + i, b] += delta * (e - F[MEAN + i, b])


@compiled_helper
def accumulate_step(
    F: np.ndarray, I: np.ndarray, parts: np.ndarray, win_total: np.ndarray,  # noqa: E741
    win_counts: np.ndarray, step_f: np.ndarray, step_i: np.ndarray, A: Accumulators,
    k: int, b: int, c: int, z_ref: float, x0: float, x1: float, x2: float, h0: float,
    h1: float, h2: float, d: float, sat: bool, nis: float, status: int, nees: float,
) -> None:  # fmt: skip
    """Add step ``k`` of run ``b`` (in chunk ``c``) to the running sums.

    The arrays written are those of ``A`` (:class:`Accumulators`), given apart: the
    compiled loop hands them over as arrays, as numba's parallel loop does not store
    through a tuple's fields; ``A`` itself is only read (the scenario's windows).
    ``x`` is the true state, ``h`` the filter's posterior, ``d`` the saturated
    command and ``sat`` whether it clipped, ``nis`` the step's NIS (used when
    ``status`` is ``UPDATED``), ``nees`` its NEES. Steps must come in order from
    ``k = 0`` (the running mean divides by ``k + 1``).
    """
    inv = 1.0 / (k + 1)
    _add_error(F, 0, b, z_ref - x0, inv)
    _add_error(F, 1, b, -x1, inv)
    _add_error(F, 2, b, -x2, inv)
    _add_error(F, 3, b, x0 - h0, inv)
    _add_error(F, 4, b, x1 - h1, inv)
    _add_error(F, 5, b, x2 - h2, inv)
    if sat:
        F[SAT_COUNT, b] += 1.0
        I[SAT_RUN, b] += 1
        if I[SAT_RUN, b] > I[SAT_BEST, b]:
            I[SAT_BEST, b] = I[SAT_RUN, b]
    else:
        I[SAT_RUN, b] = 0
    F[MAX_CMD, b] = _sticky_max(F[MAX_CMD, b], abs(d))
    used = status == UPDATED
    nis_used = nis if used else 0.0
    if used:
        F[NIS_COUNT, b] += 1.0
    F[NIS_SUM, b] += nis_used
    F[NEES_SUM, b] += nees
    parts[0, c, k] += nis_used
    parts[1, c, k] += nees
    w = A.win_of_step[k]
    if w >= 0:
        win_total[w, b] += nis_used
        if used:
            win_counts[0, w, b] += 1
        if status == REJECTED:
            win_counts[1, w, b] += 1
    if k >= A.tail_start:
        F[TAIL_MAX, b] = _sticky_max(F[TAIL_MAX, b], abs(z_ref - x0))
    s = A.step_win[k]
    if s >= 0:
        W = A.windows  # k0, level before, level, size, band
        off = k - int(W[0, s])
        size = W[3, s]
        progress = (x0 - W[1, s]) / size
        if off == 0:
            step_f[1, s, b] = progress
        if step_i[0, s, b] < 0 and progress >= 0.1:
            step_i[0, s, b] = off
        if step_i[1, s, b] < 0 and progress >= 0.9:
            step_i[1, s, b] = off
        if abs(z_ref - x0) > W[4, s]:
            step_i[2, s, b] = off
        sign = 1.0 if size > 0 else -1.0
        step_f[0, s, b] = _sticky_max(step_f[0, s, b], (x0 - W[2, s]) * sign)


class StreamedMetrics:
    """Running per-run sums of the metrics (:class:`Accumulators`), step by step.

    The batch engine's compiled loop adds each step with :func:`accumulate_step`;
    :meth:`add` does the same from Python for given trajectories.

    Parameters
    ----------
    B, n : int
        Runs and steps.
    signals : ScenarioSignals
        The scenario's reference (its steps' response windows).
    tail_start : int
        First step of the tail over which the largest depth error is kept.
    ts : float
        Sampling time [s].
    n_chunks : int
        Chunks of runs whose per-step NIS and NEES are summed apart (the compiled loop
        runs them in parallel).
    """

    def __init__(
        self, B: int, n: int, signals: ScenarioSignals, tail_start: int, ts: float,
        n_chunks: int = 1,
    ) -> None:  # fmt: skip
        self.B, self.n = B, n
        self.count = 0
        # the windowed NIS test of diagnostics.filter_divergence, summed as the run streams
        m, edges = nis_window_edges(n, ts)
        self.window_s = m * ts
        n_win = edges.size - 1
        win_of_step = np.full(n, -1, dtype=np.int64)
        for w in range(n_win):
            win_of_step[edges[w] : edges[w + 1]] = w
        self.windows = _step_windows(signals)
        nw = len(self.windows)
        step_win = np.full(n, -1, dtype=np.int64)
        for i, win in enumerate(self.windows):
            step_win[win.k0 : win.k1] = i

        F = np.zeros((36, B))
        step_f = np.empty((2, nw, B))
        step_f[0], step_f[1] = -np.inf, np.nan
        windows = np.array(
            [[w.k0, w.before, w.level, w.size, w.band] for w in self.windows], dtype=float
        ).reshape(-1, 5).T  # fmt: skip
        self.acc = Accumulators(
            F=F, I=np.zeros((2, B), dtype=np.int64), parts=np.zeros((2, n_chunks, n)),
            win_total=np.zeros((n_win, B)), win_counts=np.zeros((2, n_win, B), dtype=np.int64),
            step_f=step_f, step_i=np.full((3, nw, B), -1, dtype=np.int64),
            win_of_step=win_of_step, step_win=step_win,
            windows=np.ascontiguousarray(windows), tail_start=int(tail_start),
        )  # fmt: skip

    @property
    def nis_step(self) -> np.ndarray:
        """Each step's NIS summed over the runs (the measurements used)."""
        return self.acc.parts[0].sum(axis=0)

    @property
    def nees_step(self) -> np.ndarray:
        """Each step's NEES summed over the runs."""
        return self.acc.parts[1].sum(axis=0)

    @property
    def maxabs(self) -> np.ndarray:
        """The six errors' largest absolute values, ``(6, B)``."""
        return self.acc.F[MAXABS : MAXABS + 6]

    @property
    def nees_sum(self) -> np.ndarray:
        return self.acc.F[NEES_SUM]

    @property
    def tail_max(self) -> np.ndarray:
        """The largest depth error from the tail's first step on, ``(B,)``."""
        return self.acc.F[TAIL_MAX].copy()

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays :func:`accumulate_step` writes, in its order."""
        A = self.acc
        return A.F, A.I, A.parts, A.win_total, A.win_counts, A.step_f, A.step_i

    def add(
        self,
        k0: int,
        zref: np.ndarray,
        X: np.ndarray,
        XH: np.ndarray,
        D: np.ndarray,
        SAT: np.ndarray,
        nis: np.ndarray,
        nees: np.ndarray,
        status: np.ndarray | None = None,
    ) -> None:
        """Add steps ``k0 … k0+T−1`` from Python: X, XH (T, 4, B), D, SAT, nis, nees (T, B),
        zref (T,); ``status`` (T, B) the filter's UPDATED / MISSING / REJECTED (None: every
        step updated). Steps must come in order from 0."""
        T = X.shape[0]
        F, I, parts, win_total, win_counts, step_f, step_i = self.arrays()  # noqa: E741
        for j in range(T):
            k = k0 + j
            for b in range(self.B):
                st = UPDATED if status is None else int(status[j, b])
                x, h = X[j, :3, b], XH[j, :3, b]
                accumulate_step(
                    F, I, parts, win_total, win_counts, step_f, step_i, self.acc, k, b, 0,
                    float(zref[j]), x[0], x[1], x[2], h[0], h[1], h[2], float(D[j, b]),
                    bool(SAT[j, b]), float(nis[j, b]), st, float(nees[j, b]),
                )  # fmt: skip
        self.count += T

    def result(self, u_limit: np.ndarray, ts: float) -> dict[str, np.ndarray]:
        """The per-run metrics by :func:`metric_names` (``u_limit``: each run's limit [rad])."""
        n, A = self.count, self.acc
        F, I = A.F, A.I  # noqa: E741
        out: dict[str, np.ndarray] = {}
        for i, group in enumerate((*_ERROR_NAMES, *_ESTIMATE_NAMES)):
            out[f"{group}.mae"] = F[SUMABS + i] / n
            # mean(e²) = var + mean², both terms ≥ 0: no cancellation (a diverged run's: inf)
            with np.errstate(over="ignore"):
                out[f"{group}.rmse"] = np.sqrt(F[M2 + i] / n + F[MEAN + i] ** 2)
            out[f"{group}.bias"] = F[SUM + i] / n
            out[f"{group}.std"] = np.sqrt(F[M2 + i] / n)
            out[f"{group}.max_abs"] = F[MAXABS + i].copy()
        B = self.B
        out[SATURATED_FRACTION] = F[SAT_COUNT] / n
        out["control.longest_saturation_s"] = I[SAT_BEST] * ts
        out["control.max_abs_delta_cmd"] = F[MAX_CMD].copy()
        out["control.u_limit"] = np.array(u_limit, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):  # no measurement used: NaN
            out["filter.mean_nis"] = np.where(F[NIS_COUNT] > 0, F[NIS_SUM] / F[NIS_COUNT], np.nan)
        out["filter.nis_dof"] = np.full(B, 3.0)
        out["filter.mean_nees"] = F[NEES_SUM] / n
        out["filter.nees_dof"] = np.full(B, 4.0)
        health = window_verdicts(
            A.win_total, A.win_counts[0], A.win_counts[1], self.window_s, NIS_CONFIDENCE
        )
        out["filter.window_s"] = np.full(B, self.window_s)
        out["filter.confidence"] = np.full(B, NIS_CONFIDENCE)
        for key in _HEALTH_NAMES[2:]:
            out[f"filter.{key}"] = health[key].astype(float)
        for j, w in enumerate(self.windows):
            f10, f90 = A.step_i[0, j], A.step_i[1, j]
            defined = (f10 >= 0) & (f90 >= 0) & (A.step_f[1, j] < 0.1)
            rise = np.where(defined, w.tt[np.maximum(f90, 0)] - w.tt[np.maximum(f10, 0)], np.nan)
            last = A.step_i[2, j]
            after = np.minimum(last + 1, w.tt.size - 1)
            settling = np.where(
                last < 0, 0.0, np.where(last == w.tt.size - 1, np.nan, w.tt[after])
            )
            with np.errstate(over="ignore"):  # a step of a few ulps: ±inf, as the reference
                overshoot = np.maximum(0.0, A.step_f[0, j]) / abs(w.size) * 100
            out[step_metric(j, "t_step")] = np.full(B, w.t_step)
            out[step_metric(j, "size")] = np.full(B, w.size)
            out[step_metric(j, "band")] = np.full(B, w.band)
            out[step_metric(j, "rise_time")] = rise
            out[step_metric(j, "settling_time")] = settling
            out[step_metric(j, "overshoot_pct")] = overshoot
        return out
