"""The gain and covariance sequence of a linear Kalman filter, for many filters at once.

A linear filter's covariance and gain sequence do not depend on the
measurements, only on which steps were updated: with every step updated it is
the same for every run of one filter model. :class:`FilterGains` computes it
once per distinct model, with :func:`riccati_step` (filterpy's update in
Joseph form, then predict) vectorised over the models, and stops stepping a
model once its recursion repeats itself exactly (a floating-point fixed point,
or a short cycle between neighbouring floating-point values).
:func:`filter_gains` keeps the sequences that fit in memory in a small cache
shared between calls (and between the threads of one Dask worker).

Examples
--------
>>> import numpy as np
>>> models = np.array([[10.0, 0.8, 1.2, 2.5, 0.5]])  # u0, a1, a2, b1, tau_act
>>> kalman = np.array([[1e-4, 1e-5, 1e-5, 1e-6, 4e-4, 7.6e-5, 1e-4, 1.0, 0.01, 0.01, 0.01]])
>>> g = filter_gains(models, kalman, 0.02, "euler", 4001)
>>> g.block(0, 10).UK.shape  # [I − K H, K] of steps 0 … 9, models last
(10, 4, 7, 1)
>>> g.fixed_step is not None and g.fixed_step < 4001
True
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import ConfigError
from ..model.stacked import discretize_stack, vehicle_matrices
from ..model.vehicle import measurement_matrix
from .runaxis import inv3, joseph_update

__all__ = ["FilterGains", "GainBlock", "design_models", "filter_gains", "riccati_step"]

_FILTER_BUDGET_BYTES = 64 * 2**20
#: Longest period of a filter's floating-point cycle that is detected and frozen.
_MAX_PERIOD = 8
_CACHE_SIZE = 16


def riccati_step(
    P: np.ndarray, F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One update + predict of a stack of covariances, as filterpy's ``KalmanFilter`` does.

    ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹``, the Joseph form
    ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``, then ``P⁻ = F P⁺ Fᵀ + Q``.

    Parameters
    ----------
    P : ndarray, shape (M, n, n)
        Prior covariances at step k.
    F : ndarray, shape (M, n, n)
    H : ndarray, shape (m, n)
    Q : ndarray, shape (M, n, n)
    R : ndarray, shape (M, m, m)

    Returns
    -------
    K : (M, n, m)
    S_inv : (M, m, m)
    P_post : (M, n, n)
    P_next : (M, n, n)
        Prior covariances at step k + 1.

    Notes
    -----
    Written here rather than taken from python-control: :func:`control.dlqe` is not
    this algorithm. It solves the discrete algebraic Riccati equation for the limit
    ``P⁻ = F (P⁻ − P⁻ Hᵀ S⁻¹ H P⁻) Fᵀ + Q`` of one model (a Schur method, through
    scipy or slycot) and returns that steady state only
    (:func:`~.kalman.steady_state_kalman_gain` uses it so); the engine needs the
    time-varying sequence from ``P0``, step by step as filterpy's ``update`` (Joseph
    form) and ``predict`` produce it, so that its runs equal the reference loop's during
    the filter's start-up too, and for a stack of models at once (one numpy product per
    step for every distinct model of a campaign or a tuner's candidates, where a call per
    model and step would cost more than the runs).
    """
    PHT = P @ H.T
    S = H @ PHT + R
    SI = inv3(S.transpose(1, 2, 0)).transpose(2, 0, 1) if S.shape[-1] == 3 else np.linalg.inv(S)
    K = PHT @ SI
    P_post = joseph_update(P, K, H, R)
    P_next = F @ P_post @ np.swapaxes(F, -1, -2) + Q
    return K, SI, P_post, P_next


@dataclass(frozen=True)
class GainBlock:
    """Filter quantities for steps k0 … k1−1, models on the last axis."""

    UK: np.ndarray  # (T, n, n + m, M): [I − K H, K]
    SI: np.ndarray  # (T, m, m, M): S⁻¹
    Ppost: np.ndarray  # (T, n, n, M): P⁺
    Pdiag: np.ndarray  # (T, n, M)


def _parts(g: GainBlock) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return g.UK, g.SI, g.Ppost, g.Pdiag


class FilterGains:
    """The gain and covariance sequence of M filter models over n steps.

    Computed with :func:`riccati_step` vectorised over the models. When the
    whole sequence fits in 64 MB it is computed once and kept (and
    :func:`filter_gains` caches it between calls); otherwise it is computed
    block by block as the simulation advances. Once a model's recursion
    repeats itself exactly — a floating-point fixed point, or a cycle of up to
    eight steps between neighbouring floating-point values — it is no longer
    stepped and its remaining steps copy the repeating ones (``fixed_step``:
    the step from which every model repeats).

    Parameters
    ----------
    models : ndarray, shape (M, 5)
        The filter models' vehicle rows (``a2`` = ``a2_est``).
    kalman : ndarray, shape (M, 11)
        ``q_diag``, ``r_diag``, ``p0_diag`` of each model.
    ts : float
    method : {"euler", "zoh"}
    n : int
        Number of steps.
    """

    def __init__(
        self, models: np.ndarray, kalman: np.ndarray, ts: float, method: str, n: int
    ) -> None:
        F, Bf = design_models(models, ts, method)
        H = measurement_matrix()
        nx, ny = H.shape[1], H.shape[0]
        self._setup(F, Bf, H, kalman[:, :nx], kalman[:, nx : nx + ny],
                    kalman[:, nx + ny : 2 * nx + ny], n)  # fmt: skip

    @classmethod
    def of_matrices(
        cls, F: np.ndarray, Bf: np.ndarray, H: np.ndarray, q: np.ndarray, r: np.ndarray,
        p0: np.ndarray, n: int,
    ) -> FilterGains:  # fmt: skip
        """The sequence of M discrete filter models of any size given as matrices.

        Parameters
        ----------
        F : ndarray, shape (M, nx, nx)
        Bf : ndarray, shape (M, nx)
            The command's column of each model's input matrix.
        H : ndarray, shape (ny, nx)
        q, r, p0 : ndarray, shapes (M, nx), (M, ny), (M, nx)
            The diagonals of ``Q``, ``R`` and ``P0``.
        n : int
            Number of steps.

        Examples
        --------
        >>> F, H = 0.9 * np.eye(5)[None], np.eye(3, 5)
        >>> g = FilterGains.of_matrices(F, np.ones((1, 5)), H, np.full((1, 5), 1e-3),
        ...                             np.full((1, 3), 1e-2), np.ones((1, 5)), 50)
        >>> g.block(0, 50).UK.shape
        (50, 5, 8, 1)
        """
        gains = cls.__new__(cls)
        gains._setup(np.asarray(F, dtype=float), np.asarray(Bf, dtype=float),
                     np.asarray(H, dtype=float), q, r, p0, n)  # fmt: skip
        return gains

    def _setup(
        self, F: np.ndarray, Bf: np.ndarray, H: np.ndarray, q: np.ndarray, r: np.ndarray,
        p0: np.ndarray, n: int,
    ) -> None:  # fmt: skip
        self.M = F.shape[0]
        self.n = n
        self.F = F
        self.Bf = Bf  # (M, nx): the command's column
        self.H = H
        nx, ny = self.H.shape[1], self.H.shape[0]
        self.Q = np.stack([np.diag(d) for d in q])
        self.R = np.stack([np.diag(d) for d in r])
        self._P = np.stack([np.diag(d) for d in p0])
        self._k = 0
        L, M = _MAX_PERIOD, self.M
        # the last L steps of every model (by step mod L): priors, and what the engine reads
        self._P_ring = np.full((L, M, nx, nx), np.nan)
        self._ring = self._empty(L)
        self._period = np.zeros(M, dtype=np.int64)  # 0 while a model does not repeat
        self.fixed_step: int | None = None
        self._full: GainBlock | None = None
        self._kernel: tuple[np.ndarray, ...] | None = None
        per_step = nx * (nx + ny) + ny * ny + nx * nx + nx  # doubles of one model's step
        if self.M * n * per_step * 8 <= _FILTER_BUDGET_BYTES:
            self._full = self._advance(n)

    def _empty(self, T: int) -> GainBlock:
        """A block of ``T`` steps, its sizes those of the filter models."""
        (ny, nx), M = self.H.shape, self.M
        return GainBlock(
            np.empty((T, nx, nx + ny, M)), np.empty((T, ny, ny, M)), np.empty((T, nx, nx, M)),
            np.empty((T, nx, M)),
        )  # fmt: skip

    def _advance(self, T: int) -> GainBlock:
        """Steps ``_k … _k+T−1`` of the recursion."""
        L = _MAX_PERIOD
        nx = self.H.shape[1]
        blk = self._empty(T)
        out, ring = _parts(blk), _parts(self._ring)
        for j in range(T):
            k = self._k
            if self.fixed_step is not None:  # every model repeats: the rest of the block at once
                self._repeat(out, j, T)
                break
            act = np.flatnonzero(self._period == 0)
            done = np.flatnonzero(self._period > 0)
            if done.size:  # repeating models: step k is step k − period
                back = (k - self._period[done]) % L
                for mine, kept in zip(out, ring, strict=True):
                    got = kept[back, ..., done]  # the runs first: (D, ...)
                    mine[j][..., done] = got.transpose(*range(1, got.ndim), 0)
            if act.size:
                P = self._P[act]
                K, S_inv, P_post, P_next = riccati_step(
                    P, self.F[act], self.H, self.Q[act], self.R[act]
                )
                UK, SI, Ppost, Pdiag = out
                UK[j][:, :nx, act] = (np.eye(nx) - K @ self.H).transpose(1, 2, 0)
                UK[j][:, nx:, act] = K.transpose(1, 2, 0)
                SI[j][..., act] = S_inv.transpose(1, 2, 0)
                Ppost[j][..., act] = P_post.transpose(1, 2, 0)
                Pdiag[j][:, act] = np.diagonal(P_post, axis1=1, axis2=2).T
                self._P_ring[k % L, act] = P
                # P_{k+1} equal to P_{k+1−p}: the model repeats with period p from here on
                for p in range(1, min(L, k + 1) + 1):
                    new = (self._period[act] == 0) & np.all(
                        P_next == self._P_ring[(k + 1 - p) % L, act], axis=(1, 2)
                    )
                    self._period[act[new]] = p
                self._P[act] = P_next
                if np.all(self._period > 0):
                    self.fixed_step = k + 1
            for mine, kept in zip(out, ring, strict=True):
                kept[k % L] = mine[j]
            self._k += 1
        return blk

    def _repeat(self, out: tuple[np.ndarray, ...], j: int, T: int) -> None:
        """Steps ``j … T−1`` of the block when every model repeats: copies of their cycles."""
        L, k, R = _MAX_PERIOD, self._k, T - j
        for p in np.unique(self._period):
            models = np.flatnonzero(self._period == p)
            slots = (k - p + np.arange(R) % p) % L  # step s is step k − p + (s − k) mod p
            for mine, kept in zip(out, _parts(self._ring), strict=True):
                got = kept[slots][..., models]
                mine[j:T][..., models] = got
        for i in range(max(j, T - L), T):  # the ring holds the last L steps again
            for mine, kept in zip(out, _parts(self._ring), strict=True):
                kept[(k + i - j) % L] = mine[i]
        self._k += R

    def block(self, k0: int, k1: int) -> GainBlock:
        """The quantities for steps ``k0 … k1−1`` (blocks must be asked for in order)."""
        if self._full is not None:
            f = self._full
            return GainBlock(f.UK[k0:k1], f.SI[k0:k1], f.Ppost[k0:k1], f.Pdiag[k0:k1])
        if k0 != self._k:
            raise ConfigError(f"filter blocks must be asked for in order; got k0 = {k0}")
        return self._advance(k1 - k0)

    def kernel_block(self, k0: int, k1: int, nees_states: int = 0) -> tuple[np.ndarray, ...]:
        """Steps ``k0 … k1−1`` as the batch engine's compiled loop reads them, models before
        the matrices: ``[I − K H, K]`` (T, M, n, n + m), ``S⁻¹`` (T, M, m, m), the inverse
        of the first ``nees_states`` states' block of ``P⁺`` (T, M, t, t) (for the NEES
        over the states the truth has: their marginal covariance; all ``n`` states by
        default) and ``diag P⁺`` (T, M, n). Of a kept sequence they are made once, for
        every call that reads it."""
        t = nees_states or self.H.shape[1]
        if self._full is None:
            return _kernel_layout(self.block(k0, k1), t)
        if self._kernel is None or self._kernel[2].shape[-1] != t:
            self._kernel = _kernel_layout(self._full, t)
        return tuple(a[k0:k1] for a in self._kernel)

    def settled_step(self, rtol: float = 1e-2) -> int:
        """First step from which every model's posterior variances stay within ``rtol``
        of their final values (the end of the filter's start-up transient)."""
        if self._full is None:
            return 0 if self.fixed_step is None else self.fixed_step
        d = self._full.Pdiag  # (n, 4, M)
        final = d[-1]
        off = np.any(np.abs(d - final) > rtol * np.abs(final), axis=(1, 2))
        idx = np.flatnonzero(off)
        return int(idx[-1] + 1) if idx.size else 0


def _kernel_layout(g: GainBlock, t: int) -> tuple[np.ndarray, ...]:
    def models_second(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.moveaxis(a, -1, 1))

    return (models_second(g.UK), models_second(g.SI),
            np.ascontiguousarray(np.linalg.inv(models_second(g.Ppost)[..., :t, :t])),
            models_second(g.Pdiag))  # fmt: skip


_gain_cache: dict[tuple[Any, ...], FilterGains] = {}
_gain_lock = threading.Lock()  # Dask may run two chunks in threads of one process


def design_models(models: np.ndarray, ts: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """The discrete design models ``F`` ``(M, 4, 4)`` and the command's column ``B_f``
    ``(M, 4)`` of M vehicle rows (those :class:`FilterGains` filters with).

    Examples
    --------
    >>> F, Bf = design_models(np.array([[10.0, 0.8, 1.2, 50.0, 0.5]]), 0.02, "zoh")
    >>> F.shape, Bf.shape
    ((1, 4, 4), (1, 4))
    """
    A, B = vehicle_matrices(models)
    Ad, Bd = discretize_stack(A, B, ts, method)
    return Ad, Bd[:, :, 0]


def filter_gains(
    models: np.ndarray, kalman: np.ndarray, ts: float, method: str, n: int
) -> FilterGains:
    """A :class:`FilterGains`, from a small cache when the same models were seen before."""
    key = (models.tobytes(), kalman.tobytes(), models.shape, float(ts), method, int(n))
    with _gain_lock:
        hit = _gain_cache.get(key)
    if hit is not None:
        return hit
    gains = FilterGains(models, kalman, ts, method, n)
    if gains._full is not None:  # a kept sequence is read only from here on
        with _gain_lock:
            while len(_gain_cache) >= _CACHE_SIZE:
                _gain_cache.pop(next(iter(_gain_cache)))
            _gain_cache[key] = gains
    return gains
