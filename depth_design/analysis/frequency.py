"""Frequency responses of a loop and the grids they are evaluated on.

:func:`frequency_response` evaluates ``L(jω)`` or ``L(e^{jω·ts})`` on a grid;
:func:`frequency_grid` builds a logarithmic grid around a loop's poles and
zeros (up to the Nyquist frequency of a discrete loop). The margins, the
figures and the describing-function analysis use them.

Examples
--------
>>> import control as ct
>>> w = frequency_grid(ct.tf([1.0], [1.0, 1.0]), points_per_decade=10)
>>> float(w[0]), float(w[-1])
(0.001, 1000.0)
>>> complex(frequency_response(ct.tf([1.0], [1.0, 1.0]), [1.0])[0])
(0.5-0.5j)
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

__all__ = [
    "POINTS_PER_DECADE",
    "frequency_grid",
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
