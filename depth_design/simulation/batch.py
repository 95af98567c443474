"""The closed loop for a batch of runs at once: numpy over the runs, a loop over time.

:func:`simulate_batch` runs B closed loops of :mod:`depth_design.simulation.loop`
side by side, each with its own noise seed, gains, command limit, true plant
and filter model, in the same step order (measure, filter update, controller
with anti-windup, plant, filter predict), with the same discretisations,
feedback choices, controller structures (each structure's vectorised step,
:meth:`~depth_design.control.base.ControlStructure.batch_law`) and sensor
faults. For the same configuration and the same noise arrays its trajectories
equal :func:`~depth_design.simulation.loop.simulate`'s to 1e-9 (tests, and a
property test over random valid configurations). It is the one vectorised
engine of the package: the Monte Carlo campaigns, the report's consistency
test and the tuner's candidates all run through it. Its parts live beside it:
the batch's description (:mod:`.spec`), the noise (:mod:`.noise`), the
streamed metrics (:mod:`.streamed`), the result (:mod:`.batch_result`), the
filter's gain sequence (:mod:`depth_design.estimation.gains`) and the filters
under faults (:mod:`depth_design.estimation.fault_filter`).

How it is fast:

- the state of all runs is one ``(4, B)`` array, so each step is a handful of
  numpy calls over B-long rows; the plant step is one matrix product
  ``[A_d B_d G_d] @ [x; δ_cmd; w_z]`` and the filter step one product
  ``[I − K_k H, K_k] @ [x̂⁻_k; y_k]``;
- a linear Kalman filter's covariance and gain sequence does not depend on
  the measurements: it is computed once per distinct filter model
  (:class:`~depth_design.estimation.gains.FilterGains`, vectorised over the
  models, cached and shared between calls) and stops being recomputed once the
  Riccati recursion reaches its floating-point fixed point;
- the metrics of :func:`depth_design.simulation.metrics.metrics_dict` (plus NEES) are
  accumulated block by block of ``block_steps`` steps (running sums, Chan's
  merge of variances, running maxima, first and last crossings for the step
  figures), so memory does not grow with the length of the run unless full
  trajectories are asked for (``keep="trajectories"``). Noise is drawn block
  by block from each run's generator, in the order the reference draws it;
- one helper thread draws the next block's noise and takes the last block's
  metrics while the steps run (numpy releases the GIL in both), in
  submission order, so the numbers are the same with ``threads=False``.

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

import dataclasses
import math
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError
from ..estimation.fault_filter import FaultyFilters
from ..estimation.gains import GainBlock, filter_gains
from ..estimation.runaxis import nees4
from ..model.faults import FAULT_COUNTS, MISSING
from ..model.plant import LinearBatchPlant
from ..model.vehicle import measurement_matrix
from ..system.models import LoopModels
from .batch_result import BatchResult, BatchTrajectories
from .noise import BatchNoise, check_batch_noise
from .spec import BatchSpec
from .streamed import StreamedMetrics

__all__ = ["KEEP", "BatchResult", "BatchSpec", "BatchTrajectories", "simulate_batch"]

#: What :func:`simulate_batch` keeps: streamed metrics only, or every trajectory too.
KEEP = ("metrics", "trajectories")


class _Buffers:
    """One block of the loop's arrays, runs along the last axis, and each step's views."""

    def __init__(self, T: int, B: int, feedback: str, faulty: bool = False) -> None:
        self.Xa = np.zeros((T + 1, 6, B))  # x_k, delta_cmd_k, w_z,k
        self.XY = np.zeros((T + 1, 7, B))  # prior x̂⁻_k, y_k
        self.XHd = np.zeros((T, 5, B))  # posterior x̂_k, delta_cmd_k
        self.U = np.zeros((T, B))  # command before saturation
        self.SAT = np.zeros((T, B), dtype=bool)
        # with faults: each run's NIS, posterior covariance, and the depth measurement
        # fed back (the last finite one while y_k is missing)
        self.NIS = np.zeros((T, B)) if faulty else None
        self.PP = np.zeros((T, 4, 4, B)) if faulty else None
        Xa, XY, XHd = self.Xa, self.XY, self.XHd
        # without faults the measurement fed back is y_k itself
        self.YF = np.zeros((T, 3, B)) if faulty else XY[:, 4:]
        # the fed-back signals: z, theta, q (and delta_act for the LQI), runs last
        fbs = {"estimate": XHd[:, :4], "measurement": self.YF, "truth": Xa[:, :4]}[feedback]
        # views made once: building them each step costs as much as some of the steps' arithmetic
        self.views = [
            (Xa[j], Xa[j, :3], Xa[j, 4], XY[j], XY[j, 4:], XHd[j], XHd[j, :4], fbs[j],
             Xa[j + 1, :4], XY[j + 1, :4], self.U[j], self.SAT[j])
            for j in range(T)
        ]  # fmt: skip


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
    block_steps: int = 128,
    max_runs: int = 1000,
    threads: bool = True,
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
    block_steps : int
        Steps per block of the streamed metrics and of the noise draws.
    max_runs : int
        Runs simulated side by side; larger batches are split into groups of
        this size (memory grows with it).
    threads : bool
        Draw the noise and take the metrics of a block in a helper thread while
        the next block's steps run (the numbers are the same either way).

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
    for name, value, lo in (("block_steps", block_steps, 1), ("max_runs", max_runs, 1)):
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
            )
        )
    if len(parts) == 1:
        return parts[0]
    return _concatenate(spec, parts)


def _concatenate(spec: BatchSpec, parts: list[BatchResult]) -> BatchResult:
    first = parts[0]
    traj = None
    if first.trajectories is not None:
        traj = BatchTrajectories(
            **{
                f.name: np.concatenate([getattr(p.trajectories, f.name) for p in parts])
                for f in dataclasses.fields(BatchTrajectories)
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
    block_steps: int,
    threads: bool,
) -> BatchResult:
    cfg = spec.config
    sc = cfg.scenario
    ts, n, B = sc.ts, cfg.n_steps, len(spec)
    assert spec.models is not None
    signals = spec.models.signals
    H = measurement_matrix()
    feedback = cfg.controller.feedback

    # true plants: [A_d B_d G_d] per distinct plant (model.plant)
    plant = LinearBatchPlant(spec.plant, ts, sc.discretization)

    # filter models: gains shared per distinct model
    fkeys = np.hstack([spec.filter_vehicle, spec.kalman])
    fmodels, model_idx = _unique_rows(fkeys)
    gains_seq = filter_gains(
        np.ascontiguousarray(fmodels[:, :5]), np.ascontiguousarray(fmodels[:, 5:]), ts,
        sc.discretization, n,
    )  # fmt: skip
    shared_filter = fmodels.shape[0] == 1
    FB = np.concatenate([gains_seq.F, gains_seq.Bf[:, :, None]], axis=2)  # (M, 4, 5)
    FB_run = np.ascontiguousarray(np.moveaxis(FB[model_idx], 0, -1)) if not shared_filter else FB
    FB0 = FB[0]

    noise_src = BatchNoise(spec, n, noise, process_noise)
    acc = StreamedMetrics(B, n, signals, tail_start=math.floor(0.75 * (n - 1)), ts=ts)
    # sensor faults, or non-finite noise given: per-run covariances (see the module's notes)
    faulty = cfg.faults.any or (noise is not None and not np.all(np.isfinite(noise)))
    F_run = gains_seq.F[0] if shared_filter else np.moveaxis(gains_seq.F[model_idx], 0, -1)
    ff = (
        FaultyFilters(cfg.faults, n, ts, spec.seeds, spec.kalman, spec.x0_est, F_run, H)
        if faulty
        else None
    )
    # the structure's vectorised law, on each run's filter model
    Bf_run = gains_seq.Bf[0] if shared_filter else gains_seq.Bf[model_idx].T
    law = spec.models.structure.batch_law(spec.laws, spec.gains, F_run, Bf_run)

    T = min(block_steps, n)
    # two sets of block buffers: the steps fill one while the other's metrics are taken
    bufs = [_Buffers(T, B, feedback, faulty), _Buffers(T, B, feedback, faulty)]
    bufs[0].Xa[0, :4] = np.asarray(sc.x0, dtype=float)[:, None]
    bufs[0].XY[0, :4] = spec.x0_est.T
    zref_all, wz_all = signals.z_ref, signals.w_z
    select_y = np.array_equal(H, np.eye(3, 4))

    keep_traj = keep == "trajectories"
    tr: dict[str, np.ndarray] = {}
    if keep_traj:
        tr = {
            "x": np.empty((B, n, 4)), "y": np.empty((B, n, 3)), "x_hat": np.empty((B, n, 4)),
            "P_diag": np.empty((B, n, 4)), "innovation": np.empty((B, n, 3)),
            "nis": np.empty((B, n)), "nees": np.empty((B, n)), "delta_cmd": np.empty((B, n)),
            "u_unsat": np.empty((B, n)), "saturated": np.empty((B, n), dtype=bool),
            "status": np.zeros((B, n), dtype=np.int8),
        }  # fmt: skip
    sample_index = (
        np.arange(0, n, sample_every) if sample_every is not None else np.zeros(0, dtype=int)
    )
    samples = np.empty((B, sample_index.size)) if sample_every is not None else None

    def finish(buf: _Buffers, k0: int, k1: int, g: GainBlock) -> None:
        """The streamed metrics (and kept trajectories) of steps k0 … k1−1."""
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's inf/NaN
            _finish(buf, k0, k1, g)

    def _finish(buf: _Buffers, k0: int, k1: int, g: GainBlock) -> None:
        Tb = k1 - k0
        X, XH, Y, XP = buf.Xa[:Tb, :4], buf.XHd[:Tb, :4], buf.XY[:Tb, 4:], buf.XY[:Tb, :4]
        R = Y - np.einsum("ij,tjb->tib", H, XP)
        Ee = X - XH
        status = None
        if ff is not None:
            assert buf.NIS is not None and buf.PP is not None
            status = ff.status[k0:k1]
            R[np.broadcast_to((status == MISSING)[:, None, :], R.shape)] = np.nan
            nis = buf.NIS[:Tb]
            nees = nees4(buf.PP[:Tb], Ee)
            Pd = buf.PP[:Tb, range(4), range(4)]
        elif shared_filter:
            nis = (R * np.matmul(g.SI[..., 0], R)).sum(axis=1)
            nees = (Ee * np.matmul(np.linalg.inv(g.Ppost[..., 0]), Ee)).sum(axis=1)
            Pd = np.broadcast_to(g.Pdiag[..., 0:1], (Tb, 4, B))
        else:
            nis = np.einsum("tib,tijb,tjb->tb", R, g.SI[..., model_idx], R)
            nees = nees4(g.Ppost[..., model_idx], Ee)
            Pd = g.Pdiag[..., model_idx]
        D = buf.XHd[:Tb, 4]
        acc.add(k0, zref_all[k0:k1], X, XH, D, buf.SAT[:Tb], nis, nees, status)
        if samples is not None:
            sel = sample_index[(sample_index >= k0) & (sample_index < k1)]
            samples[:, np.searchsorted(sample_index, sel)] = X[sel - k0, 0].T
        if keep_traj:
            tr["x"][:, k0:k1] = X.transpose(2, 0, 1)
            tr["y"][:, k0:k1] = Y.transpose(2, 0, 1)
            tr["x_hat"][:, k0:k1] = XH.transpose(2, 0, 1)
            tr["P_diag"][:, k0:k1] = Pd.transpose(2, 0, 1)
            if status is not None:
                tr["status"][:, k0:k1] = status.T
            tr["innovation"][:, k0:k1] = R.transpose(2, 0, 1)
            tr["nis"][:, k0:k1] = nis.T
            tr["nees"][:, k0:k1] = nees.T
            tr["delta_cmd"][:, k0:k1] = D.T
            tr["u_unsat"][:, k0:k1] = buf.U[:Tb].T
            tr["saturated"][:, k0:k1] = buf.SAT[:Tb].T

    blocks = [(k0, min(k0 + T, n)) for k0 in range(0, n, T)]
    # One helper thread draws the next block's noise and takes the last block's
    # metrics while this thread runs the steps (numpy releases the GIL in both);
    # its tasks run in submission order, so the numbers do not depend on it.
    # a diverging run overflows to inf/NaN: expected, reported through `diverged`
    with _executor(threads) as pool, np.errstate(over="ignore", invalid="ignore"):
        noise_next = pool.submit(noise_src.block, *blocks[0])
        finishing: list[Future[None] | None] = [None, None]
        for b, (k0, k1) in enumerate(blocks):
            buf = bufs[b % 2]
            pending = finishing[b % 2]
            if pending is not None:
                pending.result()  # this buffer's previous block is done with
            if b > 0:
                prev = bufs[(b - 1) % 2]
                Tp = blocks[b - 1][1] - blocks[b - 1][0]
                buf.Xa[0, :4] = prev.Xa[Tp, :4]
                buf.XY[0, :4] = prev.XY[Tp, :4]
            V, W = noise_next.result()
            if b + 1 < len(blocks):
                noise_next = pool.submit(noise_src.block, *blocks[b + 1])
            g = gains_seq.block(k0, k1)
            buf.Xa[: k1 - k0, 5] = wz_all[k0:k1, None]  # the disturbance row of [x; δ; w_z]
            UKb = np.ascontiguousarray(g.UK[..., 0]) if shared_filter else g.UK
            zref_b = zref_all[k0:k1].tolist()
            for j, (xa, x3, d, xy, y, xhd, xh4, fbv, nxt, prior_next, u, sat) in enumerate(
                buf.views[: k1 - k0]
            ):
                # 1. measure: y = C x + v
                if select_y:
                    np.add(x3, V[j], out=y)
                else:
                    np.matmul(H, xa[:4], out=y)
                    y += V[j]
                # 2. filter update: x̂ = (I − K H) x̂⁻ + K y
                if ff is not None:  # through the faults, each run with its covariance
                    ff.update(k0 + j, y, xy[:4], xh4, buf.NIS[j], buf.PP[j], buf.YF[j])  # type: ignore[index]
                elif shared_filter:
                    np.matmul(UKb[j], xy, out=xh4)
                else:
                    np.einsum("ijb,jb->ib", UKb[j][:, :, model_idx], xy, out=xh4)
                # 3. the structure's law on the fed-back signals, with its anti-windup
                law.step(zref_b[j], fbv, u, d, sat)
                xhd[4] = d
                # 4. plant: x⁺ = A_d x + B_d δ + G_d w_z (+ w)
                plant.step(xa, nxt)
                if W is not None:
                    nxt += W[j]
                # 5. filter predict: x̂⁻ = F x̂ + B_f δ
                if ff is not None:
                    ff.predict(buf.PP[j])  # type: ignore[index]
                if shared_filter:
                    np.matmul(FB0, xhd, out=prior_next)
                else:
                    np.einsum("ijb,jb->ib", FB_run, xhd, out=prior_next)
            finishing[b % 2] = pool.submit(finish, buf, k0, k1, g)
        for pending in finishing:
            if pending is not None:
                pending.result()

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
        depth_samples=samples,
        sample_index=sample_index,
        filter_settled_step=gains_seq.settled_step(),
        trajectories=BatchTrajectories(**tr) if keep_traj else None,
        diverged=~(np.isfinite(acc.maxabs).all(axis=0) & np.isfinite(acc.nees_sum)),
    )
