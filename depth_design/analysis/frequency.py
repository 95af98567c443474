"""Frequency responses of a loop and the grids they are evaluated on.

:func:`frequency_response` evaluates ``L(jω)`` or ``L(e^{jω·ts})`` on a grid;
:func:`frequency_grid` builds a logarithmic grid around a loop's poles and
zeros (up to the Nyquist frequency of a discrete loop), and
:func:`frequency_grids` the same grids for many loops at once, from their poles
and zeros. The margins, the
figures and the describing-function analysis use them.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

__all__ = [
    "POINTS_PER_DECADE",
    "frequency_grid",
    "frequency_grids",
    "frequency_response",
    "is_discrete",
    "nyquist_frequency",
]

#: Grid density used to bracket crossings and extrema.
POINTS_PER_DECADE = 400


def is_discrete(L: ct.LTI) -> bool:
    return bool(L.isdtime(strict=True))


def nyquist_frequency(dt: float) -> float:
    """``π/dt``, rounded down so that ``ω·dt ≤ π`` holds in floating point."""
    top = math.pi / dt
    while top * dt > math.pi:
        top = float(np.nextafter(top, 0.0))
    return top


def frequency_response(L: ct.LTI, omega: np.ndarray) -> np.ndarray:
    """``L(jω)`` (continuous) or ``L(e^{jω·dt})`` (discrete) as a complex array.

    A state space is evaluated as ``C (xI − A)⁻¹ B + D`` with one batched
    :func:`numpy.linalg.solve` over every frequency: the same arithmetic as
    python-control's ``StateSpace.__call__``, which solves one frequency at a
    time and is some twenty times slower on the grids used here.

    Examples
    --------
    >>> import control as ct
    >>> complex(frequency_response(ct.tf([1.0], [1.0, 1.0]), [1.0])[0])
    (0.5-0.5j)
    """
    omega = np.asarray(omega, dtype=float)
    x = np.exp(1j * omega * L.dt) if is_discrete(L) else 1j * omega
    if isinstance(L, ct.StateSpace) and L.nstates > 0:
        A, B = np.asarray(L.A, dtype=float), np.asarray(L.B, dtype=float)
        C, D = np.asarray(L.C, dtype=float), np.asarray(L.D, dtype=float)
        flat = x.reshape(-1)
        out = np.empty(flat.size, dtype=complex)
        eye = np.eye(A.shape[0])
        for i in range(0, flat.size, 2048):  # bounded memory: 2048 n×n systems at a time
            chunk = flat[i : i + 2048]
            M = chunk[:, None, None] * eye - A
            with np.errstate(all="ignore"):
                X = np.linalg.solve(M, np.broadcast_to(B, (chunk.size, *B.shape)))
            out[i : i + chunk.size] = (C @ X)[:, 0, 0] + D[0, 0]
        return out.reshape(omega.shape)
    return np.asarray(L(x), dtype=complex).reshape(omega.shape)


def _characteristic_frequencies(L: ct.LTI) -> np.ndarray:
    roots = np.concatenate([np.atleast_1d(L.poles()), np.atleast_1d(L.zeros())])
    if is_discrete(L):
        roots = roots[np.abs(roots) > 1e-12]
        w = np.abs(np.log(roots.astype(complex))) / L.dt
    else:
        w = np.abs(roots)
    w = w[np.isfinite(w)]
    # integrators computed as roots (|s| or |ln z|/dt of order 1e-11) are not break frequencies
    w = w[w > 1e-7 * w.max()] if w.size else w
    return np.unique(w)


def frequency_grid(
    L: ct.LTI, points_per_decade: int = POINTS_PER_DECADE, decades: float = 3.0
) -> np.ndarray:
    """A logarithmic grid for ``L``: ``decades`` beyond its poles and zeros each way
    (up to ``π/dt`` for a discrete loop), with the pole and zero frequencies themselves.

    Examples
    --------
    >>> import control as ct
    >>> w = frequency_grid(ct.tf([1.0], [1.0, 1.0]), points_per_decade=10)
    >>> float(w[0]), float(w[-1])
    (0.001, 1000.0)
    """
    wc = _characteristic_frequencies(L)
    lo = (wc.min() if wc.size else 1.0) / 10**decades
    if is_discrete(L):
        hi = nyquist_frequency(float(L.dt))
        lo = min(lo, hi / 10 ** (2 * decades))
    else:
        hi = (wc.max() if wc.size else 1.0) * 10**decades
    n = max(2, int(points_per_decade * math.log10(hi / lo)) + 1)
    grid = np.logspace(math.log10(lo), math.log10(hi), n)
    grid[-1] = hi
    extra = wc[(wc > lo) & (wc < hi)]
    return np.unique(np.concatenate([grid, extra, extra * 0.999, extra * 1.001]).clip(lo, hi))


def frequency_grids(
    roots: np.ndarray,
    dt: float | None = None,
    points_per_decade: int = POINTS_PER_DECADE,
    decades: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The grids of :func:`frequency_grid` for many loops at once, from their poles and zeros.

    Row ``i`` is the grid :func:`frequency_grid` builds for a loop whose poles and zeros
    are ``roots[i]`` (the same break frequencies, span, density and added points, up to
    rounding: break frequencies within ``1e-12`` of each other count once, as a complex
    pair computed as two roots gives them); the rows are padded to one length by
    repeating their last point.

    Parameters
    ----------
    roots : ndarray, shape (N, m)
        Each loop's poles and zeros, NaN where a loop has fewer than ``m``.
    dt : float, optional
        Sampling time [s] of discrete loops; ``None``: continuous.
    points_per_decade, decades : float
        As :func:`frequency_grid`.

    Returns
    -------
    w : ndarray, shape (N, G)
        The grids [rad/s], increasing along each row.
    valid : ndarray of bool, shape (N, G)
        Which points are a row's own (the others repeat its last point).

    Examples
    --------
    >>> import control as ct
    >>> L = ct.tf([1.0], [1.0, 1.0])
    >>> w, valid = frequency_grids(np.array([[-1.0, np.nan]]), points_per_decade=10)
    >>> bool(np.allclose(w[0][valid[0]], frequency_grid(L, points_per_decade=10), rtol=1e-13))
    True
    """
    roots = np.asarray(roots, dtype=complex)
    N = roots.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        if dt is not None:
            wc = np.where(np.abs(roots) > 1e-12, np.abs(np.log(roots)) / dt, np.nan)
        else:
            wc = np.abs(roots)
    # a complex pair computed as two roots may differ in the last digits: one frequency
    wc = np.sort(np.where(np.isfinite(wc), wc, np.nan), axis=1)
    wc[:, 1:][wc[:, 1:] <= wc[:, :-1] * (1.0 + 1e-12)] = np.nan
    top = np.max(np.where(np.isnan(wc), -np.inf, wc), axis=1, keepdims=True)
    # integrators computed as roots (|s| or |ln z|/dt of order 1e-11) are not break frequencies
    wc = np.where(wc > 1e-7 * top, wc, np.nan)
    has = ~np.all(np.isnan(wc), axis=1)
    some = np.where(has[:, None], wc, 1.0)
    lo = np.where(has, np.nanmin(some, axis=1), 1.0) / 10**decades
    if dt is not None:
        hi = np.full(N, nyquist_frequency(float(dt)))
        lo = np.minimum(lo, hi / 10 ** (2 * decades))
    else:
        hi = np.where(has, np.nanmax(some, axis=1), 1.0) * 10**decades
    count = np.maximum(2, (points_per_decade * np.log10(hi / lo)).astype(int) + 1)
    # numpy.logspace's arithmetic, row by row, its last point (and the padding) hi itself
    j = np.arange(int(count.max()))
    log_lo, log_hi = np.log10(lo)[:, None], np.log10(hi)[:, None]
    grid = 10.0 ** (j * ((log_hi - log_lo) / (count[:, None] - 1)) + log_lo)
    grid = np.where(j >= count[:, None] - 1, hi[:, None], grid)
    extra = np.where((wc > lo[:, None]) & (wc < hi[:, None]), wc, np.nan)
    extra = np.concatenate([extra, extra * 0.999, extra * 1.001], axis=1)
    w = np.concatenate([grid, np.where(np.isnan(extra), hi[:, None], extra)], axis=1)
    w = np.sort(np.clip(w, lo[:, None], hi[:, None]), axis=1)
    # each row's distinct points first, in order; the others repeat its last point
    own = np.ones(w.shape, dtype=bool)
    own[:, 1:] = w[:, 1:] != w[:, :-1]
    order = np.argsort(~own, axis=1, kind="stable")
    w = np.take_along_axis(w, order, axis=1)
    valid = np.take_along_axis(own, order, axis=1)
    size = int(valid.sum(axis=1).max())
    w, valid = w[:, :size], valid[:, :size]
    last = w[np.arange(N), valid.sum(axis=1) - 1]
    return np.where(valid, w, last[:, None]), valid
