"""Monte Carlo campaigns: many seeded runs, sampled parameters, their statistics.

:func:`run_montecarlo` runs ``n`` closed loops of a configuration, each with
its own noise seed and, with ``vary``, its own sampled vehicle or gains
(:mod:`.sampling`), and reports the distribution of every metric of
``metrics.json``, how many runs stay stable, the spread of the gain and phase
margins over the sampled parameters and the filter's NEES/NIS consistency
(:mod:`depth_design.estimation.consistency`). The runs are cut into chunks of
``chunk_size`` (:mod:`.chunks`); the chunks are simulated one after the other
(or on Dask, :mod:`.dask`) and merged in order, so the same campaign gives the
same numbers wherever it runs.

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
>>> from dataclasses import replace
>>> from depth_design.config import Config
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
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..analysis.batch_margins import MarginsBatch, batch_margins, law_loop_stable
from ..config.config import Config
from ..core.errors import ConfigError
from ..estimation.consistency import ensemble_test
from ..estimation.gains import FilterGains
from ..model.stacked import VEHICLE_FIELDS, vehicle_params
from ..simulation.batch import prepare_batch
from ..system.models import LoopModels, as_models
from .checkpoint import Checkpoint, campaign_key
from .chunks import ENGINES, ChunkResult, ChunkTask, run_chunk
from .dask import SCHEDULER_TIMEOUT_S, SchedulerLostError, run_dask
from .results import MetricSummary, MonteCarloResult
from .sampling import VaryItem, parse_vary, run_seeds, sample_parameters, truth_rows

__all__ = ["FAN_POINTS", "run_local", "run_montecarlo"]

#: Steps of the depth samples kept for the fan of responses (at most).
FAN_POINTS = 400


def _tasks(
    models: LoopModels,
    engine: str,
    seeds: np.ndarray,
    plant: np.ndarray,
    gains: np.ndarray,
    chunk_size: int,
    sample_every: int,
    truth: np.ndarray | None = None,
) -> list[ChunkTask]:
    return [
        ChunkTask(
            config=models.config,
            models=models,
            engine=engine,
            start=s,
            seeds=seeds[s : s + chunk_size],
            plant=plant[s : s + chunk_size],
            gains=gains[s : s + chunk_size],
            sample_every=sample_every,
            truth=None if truth is None else truth[s : s + chunk_size],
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
        Keep each chunk's result there as it finishes (:mod:`.checkpoint`).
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
    truth = truth_rows(config, samples, n)
    tasks = _tasks(models, engine, seeds, plant, gains, chunk_size, sample_every, truth)
    kept: dict[int, ChunkResult] = {}
    if checkpoint is not None:
        key = campaign_key(config, [i.describe() for i in items], n, chunk_size, engine)
        kept = checkpoint.start(key, resume)  # n and chunk_size in the key: the same chunks
    elif resume:
        raise ConfigError("resume needs a checkpoint (depth-design montecarlo --out DIR)")
    todo = [t for t in tasks if t.start not in kept]
    resumed_runs = sum(len(p.tail_max_error) for p in kept.values())

    bar = _progress(progress, n)
    if bar is not None and resumed_runs:
        bar.update(resumed_runs)

    def done(res: ChunkResult) -> None:
        if checkpoint is not None:
            checkpoint.save(res)
        if bar is not None:
            bar.update(len(res.tail_max_error))

    if scheduler is None and engine == "batch":
        prepare_batch(models)  # set-up: the compiled loop loaded, before the clock starts
    try:
        t0 = time.perf_counter()
        recomputed: int | None = None
        if scheduler is None:
            parts = run_local(todo, done)
            elapsed = time.perf_counter() - t0
        elif todo:  # another process builds the models of its chunks
            remote = [replace(t, models=None) for t in todo]
            try:
                parts, elapsed, recomputed = run_dask(
                    remote, scheduler, done, cluster_options, scheduler_timeout
                )
            except SchedulerLostError as exc:
                if checkpoint is None:
                    raise
                raise SchedulerLostError(
                    f"{exc}; {checkpoint.finished()} of {len(tasks)} chunks are kept in "
                    f"{checkpoint.path}: run the same command with --resume"
                ) from None
        else:
            parts, elapsed = [], 0.0
    finally:
        if bar is not None:
            bar.close()
    result = _merge(models, n, engine, items, elapsed, seeds, samples, plant, gains,
                    [*kept.values(), *parts], tail_bound_m, confidence, chunk_size, scheduler,
                    sample_every)  # fmt: skip
    return replace(
        result, resumed_chunks=len(kept), resumed_runs=resumed_runs, recomputed_chunks=recomputed
    )


def _merge(
    models: LoopModels,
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
    config = models.config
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
    method = config.scenario.discretization
    margins: MarginsBatch | None = None
    if models.structure.pid_gains:  # the PID's loops, vectorised: stability and margins
        uniq, inv = np.unique(np.hstack([plant, gains[:, :3]]), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        disc = batch_margins(uniq[:, :5], uniq[:, 5:], loop=method, ts=ts)
        cont = batch_margins(uniq[:, :5], uniq[:, 5:], loop="continuous")
        margins = MarginsBatch(
            loop="continuous",
            gm=cont.gm[inv], pm_deg=cont.pm_deg[inv], wpc=cont.wpc[inv], wgc=cont.wgc[inv],
            stable=cont.stable[inv], pole_max=cont.pole_max[inv],
        )  # fmt: skip
        stable = disc.stable[inv]
    else:  # any other structure: its law as designed, on each run's plant
        uniq, inv = np.unique(plant, axis=0, return_inverse=True)
        stable = law_loop_stable(models.law_ss(), uniq, ts, method)[inv.reshape(-1)]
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
        stable=stable,
        bounded=tail <= tail_bound_m,
        tail_bound_m=tail_bound_m,
        margins=margins,
        consistency=consistency,
        signals=models.signals,
        sample_index=np.arange(0, config.n_steps, sample_every),
        depth_samples=depth,
        chunk_size=chunk_size,
        scheduler=scheduler,
    )
