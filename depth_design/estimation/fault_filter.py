"""The Kalman filters of B runs under sensor faults, each with its own covariance.

Without faults every run of one filter model shares one covariance and gain
sequence (:mod:`.gains`); with sensor faults each run skips or rejects updates
of its own, so its covariance follows its own path. :class:`FaultyFilters`
keeps those covariances as one ``(4, 4, B)`` stack (the runs last) and steps
them with filterpy's arithmetic, applying each run's fault plan as the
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
from ..model.faults import MISSING, REJECTED, UPDATED, Faults, fault_counts, fault_draws

__all__ = [
    "FaultState",
    "FaultyFilters",
    "empty_fault_state",
    "fault_predict",
    "fault_update",
]


class FaultyFilters:
    """Steps 1, 2 and 5 of the loop under sensor faults: each run's plan and covariance.

    The reference's :meth:`~depth_design.model.faults.FaultPlan.measure` and
    :func:`~depth_design.estimation.kalman.update_filter` for B runs: each run's plan
    comes from :func:`~depth_design.model.faults.fault_draws` and its seed, and its
    covariance, ``(4, 4, B)`` with the runs last, is stepped by the compiled engine
    with :func:`fault_update` and :func:`fault_predict` (filterpy's arithmetic: update
    in Joseph form when the reading is finite and passes the gate, then predict).
    ``C = [I 0]`` (eq. 6), and ``Q``, ``R`` are diagonal (the ``[kalman]`` diagonals).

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
    kalman : ndarray, shape (B, 11)
        ``q_diag``, ``r_diag`` and ``p0_diag`` of each run's filter.
    x0_est : ndarray, shape (B, 4)
        The filters' prior means (the measurement fed back before the first one).
    F : ndarray, shape (4, 4, B)
        Each run's filter state matrix.
    H : ndarray, shape (3, 4)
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
        F: np.ndarray,
        H: np.ndarray,
    ) -> None:
        if not np.array_equal(H, np.eye(3, 4)):
            raise ConfigError("the batch engine's fault path needs C = [I 0] (eq. 6)")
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
        self.last = np.zeros((3, B))  # last finite measurement delivered
        self.has_last = np.zeros(B, dtype=bool)
        self.held = np.array(x0_est.T[:3], dtype=float, order="C")  # fed back before the first
        k = kalman
        self.q = np.array(k[:, 0:4].T, order="C")  # (4, B), writeable: one compiled signature
        self.r = np.array(k[:, 4:7].T, order="C")  # (3, B)
        self.P = np.zeros((4, 4, B))
        self.P[range(4), range(4)] = k[:, 7:11].T
        self.F = np.array(F, dtype=float, order="C")  # (4, 4, B)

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
            q=self.q, r=self.r, P=self.P, F=self.F,
        )  # fmt: skip

    def written(self) -> tuple[np.ndarray, ...]:
        """The arrays :func:`fault_update` and :func:`fault_predict` write, in their order:
        ``rejections``, ``reacquired``, ``status``, ``nonfinite``, ``last``,
        ``has_last``, ``held``, ``P``."""
        return (self.rejections, self.reacquired, self.status, self.nonfinite, self.last,
                self.has_last, self.held, self.P)  # fmt: skip

    def counts(self, ts: float) -> dict[str, np.ndarray]:
        """The ``faults.*`` counts of every run."""
        return fault_counts(
            self.dropout, self.stuck, self.spiked, self.status, self.nonfinite, ts, self.reacquired
        )


class FaultState(NamedTuple):
    """The arrays of :class:`FaultyFilters` the compiled engine reads and writes (runs last).

    ``dropout`` (n, B), ``stuck`` (n,), ``signs`` (n, 3, B) int8 (empty without
    outliers) and ``size`` (3,) are the plan; ``gate`` is NaN without a NIS gate and
    ``max_rejections`` −1 when the gate never gives way; ``rejections`` (B,),
    ``last``, ``held`` (3, B), ``has_last`` (B,) and the covariances ``P`` (4, 4, B)
    are the filters' state; ``reacquired``, ``status`` and ``nonfinite`` (n, B) what
    happened at each step; ``q`` (4, B), ``r`` (3, B) and ``F`` (4, 4, B) the models.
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
    F: np.ndarray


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
        held=z2, q=z2, r=z2, P=np.zeros((0, 0, 0)), F=np.zeros((0, 0, 0)),
    )  # fmt: skip


@compiled_helper
def fault_update(
    fs: FaultState, rejections: np.ndarray, reacquired: np.ndarray, status: np.ndarray,
    nonfinite: np.ndarray, last: np.ndarray, has_last: np.ndarray, held: np.ndarray,
    P: np.ndarray, k: int, j: int, b: int, Y: np.ndarray, XP: np.ndarray, XH: np.ndarray,
    NIS: np.ndarray, PP: np.ndarray, YF: np.ndarray, W: np.ndarray,
) -> None:  # fmt: skip
    """Run ``b``'s measurement and filter update at step ``k`` (row ``j`` of the block).

    The healthy reading ``Y[j, :, b]`` becomes the step's measurement in place
    (spikes added, a stuck sensor's last reading, NaN for a dropout); the update
    from the prior ``XP[j, :, b]`` goes to ``XH[j, :, b]``, its NIS to ``NIS[j, b]``,
    the posterior covariance to ``PP[j, :, :, b]`` and the fed-back measurement (the
    last finite one while the reading is missing) to ``YF[j, :, b]``. The filters'
    state it writes (``rejections`` … ``P``, the fields of ``fs`` of those names) is
    given apart: numba's parallel loop does not store through a tuple's fields. ``W``
    ``(B, 56)`` is scratch (row ``b``: ``S``'s adjugate, the innovation, ``K``, ``I − K C``
    and ``(I − K C) P``), so that a step allocates nothing.
    """
    if fs.signs.shape[0] > 0:
        for i in range(3):
            Y[j, i, b] += fs.signs[k, i, b] * fs.size[i]
    if fs.stuck[k] and has_last[b]:
        for i in range(3):
            Y[j, i, b] = last[i, b]
    drop = fs.dropout[k, b]
    if drop:
        for i in range(3):
            Y[j, i, b] = np.nan
    y0, y1, y2 = Y[j, 0, b], Y[j, 1, b], Y[j, 2, b]
    finite = np.isfinite(y0) and np.isfinite(y1) and np.isfinite(y2)
    nonfinite[k, b] = (not finite) and (not drop)
    if finite:
        last[0, b], last[1, b], last[2, b] = y0, y1, y2
        has_last[b] = True
        held[0, b], held[1, b], held[2, b] = y0, y1, y2
    for i in range(3):
        YF[j, i, b] = held[i, b]
    # S = C P Cᵀ + R and its inverse by the adjugate, as runaxis.inv3
    a, bb, c = P[0, 0, b] + fs.r[0, b], P[0, 1, b], P[0, 2, b]
    d, e, f = P[1, 0, b], P[1, 1, b] + fs.r[1, b], P[1, 2, b]
    g, h, i_ = P[2, 0, b], P[2, 1, b], P[2, 2, b] + fs.r[2, b]
    # W[b]: adjugate 0…8 (3m+n), innovation 9…11, K 12…23 (3m+n), I − K C 24…39 and
    # (I − K C) P 40…55 (4m+n)
    W[b, 0], W[b, 1], W[b, 2] = e * i_ - f * h, c * h - bb * i_, bb * f - c * e
    W[b, 3], W[b, 4], W[b, 5] = f * g - d * i_, a * i_ - c * g, c * d - a * f
    W[b, 6], W[b, 7], W[b, 8] = d * h - e * g, bb * g - a * h, a * e - bb * d
    det = a * W[b, 0] + bb * W[b, 3] + c * W[b, 6]
    W[b, 9], W[b, 10], W[b, 11] = y0 - XP[j, 0, b], y1 - XP[j, 1, b], y2 - XP[j, 2, b]
    nis = 0.0
    for m in range(3):
        for n in range(3):
            nis += W[b, 9 + m] * (W[b, 3 * m + n] / det) * W[b, 9 + n]
    if not finite:
        nis = np.nan
    rejected = False
    if not np.isnan(fs.gate):
        over = finite and not (nis <= fs.gate)
        if fs.max_rejections >= 0:  # the gate gives way after so many in a row
            give_way = over and rejections[b] >= fs.max_rejections
            reacquired[k, b] = give_way
            over = over and not give_way
        rejected = over
    used = finite and not rejected
    if rejected:
        rejections[b] += 1
    elif used:
        rejections[b] = 0
    for m in range(4):
        for n in range(3):
            W[b, 12 + 3 * m + n] = (
                (P[m, 0, b] * W[b, n] + P[m, 1, b] * W[b, 3 + n] + P[m, 2, b] * W[b, 6 + n]) / det
                if used else 0.0
            )  # fmt: skip
    for m in range(4):
        corr = 0.0
        if used:
            corr = (W[b, 12 + 3 * m] * W[b, 9] + W[b, 13 + 3 * m] * W[b, 10]
                    + W[b, 14 + 3 * m] * W[b, 11])  # fmt: skip
        XH[j, m, b] = XP[j, m, b] + corr
    # Joseph form (I − K C) P (I − K C)ᵀ + K R Kᵀ, C = [I 0], R diagonal
    for m in range(4):
        for n in range(4):
            kmn = W[b, 12 + 3 * m + n] if n < 3 else 0.0
            W[b, 24 + 4 * m + n] = (1.0 if m == n else 0.0) - kmn
    for m in range(4):
        for n in range(4):
            acc = 0.0
            for t in range(4):
                acc += W[b, 24 + 4 * m + t] * P[t, n, b]
            W[b, 40 + 4 * m + n] = acc
    for m in range(4):
        for n in range(4):
            acc = 0.0
            for t in range(4):
                acc += W[b, 40 + 4 * m + t] * W[b, 24 + 4 * n + t]
            for t in range(3):
                acc += W[b, 12 + 3 * m + t] * fs.r[t, b] * W[b, 12 + 3 * n + t]
            PP[j, m, n, b] = acc
    NIS[j, b] = nis
    status[k, b] = MISSING if not finite else (REJECTED if rejected else UPDATED)


@compiled_helper
def fault_predict(
    fs: FaultState, P: np.ndarray, j: int, b: int, PP: np.ndarray, W: np.ndarray
) -> None:
    """Run ``b``'s covariance prediction ``P⁻ = F P⁺ Fᵀ + Q`` (filterpy's predict, Q
    diagonal) from ``PP[j, :, :, b]`` into ``P[:, :, b]`` (``fs.P``, given apart); ``W[b]``
    is scratch (``F P⁺`` in 0…15)."""
    F = fs.F
    for m in range(4):
        for n in range(4):
            acc = 0.0
            for t in range(4):
                acc += F[m, t, b] * PP[j, t, n, b]
            W[b, 4 * m + n] = acc
    for m in range(4):
        for n in range(4):
            acc = 0.0
            for t in range(4):
                acc += W[b, 4 * m + t] * F[n, t, b]
            P[m, n, b] = acc
        P[m, m, b] += fs.q[m, b]
