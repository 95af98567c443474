"""The unit of work of a campaign: a chunk of runs, as plain data, and its result.

:class:`ChunkTask` holds runs ``start … start+len(seeds)−1`` of a campaign
(picklable: what Dask sends to a worker); :func:`run_chunk` simulates it with
its engine — the batch engine, or the reference loop run by run (slow; the
check) — and returns a :class:`ChunkResult`: per-run metrics and the ensemble
sums of NEES and NIS. :func:`run_chunk` is a pure function of the task, so a
chunk gives the same numbers wherever and however often it runs.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..analysis.batch_margins import batch_margins, law_loop_stable
from ..config.config import Config
from ..core.errors import SimulationDivergedError
from ..estimation.kalman import kalman_filter
from ..model.faults import UPDATED
from ..model.truth import TRUTH_MODELS
from ..simulation.batch import simulate_batch
from ..simulation.loop import simulate
from ..simulation.metrics import metrics_dict
from ..simulation.spec import BatchSpec
from ..simulation.streamed import flatten_metrics, metric_names
from ..system.models import LoopModels, build_models
from .engines import ENGINES

__all__ = [
    "CHUNK_ARRAYS",
    "ENGINES",
    "FAN_RUNS",
    "MARGIN_FIELDS",
    "ChunkResult",
    "ChunkTask",
    "run_chunk",
]

#: Runs whose sampled depth a campaign keeps for the fan of depth responses (the first
#: ones): its percentiles need no more, and the campaign's memory then does not grow with N.
FAN_RUNS = 2000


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
        Keep the depth every this many steps (for the fan figure; of the campaign's first
        :data:`FAN_RUNS` runs).
    models : LoopModels or None
        The models of ``config`` when the chunk runs in this process (built once for the
        whole campaign); None for a chunk sent to another process, which builds them.
    truth : ndarray, shape (m, k), optional
        Each run's nonlinear truth plant as its row of numbers, when ``config.plant`` is
        not the linear model (``plant`` is then the design model only).
    samples : dict of str to ndarray
        The runs' sampled values (given back with the result, for the table of runs).
    """

    config: Config
    engine: str
    start: int
    seeds: np.ndarray
    plant: np.ndarray
    gains: np.ndarray
    sample_every: int
    models: LoopModels | None = field(default=None, compare=False, repr=False)
    truth: np.ndarray | None = None
    samples: dict[str, np.ndarray] = field(default_factory=dict)

    def _models(self) -> LoopModels:
        return self.models if self.models is not None else build_models(self.config)


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk sends back: its runs' columns and the ensemble sums of NEES/NIS.

    Attributes
    ----------
    start : int
        Index of the chunk's first run in the campaign.
    metrics : dict of str to ndarray
        Every metric of each run (dotted names).
    nees_step_sum, nis_step_sum : ndarray, shape (n_steps,)
        Sums over the chunk's runs, step by step.
    nees_available : bool
    tail_max_error : ndarray
        ``max |z_ref − z|`` of each run over its last quarter [m].
    depth_samples : ndarray
        Sampled depth of the chunk's runs among the campaign's first :data:`FAN_RUNS`.
    filter_settled_step : int
    seeds : ndarray of int64
    samples : dict of str to ndarray
        Each run's sampled values.
    stable : ndarray of bool
        Each run's linear discrete loop stable (see :mod:`.montecarlo`).
    margins : dict of str to ndarray
        The continuous loop's ``gm, pm_deg, wpc, wgc, stable, pole_max`` of each run
        (:class:`~depth_design.analysis.batch_margins.MarginsBatch`'s fields), for the
        PID; empty for another structure.
    diverged : ndarray of bool or None
        Each run's simulated state left the floating-point range (inf or NaN): the run
        is kept, its metrics as the engine left them (not finite where the divergence
        reached them; all NaN from the reference loop, which stops there). None: no
        run diverged.
    """

    start: int
    metrics: dict[str, np.ndarray]
    nees_step_sum: np.ndarray
    nis_step_sum: np.ndarray
    nees_available: bool
    tail_max_error: np.ndarray
    depth_samples: np.ndarray
    filter_settled_step: int
    seeds: np.ndarray
    samples: dict[str, np.ndarray]
    stable: np.ndarray
    margins: dict[str, np.ndarray]
    diverged: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Runs in the chunk."""
        return int(self.seeds.size)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array of the chunk by its name in a campaign's table of runs
        (:mod:`.runs`): the fields, ``metric:<name>``, ``sample:<name>`` and
        ``margin:<name>``."""
        out = {f: getattr(self, f) for f in CHUNK_ARRAYS}
        if self.diverged is None:
            out["diverged"] = np.zeros(self.size, dtype=bool)
        out.update({f"metric:{k}": v for k, v in self.metrics.items()})
        out.update({f"sample:{k}": v for k, v in self.samples.items()})
        out.update({f"margin:{k}": v for k, v in self.margins.items()})
        return out

    @property
    def names(self) -> list[str]:
        """The names of :meth:`arrays`."""
        return list(self.arrays())

    def array(self, name: str) -> np.ndarray:
        """One array of :meth:`arrays`."""
        return self.arrays()[name]


#: The array fields of a :class:`ChunkResult` (beside its metrics, samples and margins).
CHUNK_ARRAYS = ("seeds", "tail_max_error", "stable", "nees_step_sum", "nis_step_sum",
                "depth_samples", "diverged")  # fmt: skip

#: The fields of :class:`~depth_design.analysis.batch_margins.MarginsBatch` a chunk keeps.
MARGIN_FIELDS = ("gm", "pm_deg", "wpc", "wgc", "stable", "pole_max")


def run_chunk(task: ChunkTask) -> ChunkResult:
    """Simulate one chunk with its engine, and check each run's linear loop (a pure
    function of the task)."""
    if task.models is None:  # a chunk sent to another process builds its models once
        task = replace(task, models=build_models(task.config))
    return _batch_chunk(task) if task.engine == "batch" else _reference_chunk(task)


def _run_columns(task: ChunkTask) -> dict[str, Any]:
    """The chunk's seeds and samples, each run's linear discrete loop stable, and the
    PID's continuous-loop margins.

    Runs of the same plant and gains share one loop (without ``vary``, the chunk's
    runs are one loop); each loop's numbers do not depend on the others computed
    with it, so a campaign gives the same values whatever its chunks.
    """
    cfg, models = task.config, task._models()
    ts, method = cfg.scenario.ts, cfg.scenario.discretization
    columns: dict[str, Any] = {"seeds": task.seeds, "samples": task.samples}
    if models.structure.pid_gains:  # the PID's loops, vectorised: stability and margins
        uniq, inv = np.unique(np.hstack([task.plant, task.gains[:, :3]]), axis=0,
                              return_inverse=True)  # fmt: skip
        inv = inv.reshape(-1)
        disc = batch_margins(uniq[:, :5], uniq[:, 5:], loop=method, ts=ts)
        cont = batch_margins(uniq[:, :5], uniq[:, 5:], loop="continuous")
        margins = {f: getattr(cont, f)[inv] for f in MARGIN_FIELDS}
        return {**columns, "stable": disc.stable[inv], "margins": margins}
    # any other structure: its law as designed, on each run's plant
    uniq, inv = np.unique(task.plant, axis=0, return_inverse=True)
    stable = law_loop_stable(models.law_ss(), uniq, ts, method)[inv.reshape(-1)]
    return {**columns, "stable": stable, "margins": {}}


def _batch_chunk(task: ChunkTask) -> ChunkResult:
    gains = task.gains.copy()
    gains[:, 3] = np.radians(gains[:, 3])
    spec = BatchSpec.from_config(
        task._models(), seeds=task.seeds, plant=task.plant, gains=gains, truth=task.truth
    )
    r = simulate_batch(spec, sample_every=task.sample_every)
    assert r.depth_samples is not None
    return ChunkResult(
        start=task.start,
        metrics=r.metrics,
        nees_step_sum=r.nees_step_sum,
        nis_step_sum=r.nis_step_sum,
        nees_available=True,
        tail_max_error=r.tail_max_error,
        depth_samples=r.depth_samples[: _fan_rows(task)].copy(),
        filter_settled_step=r.filter_settled_step,
        diverged=r.diverged.copy(),
        **_run_columns(task),
    )


def _fan_rows(task: ChunkTask) -> int:
    """How many of the chunk's runs keep their sampled depth (those before :data:`FAN_RUNS`)."""
    return max(0, min(len(task.seeds), FAN_RUNS - task.start))


def _run_config(task: ChunkTask, i: int) -> Config:
    """The configuration of the chunk's run ``i``: its seed and gains."""
    cfg = task.config
    kp, ki, kd, lim_deg = (float(v) for v in task.gains[i])
    controller = replace(cfg.controller, kp=kp, ki=ki, kd=kd, u_limit_deg=lim_deg)
    return replace(cfg, controller=controller, sensor=replace(cfg.sensor, seed=int(task.seeds[i])))


def _reference_chunk(task: ChunkTask) -> ChunkResult:
    cfg = task.config
    nominal = task._models()
    n = cfg.n_steps
    names = metric_names(nominal.signals)
    m = len(task.seeds)
    metrics = {k: np.full(m, np.nan) for k in names}
    # The filter's covariance does not depend on the measurements when every update
    # is made (no faults): its posterior sequence, from filterpy, gives the NEES.
    faults_free = not getattr(cfg, "faults", None) or cfg.faults == type(cfg.faults)()
    p_inv = None
    if faults_free:
        kf = kalman_filter(cfg.kalman, nominal.filter_model)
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
    diverged = np.zeros(m, dtype=bool)
    k_tail = math.floor(0.75 * (n - 1))
    for i in range(m):
        run = nominal.with_config(_run_config(task, i))
        row = task.plant[i] if task.truth is None else task.truth[i]
        truth = TRUTH_MODELS[cfg.plant.model].from_row(
            row, cfg.scenario.ts, cfg.scenario.discretization
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the design warnings are the same for every run
            try:
                result = simulate(run, plant=truth)
            except SimulationDivergedError:  # the run stops there: reported as diverged
                diverged[i] = True
                tail[i], depth[i] = math.inf, math.nan
                nees_sum[:] = nis_sum[:] = math.inf
                continue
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
        depth_samples=depth[: _fan_rows(task)].copy(),
        filter_settled_step=0,
        diverged=diverged,
        **_run_columns(task),
    )
