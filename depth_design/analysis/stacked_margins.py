"""Margins of many loops of one order at once: :class:`StackedMargins`, :func:`stacked_margins`.

A tuner needs, for every candidate of a generation, whether each of its loops is
stable in closed loop and what its gain and phase margins are.
:func:`~.margins.loop_margins` computes them one loop at a time (about 20 ms a
loop); :func:`stacked_margins` computes the same quantities, **defined exactly
as** :func:`~.margins.loop_margins` **defines them**, for a stack of N SISO loops
given as state-space arrays, and :func:`stacked_design_margins` for the three
loops of a sequence of designs of one structure:

* closed-loop stability of ``feedback(L, 1)``: every eigenvalue of
  ``A − B C/(1 + D)`` with ``Re p < 0`` (continuous) or ``|p| < 1`` (discrete),
  and the largest of them (:attr:`StackedMargins.stability_index`);
* every phase crossover (``L`` real and negative, ``ω > 0``, and the Nyquist
  frequency of a discrete loop when ``L(−1) < 0``): the critical gain margin
  (the one nearest 0 dB) and the nearest upper and lower ones [dB];
* every gain crossover: the phase margin with the smallest ``|PM|`` [deg],
  wrapped to (−180°, 180°];
* when asked, the peak sensitivity ``Ms`` and the balanced disk margin.

How. The frequency grid of each loop is :func:`~.frequency.frequency_grid`'s,
built from the same poles and zeros. Each loop is reduced to the states that lie
on a path from its input to its output (a state the input cannot reach, or that
cannot reach the output, changes neither ``L`` nor, but for its own eigenvalues,
the closed loop; these "fixed modes" are found from the zero pattern of the stack,
so no rounding is involved), and the reduced state matrix is brought to complex
Schur form ``A = Z T Zᴴ`` once per loop (of a discrete loop, ``A − I``, so that
the poles crowding near ``z = 1`` keep their digits). Every frequency response is
then a back substitution ``c̃ (xI − T)⁻¹ b̃`` over the whole stack and grid at
once: ``O(n²)`` operations a point, with no factorisation a point
(:func:`numpy.linalg.solve` on the stacked ``xI − A`` costs 1.5 µs a point at
``n = 5`` and 15 µs at ``n = 14``, milliseconds a loop). Defective matrices (two
integrators in series, which every loop here has) are no harder for it than any
other; an eigendecomposition, by contrast, loses every digit on them. Far below
a double integrator's break frequency the Schur form's rounding grows as
``ε/|x − 1|²``, so every value a margin is read from gets one step of iterative
refinement with the residual formed on ``A`` itself. Crossings are bracketed on
the grid as :func:`~.margins.loop_margins` brackets them and refined by the
vectorised Illinois iteration of :mod:`.batch_margins`, to ``1e-14`` in ``log ω``.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.analysis.margins import loop_margins
>>> from depth_design.system.loops import design_loops
>>> stacked = stacked_design_margins([Config()])
>>> m = loop_margins(design_loops(Config())["continuous"])
>>> bool(stacked["continuous"].stable[0]), m.stable
(False, False)
>>> round(float(stacked["continuous"].gm_db[0]), 9) == round(m.gm_db, 9)
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import lapack

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.records import json_number
from ..system.loop_matrices import LoopMatrices, loop_matrices
from ..system.loops import LOOP_KEYS
from ..system.models import LoopModels
from . import tables
from .batch_margins import _critical, _refine
from .frequency import POINTS_PER_DECADE, frequency_grids

__all__ = [
    "SEARCH_POINTS_PER_DECADE",
    "StackedMargins",
    "stacked_design_margins",
    "stacked_margins",
]

#: Grid density of the margins inside a search [points per decade]: the tuner's and the
#: worst case's (crossings are refined between grid points either way).
SEARCH_POINTS_PER_DECADE = 40

#: Loops evaluated together in one back substitution (bounded memory).
_CHUNK = 128
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True, eq=False)
class StackedMargins:
    """Stability and margins of N loops, each entry as :class:`~.margins.LoopMargins`
    defines it.

    Attributes
    ----------
    dt : float or None
        Sampling time [s] of the (discrete) loops; ``None`` for continuous ones.
    stable : ndarray of bool, shape (N,)
        Whether each closed loop ``feedback(L, 1)`` is stable.
    stability_index : ndarray, shape (N,)
        The largest real part (continuous) or modulus (discrete) of its poles.
    gm_db : ndarray, shape (N,)
        Gain margin [dB] at the critical phase crossover; ``inf`` without one.
    wpc_rad_s : ndarray, shape (N,)
        Its frequency [rad/s]; NaN without one.
    gm_upper_db, gm_lower_db : ndarray, shape (N,)
        Nearest gain margin above 0 dB (``inf`` if none) and below (``−inf`` if none).
    pm_deg : ndarray, shape (N,)
        Phase margin [deg] at the gain crossover of smallest ``|PM|``; ``inf`` without one.
    wgc_rad_s : ndarray, shape (N,)
        Its frequency [rad/s]; NaN without one.
    ms : ndarray or None, shape (N,)
        Peak sensitivity ``max |1/(1 + L)|``, when asked for.
    disk_margin : ndarray or None, shape (N,)
        Balanced disk margin ``α``, when asked for.
    """

    dt: float | None
    stable: np.ndarray
    stability_index: np.ndarray
    gm_db: np.ndarray
    wpc_rad_s: np.ndarray
    gm_upper_db: np.ndarray
    gm_lower_db: np.ndarray
    pm_deg: np.ndarray
    wgc_rad_s: np.ndarray
    ms: np.ndarray | None = None
    disk_margin: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.stable.size)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready lists, one entry a loop; non-finite numbers as ``None``."""
        out: dict[str, Any] = {"dt": self.dt, "stable": [bool(s) for s in self.stable]}
        for key in ("stability_index", "gm_db", "wpc_rad_s", "gm_upper_db", "gm_lower_db",
                    "pm_deg", "wgc_rad_s", "ms", "disk_margin"):  # fmt: skip
            values = getattr(self, key)
            if values is not None:
                out[key] = [json_number(v) for v in values]
        return out

    def _repr_html_(self) -> str:
        return tables.stacked_margins_html(self)


def stacked_margins(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    dt: float | None = None,
    *,
    points_per_decade: int = POINTS_PER_DECADE,
    ms: bool = False,
    disk: bool = False,
) -> StackedMargins:
    """Stability and margins of N SISO loops of one order, all at once.

    Parameters
    ----------
    A, B, C, D : array_like
        The loops' matrices, ``(N, n, n)``, ``(N, n, 1)``, ``(N, 1, n)``, ``(N, 1, 1)``;
        each loop ``L = C (xI − A)⁻¹ B + D`` in negative unity feedback.
    dt : float, optional
        Sampling time [s] of discrete loops (``x = e^{jω·dt}``); ``None``: continuous.
    points_per_decade : int
        Density of each loop's grid (:func:`~.frequency.frequency_grid`); crossings are
        refined between grid points either way.
    ms, disk : bool
        Also compute the peak sensitivity / the balanced disk margin.

    Returns
    -------
    StackedMargins

    Raises
    ------
    ConfigError
        On arrays of the wrong shapes or with non-finite entries, a bad ``dt``, or a
        loop with ``D = −1`` (no closed loop).

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -2.0]]])
    >>> B = np.array([[[0.0], [0.0], [1.0]]])
    >>> C = np.array([[[4.0, 0.0, 0.0]]])  # K/(s(s+1)(s+2)), K = 4
    >>> m = stacked_margins(A, B, C, np.zeros((1, 1, 1)))
    >>> round(float(m.gm_db[0]), 6), round(float(m.wpc_rad_s[0]), 6), bool(m.stable[0])
    (3.521825, 1.414214, True)
    """
    A, B, C, D, dt = _checked(A, B, C, D, dt)
    if not (isinstance(points_per_decade, int) and points_per_decade >= 1):
        raise ConfigError(f"points_per_decade must be an integer ≥ 1; got {points_per_decade!r}")
    keep, fixed_sets = _paths(A, B, C)
    Ak, Bk, Ck = A[:, keep][:, :, keep], B[:, keep], C[:, :, keep]
    fixed = [np.linalg.eigvals(A[:, s][:, :, s]) for s in fixed_sets if s.size]
    fixed_modes = np.concatenate(fixed, axis=1) if fixed else np.zeros((A.shape[0], 0))
    tri = _Triangular.of(Ak, Bk, Ck, D, dt)
    # the break frequencies of the poles and zeros (the fixed modes are both)
    roots = np.concatenate([tri.poles(), fixed_modes, _zeros(Ak, Bk, Ck, D), fixed_modes], 1)
    w, valid = frequency_grids(roots, dt, points_per_decade)
    Lw = tri.response(w)
    gm, wpc, gm_up, gm_dn, pm, wgc = _crossings(tri, w, valid, Lw)
    index = _closed_loop_index(Ak, Bk, Ck, D, fixed_modes, dt)
    stable = index < (1.0 if dt is not None else 0.0)
    return StackedMargins(
        dt=dt, stable=stable, stability_index=index, gm_db=gm, wpc_rad_s=wpc,
        gm_upper_db=gm_up, gm_lower_db=gm_dn, pm_deg=pm, wgc_rad_s=wgc,
        ms=_peak_sensitivity(tri, w, valid, Lw) if ms else None,
        disk_margin=_disk_margin(tri, w, valid, Lw) if disk else None,
    )  # fmt: skip


def stacked_design_margins(
    designs: Sequence[Config | LoopModels],
    points_per_decade: int | None = None,
    *,
    ms: bool = False,
    disk: bool = False,
) -> dict[str, StackedMargins]:
    """:func:`stacked_margins` of the three loops (:data:`LOOP_KEYS`) of many designs.

    The loops' matrices are composed with numpy
    (:func:`~depth_design.system.loop_matrices.loop_matrices`); the designs must have
    one structure, feedback and sampling time, so that each loop has one order.

    Parameters
    ----------
    designs : sequence of Config or LoopModels
        The designs (entry ``i`` of every result is design ``i``'s).
    points_per_decade : int, optional
        Grid density; default the analysis layer's (as :func:`~.summary.design_margins`).
    ms, disk : bool
        Also compute the peak sensitivity / the disk margin.

    Returns
    -------
    dict of str to StackedMargins

    Raises
    ------
    ConfigError
        When the designs' loops differ in order or sampling time, or a law cannot run.
    """
    ppd = POINTS_PER_DECADE if points_per_decade is None else int(points_per_decade)
    mats = [loop_matrices(d) for d in designs]
    return {key: stack_margins([m[key] for m in mats], ppd, ms=ms, disk=disk) for key in LOOP_KEYS}


def stack_margins(
    loops: Sequence[LoopMatrices], points_per_decade: int, *, ms: bool = False, disk: bool = False
) -> StackedMargins:
    """:func:`stacked_margins` of loops given one by one (of one order and sampling time)."""
    if not loops:
        raise ConfigError("stacked margins need at least one loop; got none")
    dts = {m.dt for m in loops}
    shapes = {m.A.shape for m in loops}
    if len(dts) > 1 or len(shapes) > 1:
        raise ConfigError(
            "stacked loops must share their order and sampling time; got orders "
            f"{sorted(s[0] for s in shapes)} and dt {sorted(dts, key=str)}"
        )
    A, B, C, D = (np.stack([getattr(m, k) for m in loops]) for k in "ABCD")
    return stacked_margins(A, B, C, D, loops[0].dt, points_per_decade=points_per_decade,
                           ms=ms, disk=disk)  # fmt: skip


# ---------------------------------------------------------------------------- the pieces


def _checked(
    A: Any, B: Any, C: Any, D: Any, dt: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float | None]:
    A, B, C, D = (np.asarray(v, dtype=float) for v in (A, B, C, D))
    if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[0] < 1 or A.shape[1] < 1:
        raise ConfigError(f"A must have shape (N, n, n) with N, n ≥ 1; got shape {A.shape}")
    N, n = A.shape[:2]
    for name, arr, shape in (("B", B, (N, n, 1)), ("C", C, (N, 1, n)), ("D", D, (N, 1, 1))):
        if arr.shape != shape:
            raise ConfigError(f"{name} must have shape {shape}; got shape {arr.shape}")
    for name, arr in (("A", A), ("B", B), ("C", C), ("D", D)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(N, -1)), axis=1))
        if bad.size:
            raise ConfigError(f"{name} must be finite; loop {int(bad[0])} is not")
    if np.any(1.0 + D[:, 0, 0] == 0.0):
        raise ConfigError("a loop with D = −1 has no closed loop feedback(L, 1)")
    if dt is not None and not (
        isinstance(dt, int | float) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0
    ):
        raise ConfigError(f"dt must be None or a float in the range (0, inf); got {dt!r}")
    return A, B, C, D, (None if dt is None else float(dt))


def _closure(edges: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The states reachable from ``start`` along ``edges[i, j]`` (an edge ``j → i``)."""
    seen = start.copy()
    while True:
        grown = seen | np.any(edges[:, seen], axis=1)
        if np.array_equal(grown, seen):
            return seen
        seen = grown


def _paths(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The states on a path from the input to the output in some loop of the stack, and
    the two sets of the others: reachable but not reaching the output, and unreachable.

    ``A[i, j] ≠ 0`` (in any loop) is an edge ``j → i``. With the states ordered
    unreachable (U), on a path (K), reachable but not reaching the output (M), ``A`` is
    block lower triangular (no edge leaves K or M for U, none leaves M for K), ``B``
    vanishes on U and ``C`` on M; so ``L`` is K's own, ``C_K (xI − A_KK)⁻¹ B_K + D``, and
    the closed loop's matrix is block lower triangular too: its eigenvalues are those of
    ``A_KK − B_K C_K/(1 + D)``, ``A_UU`` and ``A_MM``.
    """
    edges = np.any(A != 0.0, axis=0)
    reach = _closure(edges, np.any(B[:, :, 0] != 0.0, axis=0))
    observe = _closure(edges.T, np.any(C[:, 0, :] != 0.0, axis=0))
    keep = reach & observe
    if not keep.any():  # no path: L = D, and every state is kept as it is
        return np.arange(A.shape[1]), []
    return np.flatnonzero(keep), [np.flatnonzero(reach & ~keep), np.flatnonzero(~reach & ~keep)]


@dataclass(frozen=True, eq=False)
class _Triangular:
    """A stack of loops ``L(x) = c (ξI − F)⁻¹ b + d`` and the Schur forms ``F = Z T Zᴴ``:
    ``ξ = x``, ``F = A`` of a continuous loop, ``ξ = x − 1``, ``F = A − I`` of a discrete one.

    :meth:`response` is the back substitution ``(ξI − T) y = Zᴴ b``, ``L = c Z y + d``.
    ``T`` is exactly similar to a matrix within rounding of ``F``, not to ``F`` itself,
    and a loop's double integrator (two eigenvalues of ``F`` at 0 in one Jordan block)
    turns that rounding into a relative error of order ``ε/|ξ|²`` at low frequency (1e-8
    at 1e-3 rad/s and 50 Hz, 1e-4 at 1e-5 rad/s), where ``|L|`` is 1e4 and more. So the
    grid, which only brackets crossings, is evaluated that way, and every value a margin
    is read from (:meth:`accurate`) gets one step of iterative refinement whose residual
    ``b − (ξI − F) Z y`` is formed with ``F`` itself: its exact zeros bring the error
    down to that of :func:`numpy.linalg.solve` on ``ξI − F`` (what
    :func:`~.frequency.frequency_response` does), or, where the step is not small (far
    below a double integrator's break frequency), that solve is done.
    """

    F: np.ndarray  # (N, n, n) real
    T: np.ndarray  # (N, n, n) complex upper triangular
    Z: np.ndarray  # (N, n, n) unitary
    b: np.ndarray  # (N, n)
    c: np.ndarray  # (N, n)
    d: np.ndarray  # (N,)
    bt: np.ndarray  # (N, n): Zᴴ b
    ct: np.ndarray  # (N, n): c Z
    dt: float | None

    @classmethod
    def of(
        cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None
    ) -> _Triangular:
        N, n = A.shape[:2]
        F = A - np.eye(n) if dt is not None else A.copy()
        T = np.empty((N, n, n), dtype=complex)
        Z = np.empty((N, n, n), dtype=complex)
        for i in range(N):
            t, _, _, z, _, info = lapack.zgees(_no_sort, F[i].astype(complex))
            if info != 0:
                raise np.linalg.LinAlgError(f"the Schur form of loop {i} did not converge")
            T[i], Z[i] = t, z
        b, c = B[:, :, 0].copy(), C[:, 0, :].copy()
        bt = np.einsum("nji,nj->ni", Z.conj(), b)
        ct = np.einsum("nj,nji->ni", c, Z)
        return cls(F, T, Z, b, c, D[:, 0, 0].copy(), bt, ct, dt)

    def poles(self) -> np.ndarray:
        """Eigenvalues of each loop's (reduced) ``A``, shape (N, n)."""
        p = np.diagonal(self.T, axis1=1, axis2=2)
        return p + 1.0 if self.dt is not None else p

    def take(self, rows: np.ndarray) -> _Triangular:
        return _Triangular(
            self.F[rows], self.T[rows], self.Z[rows], self.b[rows], self.c[rows],
            self.d[rows], self.bt[rows], self.ct[rows], self.dt,
        )  # fmt: skip

    def _xi(self, w: np.ndarray) -> np.ndarray:
        return np.expm1(1j * w * self.dt) if self.dt is not None else 1j * w

    def response(self, w: np.ndarray) -> np.ndarray:
        """``L`` of loop ``i`` at the frequencies ``w[i, :]`` [rad/s] (the grid's way)."""
        w = np.asarray(w, dtype=float)
        out = np.empty(w.shape, dtype=complex)
        with np.errstate(all="ignore"):
            for s in range(0, w.shape[0], _CHUNK):
                rows = slice(s, s + _CHUNK)
                xi = self._xi(w[rows])
                y = _back_substitute(self.T[rows], xi, self.bt[rows, None, :])
                out[rows] = np.einsum("rk,rgk->rg", self.ct[rows], y) + self.d[rows, None]
        return out

    def accurate(self, w: np.ndarray) -> np.ndarray:
        """``L`` of loop ``i`` at the one frequency ``w[i]`` [rad/s], refined (see above)."""
        w = np.asarray(w, dtype=float)
        F, Z, b = self.F, self.Z, self.b
        xi = self._xi(w)[:, None]
        with np.errstate(all="ignore"):
            y = _back_substitute(self.T, xi, self.bt[:, None, :])[:, 0]
            v = np.einsum("rij,rj->ri", Z, y)
            r = b - xi * v + np.einsum("rij,rj->ri", F, v)
            r_t = np.einsum("rji,rj->ri", Z.conj(), r)  # Zᴴ r
            dv = np.einsum("rij,rj->ri", Z, _back_substitute(self.T, xi, r_t[:, None])[:, 0])
            v = v + dv
            # where the step was not small the refinement has not converged (a double
            # integrator far below its break frequency): factorise ξI − F there
            redo = ~(np.sum(np.abs(dv), axis=1) <= 1e-5 * np.sum(np.abs(v), axis=1))
            if np.any(redo):
                v[redo] = _solve(xi[redo, 0], F[redo], b[redo])
            return np.einsum("rk,rk->r", self.c, v) + self.d


def _solve(xi: np.ndarray, F: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(ξI − F)⁻¹ b`` for each row (LU); infinite where ``ξ`` is an eigenvalue."""
    M = xi[:, None, None] * np.eye(F.shape[1]) - F
    try:
        return np.linalg.solve(M, b[:, :, None].astype(complex))[:, :, 0]
    except np.linalg.LinAlgError:  # one of them is singular: the others one by one
        out = np.full(b.shape, np.inf, dtype=complex)
        for i in range(M.shape[0]):
            try:
                out[i] = np.linalg.solve(M[i], b[i].astype(complex))
            except np.linalg.LinAlgError:
                pass
        return out


def _back_substitute(T: np.ndarray, xi: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``y`` with ``(ξI − T) y = rhs`` at every point: ``T`` (R, n, n) upper triangular,
    ``ξ`` (R, G), ``rhs`` (R, G, n) or (R, 1, n); from the last row up."""
    n = T.shape[1]
    y = np.empty((*xi.shape, n), dtype=complex)
    for k in range(n - 1, -1, -1):
        acc = rhs[:, :, k] + np.einsum("rj,rgj->rg", T[:, k, k + 1 :], y[:, :, k + 1 :])
        y[:, :, k] = acc / (xi - T[:, k, k, None])
    return y


def _no_sort(x: complex) -> None:
    """zgees's eigenvalue selection, unused (``sort_t = 0``)."""
    return None


def _zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """The invariant zeros of each loop: the finite generalised eigenvalues of the pencil
    ``([[A, B], [C, D]], [[I, 0], [0, 0]])``, as python-control computes them; (N, n + 1),
    NaN where a row has fewer."""
    N, n = A.shape[:2]
    P = np.zeros((N, n + 1, n + 1))
    P[:, :n, :n], P[:, :n, n:], P[:, n:, :n], P[:, n:, n:] = A, B, C, D
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    out = np.full((N, n + 1), np.nan, dtype=complex)
    for i in range(N):
        ar, ai, beta, _, _, _, info = lapack.dggev(P[i], E, compute_vl=0, compute_vr=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"the zeros of loop {i} could not be computed")
        finite = beta != 0.0
        out[i, : np.count_nonzero(finite)] = (ar[finite] + 1j * ai[finite]) / beta[finite]
    return out


def _last(valid: np.ndarray) -> np.ndarray:
    """Index of each row's last grid point."""
    return valid.sum(axis=1) - 1


def _unique(rows: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct ``(row, x)`` pairs, by row then by ``x``."""
    order = np.lexsort((x, rows))
    rows, x = rows[order], x[order]
    keep = np.ones(rows.size, dtype=bool)
    keep[1:] = (rows[1:] != rows[:-1]) | (x[1:] != x[:-1])
    return rows[keep], x[keep]


@dataclass(frozen=True)
class _Brackets:
    """Where a crossing function changes sign on the grid, as
    :func:`~.margins.loop_margins` finds it: the left end of an ``ok`` cell where the
    value is 0 is a root, and so is a row's last point when it is 0 and its last cell is
    ``ok`` (``rows``, ``x``); the other sign changes are brackets to refine."""

    rows: np.ndarray
    x: np.ndarray
    bracket_rows: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, w: np.ndarray, valid: np.ndarray, values: np.ndarray, ok: np.ndarray) -> _Brackets:
        fa, fb = values[:, :-1], values[:, 1:]
        with np.errstate(invalid="ignore"):
            r_x, c_x = np.nonzero(ok & (fa == 0.0))
            r_c, c_c = np.nonzero(ok & (fa * fb < 0.0))
        ar = np.arange(w.shape[0])
        end = np.maximum(_last(valid) - 1, 0)  # each row's last cell
        at_end = ok[ar, end] & (values[ar, end + 1] == 0.0)
        rows = np.concatenate([r_x, ar[at_end]])
        x = np.concatenate([w[r_x, c_x], w[ar[at_end], end[at_end] + 1]])
        return cls(rows, x, r_c, w[r_c, c_c], w[r_c, c_c + 1])


def _crossings(
    tri: _Triangular, w: np.ndarray, valid: np.ndarray, Lw: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Every phase and gain crossover of every loop, refined together; returns the critical
    GM [dB] and its frequency, the nearest upper and lower GM [dB], and the PM [deg] of
    smallest ``|PM|`` and its frequency."""
    N = w.shape[0]
    cells = valid[:, :-1] & valid[:, 1:]
    # phase crossovers: angle(−L) through 0 with Re L < 0 (|angle(−L)| < 90° both sides)
    ang = np.angle(-Lw)
    with np.errstate(invalid="ignore"):
        near = np.abs(ang) < math.pi / 2
    phase = _Brackets.of(w, valid, ang, near[:, :-1] & near[:, 1:] & cells)
    # gain crossovers: log|L| through 0
    with np.errstate(divide="ignore", invalid="ignore"):
        logmag = np.log(np.abs(Lw))
    finite = np.isfinite(logmag)
    gain = _Brackets.of(w, valid, logmag, finite[:, :-1] & finite[:, 1:] & cells)
    # both refined at once, on the refined responses: one per bracket per iteration
    n_phase = phase.bracket_rows.size
    b_rows = np.concatenate([phase.bracket_rows, gain.bracket_rows])
    is_phase = np.arange(b_rows.size) < n_phase
    lo, hi = np.concatenate([phase.lo, gain.lo]), np.concatenate([phase.hi, gain.hi])

    def crossing(sub: _Triangular, kind: np.ndarray, x: np.ndarray) -> np.ndarray:
        L = sub.accurate(x)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(kind, np.angle(-L), np.log(np.abs(L)))

    # a sign change the grid's values show and the refined ones do not is no crossing
    sub = tri.take(b_rows)
    f_lo, f_hi = crossing(sub, is_phase, lo), crossing(sub, is_phase, hi)
    at_lo, at_hi, keep = f_lo == 0.0, (f_hi == 0.0) & (f_lo != 0.0), f_lo * f_hi < 0.0
    extra_rows = np.concatenate([b_rows[at_lo], b_rows[at_hi]])
    extra_x = np.concatenate([lo[at_lo], hi[at_hi]])
    extra_phase = np.concatenate([is_phase[at_lo], is_phase[at_hi]])
    b_rows, is_phase, lo, hi = b_rows[keep], is_phase[keep], lo[keep], hi[keep]
    sub = tri.take(b_rows)
    refined = _refine(lambda x: crossing(sub, is_phase, x), lo, hi)
    b_rows = np.concatenate([b_rows, extra_rows])
    refined = np.concatenate([refined, extra_x])
    is_phase = np.concatenate([is_phase, extra_phase])
    p_rows, p_x = _unique(
        np.concatenate([phase.rows, b_rows[is_phase]]),
        np.concatenate([phase.x, refined[is_phase]]),
    )
    g_rows, g_x = _unique(
        np.concatenate([gain.rows, b_rows[~is_phase]]),
        np.concatenate([gain.x, refined[~is_phase]]),
    )
    if tri.dt is not None:
        # L(e^{jπ}) = L(−1) is real: a negative value is a crossing at the Nyquist frequency,
        # where the curve ends on the axis and need not change sign on the grid
        ar = np.arange(N)
        last = _last(valid)
        w_end = w[ar, last]
        found = np.zeros(N, dtype=bool)
        found[p_rows[np.abs(p_x - w_end[p_rows]) <= 1e-9 * w_end[p_rows]]] = True
        add = (np.abs(ang[ar, last]) < 1e-9) & ~found
        p_rows, p_x = np.concatenate([p_rows, ar[add]]), np.concatenate([p_x, w_end[add]])
    L = tri.take(np.concatenate([p_rows, g_rows])).accurate(np.concatenate([p_x, g_x]))
    mag = np.abs(L[: p_rows.size])
    p_rows, p_x, mag = p_rows[mag > 0], p_x[mag > 0], mag[mag > 0]
    g = -20.0 * np.log10(mag)
    gm, wpc = _critical(p_rows, np.abs(g), g, p_x, N, math.inf)
    upper = np.full(N, math.inf)
    np.minimum.at(upper, p_rows[g > 0], g[g > 0])
    lower = np.full(N, -math.inf)
    np.maximum.at(lower, p_rows[g < 0], g[g < 0])
    pm_all = np.degrees(np.angle(-L[L.size - g_rows.size :]))
    pm, wgc = _critical(g_rows, np.abs(pm_all), pm_all, g_x, N, math.inf)
    return gm, wpc, upper, lower, pm, wgc


def _closed_loop_index(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    fixed_modes: np.ndarray,
    dt: float | None,
) -> np.ndarray:
    """Largest real part (continuous) or modulus (discrete) of the poles of
    ``feedback(L, 1)``: the eigenvalues of ``A − B C/(1 + D)`` and the fixed modes."""
    poles = np.concatenate([np.linalg.eigvals(A - B @ C / (1.0 + D)), fixed_modes], axis=1)
    return np.max(np.abs(poles), axis=1) if dt is not None else np.max(poles.real, axis=1)


def _neighbours(w: np.ndarray, valid: np.ndarray, i: np.ndarray) -> tuple[np.ndarray, ...]:
    """The grid points either side of point ``i`` of each row (clipped to the row)."""
    ar = np.arange(w.shape[0])
    return w[ar, np.maximum(i - 1, 0)], w[ar, np.minimum(i + 1, _last(valid))]


def _peak_sensitivity(
    tri: _Triangular, w: np.ndarray, valid: np.ndarray, Lw: np.ndarray
) -> np.ndarray:
    """``max |1/(1 + L)|``: the grid's smallest ``|1 + L|`` refined between its neighbours
    (golden section to ``1e-12·ω``, as :func:`~.margins.loop_margins` bounds it)."""
    dist = np.where(valid, np.abs(1.0 + Lw), np.inf)
    i = np.argmin(dist, axis=1)
    best = dist[np.arange(w.shape[0]), i]
    lo, hi = _neighbours(w, valid, i)
    rows = np.flatnonzero(hi > lo)
    if rows.size:
        sub = tri.take(rows)
        refined = _golden_min(lambda x: np.abs(1.0 + sub.accurate(x)), lo[rows], hi[rows])
        best[rows] = np.minimum(best[rows], refined)
    with np.errstate(divide="ignore"):
        return np.where(best == 0.0, math.inf, 1.0 / best)


def _golden_min(f: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest value of ``f`` on each interval ``[a, b]`` (golden-section search to
    ``1e-12·b``, every interval at once)."""
    tol = 1e-12 * b
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(200):
        if np.all(b - a <= tol):
            break
        left = fc < fd  # the minimum is in [a, d]: d becomes b, c becomes d
        a, b = np.where(left, a, c), np.where(left, d, b)
        x = np.where(left, b - _GOLDEN * (b - a), a + _GOLDEN * (b - a))
        fx = f(x)
        c, d, fc, fd = (
            np.where(left, x, d), np.where(left, c, x),
            np.where(left, fx, fd), np.where(left, fc, fx),
        )  # fmt: skip
    return np.minimum(fc, fd)


def _disk_margin(tri: _Triangular, w: np.ndarray, valid: np.ndarray, Lw: np.ndarray) -> np.ndarray:
    """Balanced disk margin ``1/max |S − 1/2|``: located on the grid, then evaluated on
    201 points between the grid neighbours of the worst point and that point, as
    :func:`~.margins.loop_margins` evaluates it (:func:`control.disk_margins`)."""
    with np.errstate(all="ignore"):
        balanced = np.abs(1.0 / (1.0 + Lw) - 0.5)
    balanced = np.where(np.isfinite(balanced), balanced, np.inf)
    balanced = np.where(valid, balanced, -np.inf)
    i = np.argmax(balanced, axis=1)
    lo, hi = _neighbours(w, valid, i)
    u = np.linspace(0.0, 1.0, 201)
    fine = np.concatenate(
        [lo[:, None] + (hi - lo)[:, None] * u, w[np.arange(w.shape[0]), i][:, None]], axis=1
    )
    with np.errstate(all="ignore"):
        worst = np.max(np.abs(1.0 / (1.0 + tri.response(fine)) - 0.5), axis=1)
        return np.where(np.isfinite(worst), 1.0 / worst, 0.0)
