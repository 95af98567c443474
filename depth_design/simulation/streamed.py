"""The metrics of a batch's runs, accumulated block by block as the runs stream.

:class:`StreamedMetrics` keeps running per-run sums of everything
:func:`~.metrics.metrics_dict` reports (plus NEES): sums, Chan's merge of
variances, running maxima, the longest saturated stretch carried across
blocks, first and last crossings for the step figures, and the windowed NIS
test's per-window sums (:func:`~depth_design.estimation.nis.window_verdicts`),
so that memory does not grow with the length of the run. :func:`metric_names`
lists the dotted names, :func:`flatten_metrics` turns ``metrics.json`` into the
same names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..estimation.nis import NIS_CONFIDENCE, nis_window_edges, window_verdicts
from ..model.faults import FAULT_COUNTS, REJECTED, UPDATED
from ..model.scenario import ScenarioSignals
from .metrics import SETTLING_BAND_FRACTION

__all__ = ["StreamedMetrics", "flatten_metrics", "metric_names"]

_ERROR_NAMES = ("tracking.z", "tracking.theta", "tracking.q")
_ESTIMATE_NAMES = ("estimation.z", "estimation.theta", "estimation.q")
_STAT_NAMES = ("mae", "rmse", "bias", "std", "max_abs")
_HEALTH_NAMES = (
    "window_s", "confidence", "windows", "above_fraction", "below_fraction", "longest_above_s",
    "diverging",
)  # fmt: skip
_STEP_NAMES = ("t_step", "size", "band", "rise_time", "settling_time", "overshoot_pct")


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
        "control.saturated_fraction", "control.longest_saturation_s",
        "control.max_abs_delta_cmd", "control.u_limit",
        "filter.mean_nis", "filter.nis_dof", "filter.mean_nees", "filter.nees_dof",
        *(f"filter.{key}" for key in _HEALTH_NAMES),
        *(f"faults.{key}" for key in FAULT_COUNTS),
    ]  # fmt: skip
    for j in range(len(_step_windows(signals))):
        names += [f"steps.{j}.{s}" for s in _STEP_NAMES]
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


class StreamedMetrics:
    """Running per-run sums of the metrics, fed block by block."""

    def __init__(
        self, B: int, n: int, signals: ScenarioSignals, tail_start: int, ts: float
    ) -> None:
        self.B, self.n = B, n
        self.count = 0
        self.nis_count = np.zeros(B)
        # the windowed NIS test of diagnostics.filter_divergence, summed as the run streams
        m, self.win_edges = nis_window_edges(n, ts)
        self.window_s = m * ts
        n_win = self.win_edges.size - 1
        self.win_total = np.zeros((n_win, B))
        self.win_count = np.zeros((n_win, B), dtype=np.int64)
        self.win_gated = np.zeros((n_win, B), dtype=np.int64)
        self.sum = np.zeros((6, B))
        self.sumabs = np.zeros((6, B))
        self.mean = np.zeros((6, B))
        self.m2 = np.zeros((6, B))
        self.maxabs = np.zeros((6, B))
        self.sat_count = np.zeros(B)
        self.sat_run = np.zeros(B, dtype=np.int64)
        self.sat_best = np.zeros(B, dtype=np.int64)
        self.max_cmd = np.zeros(B)
        self.nis_sum = np.zeros(B)
        self.nees_sum = np.zeros(B)
        self.nis_step = np.zeros(n)
        self.nees_step = np.zeros(n)
        self.tail_start = tail_start
        self.tail_max = np.zeros(B)
        self.windows = _step_windows(signals)
        nw = len(self.windows)
        self.first10 = np.full((nw, B), -1, dtype=np.int64)
        self.first90 = np.full((nw, B), -1, dtype=np.int64)
        self.last_out = np.full((nw, B), -1, dtype=np.int64)
        self.max_exc = np.full((nw, B), -np.inf)
        self.progress0 = np.full((nw, B), np.nan)
        self._E = np.empty((0, 6, B))
        self._absE = np.empty((0, 6, B))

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
        """Steps ``k0 … k0+T−1``: X, XH (T, 4, B), D, SAT, nis, nees (T, B), zref (T,).

        ``status`` (T, B): the filter's UPDATED / MISSING / REJECTED of each step
        (None: every step updated). The NIS sums take the measurements used.
        """
        T = X.shape[0]
        if self._E.shape[0] < T:
            self._E = np.empty((T, 6, self.B))
            self._absE = np.empty((T, 6, self.B))
        E, absE = self._E[:T], self._absE[:T]
        np.subtract(zref[:, None], X[:, 0], out=E[:, 0])
        np.negative(X[:, 1:3], out=E[:, 1:3])
        np.subtract(X[:, :3], XH[:, :3], out=E[:, 3:6])
        np.abs(E, out=absE)
        sum_b = E.sum(axis=0)
        self.sum += sum_b
        self.sumabs += absE.sum(axis=0)
        np.maximum(self.maxabs, absE.max(axis=0), out=self.maxabs)
        # Chan et al.'s merge of (count, mean, M2), two-pass within the block
        mean_b = sum_b / T
        E -= mean_b
        m2_b = np.einsum("tib,tib->ib", E, E)
        n_a, n_ab = self.count, self.count + T
        delta = mean_b - self.mean
        self.mean += delta * (T / n_ab)
        self.m2 += m2_b + delta**2 * (n_a * T / n_ab)
        self.count = n_ab
        # saturation: count, longest run (carried across blocks), largest command
        self.sat_count += SAT.sum(axis=0)
        idx = np.arange(T)[:, None]
        last_free = np.maximum.accumulate(np.where(SAT, -1 - self.sat_run[None, :], idx), axis=0)
        run = idx - last_free
        np.maximum(self.sat_best, run.max(axis=0), out=self.sat_best)
        self.sat_run = run[-1].copy()
        np.maximum(self.max_cmd, np.abs(D).max(axis=0), out=self.max_cmd)
        if status is None:
            nis_used = nis
            self.nis_count += T
            used_count = None  # every step used: a window's count is its length
            gated = None
        else:
            used = status == UPDATED
            nis_used = np.where(used, nis, 0.0)
            self.nis_count += used.sum(axis=0)
            used_count = used.astype(np.int64)
            gated = (status == REJECTED).astype(np.int64)
        self.nis_sum += nis_used.sum(axis=0)
        self.nees_sum += nees.sum(axis=0)
        self.nis_step[k0 : k0 + T] = nis_used.sum(axis=1)
        edges = self.win_edges
        w0 = int(np.searchsorted(edges, k0, side="right")) - 1
        while w0 < edges.size - 1 and edges[w0] < k0 + T:
            a, b = max(int(edges[w0]), k0) - k0, min(int(edges[w0 + 1]), k0 + T) - k0
            self.win_total[w0] += nis_used[a:b].sum(axis=0)
            self.win_count[w0] += b - a if used_count is None else used_count[a:b].sum(axis=0)
            if gated is not None:
                self.win_gated[w0] += gated[a:b].sum(axis=0)
            w0 += 1
        self.nees_step[k0 : k0 + T] = nees.sum(axis=1)
        j0 = max(self.tail_start - k0, 0)
        if j0 < T:
            np.maximum(self.tail_max, absE[j0:, 0].max(axis=0), out=self.tail_max)
        for w_i, w in enumerate(self.windows):
            a, b = max(w.k0, k0), min(w.k1, k0 + T)
            if a >= b:
                continue
            zz = X[a - k0 : b - k0, 0]
            off = a - w.k0  # index of this slice's first sample inside the window
            progress = (zz - w.before) / w.size
            if a == w.k0:
                self.progress0[w_i] = progress[0]
            for hits, first in ((progress >= 0.1, self.first10), (progress >= 0.9, self.first90)):
                any_hit = hits.any(axis=0)
                new = any_hit & (first[w_i] < 0)
                first[w_i] = np.where(new, off + np.argmax(hits, axis=0), first[w_i])
            outside = np.abs(zref[a - k0 : b - k0, None] - zz) > w.band
            any_out = outside.any(axis=0)
            last = off + (b - a - 1) - np.argmax(outside[::-1], axis=0)
            self.last_out[w_i] = np.where(any_out, last, self.last_out[w_i])
            exc = ((zz - w.level) * np.sign(w.size)).max(axis=0)
            np.maximum(self.max_exc[w_i], exc, out=self.max_exc[w_i])

    def result(self, u_limit: np.ndarray, ts: float) -> dict[str, np.ndarray]:
        """The per-run metrics by :func:`metric_names` (``u_limit``: each run's limit [rad])."""
        n = self.count
        out: dict[str, np.ndarray] = {}
        for i, group in enumerate((*_ERROR_NAMES, *_ESTIMATE_NAMES)):
            out[f"{group}.mae"] = self.sumabs[i] / n
            # mean(e²) = var + mean², both terms ≥ 0: no cancellation
            out[f"{group}.rmse"] = np.sqrt(self.m2[i] / n + self.mean[i] ** 2)
            out[f"{group}.bias"] = self.sum[i] / n
            out[f"{group}.std"] = np.sqrt(self.m2[i] / n)
            out[f"{group}.max_abs"] = self.maxabs[i].copy()
        B = self.B
        out["control.saturated_fraction"] = self.sat_count / n
        out["control.longest_saturation_s"] = self.sat_best * ts
        out["control.max_abs_delta_cmd"] = self.max_cmd.copy()
        out["control.u_limit"] = np.array(u_limit, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):  # no measurement used: NaN
            out["filter.mean_nis"] = np.where(
                self.nis_count > 0, self.nis_sum / self.nis_count, np.nan
            )
        out["filter.nis_dof"] = np.full(B, 3.0)
        out["filter.mean_nees"] = self.nees_sum / n
        out["filter.nees_dof"] = np.full(B, 4.0)
        health = window_verdicts(
            self.win_total, self.win_count, self.win_gated, self.window_s, NIS_CONFIDENCE
        )
        out["filter.window_s"] = np.full(B, self.window_s)
        out["filter.confidence"] = np.full(B, NIS_CONFIDENCE)
        for key in _HEALTH_NAMES[2:]:
            out[f"filter.{key}"] = health[key].astype(float)
        for j, w in enumerate(self.windows):
            f10, f90 = self.first10[j], self.first90[j]
            defined = (f10 >= 0) & (f90 >= 0) & (self.progress0[j] < 0.1)
            rise = np.where(defined, w.tt[np.maximum(f90, 0)] - w.tt[np.maximum(f10, 0)], np.nan)
            last = self.last_out[j]
            after = np.minimum(last + 1, w.tt.size - 1)
            settling = np.where(
                last < 0, 0.0, np.where(last == w.tt.size - 1, np.nan, w.tt[after])
            )
            with np.errstate(over="ignore"):  # a step of a few ulps: ±inf, as the reference
                overshoot = np.maximum(0.0, self.max_exc[j]) / abs(w.size) * 100
            out[f"steps.{j}.t_step"] = np.full(B, w.t_step)
            out[f"steps.{j}.size"] = np.full(B, w.size)
            out[f"steps.{j}.band"] = np.full(B, w.band)
            out[f"steps.{j}.rise_time"] = rise
            out[f"steps.{j}.settling_time"] = settling
            out[f"steps.{j}.overshoot_pct"] = overshoot
        return out
