"""A campaign's statistics: :class:`MetricSummary` of each metric, :class:`MonteCarloResult`."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats

from ..analysis.batch_margins import MarginsBatch
from ..config.config import Config
from ..core.records import json_number
from ..estimation.consistency import ConsistencyTest
from ..model.scenario import ScenarioSignals
from . import tables
from .chunks import MARGIN_FIELDS
from .runs import Columns, RunTable
from .sampling import VaryItem

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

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
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's: inf, as such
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
            "mean": json_number(self.mean),
            "std": json_number(self.std),
            "percentiles": {
                "p5": json_number(self.p5),
                "p50": json_number(self.p50),
                "p95": json_number(self.p95),
            },
            "ci": {
                "level": CI_LEVEL,
                "low": json_number(self.ci_low),
                "high": json_number(self.ci_high),
            },
            "count": self.count,
            "undefined": self.undefined,
        }


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """A Monte Carlo campaign and its statistics.

    The statistics are computed when the campaign ends; every run's numbers stay in its
    table of runs (:class:`~depth_design.campaigns.runs.RunTable`: in memory, or the
    checkpoint's files on disk when the campaign kept one), and the per-run attributes
    (``per_run``, ``seeds``, ``samples``, ``stable``, ``bounded``, ``margins``) read
    their columns from it when they are asked for. A table kept on disk is gone once
    its checkpoint is discarded (``depth-design montecarlo --out`` does so once the
    outputs are written).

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
        Wall time of the chunks themselves (their inputs made, their runs simulated and
        their loops checked; not the set-up, the merge or the figures) [s].
    runs : RunTable
        Every run's seed, samples, metrics and loop checks.
    metrics : dict of str to MetricSummary
    stable_fraction : float
        Fraction of runs whose linear discrete loop is stable (see the module notes).
    bounded_fraction : float
        Fraction of runs that kept ``|z_ref − z| ≤ tail_bound_m`` over the last quarter.
    tail_bound_m : float
    margin_summary : dict or None
        For the PID: ``gm_db`` and ``pm_deg`` (:class:`MetricSummary`), the counts of
        loops without a phase (``no_phase_crossover``) or gain crossover, and the
        continuous loops' ``continuous_stable_fraction``; None for another structure.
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
    diverged_runs : int
        Runs whose simulated state left the floating-point range (inf or NaN): kept and
        counted, their metrics not finite where the divergence reached them (``null`` in
        the JSON, empty in ``runs.csv``, counted in each metric's ``undefined``), their
        depth not drawn (counted in the figures' titles).
    """

    config: Config
    n: int
    engine: str
    vary: tuple[VaryItem, ...]
    elapsed_s: float
    runs: RunTable = field(repr=False)
    metrics: dict[str, MetricSummary]
    stable_fraction: float
    bounded_fraction: float
    tail_bound_m: float
    margin_summary: dict[str, Any] | None
    consistency: dict[str, ConsistencyTest]
    signals: ScenarioSignals
    sample_index: np.ndarray
    depth_samples: np.ndarray
    chunk_size: int
    scheduler: str | None = None
    resumed_chunks: int = 0
    resumed_runs: int = 0
    recomputed_chunks: int | None = None
    diverged_runs: int = 0

    @property
    def per_run(self) -> Columns:
        """Every metric of every run (dotted names → arrays of shape (n,), each read from
        the table when it is looked up)."""
        return self.runs.group("metric")

    @property
    def samples(self) -> dict[str, np.ndarray]:
        """The sampled parameter values, per run."""
        return dict(self.runs.group("sample"))

    @property
    def seeds(self) -> np.ndarray:
        """Each run's ``sensor.seed`` (int64, shape (n,))."""
        return self.runs.column("seeds")

    @property
    def diverged(self) -> np.ndarray:
        """Each run's simulated state left the floating-point range (bool, shape (n,))."""
        return self.runs.column("diverged")

    @property
    def stable(self) -> np.ndarray:
        """Each run's linear discrete loop stable (bool, shape (n,))."""
        return self.runs.column("stable")

    @property
    def bounded(self) -> np.ndarray:
        """Each run kept ``|z_ref − z| ≤ tail_bound_m`` over its last quarter (bool)."""
        return self.runs.column("tail_max_error") <= self.tail_bound_m

    @property
    def margins(self) -> MarginsBatch | None:
        """Continuous-loop margins of each run's plant and gains, for the PID (the
        vectorised margins are those of its loop; None for another structure)."""
        if self.margin_summary is None:
            return None
        fields = {f: self.runs.column(f"margin:{f}") for f in MARGIN_FIELDS}
        return MarginsBatch(loop="continuous", **fields)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``depth-design montecarlo --json`` (NaN and inf as null)."""
        m, sc = self.margin_summary, self.config.scenario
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
                "gm_db": m["gm_db"].to_dict(),
                "pm_deg": m["pm_deg"].to_dict(),
                "no_phase_crossover": m["no_phase_crossover"],
                "no_gain_crossover": m["no_gain_crossover"],
            }
            definition = (
                "linear closed loop (PID law, no saturation) on each run's plant, "
                f"{sc.discretization} at ts = {sc.ts:g} s, poles inside the unit circle"
            )
            continuous = m["continuous_stable_fraction"]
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
            "diverged": {
                "runs": self.diverged_runs,
                "fraction": self.diverged_runs / self.n,
                "definition": "the simulated state left the floating-point range (inf or "
                "NaN); the run is kept, its metrics null where the divergence reached them",
            },
        }

    def _repr_html_(self) -> str:
        return tables.montecarlo_html(self)

    def summary(self) -> str:
        """The few lines ``depth-design montecarlo`` prints
        (:func:`~depth_design.campaigns.tables.montecarlo_summary`)."""
        return tables.montecarlo_summary(self)

    def runs_table(self, start: int = 0, stop: int | None = None) -> tuple[list[str], np.ndarray]:
        """Column names and a (runs, columns) array of runs ``start … stop−1`` (all by
        default): run, seed, sampled values, metrics."""
        stop = self.n if stop is None else stop
        names, blocks = self._columns(), []
        for first, cols in self.runs.blocks(names):
            lo, hi = max(start, first), min(stop, first + cols[0].size)
            if lo < hi:
                run = np.arange(lo, hi, dtype=float)
                block = [c[lo - first : hi - first].astype(float) for c in cols]
                blocks.append(np.column_stack([run, *block]))
        data = np.vstack(blocks) if blocks else np.zeros((0, len(names) + 1))
        return ["run", "seed", *self.runs.group("sample"), *self.per_run], data

    def _columns(self) -> list[str]:
        """The table's columns of :meth:`runs_table` but the run index."""
        return ["seeds", *(f"sample:{k}" for k in self.runs.group("sample")),
                *(f"metric:{k}" for k in self.per_run)]  # fmt: skip

    def _csv_blocks(self, rows: int = 10_000) -> Iterator[str]:
        """The CSV text of :meth:`runs_csv`, a block of at most ``rows`` runs at a time
        (a chunk's columns read once), so that a campaign's table is never held whole, in
        memory or as text."""
        yield ",".join(["run", "seed", *self.runs.group("sample"), *self.per_run]) + "\n"
        for first, cols in self.runs.blocks(self._columns(), rows):
            seeds, values = cols[0], np.column_stack([c.astype(float) for c in cols[1:]])
            lines = []
            for i, row in enumerate(values):
                cells = [str(first + i), str(int(seeds[i]))]
                cells += ["" if not math.isfinite(v) else repr(float(v)) for v in row]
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
        """The campaign's figures: histograms, the fan of depth responses, margins, NEES/NIS
        (:func:`~depth_design.campaigns.figures.montecarlo_figures`)."""
        from .figures import montecarlo_figures

        return montecarlo_figures(self)
