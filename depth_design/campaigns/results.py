"""A campaign's statistics: :class:`MetricSummary` of each metric, :class:`MonteCarloResult`."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from ..analysis.batch_margins import MarginsBatch
from ..config.config import Config
from ..core.html import Mark, html_table
from ..estimation.consistency import ConsistencyTest
from ..model.scenario import ScenarioSignals
from .sampling import VaryItem

__all__ = ["CI_LEVEL", "MetricSummary", "MonteCarloResult"]

#: Confidence level of the interval on each metric's mean.
CI_LEVEL = 0.95


@dataclass(frozen=True)
class MetricSummary:
    """Distribution of one metric over the runs where it is defined.

    Attributes
    ----------
    count : int
        Runs where the metric is defined (finite).
    undefined : int
        Runs where it is not (``null`` in ``metrics.json``, e.g. a step that never settles).
    mean, std : float
        Sample mean and standard deviation (``ddof = 1``).
    p5, p50, p95 : float
        Percentiles (linear interpolation).
    ci_low, ci_high : float
        95 % confidence interval on the mean, Student's t with ``count − 1`` dof.
    """

    count: int
    undefined: int
    mean: float
    std: float
    p5: float
    p50: float
    p95: float
    ci_low: float
    ci_high: float

    @classmethod
    def of(cls, values: np.ndarray) -> MetricSummary:
        v = np.asarray(values, dtype=float)
        finite = v[np.isfinite(v)]
        c = int(finite.size)
        if c == 0:
            nan = math.nan
            return cls(0, int(v.size), nan, nan, nan, nan, nan, nan, nan)
        mean = float(np.mean(finite))
        std = float(np.std(finite, ddof=1)) if c > 1 else 0.0
        p5, p50, p95 = (float(x) for x in np.percentile(finite, [5, 50, 95]))
        if c > 1:
            half = float(stats.t.ppf(0.5 + CI_LEVEL / 2, c - 1)) * std / math.sqrt(c)
        else:
            half = math.nan
        return cls(c, int(v.size - c), mean, std, p5, p50, p95, mean - half, mean + half)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": _json(self.mean),
            "std": _json(self.std),
            "percentiles": {"p5": _json(self.p5), "p50": _json(self.p50), "p95": _json(self.p95)},
            "ci": {"level": CI_LEVEL, "low": _json(self.ci_low), "high": _json(self.ci_high)},
            "count": self.count,
            "undefined": self.undefined,
        }


def _json(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo campaign and its statistics.

    Attributes
    ----------
    config : Config
        The nominal configuration.
    n : int
        Number of runs.
    engine : str
    vary : tuple of VaryItem
        The sampled parameters.
    elapsed_s : float
        Wall time of the simulations themselves (chunks run and merged; not the
        set-up, the margins or the figures) [s].
    seeds : ndarray of int64, shape (n,)
    samples : dict of str to ndarray
        The sampled parameter values, per run.
    per_run : dict of str to ndarray
        Every metric of every run (dotted names).
    metrics : dict of str to MetricSummary
    stable : ndarray of bool, shape (n,)
        Linear discrete loop of each run stable (see the module notes).
    bounded : ndarray of bool, shape (n,)
        ``|z_ref − z| ≤ tail_bound_m`` over the last quarter of the run.
    tail_bound_m : float
    margins : MarginsBatch or None
        Continuous-loop margins of each run's plant and gains, for the PID (the
        vectorised margins are those of its loop; None for another structure).
    consistency : dict of str to ConsistencyTest
        ``"nees"`` (when available: always from the batch engine, from the
        reference engine without faults) and ``"nis"`` (without faults: with
        them the NIS average over the runs is not ``χ²(3N)/N``).
    signals : ScenarioSignals
    sample_index : ndarray of int
        Steps of ``depth_samples``.
    depth_samples : ndarray, shape (min(n, FAN_RUNS), m)
        True depth at ``sample_index`` of the first
        :data:`~depth_design.campaigns.chunks.FAN_RUNS` runs (the fan of depth responses).
    chunk_size : int
    scheduler : str or None
        The Dask scheduler used, if any.
    resumed_chunks, resumed_runs : int
        Chunks (and their runs) taken from the checkpoint of an interrupted campaign
        rather than run (``--resume``); ``elapsed_s`` is the time of the others.
    recomputed_chunks : int or None
        On Dask, chunks run more than once because their worker was lost (None without
        Dask, or when the scheduler could not count them).
    """

    config: Config
    n: int
    engine: str
    vary: tuple[VaryItem, ...]
    elapsed_s: float
    seeds: np.ndarray
    samples: dict[str, np.ndarray]
    per_run: dict[str, np.ndarray]
    metrics: dict[str, MetricSummary]
    stable: np.ndarray
    bounded: np.ndarray
    tail_bound_m: float
    margins: MarginsBatch | None
    consistency: dict[str, ConsistencyTest]
    signals: ScenarioSignals
    sample_index: np.ndarray
    depth_samples: np.ndarray
    chunk_size: int
    scheduler: str | None = None
    resumed_chunks: int = 0
    resumed_runs: int = 0
    recomputed_chunks: int | None = None

    @property
    def stable_fraction(self) -> float:
        """Fraction of runs whose linear discrete loop is stable."""
        return float(np.mean(self.stable))

    @property
    def bounded_fraction(self) -> float:
        """Fraction of runs that kept the depth error within ``tail_bound_m`` at the end."""
        return float(np.mean(self.bounded))

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``depth-design montecarlo --json`` (NaN and inf as null)."""
        m, sc = self.margins, self.config.scenario
        structure = self.config.controller.structure
        if m is None:
            loop = (
                f"not computed for structure {structure!r}: the vectorised margins are those "
                "of the PID's loop (depth-design margins gives the nominal design's)"
            )
            margins: dict[str, Any] = {
                "loop": loop,
                "gm_db": MetricSummary.of(np.zeros(0)).to_dict(),
                "pm_deg": MetricSummary.of(np.zeros(0)).to_dict(),
                "no_phase_crossover": None,
                "no_gain_crossover": None,
            }
            definition = (
                f"linear closed loop ({structure} law as designed on the nominal model, no "
                f"saturation, fed the plant's outputs) on each run's plant, {sc.discretization} "
                f"at ts = {sc.ts:g} s, poles inside the unit circle"
            )
            continuous = None
        else:
            margins = {
                "loop": "continuous: (kp + ki/s + kd s) G(s)",
                "gm_db": MetricSummary.of(m.gm_db).to_dict(),
                "pm_deg": MetricSummary.of(m.pm_deg).to_dict(),
                "no_phase_crossover": int(np.sum(~np.isfinite(m.gm))),
                "no_gain_crossover": int(np.sum(~np.isfinite(m.pm_deg))),
            }
            definition = (
                "linear closed loop (PID law, no saturation) on each run's plant, "
                f"{sc.discretization} at ts = {sc.ts:g} s, poles inside the unit circle"
            )
            continuous = float(np.mean(m.stable))
        return {
            "n": self.n,
            "elapsed_s": self.elapsed_s,
            "resumed": {"chunks": self.resumed_chunks, "runs": self.resumed_runs},
            "engine": self.engine,
            "scheduler": self.scheduler,
            "recomputed_chunks": self.recomputed_chunks,
            "chunk_size": self.chunk_size,
            "seed": self.config.sensor.seed,
            "vary": [i.describe() for i in self.vary],
            "sampling": "uniform within ± the given width of the nominal value",
            "metrics": {k: s.to_dict() for k, s in self.metrics.items()},
            "stable_fraction": self.stable_fraction,
            "stability": {
                "definition": definition,
                "stable_fraction": self.stable_fraction,
                "continuous_stable_fraction": continuous,
                "bounded_fraction": self.bounded_fraction,
                "bounded_definition": (
                    f"|z_ref - z| <= {self.tail_bound_m:g} m over the last quarter of the run"
                ),
            },
            "margins": margins,
            "consistency": {k: t.to_dict() for k, t in self.consistency.items()},
        }

    def _repr_html_(self) -> str:
        names = ("tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
                 "control.saturated_fraction", "filter.mean_nees", "filter.mean_nis")  # fmt: skip
        rows: list[list[Any]] = []
        for name in names:
            s = self.metrics.get(name)
            if s is not None:
                rows.append([name, s.mean, s.std, s.p5, s.p50, s.p95])
        out = html_table(
            ["metric", "mean", "std", "p5", "p50", "p95"], rows,
            caption=f"{self.n} runs ({', '.join(i.describe() for i in self.vary) or 'seeds'})",
        )  # fmt: skip
        checks: list[list[Any]] = [
            ["stable fraction", Mark(f"{self.stable_fraction:.3f}", self.stable_fraction == 1.0)],
            ["bounded fraction", f"{self.bounded_fraction:.3f}"],
        ]
        checks += [
            [f"{k.upper()} consistency", Mark(t.verdict, t.passed)]
            for k, t in self.consistency.items()
        ]
        return out + html_table(["", "value"], checks)

    def runs_table(self, start: int = 0, stop: int | None = None) -> tuple[list[str], np.ndarray]:
        """Column names and a (runs, columns) array of runs ``start … stop−1`` (all by
        default): run, seed, sampled values, metrics."""
        rows = slice(start, self.n if stop is None else stop)
        names = ["run", "seed", *self.samples, *self.per_run]
        cols = [np.arange(self.n)[rows], self.seeds[rows].astype(float)]
        cols += [v[rows] for v in self.samples.values()]
        cols += [v[rows] for v in self.per_run.values()]
        return names, np.column_stack(cols)

    def _csv_blocks(self, rows: int = 10_000) -> Iterator[str]:
        """The CSV text of :meth:`runs_csv`, a block of ``rows`` runs at a time (so that a
        large campaign's table is never held whole, in memory or as text)."""
        names = ["run", "seed", *self.samples, *self.per_run]
        yield ",".join(names) + "\n"
        for start in range(0, self.n, rows):
            _, data = self.runs_table(start, start + rows)
            lines = []
            for row in data:
                cells = [str(int(row[0])), str(int(self.seeds[int(row[0])]))]
                cells += ["" if not math.isfinite(v) else repr(float(v)) for v in row[2:]]
                lines.append(",".join(cells))
            yield "\n".join(lines) + "\n"

    def runs_csv(self) -> str:
        """:meth:`runs_table` as CSV text (empty cells where a metric is undefined)."""
        return "".join(self._csv_blocks())

    def write_runs_csv(self, path: Path) -> None:
        """:meth:`runs_csv` written to ``path`` block by block (the same bytes)."""
        with open(path, "w", encoding="utf-8", newline="") as fh:
            for block in self._csv_blocks():
                fh.write(block)

    def plot(self) -> dict[str, Figure]:
        """The campaign's figures: histograms, the fan of depth responses, margins, NEES/NIS."""
        figs = {"histograms": self._histograms(), "fan": self._fan()}
        if self.margins is not None:
            figs["margins"] = self.margins.plot()
        for name, test in self.consistency.items():
            figs[f"consistency_{name}"] = test.plot(self.signals.t)
        return figs

    def _histograms(self) -> Figure:
        names = [
            "tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
            "estimation.theta.rmse", "control.saturated_fraction", "filter.mean_nis",
        ]  # fmt: skip
        fig = Figure(figsize=(10, 6), layout="constrained")
        axes = fig.subplots(2, 3).ravel()
        for ax, name in zip(axes, names, strict=True):
            v = self.per_run.get(name, np.zeros(0))
            v = v[np.isfinite(v)]
            if v.size:
                ax.hist(v, bins=min(50, max(5, v.size // 10)), color="C0")
                ax.axvline(float(np.mean(v)), color="C3", lw=1.0)
            ax.set(xlabel=name, ylabel="runs")
            ax.grid(True, alpha=0.3)
        vary = ", ".join(i.describe() for i in self.vary) or "noise seeds only"
        fig.suptitle(f"{self.n} runs ({vary})")
        return fig

    def _fan(self) -> Figure:
        fig = Figure(figsize=(9, 4), layout="constrained")
        ax = fig.subplots()
        t = self.signals.t[self.sample_index]
        z = self.depth_samples
        q = np.nanpercentile(z, [5, 25, 50, 75, 95], axis=0)
        ax.fill_between(t, q[0], q[4], color="C0", alpha=0.2, label="5–95 %")
        ax.fill_between(t, q[1], q[3], color="C0", alpha=0.4, label="25–75 %")
        ax.plot(t, q[2], color="C0", lw=1.0, label="median")
        ax.plot(self.signals.t, self.signals.z_ref, "k--", lw=1.0, label="z reference")
        shown = "" if len(z) == self.n else f" (the first {len(z)})"
        ax.set(xlabel="time [s]", ylabel="z [m]", title=f"Depth of {self.n} runs{shown}")
        ax.invert_yaxis()
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
        return fig
