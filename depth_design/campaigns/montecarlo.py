"""Monte Carlo campaigns: many seeded runs, sampled parameters, their statistics.

:func:`run_montecarlo` runs ``n`` closed loops of a configuration, each with
its own noise seed and, with ``vary``, its own sampled vehicle or gains
(:mod:`.sampling`), and reports the distribution of every metric of
``metrics.json``, how many runs stay stable, the spread of the gain and phase
margins over the sampled parameters and the filter's NEES/NIS consistency
(:mod:`depth_design.estimation.consistency`). The runs are cut into chunks of
``chunk_size`` (:mod:`.chunks`), each made when it starts (:mod:`.plan`); the
chunks are simulated one after the other (or on Dask, :mod:`.dask`) and merged in
order, a column of the table of runs at a time (:mod:`.runs`), so the same campaign
gives the same numbers wherever it runs.

Stability. ``stable_fraction`` is the fraction of runs whose linear closed
loop is stable: the run's PID law (:func:`~depth_design.control.pid.pid_law_ss`,
no saturation) on its sampled plant discretised as the scenario says, unity
feedback on the true depth (:mod:`depth_design.analysis.batch_margins`, loop
``"euler"``/``"zoh"``). The saturated simulation can stay bounded when this
loop is unstable (the paper's limit cycle), so ``bounded_fraction`` says in
addition how many runs kept ``|z_ref − z|`` within ``tail_bound_m`` over the
last quarter of the run. The margins (GM [dB], PM [deg]) are those of the
continuous loop ``(kp + ki/s + kd·s)·G(s)``. With a nonlinear truth plant
(``[plant] model``, :mod:`depth_design.model.truth`), ``vary`` samples its
coefficients and the runs fly it; the linear checks (``stable_fraction``, the
margins) are then those of the design model ``[vehicle]``, the same for every run,
and ``bounded_fraction`` is what the sampled vehicles did.

Examples
--------
>>> from depth_design.config import Config
>>> cfg = Config().with_(scenario={"duration": 4.0, "steps": [[0.5, 5.0]], "disturbance": []})
>>> mc = run_montecarlo(cfg, 20, vary="a2=±20%", progress=False)
>>> mc.n, round(mc.metrics["tracking.z.rmse"].mean, 2) > 0
(20, True)
>>> sorted(mc.consistency)
['nees', 'nis']
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..analysis.batch_margins import gain_margin_db
from ..config.config import Config
from ..core.errors import ConfigError
from ..estimation.consistency import ensemble_test
from ..estimation.gains import FilterGains
from ..model.stacked import vehicle_params
from ..simulation.batch import prepare_batch
from ..system.models import LoopModels, as_models
from .checkpoint import Checkpoint, StoredChunk, campaign_key
from .chunks import ENGINES, FAN_RUNS, ChunkResult, ChunkTask, run_chunk
from .dask import SCHEDULER_TIMEOUT_S, SchedulerLostError, run_dask
from .plan import FAN_POINTS, CampaignPlan
from .results import MetricSummary, MonteCarloResult
from .runs import ChunkPart, RunTable
from .sampling import VaryItem, parse_vary

__all__ = ["FAN_POINTS", "run_local", "run_montecarlo"]


def _progress(enabled: bool | None, total: int) -> Any:
    show = sys.stderr.isatty() if enabled is None else enabled
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc="montecarlo", file=sys.stderr)


def run_local(tasks: Iterable[ChunkTask], on_done: Callable[[ChunkResult], None]) -> None:
    """Run the chunks one after the other in this process, handing each result to
    ``on_done``."""
    for task in tasks:
        on_done(run_chunk(task))


def run_montecarlo(
    design: Config | LoopModels,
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
    checkpoint: Checkpoint | None = None,
    resume: bool = False,
    scheduler_timeout: float = SCHEDULER_TIMEOUT_S,
) -> MonteCarloResult:
    """Run a Monte Carlo campaign of ``n`` runs of ``config``.

    Parameters
    ----------
    design : Config or LoopModels
        The nominal design and scenario (its models are built once for the whole
        campaign); ``sensor.seed`` seeds the campaign.
    n : int
        Number of runs (≥ 2).
    vary : str or sequence of VaryItem, optional
        Parameters to sample (:func:`parse_vary`).
    engine : {"batch", "reference"}
        :func:`~depth_design.simulation.batch.simulate_batch` or
        :func:`~depth_design.simulation.loop.simulate` run by run (slow; the check).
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
    checkpoint : Checkpoint, optional
        Keep each chunk's result there as it finishes (:mod:`.checkpoint`); the result's
        table of runs is then those files, read a column at a time (the campaign holds one
        chunk in memory, whatever ``n``), until the checkpoint is discarded. Without one,
        the table stays in memory (about 600 bytes a run).
    resume : bool
        Take the chunks ``checkpoint`` holds (of the same campaign: checked) and run the
        others only; the result is the same as the uninterrupted campaign's, bit for bit,
        but for ``elapsed_s`` and the resumed counts.
    scheduler_timeout : float
        On Dask, how long [s] a lost scheduler may stay away before the campaign stops
        (a :class:`~.dask.SchedulerLostError`; the checkpoint keeps the finished chunks).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ConfigError
        On a bad argument, a bad ``vary`` item (a PID gain of a cascade or an
        LQI design included), or Dask missing when a scheduler is asked for.
    """
    models = as_models(design)
    config = models.config
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise ConfigError(f"n must be an integer ≥ 2; got {n!r}")
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(map(repr, ENGINES))}; got {engine!r}")
    if not (isinstance(scheduler_timeout, int | float) and scheduler_timeout > 0):
        raise ConfigError(
            f"scheduler_timeout must be a float in the range (0, inf); got {scheduler_timeout!r}"
        )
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
    plan = CampaignPlan(models, n, items, engine, chunk_size)
    kept: dict[int, StoredChunk] = {}
    if checkpoint is not None:
        key = campaign_key(config, [i.describe() for i in items], n, chunk_size, engine)
        kept = checkpoint.start(key, resume)  # n and chunk_size in the key: the same chunks
    elif resume:
        raise ConfigError("resume needs a checkpoint (depth-design montecarlo --out DIR)")
    todo = [s for s in plan.starts if s not in kept]
    resumed_runs = sum(p.size for p in kept.values())
    parts: list[ChunkPart] = list(kept.values())

    bar = _progress(progress, n)
    if bar is not None and resumed_runs:
        bar.update(resumed_runs)

    def done(res: ChunkResult) -> None:
        # with a checkpoint, the table reads the chunk's file: nothing is held here
        parts.append(res if checkpoint is None else checkpoint.save(res))
        if bar is not None:
            bar.update(res.size)

    if scheduler is None and engine == "batch":
        prepare_batch(models)  # set-up: the compiled loop loaded, before the clock starts
    try:
        t0 = time.perf_counter()
        recomputed: int | None = None
        if scheduler is None:
            run_local(plan.tasks(todo), done)  # each chunk's inputs made as it starts
            elapsed = time.perf_counter() - t0
        elif todo:  # another process builds the models of its chunks
            remote = [replace(t, models=None) for t in plan.tasks(todo)]
            try:
                elapsed, recomputed = run_dask(
                    remote, scheduler, done, cluster_options, scheduler_timeout
                )
            except SchedulerLostError as exc:
                if checkpoint is None:
                    raise
                raise SchedulerLostError(
                    f"{exc}; {checkpoint.finished()} of {len(plan.starts)} chunks are kept in "
                    f"{checkpoint.path}: run the same command with --resume"
                ) from None
        else:
            elapsed = 0.0
    finally:
        if bar is not None:
            bar.close()
    result = _merge(models, plan, RunTable(parts), elapsed, tail_bound_m, confidence, scheduler)
    return replace(
        result, resumed_chunks=len(kept), resumed_runs=resumed_runs, recomputed_chunks=recomputed
    )


def _merge(
    models: LoopModels,
    plan: CampaignPlan,
    table: RunTable,
    elapsed: float,
    tail_bound_m: float,
    confidence: float,
    scheduler: str | None,
) -> MonteCarloResult:
    """The campaign's statistics, read from its table a column (or a chunk) at a time, so
    that nothing here grows with the number of runs but one column."""
    config, n = models.config, plan.n
    parts = table.parts
    nees_sum = np.zeros(config.n_steps)
    nis_sum = np.zeros(config.n_steps)
    for p in parts:  # in chunk order, so the sums do not depend on where chunks ran
        nees_sum += p.array("nees_step_sum")
        nis_sum += p.array("nis_step_sum")
    depth = np.concatenate([p.array("depth_samples") for p in parts if p.start < FAN_RUNS])
    settled = max(p.filter_settled_step for p in parts)
    if plan.engine == "reference":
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
    metrics = {k: MetricSummary.of(v) for k, v in table.group("metric").items()}
    margins: dict[str, Any] | None = None
    if "margin:gm" in table.names:  # the PID's continuous loops
        gm = table.column("margin:gm")
        no_phase_crossover = int(np.sum(~np.isfinite(gm)))
        gm_db = MetricSummary.of(gain_margin_db(gm))
        del gm
        pm = table.column("margin:pm_deg")
        margins = {
            "gm_db": gm_db,
            "pm_deg": MetricSummary.of(pm),
            "no_phase_crossover": no_phase_crossover,
            "no_gain_crossover": int(np.sum(~np.isfinite(pm))),
            "continuous_stable_fraction": float(np.mean(table.column("margin:stable"))),
        }
    return MonteCarloResult(
        config=config,
        n=n,
        engine=plan.engine,
        vary=plan.items,
        elapsed_s=elapsed,
        runs=table,
        metrics=metrics,
        stable_fraction=float(np.mean(table.column("stable"))),
        diverged_runs=int(np.sum(table.column("diverged"))),
        bounded_fraction=float(np.mean(table.column("tail_max_error") <= tail_bound_m)),
        tail_bound_m=tail_bound_m,
        margin_summary=margins,
        consistency=consistency,
        signals=models.signals,
        sample_index=np.arange(0, config.n_steps, plan.sample_every),
        depth_samples=depth,
        chunk_size=plan.chunk_size,
        scheduler=scheduler,
    )
