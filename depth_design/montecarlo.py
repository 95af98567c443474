"""Monte Carlo campaigns: many seeded runs, sampled parameters, their statistics.

:func:`run_montecarlo` runs ``n`` closed loops of a configuration, each with
its own noise seed and, with ``vary``, its own sampled vehicle or gains, and
reports the distribution of every metric of ``metrics.json``, how many runs
stay stable, the spread of the gain and phase margins over the sampled
parameters and the filter's NEES/NIS consistency (:mod:`depth_design.consistency`).

Reproducibility. From ``SeedSequence(config.sensor.seed)`` two children are
spawned: the first spawns one child per run, whose first 64-bit word (shifted
to 63 bits) is the run's ``sensor.seed``, so run ``i`` is exactly
``simulate(config with sensor.seed = seeds[i])``; the second seeds the
generator of the parameter samples, which draws ``(n, 9)`` uniforms on
``[−1, 1]`` for all the parameters of :data:`VARY_FIELDS` in that order and
uses the columns of the varied ones (so varying one more parameter does not
change the others' samples). The runs are cut into chunks of ``chunk_size``;
the chunks are simulated one after the other (or on Dask, see
:mod:`depth_design.distributed`) and merged in order, so the same campaign
gives the same numbers wherever it runs.

Sampling (``vary``). ``"u0=±10%,a2=±20%"`` samples each named parameter
uniformly within ± that fraction of its nominal value (``"kd=±0.05"`` without
``%``: within ± that amount, in the parameter's unit). Vehicle parameters are
those of the TRUE plant: the controller and the filter keep the nominal
design (a robustness study of the design as built). Every sampled value must
satisfy the field's constraint at both ends of its range.

Stability. ``stable_fraction`` is the fraction of runs whose linear closed
loop is stable: the run's PID law (:func:`~depth_design.controller.pid_law_ss`,
no saturation) on its sampled plant discretised as the scenario says, unity
feedback on the true depth (:mod:`depth_design.fastmargins`, loop
``"euler"``/``"zoh"``). The saturated simulation can stay bounded when this
loop is unstable (the paper's limit cycle), so ``bounded_fraction`` says in
addition how many runs kept ``|z_ref − z|`` within ``tail_bound_m`` over the
last quarter of the run. The margins (GM [dB], PM [deg]) are those of the
continuous loop ``(kp + ki/s + kd·s)·G(s)``.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design import Config
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=4.0, steps=((0.5, 5.0),),
...                                        disturbance=()))
>>> mc = run_montecarlo(cfg, 20, vary="a2=±20%", progress=False)
>>> mc.n, round(mc.metrics["tracking.z.rmse"].mean, 2) > 0
(20, True)
>>> sorted(mc.consistency)
['nees', 'nis']
"""

from __future__ import annotations

import math
import re
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from .batch import BatchSpec, flatten_metrics, metric_names, simulate_batch
from .config import Config, Controller, Vehicle
from .consistency import ConsistencyTest, ensemble_test
from .errors import ConfigError, SimulationDivergedError
from .fastmargins import MarginsBatch, batch_margins
from .faults import UPDATED
from .scenario import ScenarioSignals, scenario_signals
from .stacked import VEHICLE_FIELDS, vehicle_params

__all__ = [
    "ENGINES",
    "VARY_FIELDS",
    "ChunkResult",
    "ChunkTask",
    "MetricSummary",
    "MonteCarloResult",
    "VaryItem",
    "parse_vary",
    "run_chunk",
    "run_local",
    "run_montecarlo",
    "run_seeds",
    "sample_parameters",
]

#: The engines a campaign can run on.
ENGINES = ("batch", "reference")

#: Parameters ``vary`` can sample, in the order their uniforms are drawn.
VARY_FIELDS = (*VEHICLE_FIELDS, "kp", "ki", "kd", "u_limit_deg")

#: Confidence level of the interval on each metric's mean.
CI_LEVEL = 0.95

#: Steps of the depth samples kept for the fan of responses (at most).
FAN_POINTS = 400


# ---------------------------------------------------------------------------
# parameter sampling


@dataclass(frozen=True)
class VaryItem:
    """One sampled parameter: uniform within ``± half_width`` (× nominal if relative)."""

    name: str
    half_width: float
    relative: bool

    def describe(self) -> str:
        return (
            f"{self.name}=±{self.half_width * 100:g}%"
            if self.relative
            else (f"{self.name}=±{self.half_width:g}")
        )


_ITEM = re.compile(
    r"^\s*(?P<name>[a-z_0-9]+)\s*=\s*(?:±|\+-|\+/-)\s*(?P<num>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"
    r"\s*(?P<pct>%?)\s*$"
)


def _field_constraint(name: str) -> Any:
    import dataclasses

    cls = Vehicle if name in VEHICLE_FIELDS else Controller
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata["constraint"]


def parse_vary(spec: str | None, config: Config | None = None) -> tuple[VaryItem, ...]:
    """Parse ``"u0=±10%,a2=±20%,kd=±0.05"`` into items (``+-`` may stand for ``±``).

    Parameters
    ----------
    spec : str or None
        Comma-separated ``name=±X%`` (relative) or ``name=±X`` (absolute) items;
        ``None`` or ``""`` samples nothing.
    config : Config, optional
        When given, each parameter's range around its nominal value is checked
        against the field's constraint (e.g. ``tau_act`` must stay > 0).

    Raises
    ------
    ConfigError
        Naming the item, on an unknown parameter, a malformed item, a
        duplicate, a zero width, or a range the parameter does not allow.

    Examples
    --------
    >>> [i.describe() for i in parse_vary("u0=±10%, a2=+-20%,kd=±0.05")]
    ['u0=±10%', 'a2=±20%', 'kd=±0.05']
    >>> parse_vary("a3=±10%")
    Traceback (most recent call last):
    ...
    depth_design.errors.ConfigError: --vary item 'a3=±10%' names an unknown parameter 'a3'; ...
    """
    if spec is None or not spec.strip():
        return ()
    items: list[VaryItem] = []
    for raw in spec.split(","):
        m = _ITEM.match(raw)
        if m is None:
            raise ConfigError(
                f"--vary item {raw.strip()!r} must look like 'name=±10%' or 'name=±0.5'"
            )
        name, num, pct = m["name"], float(m["num"]), m["pct"] == "%"
        if name not in VARY_FIELDS:
            raise ConfigError(
                f"--vary item {raw.strip()!r} names an unknown parameter {name!r}; "
                f"allowed: {', '.join(VARY_FIELDS)}"
            )
        if any(i.name == name for i in items):
            raise ConfigError(f"--vary item {raw.strip()!r} repeats the parameter {name!r}")
        width = num / 100 if pct else num
        if not (math.isfinite(width) and width > 0):
            raise ConfigError(f"--vary item {raw.strip()!r} must have a width > 0; got {num!r}")
        item = VaryItem(name, width, pct)
        structure = None if config is None else config.controller.structure
        if name in ("kp", "ki", "kd") and structure not in (None, "pid"):
            others = ", ".join(p for p in VARY_FIELDS if p not in ("kp", "ki", "kd"))
            raise ConfigError(
                f"--vary item {raw.strip()!r} varies a PID gain, but controller.structure is "
                f"{structure!r}; allowed for it: {others}"
            )
        if config is not None:
            lo, hi = _range(item, config)
            constraint = _field_constraint(name)
            for end in (lo, hi):
                if not constraint.contains(end):
                    raise ConfigError(
                        f"--vary item {raw.strip()!r} reaches {name} = {end:g}, outside "
                        f"{constraint.describe()}"
                    )
        items.append(item)
    return tuple(items)


def _nominal(name: str, config: Config) -> float:
    section = config.vehicle if name in VEHICLE_FIELDS else config.controller
    return float(getattr(section, name))


def _range(item: VaryItem, config: Config) -> tuple[float, float]:
    nominal = _nominal(item.name, config)
    half = abs(nominal) * item.half_width if item.relative else item.half_width
    return nominal - half, nominal + half


def run_seeds(seed: int, n: int) -> np.ndarray:
    """The ``n`` runs' seeds derived from ``seed`` (see the module notes).

    Examples
    --------
    >>> s = run_seeds(0, 3)
    >>> s.dtype, bool(np.array_equal(s, run_seeds(0, 3))), len(set(s.tolist()))
    (dtype('int64'), True, 3)
    """
    noise_root = np.random.SeedSequence(seed).spawn(2)[0]
    words = [child.generate_state(1, np.uint64)[0] for child in noise_root.spawn(n)]
    return (np.array(words, dtype=np.uint64) >> np.uint64(1)).astype(np.int64)


def sample_parameters(config: Config, n: int, items: Sequence[VaryItem]) -> dict[str, np.ndarray]:
    """The sampled values of the varied parameters, ``name → (n,)`` (see the module notes)."""
    param_root = np.random.SeedSequence(config.sensor.seed).spawn(2)[1]
    u = np.random.default_rng(param_root).uniform(-1.0, 1.0, (n, len(VARY_FIELDS)))
    out: dict[str, np.ndarray] = {}
    for item in items:
        lo, hi = _range(item, config)
        col = u[:, VARY_FIELDS.index(item.name)]
        out[item.name] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * col
    return out


# ---------------------------------------------------------------------------
# chunks: the unit of work, local or on Dask


@dataclass(frozen=True)
class ChunkTask:
    """Runs ``start … start+len(seeds)−1`` of a campaign, as plain data (picklable).

    Attributes
    ----------
    config : Config
    engine : str
        ``"batch"`` or ``"reference"``.
    start : int
        Index of the chunk's first run in the campaign.
    seeds : ndarray of int64
    plant : ndarray, shape (m, 5)
        True plant of each run.
    gains : ndarray, shape (m, 4)
        ``[kp, ki, kd, u_limit_deg]`` of each run.
    sample_every : int
        Keep the depth every this many steps (for the fan figure).
    """

    config: Config
    engine: str
    start: int
    seeds: np.ndarray
    plant: np.ndarray
    gains: np.ndarray
    sample_every: int


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk sends back: per-run metrics and the ensemble sums of NEES/NIS."""

    start: int
    metrics: dict[str, np.ndarray]
    nees_step_sum: np.ndarray
    nis_step_sum: np.ndarray
    nees_available: bool
    tail_max_error: np.ndarray
    depth_samples: np.ndarray
    filter_settled_step: int


def run_chunk(task: ChunkTask) -> ChunkResult:
    """Simulate one chunk with its engine (a pure function of the task)."""
    if task.engine == "batch":
        return _batch_chunk(task)
    return _reference_chunk(task)


def _batch_chunk(task: ChunkTask) -> ChunkResult:
    gains = task.gains.copy()
    gains[:, 3] = np.radians(gains[:, 3])
    spec = BatchSpec.from_config(task.config, seeds=task.seeds, plant=task.plant, gains=gains)
    r = simulate_batch(spec, sample_every=task.sample_every)
    assert r.depth_samples is not None
    if r.diverged.any():
        bad = task.start + np.flatnonzero(r.diverged)
        seed = int(task.seeds[bad[0] - task.start])
        raise SimulationDivergedError(
            f"the closed loop diverged (non-finite state) in {bad.size} runs, the first run "
            f"{int(bad[0])} (seed {seed}); narrow the sampled ranges"
        )
    return ChunkResult(
        start=task.start,
        metrics=r.metrics,
        nees_step_sum=r.nees_step_sum,
        nis_step_sum=r.nis_step_sum,
        nees_available=True,
        tail_max_error=r.tail_max_error,
        depth_samples=r.depth_samples,
        filter_settled_step=r.filter_settled_step,
    )


def _run_config(task: ChunkTask, i: int) -> Config:
    """The configuration of the chunk's run ``i``: its seed and gains."""
    cfg = task.config
    kp, ki, kd, lim_deg = (float(v) for v in task.gains[i])
    controller = replace(cfg.controller, kp=kp, ki=ki, kd=kd, u_limit_deg=lim_deg)
    return replace(cfg, controller=controller, sensor=replace(cfg.sensor, seed=int(task.seeds[i])))


def _reference_chunk(task: ChunkTask) -> ChunkResult:
    from .discretization import plant_model
    from .estimator import kalman_filter
    from .loop import simulate
    from .metrics import metrics_dict

    cfg = task.config
    n = cfg.n_steps
    names = metric_names(scenario_signals(cfg.scenario))
    m = len(task.seeds)
    metrics = {k: np.full(m, np.nan) for k in names}
    # The filter's covariance does not depend on the measurements when every update
    # is made (no faults): its posterior sequence, from filterpy, gives the NEES.
    faults_free = not getattr(cfg, "faults", None) or cfg.faults == type(cfg.faults)()
    p_inv = None
    if faults_free:
        kf = kalman_filter(cfg)
        p_inv = np.empty((n, 4, 4))
        for k in range(n):
            kf.update(np.zeros(3))
            p_inv[k] = np.linalg.inv(kf.P)
            kf.predict(u=np.zeros((1, 1)))
    nees_sum = np.zeros(n)
    nis_sum = np.zeros(n)
    tail = np.zeros(m)
    idx = np.arange(0, n, task.sample_every)
    depth = np.empty((m, idx.size))
    k_tail = math.floor(0.75 * (n - 1))
    for i in range(m):
        run_cfg = _run_config(task, i)
        vehicle = Vehicle(**dict(zip(VEHICLE_FIELDS, task.plant[i].tolist(), strict=True)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the design warnings are the same for every run
            result = simulate(run_cfg, plant=plant_model(replace(run_cfg, vehicle=vehicle)))
            flat = flatten_metrics(metrics_dict(result))
        for name in names:
            if name in flat:
                metrics[name][i] = flat[name]
        e = result.x - result.x_hat
        if p_inv is not None:
            nees = np.einsum("ki,kij,kj->k", e, p_inv, e)
            nees_sum += nees
            metrics["filter.mean_nees"][i] = float(np.mean(nees))
        metrics["filter.nees_dof"][i] = 4.0
        used = result.fault_log is None or result.fault_log.status == UPDATED
        nis_sum += np.where(used, result.nis, 0.0)  # the measurements the filter used, as batch
        tail[i] = float(np.max(np.abs(result.z_ref[k_tail:] - result.x[k_tail:, 0])))
        depth[i] = result.x[idx, 0]
    return ChunkResult(
        start=task.start,
        metrics=metrics,
        nees_step_sum=nees_sum,
        nis_step_sum=nis_sum,
        nees_available=p_inv is not None,
        tail_max_error=tail,
        depth_samples=depth,
        filter_settled_step=0,
    )


# ---------------------------------------------------------------------------
# statistics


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
    margins : MarginsBatch
        Continuous-loop margins of each run's plant and gains.
    consistency : dict of str to ConsistencyTest
        ``"nees"`` (when available: always from the batch engine, from the
        reference engine without faults) and ``"nis"`` (without faults: with
        them the NIS average over the runs is not ``χ²(3N)/N``).
    signals : ScenarioSignals
    sample_index : ndarray of int
        Steps of ``depth_samples``.
    depth_samples : ndarray, shape (n, m)
        True depth of each run at ``sample_index``.
    chunk_size : int
    scheduler : str or None
        The Dask scheduler used, if any.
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
    margins: MarginsBatch
    consistency: dict[str, ConsistencyTest]
    signals: ScenarioSignals
    sample_index: np.ndarray
    depth_samples: np.ndarray
    chunk_size: int
    scheduler: str | None = None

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
        return {
            "n": self.n,
            "elapsed_s": self.elapsed_s,
            "engine": self.engine,
            "scheduler": self.scheduler,
            "chunk_size": self.chunk_size,
            "seed": self.config.sensor.seed,
            "vary": [i.describe() for i in self.vary],
            "sampling": "uniform within ± the given width of the nominal value",
            "metrics": {k: s.to_dict() for k, s in self.metrics.items()},
            "stable_fraction": self.stable_fraction,
            "stability": {
                "definition": (
                    "linear closed loop (PID law, no saturation) on each run's plant, "
                    f"{sc.discretization} at ts = {sc.ts:g} s, poles inside the unit circle"
                ),
                "stable_fraction": self.stable_fraction,
                "continuous_stable_fraction": float(np.mean(m.stable)),
                "bounded_fraction": self.bounded_fraction,
                "bounded_definition": (
                    f"|z_ref - z| <= {self.tail_bound_m:g} m over the last quarter of the run"
                ),
            },
            "margins": {
                "loop": "continuous: (kp + ki/s + kd s) G(s)",
                "gm_db": MetricSummary.of(m.gm_db).to_dict(),
                "pm_deg": MetricSummary.of(m.pm_deg).to_dict(),
                "no_phase_crossover": int(np.sum(~np.isfinite(m.gm))),
                "no_gain_crossover": int(np.sum(~np.isfinite(m.pm_deg))),
            },
            "consistency": {k: t.to_dict() for k, t in self.consistency.items()},
        }

    def runs_table(self) -> tuple[list[str], np.ndarray]:
        """Column names and an (n, columns) array: run, seed, sampled values, metrics."""
        names = ["run", "seed", *self.samples, *self.per_run]
        cols = [np.arange(self.n), self.seeds.astype(float), *self.samples.values()]
        cols += list(self.per_run.values())
        return names, np.column_stack(cols)

    def runs_csv(self) -> str:
        """:meth:`runs_table` as CSV text (empty cells where a metric is undefined)."""
        names, data = self.runs_table()
        lines = [",".join(names)]
        for row in data:
            cells = [str(int(row[0])), str(int(self.seeds[int(row[0])]))]
            cells += ["" if not math.isfinite(v) else repr(float(v)) for v in row[2:]]
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"

    def plot(self) -> dict[str, Figure]:
        """The campaign's figures: histograms, the fan of depth responses, margins, NEES/NIS."""
        figs = {
            "histograms": self._histograms(),
            "fan": self._fan(),
            "margins": self.margins.plot(),
        }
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
        ax.set(xlabel="time [s]", ylabel="z [m]", title=f"Depth of {self.n} runs")
        ax.invert_yaxis()
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
        return fig


# ---------------------------------------------------------------------------
# the campaign


def _tasks(
    config: Config,
    engine: str,
    seeds: np.ndarray,
    plant: np.ndarray,
    gains: np.ndarray,
    chunk_size: int,
    sample_every: int,
) -> list[ChunkTask]:
    return [
        ChunkTask(
            config=config,
            engine=engine,
            start=s,
            seeds=seeds[s : s + chunk_size],
            plant=plant[s : s + chunk_size],
            gains=gains[s : s + chunk_size],
            sample_every=sample_every,
        )
        for s in range(0, len(seeds), chunk_size)
    ]


def _progress(enabled: bool | None, total: int) -> Any:
    show = sys.stderr.isatty() if enabled is None else enabled
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc="montecarlo", file=sys.stderr)


def run_local(
    tasks: Sequence[ChunkTask], on_done: Callable[[ChunkResult], None] | None = None
) -> list[ChunkResult]:
    """Run the chunks one after the other in this process."""
    out = []
    for task in tasks:
        res = run_chunk(task)
        if on_done is not None:
            on_done(res)
        out.append(res)
    return out


def run_montecarlo(
    config: Config,
    n: int,
    *,
    vary: str | Sequence[VaryItem] | None = None,
    engine: str = "batch",
    scheduler: str | None = None,
    chunk_size: int = 1000,
    progress: bool | None = None,
    tail_bound_m: float = 1.0,
    confidence: float = 0.95,
    cluster_options: dict[str, Any] | None = None,
) -> MonteCarloResult:
    """Run a Monte Carlo campaign of ``n`` runs of ``config``.

    Parameters
    ----------
    config : Config
        The nominal design and scenario; ``config.sensor.seed`` seeds the campaign.
    n : int
        Number of runs (≥ 2).
    vary : str or sequence of VaryItem, optional
        Parameters to sample (:func:`parse_vary`).
    engine : {"batch", "reference"}
        :func:`~depth_design.batch.simulate_batch` or
        :func:`~depth_design.loop.simulate` run by run (slow; the check).
    scheduler : str, optional
        ``"local"`` for a Dask ``LocalCluster``, or a scheduler address
        (``"tcp://host:8786"``); default: run in this process.
    chunk_size : int
        Runs per chunk (one Dask task each).
    progress : bool, optional
        Show a tqdm progress bar on stderr; default: when stderr is a terminal.
    tail_bound_m : float
        Bound on ``|z_ref − z|`` over the last quarter of a run for ``bounded_fraction`` [m].
    confidence : float
        Two-sided confidence level of the NEES/NIS intervals.
    cluster_options : dict, optional
        Keyword arguments of ``dask.distributed.LocalCluster`` (``scheduler="local"``).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ConfigError
        On a bad argument, a bad ``vary`` item (a PID gain of a cascade or an
        LQI design included), or Dask missing when a scheduler is asked for.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise ConfigError(f"n must be an integer ≥ 2; got {n!r}")
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(map(repr, ENGINES))}; got {engine!r}")
    if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise ConfigError(f"chunk_size must be an integer ≥ 1; got {chunk_size!r}")
    if not (isinstance(tail_bound_m, int | float) and math.isfinite(tail_bound_m)) or (
        tail_bound_m <= 0
    ):
        raise ConfigError(
            f"tail_bound_m must be a float in the range (0, inf); got {tail_bound_m!r}"
        )
    items = (
        tuple(vary) if vary is not None and not isinstance(vary, str) else parse_vary(vary, config)
    )
    seeds = run_seeds(config.sensor.seed, n)
    samples = sample_parameters(config, n, items)
    plant = np.tile(vehicle_params(config.vehicle), (n, 1))
    for j, name in enumerate(VEHICLE_FIELDS):
        if name in samples:
            plant[:, j] = samples[name]
    c = config.controller
    gains = np.tile([c.kp, c.ki, c.kd, c.u_limit_deg], (n, 1))
    for j, name in enumerate(("kp", "ki", "kd", "u_limit_deg")):
        if name in samples:
            gains[:, j] = samples[name]
    n_steps = config.n_steps
    sample_every = max(1, math.ceil(n_steps / FAN_POINTS))
    tasks = _tasks(config, engine, seeds, plant, gains, chunk_size, sample_every)

    bar = _progress(progress, n)

    def done(res: ChunkResult) -> None:
        if bar is not None:
            bar.update(len(res.tail_max_error))

    try:
        t0 = time.perf_counter()
        if scheduler is None:
            parts = run_local(tasks, done)
            elapsed = time.perf_counter() - t0
        else:
            from .distributed import run_dask

            parts, elapsed = run_dask(tasks, scheduler, done, cluster_options)
    finally:
        if bar is not None:
            bar.close()
    return _merge(config, n, engine, items, elapsed, seeds, samples, plant, gains, parts,
                  tail_bound_m, confidence, chunk_size, scheduler, sample_every)  # fmt: skip


def _merge(
    config: Config,
    n: int,
    engine: str,
    items: tuple[VaryItem, ...],
    elapsed: float,
    seeds: np.ndarray,
    samples: dict[str, np.ndarray],
    plant: np.ndarray,
    gains: np.ndarray,
    parts: list[ChunkResult],
    tail_bound_m: float,
    confidence: float,
    chunk_size: int,
    scheduler: str | None,
    sample_every: int,
) -> MonteCarloResult:
    parts = sorted(parts, key=lambda p: p.start)
    per_run = {k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics}
    nees_sum = np.zeros_like(parts[0].nees_step_sum)
    nis_sum = np.zeros_like(parts[0].nis_step_sum)
    for p in parts:  # in chunk order, so the sums do not depend on where chunks ran
        nees_sum += p.nees_step_sum
        nis_sum += p.nis_step_sum
    tail = np.concatenate([p.tail_max_error for p in parts])
    depth = np.concatenate([p.depth_samples for p in parts])
    settled = max(p.filter_settled_step for p in parts)
    if engine == "reference":
        from .batch import FilterGains

        k = config.kalman
        fg = FilterGains(
            vehicle_params(config.vehicle, a2=config.a2_est)[None, :],
            np.array([[*k.q_diag, *k.r_diag, *k.p0_diag]]),
            config.scenario.ts, config.scenario.discretization, config.n_steps,
        )  # fmt: skip
        settled = fg.settled_step()
    settled = min(settled, config.n_steps - 1)
    consistency = {}
    if all(p.nees_available for p in parts):
        consistency["nees"] = ensemble_test(
            "nees", nees_sum, runs=n, dof=4, confidence=confidence, first_step=settled
        )
    if not config.faults.any:
        # with faults, the runs' measurements at a step are not all used (dropouts, the
        # gate) and the spikes are not Gaussian: the NIS average is not χ²(3N)/N
        consistency["nis"] = ensemble_test(
            "nis", nis_sum, runs=n, dof=3, confidence=confidence, first_step=settled
        )
    ts = config.scenario.ts
    uniq, inv = np.unique(np.hstack([plant, gains[:, :3]]), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    disc = batch_margins(uniq[:, :5], uniq[:, 5:], loop=config.scenario.discretization, ts=ts)
    cont = batch_margins(uniq[:, :5], uniq[:, 5:], loop="continuous")
    margins = MarginsBatch(
        loop="continuous",
        gm=cont.gm[inv], pm_deg=cont.pm_deg[inv], wpc=cont.wpc[inv], wgc=cont.wgc[inv],
        stable=cont.stable[inv], pole_max=cont.pole_max[inv],
    )  # fmt: skip
    return MonteCarloResult(
        config=config,
        n=n,
        engine=engine,
        vary=items,
        elapsed_s=elapsed,
        seeds=seeds,
        samples=samples,
        per_run=per_run,
        metrics={k: MetricSummary.of(v) for k, v in per_run.items()},
        stable=disc.stable[inv],
        bounded=tail <= tail_bound_m,
        tail_bound_m=tail_bound_m,
        margins=margins,
        consistency=consistency,
        signals=scenario_signals(config.scenario),
        sample_index=np.arange(0, config.n_steps, sample_every),
        depth_samples=depth,
        chunk_size=chunk_size,
        scheduler=scheduler,
    )
