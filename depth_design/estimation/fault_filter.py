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

import numpy as np

from ..core.errors import ConfigError
from ..model.faults import MISSING, REJECTED, UPDATED, Faults, fault_counts, fault_draws
from .runaxis import inv3

__all__ = ["FaultyFilters"]


class FaultyFilters:
    """Steps 1, 2 and 5 of the loop under sensor faults: each run's plan and covariance.

    The reference's :meth:`~depth_design.model.faults.FaultPlan.measure` and
    :func:`~depth_design.estimation.kalman.update_filter` for B runs: each run's plan
    comes from :func:`~depth_design.model.faults.fault_draws` and its seed, and its
    covariance, ``(4, 4, B)`` with the runs last, is stepped with filterpy's
    arithmetic: update in Joseph form when the reading is finite and passes the
    gate, then predict. ``C = [I 0]`` (eq. 6), and ``Q``, ``R`` are diagonal
    (the ``[kalman]`` diagonals).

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
    F : ndarray, shape (4, 4) or (4, 4, B)
        The filters' state matrix, shared or per run.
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
        self.dropout = np.stack([d[0] for d in draws], axis=1)  # (n, B)
        self.stuck = draws[0][1]  # (n,): the windows are the same for every run
        size = np.asarray(f.outlier_size, dtype=float)
        self.spiked = np.zeros((n, B), dtype=bool)
        self.signs: np.ndarray | None = None
        if f.outlier_rate > 0 and np.any(size):
            self.signs = np.stack([d[2] for d in draws], axis=2)  # (n, 3, B) int8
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
        self.held = x0_est.T[:3].copy()  # fed back before the first measurement
        k = kalman
        self.q = np.ascontiguousarray(k[:, 0:4].T)  # (4, B)
        self.r = np.ascontiguousarray(k[:, 4:7].T)  # (3, B)
        self.P = np.zeros((4, 4, B))
        self.P[range(4), range(4)] = k[:, 7:11].T
        self.F = F  # (4, 4) shared, or (4, 4, B)
        self._I_KH = np.zeros((4, 4, B))
        self._I_KH[3, 3] = 1.0

    def update(
        self,
        k: int,
        y: np.ndarray,
        prior: np.ndarray,
        post: np.ndarray,
        nis_out: np.ndarray,
        P_out: np.ndarray,
        y_fed: np.ndarray,
    ) -> None:
        """Turn the healthy reading ``y`` (3, B) into step k's measurement, in place, and
        update the filters from ``prior`` (4, B) into ``post``; NIS and posterior covariance
        into ``nis_out`` (B,) and ``P_out`` (4, 4, B), the fed-back measurement into
        ``y_fed`` (3, B: the last finite one while y_k is missing)."""
        if self.signs is not None:
            y += self.signs[k] * self.size
        if self.stuck[k]:
            np.copyto(y, self.last, where=self.has_last)
        drop = self.dropout[k]
        y[:, drop] = np.nan
        finite = np.isfinite(y).all(axis=0)
        self.nonfinite[k] = ~finite & ~drop
        np.copyto(self.last, y, where=finite)
        self.has_last |= finite
        np.copyto(self.held, y, where=finite)
        y_fed[:] = self.held
        P = self.P
        S = P[:3, :3].copy()
        S[range(3), range(3)] += self.r
        S_inv = inv3(S)
        r = y - prior[:3]
        nis = np.einsum("ib,ijb,jb->b", r, S_inv, r)
        nis[~finite] = np.nan
        rejected = np.zeros_like(finite)
        if self.gate is not None:
            over = finite & ~(nis <= self.gate)
            if self.max_rejections is not None:  # the gate gives way after so many in a row
                give_way = over & (self.rejections >= self.max_rejections)
                self.reacquired[k] = give_way
                over &= ~give_way
            rejected = over
        used = finite & ~rejected
        self.rejections = np.where(
            rejected, self.rejections + 1, np.where(used, 0, self.rejections)
        )
        K = np.einsum("imb,mjb->ijb", P[:, :3], S_inv)
        K[:, :, ~used] = 0.0  # prediction only: the Joseph form leaves P as it is
        np.add(prior, np.einsum("ijb,jb->ib", K, np.where(used, r, 0.0)), out=post)
        # Joseph form (I − K C) P (I − K C)ᵀ + K R Kᵀ, C = [I 0], R diagonal
        I_KH = self._I_KH
        np.subtract(np.eye(4, 3)[:, :, None], K, out=I_KH[:, :3])
        A = np.einsum("ikb,klb->ilb", I_KH, P)
        np.einsum("ilb,jlb->ijb", A, I_KH, out=P_out)
        P_out += np.einsum("imb,mb,jmb->ijb", K, self.r, K)
        nis_out[:] = nis
        self.status[k] = np.where(~finite, MISSING, np.where(rejected, REJECTED, UPDATED))

    def predict(self, P_post: np.ndarray) -> None:
        """``P⁻ = F P⁺ Fᵀ + Q`` (filterpy's predict), Q diagonal."""
        F = self.F
        if F.ndim == 2:  # one model: two BLAS products over all runs at once
            FP = (F @ P_post.reshape(4, -1)).reshape(P_post.shape)
            P = np.tensordot(F, FP, axes=([1], [1])).transpose(1, 0, 2)
        else:
            P = np.einsum("ilb,jlb->ijb", np.einsum("ikb,klb->ilb", F, P_post), F)
        P = np.ascontiguousarray(P)
        P[range(4), range(4)] += self.q
        self.P = P

    def counts(self, ts: float) -> dict[str, np.ndarray]:
        """The ``faults.*`` counts of every run."""
        return fault_counts(
            self.dropout, self.stuck, self.spiked, self.status, self.nonfinite, ts, self.reacquired
        )
