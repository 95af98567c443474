"""The Kalman filters of B runs under sensor faults, each with its own covariance.

Without faults every run of one filter model shares one covariance and gain
sequence (:mod:`.gains`); with sensor faults each run skips or rejects updates
of its own, so its covariance follows its own path. :class:`FaultyFilters`
keeps those covariances as one ``(n, n, B)`` stack (the runs last), which the
engine steps with the filter written once for it and the export
(:mod:`depth_design.control.filter_program`), applying each run's fault plan
(:func:`fault_reading`, the NIS gate :func:`~.filter_step.nis_gate`) as the
reference loop does. The batch engine
(:func:`~depth_design.simulation.batch.simulate_batch`) uses it for steps 1,
2 and 5 of the loop whenever ``[faults]`` is set or the given noise is not finite.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..core.compiled import compiled_helper
from ..core.errors import ConfigError
from ..model.faults import Faults, fault_counts, fault_draws

__all__ = [
    "FaultState",
    "FaultyFilters",
    "empty_fault_state",
    "fault_reading",
]


class FaultyFilters:
    """Steps 1, 2 and 5 of the loop under sensor faults: each run's plan and covariance.

    The reference's :meth:`~depth_design.model.faults.FaultPlan.measure` and
    :func:`~depth_design.estimation.kalman.update_filter` for B runs: each run's plan
    comes from :func:`~depth_design.model.faults.fault_draws` and its seed, and its
    covariance, ``(n, n, B)`` with the runs last, is stepped by the compiled engine
    (:func:`fault_reading`, then filterpy's arithmetic as
    :mod:`depth_design.control.filter_program` writes it: the update in Joseph form
    when the reading is finite and passes the gate, then the prediction).
    ``C = [I 0]`` (eq. 6), and ``Q``, ``R`` are diagonal (the ``[kalman]`` diagonals).
    The sizes, ``n`` states and ``m`` outputs, are those of ``H`` (m, n).

    Parameters
    ----------
    faults : Faults
        The runs' shared ``[faults]`` section (each run draws its own plan from its seed).
    n : int
        Steps of the runs.
    ts : float
        Sampling time [s].
    seeds : ndarray of int, shape (B,)
        The runs' seeds.
    kalman : ndarray, shape (B, 2 n + m)
        ``q_diag`` (n), ``r_diag`` (m) and ``p0_diag`` (n) of each run's filter.
    x0_est : ndarray, shape (B, n)
        The filters' prior means (the measurement fed back before the first one).
    H : ndarray, shape (m, n)
        The measurement matrix (must be ``[I 0]``).
    """

    def __init__(
        self,
        faults: Faults,
        n: int,
        ts: float,
        seeds: np.ndarray,
        kalman: np.ndarray,
        x0_est: np.ndarray,
        H: np.ndarray,
    ) -> None:
        ny, nx = H.shape
        if not np.array_equal(H, np.eye(ny, nx)):
            raise ConfigError(
                f"H of the batch engine's fault path must be [I 0] (eq. 6), of shape "
                f"({ny}, {nx}); got {H.tolist()}"
            )
        if kalman.shape[1:] != (2 * nx + ny,):
            raise ConfigError(
                f"kalman of the batch engine's fault path must have {2 * nx + ny} columns "
                f"(q_diag, r_diag, p0_diag for {nx} states, {ny} outputs); got "
                f"{kalman.shape[1:]}"
            )
        f, B = faults, len(seeds)
        draws = [fault_draws(f, n, ts, int(seed)) for seed in seeds]
        self.dropout = np.ascontiguousarray(np.stack([d[0] for d in draws], axis=1), dtype=bool)
        self.stuck = np.ascontiguousarray(draws[0][1], dtype=bool)  # the same for every run
        size = np.asarray(f.outlier_size, dtype=float)
        self.spiked = np.zeros((n, B), dtype=bool)
        self.signs: np.ndarray | None = None
        if f.outlier_rate > 0 and np.any(size):
            self.signs = np.ascontiguousarray(np.stack([d[2] for d in draws], axis=2), np.int8)
            self.spiked = np.any((self.signs != 0) & (size != 0)[None, :, None], axis=1)
        self.size = size[:, None]
        self.gate = f.nis_gate
        self.max_rejections = f.gate_max_rejections
        self.rejections = np.zeros(B, dtype=np.int64)  # consecutive, by the gate
        self.reacquired = np.zeros((n, B), dtype=bool)
        self.status = np.zeros((n, B), dtype=np.int8)
        self.nonfinite = np.zeros((n, B), dtype=bool)
        self.last = np.zeros((ny, B))  # last finite measurement delivered
        self.has_last = np.zeros(B, dtype=bool)
        self.held = np.array(x0_est.T[:ny], dtype=float, order="C")  # fed back before the first
        k = kalman
        self.q = np.array(k[:, :nx].T, order="C")  # (n, B), writeable: one compiled signature
        self.r = np.array(k[:, nx : nx + ny].T, order="C")  # (m, B)
        self.P = np.zeros((nx, nx, B))
        self.P[range(nx), range(nx)] = k[:, nx + ny :].T

    def kernel_state(self) -> FaultState:
        """The plan and the filters' state as the compiled engine reads and writes them
        (the same arrays: what the engine writes, :meth:`counts` reads; the arrays it
        writes are also given apart by :meth:`written`)."""
        gate = math.nan if self.gate is None else float(self.gate)
        max_rej = -1 if self.max_rejections is None else int(self.max_rejections)
        signs = self.signs if self.signs is not None else np.zeros((0, 3, 0), dtype=np.int8)
        return FaultState(
            dropout=self.dropout, stuck=self.stuck, signs=signs,
            size=np.ascontiguousarray(self.size[:, 0]), gate=gate, max_rejections=max_rej,
            rejections=self.rejections, reacquired=self.reacquired, status=self.status,
            nonfinite=self.nonfinite, last=self.last, has_last=self.has_last, held=self.held,
            q=self.q, r=self.r, P=self.P,
        )  # fmt: skip

    def written(self) -> tuple[np.ndarray, ...]:
        """The arrays the engine's fault path writes, in this order: ``rejections``,
        ``reacquired`` (the gate's), ``status``, ``nonfinite``, ``last``, ``has_last``,
        ``held`` (:func:`fault_reading`'s), ``P`` (the filter's covariance)."""
        return (self.rejections, self.reacquired, self.status, self.nonfinite, self.last,
                self.has_last, self.held, self.P)  # fmt: skip

    def counts(self, ts: float) -> dict[str, np.ndarray]:
        """The ``faults.*`` counts of every run."""
        return fault_counts(
            self.dropout, self.stuck, self.spiked, self.status, self.nonfinite, ts, self.reacquired
        )


class FaultState(NamedTuple):
    """The arrays of :class:`FaultyFilters` the compiled engine reads and writes (runs last).

    ``dropout`` (steps, B), ``stuck`` (steps,), ``signs`` (steps, m, B) int8 (empty without
    outliers) and ``size`` (m,) are the plan; ``gate`` is NaN without a NIS gate and
    ``max_rejections`` −1 when the gate never gives way; ``rejections`` (B,),
    ``last``, ``held`` (m, B), ``has_last`` (B,) and the covariances ``P`` (n, n, B)
    are the filters' state; ``reacquired``, ``status`` and ``nonfinite`` (n, B) what
    happened at each step; ``q`` (n, B) and ``r`` (m, B) the models' noise.
    """

    dropout: np.ndarray
    stuck: np.ndarray
    signs: np.ndarray
    size: np.ndarray
    gate: float
    max_rejections: int
    rejections: np.ndarray
    reacquired: np.ndarray
    status: np.ndarray
    nonfinite: np.ndarray
    last: np.ndarray
    has_last: np.ndarray
    held: np.ndarray
    q: np.ndarray
    r: np.ndarray
    P: np.ndarray


def empty_fault_state() -> FaultState:
    """A :class:`FaultState` of zero-sized arrays, for runs without faults (the compiled
    loop's signature is then the same with and without them)."""
    z2 = np.zeros((0, 0))
    return FaultState(
        dropout=np.zeros((0, 0), dtype=bool), stuck=np.zeros(0, dtype=bool),
        signs=np.zeros((0, 3, 0), dtype=np.int8), size=np.zeros(3), gate=math.nan,
        max_rejections=-1, rejections=np.zeros(0, dtype=np.int64),
        reacquired=np.zeros((0, 0), dtype=bool), status=np.zeros((0, 0), dtype=np.int8),
        nonfinite=np.zeros((0, 0), dtype=bool), last=z2, has_last=np.zeros(0, dtype=bool),
        held=z2, q=z2, r=z2, P=np.zeros((0, 0, 0)),
    )  # fmt: skip


@compiled_helper
def fault_reading(
    fs: FaultState, nonfinite: np.ndarray, last: np.ndarray, has_last: np.ndarray,
    held: np.ndarray, k: int, j: int, b: int, Y: np.ndarray, YF: np.ndarray, m: int,
) -> bool:  # fmt: skip
    """Run ``b``'s reading at step ``k`` (row ``j`` of the block) under its fault plan, for a
    filter of ``m`` outputs; whether it is finite (the filter may use it).

    The healthy reading ``Y[j, :, b]`` becomes the step's measurement in place
    (spikes added, a stuck sensor's last reading, NaN for a dropout), and the fed-back
    measurement (the last finite one while the reading is missing) goes to
    ``YF[j, :, b]``. The filters' state it writes (``nonfinite`` … ``held``, the fields
    of ``fs`` of those names) is given apart: numba's parallel loop does not store
    through a tuple's fields. The update itself is the filter's
    (:mod:`depth_design.control.filter_program`), behind the NIS gate
    (:func:`~.filter_step.nis_gate`).
    """
    if fs.signs.shape[0] > 0:
        for i in range(m):
            Y[j, i, b] += fs.signs[k, i, b] * fs.size[i]
    if fs.stuck[k] and has_last[b]:
        for i in range(m):
            Y[j, i, b] = last[i, b]
    drop = fs.dropout[k, b]
    if drop:
        for i in range(m):
            Y[j, i, b] = np.nan
    finite = True
    for i in range(m):
        finite = finite and np.isfinite(Y[j, i, b])
    nonfinite[k, b] = (not finite) and (not drop)
    if finite:
        for i in range(m):
            last[i, b] = Y[j, i, b]
            held[i, b] = Y[j, i, b]
        has_last[b] = True
    for i in range(m):
        YF[j, i, b] = held[i, b]
    return finite
