"""The closed loop for a batch of runs at once: a compiled loop over runs and time.

:func:`simulate_batch` runs B closed loops of :mod:`depth_design.simulation.loop`
side by side, each with its own noise seed, gains, command limit, true plant
and filter model, in the same step order (measure, filter update, controller
with anti-windup, plant, filter predict), with the same discretisations,
feedback choices, controller structures (each structure's compiled step,
:meth:`~depth_design.control.base.ControlStructure.batch_law`) and sensor
faults. For the same configuration and the same noise arrays its trajectories
equal :func:`~depth_design.simulation.loop.simulate`'s to 1e-9 (tests, and a
property test over random valid configurations). It is the one vectorised
engine of the package: the Monte Carlo campaigns, the report's consistency
test and the tuner's candidates all run through it. Its parts live beside it:
the compiled loop (:mod:`.kernel`), the batch's description (:mod:`.spec`),
the noise (:mod:`.noise`), the streamed metrics (:mod:`.streamed`), the result
(:mod:`.batch_result`), the filter's gain sequence
(:mod:`depth_design.estimation.gains`) and the filters under faults
(:mod:`depth_design.estimation.fault_filter`).

How it is fast:

- the step loop, the filter, the law and every streamed metric are one
  compiled function (numba, :mod:`.kernel`), run in parallel over chunks of
  runs and cached on disk (the first batch of a structure after install
  compiles it);
- a linear Kalman filter's covariance and gain sequence does not depend on
  the measurements: it is computed once per distinct filter model
  (:class:`~depth_design.estimation.gains.FilterGains`, vectorised over the
  models, cached and shared between calls) and stops being recomputed once the
  Riccati recursion reaches its floating-point fixed point;
- the metrics of :func:`depth_design.simulation.metrics.metrics_dict` (plus NEES) are
  accumulated step by step (running sums, Welford's variances, running maxima,
  first and last crossings for the step figures), so memory does not grow with
  the length of the run unless full trajectories are asked for
  (``keep="trajectories"``). Noise is drawn block by block of ``block_steps``
  steps from each run's generator, in the order the reference draws it;
- the calling thread draws the next block's noise while a worker thread runs
  the compiled loop on the current one (which releases the GIL), so the
  numbers are the same with ``threads=False``.

A run's noise is that of :func:`~depth_design.model.sensors.draw_noise` for its seed:
``default_rng(seed)`` gives the ``(n, 3)`` measurement normals, then the
``(n, 4)`` process normals. Process noise with all-zero standard deviations
is not drawn at all (adding ``0·w`` leaves the state as it is, and nothing is
drawn after it).

With sensor faults (``[faults]``, :mod:`depth_design.model.faults`), or measurement
noise that is not finite, a run's filter skips or rejects updates of its own,
so its covariance no longer follows the shared sequence: the engine then keeps
a covariance stack (``(4, 4, B)``, the runs last) and applies each run's
:class:`~depth_design.model.faults.FaultPlan` as the reference does (a dropout or a
non-finite reading: prediction only; a stuck sensor repeats its last reading;
spikes added; the NIS gate rejects), with filterpy's update (Joseph form) and
predict written over the stack. The plan (dropouts, and the outliers' signs
as int8) and the filter's status are kept for the whole run, 4 bytes per step
and run (7 with outliers); everything else still streams. The ``faults.*``
counts of :func:`~depth_design.simulation.metrics.fault_metrics` are in every run's metrics
(zeros, and every step updated, without faults).

Every run's metrics include the windowed NIS test of
:func:`~depth_design.estimation.nis.filter_divergence` (``filter.diverging`` and
the fractions of windows above and below their bounds), summed window by
window as the run streams.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design.config import Config
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=2.0, steps=((0.5, 1.0),),
...                                        disturbance=()))
>>> spec = BatchSpec.from_config(cfg, seeds=[0, 1, 2])
>>> result = simulate_batch(spec)
>>> len(result), result.metrics["tracking.z.rmse"].shape
(3, (3,))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError
from ..estimation.fault_filter import FaultyFilters, empty_fault_state
from ..estimation.filter_model import FilterModel
from ..estimation.gains import FilterGains, design_models, filter_gains
from ..model.faults import FAULT_COUNTS
from ..model.truth import TRUTH_MODELS
from ..model.vehicle import measurement_matrix
from ..system.models import LoopModels
from .batch_result import BatchResult, BatchTrajectories
from .noise import BatchNoise, check_batch_noise
from .spec import BatchSpec
from .streamed import StreamedMetrics

__all__ = [
    "KEEP",
    "BatchResult",
    "BatchSpec",
    "BatchTrajectories",
    "prepare_batch",
    "simulate_batch",
]

#: What :func:`simulate_batch` keeps: streamed metrics only, or every trajectory too.
KEEP = ("metrics", "trajectories")

#: The filter models' gain-sequence blocks when every run keeps its own covariance.
_NO_GAINS = (np.zeros((0, 0, 4, 7)), np.zeros((0, 0, 3, 3)), np.zeros((0, 0, 4, 4)),
             np.zeros((0, 0, 4)))  # fmt: skip


class _Inline:
    """An executor that runs each task at once, in the calling thread."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        fut: Future[Any] = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # handed to .result(), as a thread pool would
            fut.set_exception(exc)
        return fut


def _executor(threads: bool) -> ThreadPoolExecutor | _Inline:
    return ThreadPoolExecutor(max_workers=1) if threads else _Inline()


def _writeable(a: np.ndarray) -> np.ndarray:
    """``a`` itself when C-contiguous and writeable, else a copy that is."""
    return a if a.flags.c_contiguous and a.flags.writeable else np.array(a, order="C")


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    uniq, inverse = np.unique(a, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)


def simulate_batch(
    batch: BatchSpec | Sequence[Config | LoopModels],
    *,
    noise: np.ndarray | None = None,
    process_noise: np.ndarray | None = None,
    keep: str = "metrics",
    sample_every: int | None = None,
    block_steps: int | None = None,
    max_runs: int = 1000,
    threads: bool = True,
    filter_model: FilterModel | None = None,
) -> BatchResult:
    """Run a batch of closed loops.

    Parameters
    ----------
    batch : BatchSpec or sequence of Config or LoopModels
        The runs (a list of designs goes through :meth:`BatchSpec.from_configs`).
    noise : ndarray, shape (B, n_steps, 3), optional
        Measurement noise of every run instead of drawing it from the seeds.
    process_noise : ndarray, shape (B, n_steps, 4), optional
        Process noise of every run instead of drawing it from the seeds.
    keep : {"metrics", "trajectories"}
        Streamed metrics only (bounded memory), or every trajectory too.
    sample_every : int, optional
        Also keep the true depth every this many steps (``depth_samples``).
    block_steps : int, optional
        Steps per block of the noise draws (and of the compiled loop's calls); by
        default as many as keep a block's noise near 2 MB (at least 128).
    max_runs : int
        Runs simulated side by side; larger batches are split into groups of
        this size (memory grows with it).
    threads : bool
        Draw the next block's noise while a worker thread runs the compiled loop on
        this one (the numbers are the same either way; the loop itself runs on
        numba's threads, :func:`~depth_design.simulation.kernel.threads`).
    filter_model : FilterModel, optional
        Every run's Kalman filter, its model and settings, of any size (a design model
        of more states than the truth's 4: the compiled loop is compiled for its sizes),
        instead of the batch's filter models, ``kalman`` rows and ``x0_est``. The law is
        still that of each run's design.

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        On configurations that do not share what a batch shares, mismatched
        noise shapes or a bad argument.
    """
    spec = batch if isinstance(batch, BatchSpec) else BatchSpec.from_configs(batch)
    if keep not in KEEP:
        raise ConfigError(f"keep must be one of {', '.join(map(repr, KEEP))}; got {keep!r}")
    if block_steps is not None and (
        not isinstance(block_steps, int) or isinstance(block_steps, bool) or block_steps < 1
    ):
        raise ConfigError(f"block_steps must be an integer ≥ 1 or None; got {block_steps!r}")
    for name, value, lo in (("max_runs", max_runs, 1),):
        if not isinstance(value, int) or isinstance(value, bool) or value < lo:
            raise ConfigError(f"{name} must be an integer ≥ {lo}; got {value!r}")
    if sample_every is not None and (not isinstance(sample_every, int) or sample_every < 1):
        raise ConfigError(f"sample_every must be an integer ≥ 1; got {sample_every!r}")
    B = len(spec)
    n = spec.config.n_steps
    if noise is not None:
        check_batch_noise(noise, B, n, 3, "noise")
    if process_noise is not None:
        check_batch_noise(process_noise, B, n, 4, "process_noise")
    parts = []
    for s in range(0, B, max_runs):
        idx = slice(s, min(s + max_runs, B))
        parts.append(
            _simulate_group(
                spec.subset(idx) if B > max_runs else spec,
                None if noise is None else np.asarray(noise)[idx],
                None if process_noise is None else np.asarray(process_noise)[idx],
                keep,
                sample_every,
                block_steps,
                threads,
                filter_model,
            )
        )
    if len(parts) == 1:
        return parts[0]
    return _concatenate(spec, parts)


def prepare_batch(design: Config | LoopModels) -> None:
    """Load the compiled loop of the design's structure (compiling it, the first time after
    install), and the design's filter gains, by running one of its runs.

    What a timed campaign does first, so that its time is that of its runs.
    """
    simulate_batch(BatchSpec.from_config(design, seeds=[0]), threads=False)


def _concatenate(spec: BatchSpec, parts: list[BatchResult]) -> BatchResult:
    first = parts[0]
    traj = None
    if first.trajectories is not None:
        traj = BatchTrajectories(
            **{
                name: np.concatenate([getattr(p.trajectories, name) for p in parts])
                for name in BatchTrajectories._fields
            }
        )
    samples = (
        None
        if first.depth_samples is None
        else np.concatenate([p.depth_samples for p in parts if p.depth_samples is not None])
    )
    return BatchResult(
        spec=spec,
        signals=first.signals,
        metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics},
        nees_step_sum=np.sum([p.nees_step_sum for p in parts], axis=0),
        nis_step_sum=np.sum([p.nis_step_sum for p in parts], axis=0),
        tail_max_error=np.concatenate([p.tail_max_error for p in parts]),
        depth_samples=samples,
        sample_index=first.sample_index,
        filter_settled_step=max(p.filter_settled_step for p in parts),
        trajectories=traj,
        diverged=np.concatenate([p.diverged for p in parts]),
    )


def _simulate_group(
    spec: BatchSpec,
    noise: np.ndarray | None,
    process_noise: np.ndarray | None,
    keep: str,
    sample_every: int | None,
    block_steps: int | None,
    threads: bool,
    filter_model: FilterModel | None = None,
) -> BatchResult:
    from . import kernel  # numba is imported when a batch first runs

    cfg = spec.config
    sc = cfg.scenario
    ts, n, B = sc.ts, cfg.n_steps, len(spec)
    assert spec.models is not None
    signals = spec.models.signals
    H = measurement_matrix() if filter_model is None else filter_model.H
    ny, nx = H.shape  # the filter's outputs and states
    if filter_model is None and (
        not np.array_equal(H, np.eye(ny, nx))
        or (nx, ny) != (kernel.FILTER_STATES, kernel.FILTER_OUTPUTS)
    ):
        raise ConfigError(
            f"the batch engine's measurement matrix must be C = [I 0] (eq. 6) of shape "
            f"({kernel.FILTER_OUTPUTS}, {kernel.FILTER_STATES}); got {H.tolist()}"
        )
    if filter_model is not None and ny != kernel.FILTER_OUTPUTS:
        raise ConfigError(
            f"filter_model must take the batch's {kernel.FILTER_OUTPUTS} measurements "
            f"(z, theta, q: its first states); got {ny} outputs"
        )
    feedback = kernel.FEEDBACK_CODES[cfg.controller.feedback]

    # true plants: the compiled step's parameters per distinct plant (model.truth)
    truth = TRUTH_MODELS[cfg.plant.model]
    rows = spec.plant if truth.linear else spec.truth
    assert rows is not None
    plant_rows, plant_idx = _unique_rows(rows)
    plant = truth.kernel(plant_rows, ts, sc.discretization)
    pidx = np.ascontiguousarray(plant_idx, dtype=np.int64)

    # filter models: gains shared per distinct model
    fkeys = np.hstack([spec.filter_vehicle, spec.kalman])
    fmodels, model_idx = _unique_rows(fkeys)
    design_idx = model_idx
    vehicle_rows = np.ascontiguousarray(fmodels[:, :5])
    kalman_rows, x0_est = spec.kalman, spec.x0_est
    if filter_model is None:
        gains_seq = filter_gains(
            vehicle_rows, np.ascontiguousarray(fmodels[:, 5:]), ts, sc.discretization, n
        )
        design_F, design_Bf = gains_seq.F, gains_seq.Bf
    else:  # one filter of its own sizes for every run; the laws keep their design models
        design_F, design_Bf = design_models(vehicle_rows, ts, sc.discretization)
        fm = filter_model
        gains_seq = FilterGains.of_matrices(
            fm.F[None], fm.B[None], fm.H, fm.q_diag[None], fm.r_diag[None], fm.p0_diag[None], n
        )  # fmt: skip
        model_idx = np.zeros(B, dtype=np.int64)
        kalman_rows = np.tile(fm.kalman_row(), (B, 1))
        x0_est = np.tile(fm.x0, (B, 1))
    # each run's design model: the law's (the shaped reference flies it)
    law_F = np.ascontiguousarray(np.moveaxis(design_F[design_idx], 0, -1))  # (4, 4, B)
    law_Bf = np.ascontiguousarray(design_Bf[design_idx].T)  # (4, B)
    FB = np.ascontiguousarray(
        np.concatenate([gains_seq.F, gains_seq.Bf[:, :, None]], axis=2)
    )  # (M, nx, nx + 1)
    midx = np.ascontiguousarray(model_idx, dtype=np.int64)

    noise_src = BatchNoise(spec, n, noise, process_noise)
    nchunks = -(-B // kernel.CHUNK_RUNS)
    acc = StreamedMetrics(
        B, n, signals, tail_start=math.floor(0.75 * (n - 1)), ts=ts, n_chunks=nchunks
    )
    # sensor faults, or non-finite noise given: per-run covariances (see the module's notes)
    faulty = cfg.faults.any or (noise is not None and not np.all(np.isfinite(noise)))
    ff = FaultyFilters(cfg.faults, n, ts, spec.seeds, kalman_rows, x0_est, H) if faulty else None
    fs = ff.kernel_state() if ff is not None else empty_fault_state()
    # the structure's law, on each run's filter model
    law = spec.models.structure.batch_law(spec.laws, spec.gains, law_F, law_Bf)
    params, _ = kernel.law_kernel(law)
    # contiguous, writeable arrays: the compiled loop's signature (one compile per
    # structure) says so; numba types a read-only array apart
    params = type(params)(*(_writeable(f) if isinstance(f, np.ndarray) else f
                            for f in params))  # fmt: skip
    S = np.array(law.state, dtype=float, order="C")
    run_block = kernel.compiled(nx, ny)

    # the true states (the plant's own, and in the design model's states) and the
    # filters' priors, stepped in place (copies: the spec is not)
    X, x = truth.initial(rows, np.asarray(sc.x0, dtype=float))
    xp = np.array(x0_est.T, dtype=float, order="C")
    zref_all = _writeable(np.asarray(signals.z_ref, dtype=float))
    wz_all = _writeable(np.asarray(signals.w_z, dtype=float))
    scratch = kernel.StepScratch.empty(B, nx, ny)
    keep_traj = keep == "trajectories"
    traj = kernel.Trajectories.empty(B if keep_traj else 0, n if keep_traj else 0, nx, ny)
    sample_index = (
        np.arange(0, n, sample_every) if sample_every is not None else np.zeros(0, dtype=int)
    )
    sample_slot = np.full(n, -1, dtype=np.int64)
    sample_slot[sample_index] = np.arange(sample_index.size)
    samples = np.empty((B, sample_index.size))

    # blocks of ~32 MB of noise (7 doubles per step and run), at least 128 steps
    T = min(block_steps or max(128, (1 << 22) // (7 * B)), n)
    blocks = [(k0, min(k0 + T, n)) for k0 in range(0, n, T)]

    def step_block(k0: int, k1: int, noise: tuple[np.ndarray, ...]) -> None:
        kernel.use_threads(B)
        UK, SI, Pinv, Pdiag = (
            _NO_GAINS if faulty else gains_seq.kernel_block(k0, k1, kernel.NEES_STATES)
        )
        run_block(
            k0, k1 - k0, params, S, x, xp, *(_writeable(a) for a in noise), zref_all[k0:k1],
            wz_all[k0:k1],
            plant, X, pidx, UK, SI, Pinv, Pdiag, FB, midx, feedback, faulty, fs,
            scratch, acc.acc, traj, samples, sample_slot,
        )  # fmt: skip

    # The calling thread draws the next block's noise while a worker runs the compiled
    # loop on this one (it releases the GIL; the noise draw holds it between runs, so
    # that is the thread that draws); the draws are in order, so the numbers do not
    # depend on it. A diverging run overflows to inf/NaN: expected, reported through
    # `diverged`.
    with _executor(threads and len(blocks) > 1) as pool:
        with np.errstate(over="ignore", invalid="ignore"):
            drawn = noise_src.block(*blocks[0])
            for b, (k0, k1) in enumerate(blocks):
                stepping = pool.submit(step_block, k0, k1, drawn)
                if b + 1 < len(blocks):
                    drawn = noise_src.block(*blocks[b + 1])
                stepping.result()
    acc.count = n
    tr: dict[str, np.ndarray] = {}
    if keep_traj:
        tr = traj._asdict()  # its status as allocated (every step updated), or the faults'
        if ff is not None:
            tr["status"] = np.ascontiguousarray(ff.status.T)

    metrics = acc.result(spec.gains[:, 3], ts)
    if ff is not None:
        counts = ff.counts(ts)
    else:  # every step updated
        zero = np.zeros(B)
        counts = {key: zero for key in FAULT_COUNTS}
        counts["filter.updates"] = np.full(B, float(n))
    for key in FAULT_COUNTS:
        metrics[f"faults.{key}"] = np.array(counts[key], dtype=float)
    return BatchResult(
        spec=spec,
        signals=signals,
        metrics=metrics,
        nees_step_sum=acc.nees_step,
        nis_step_sum=acc.nis_step,
        tail_max_error=acc.tail_max,
        depth_samples=samples if sample_every is not None else None,
        sample_index=sample_index,
        filter_settled_step=gains_seq.settled_step(),
        trajectories=BatchTrajectories(**tr) if keep_traj else None,
        diverged=~(np.isfinite(acc.maxabs).all(axis=0) & np.isfinite(acc.nees_sum)),
    )
