"""Gain and phase margins and closed-loop stability of many sampled PID loops at once.

The loop is the depth PID on the vehicle, unity negative feedback on depth:

``"continuous"``
    ``L(s) = (kp + ki/s + kd·s) · G(s)``, ``G(s) = z(s)/delta_cmd(s)`` of
    :func:`depth_design.model.vehicle.vehicle_ss` (actuator included);
``"euler"`` / ``"zoh"``
    the discrete loop the simulation runs: the PID law of
    :func:`depth_design.control.pid.pid_law_ss`,
    ``kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z)``, on the plant discretised with
    that method (no saturation, the linear loop).

Margins are defined as :func:`control.stability_margins` defines them: the gain
margin ``GM = 1/|L(jω_pc)|`` at a phase crossover (``L`` real and negative,
``ω_pc > 0``), the phase margin ``PM = (∠L(jω_gc) mod 360°) − 180°`` at a gain
crossover (``|L| = 1``); of several crossings the critical one is reported, the
``GM`` with the smallest ``|log GM|`` and the ``PM`` with the smallest ``|PM|``.
``GM = inf`` (and ``ω_pc`` NaN) when the phase never crosses −180° at
``ω > 0``; ``PM = inf`` when ``|L|`` never crosses 1. (``control.stability_margins``
also counts a crossing at ``ω = 0``, where a double integrator's phase starts;
here only ``ω > 0`` counts.)

How: the loop is a rational function ``L = N/D`` of ``s`` (continuous) or of
the delta variable ``δ = (z − 1)/ts`` (discrete, :func:`~depth_design.model.stacked.delta_stack`:
polynomials in ``z`` lose digits when the poles crowd near ``z = 1``; in
``δ`` they do not). The crossing functions ``|N|² − |D|²`` and
``Im(N·conj(D))`` are evaluated on a log-spaced frequency grid for all loops at
once (numpy over the stack); every sign change is refined by a vectorised
Illinois (bracketing secant) iteration in ``log ω``. The continuous grid spans
Cauchy's bounds on the positive roots of those two polynomials in ``ω``, so
no crossing lies outside it; the discrete grid spans ``(1e-6, 1)·π/ts``.
Two crossings closer than one grid cell can be missed (the tests check the
results against :func:`control.stability_margins` on samples). Stability is
read from the roots of the closed-loop polynomial ``D + N`` (companion-matrix
eigenvalues on the stack): all in the open left half-plane, or, for the
discrete loops, ``z = 1 + ts·δ`` inside the unit circle.

Examples
--------
>>> from depth_design.config import Config
>>> m = config_margins(Config())
>>> round(float(m.gm[0]), 4), round(float(m.gm_db[0]), 1), round(float(m.pm_deg[0]), 2)
(0.0263, -31.6, -91.25)
>>> bool(m.stable[0])
False
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np

from ..config.config import Config
from ..control.pid import pid_law_ss
from ..control.settings import Controller
from ..core.drawable import drawable, off_scale_note, off_scale_reason, with_note
from ..core.errors import ConfigError
from ..model.stacked import (
    VEHICLE_FIELDS,
    delta_stack,
    discretize_stack,
    polymul_stack,
    polyval_stack,
    roots_stack,
    ss2tf_stack,
    vehicle_matrices,
    vehicle_params,
)
from ..model.vehicle import Vehicle, depth_tf, vehicle_ss

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "LOOPS",
    "MarginsBatch",
    "batch_margins",
    "config_margins",
    "gain_margin_db",
    "law_loop_stable",
    "loop_polynomials",
    "margins_figure",
    "reference_margins",
]

#: The loops :func:`batch_margins` can analyse.
LOOPS = ("continuous", "euler", "zoh")

_GRID = 256
_CHUNK = 2048
_ITERATIONS = 60


@dataclass(frozen=True)
class MarginsBatch:
    """Margins and stability of N loops.

    Attributes
    ----------
    loop : str
        ``"continuous"``, ``"euler"`` or ``"zoh"``.
    gm : ndarray, shape (N,)
        Gain margin (ratio); ``inf`` when there is no phase crossover.
    pm_deg : ndarray, shape (N,)
        Phase margin [deg]; ``inf`` when there is no gain crossover.
    wpc, wgc : ndarray, shape (N,)
        Phase- and gain-crossover frequencies [rad/s]; NaN when absent.
    stable : ndarray of bool, shape (N,)
        Closed-loop poles all in the open left half-plane (continuous) or
        inside the unit circle (discrete).
    pole_max : ndarray, shape (N,)
        Largest real part (continuous) or modulus (discrete) of the closed-loop poles.
    """

    loop: str
    gm: np.ndarray
    pm_deg: np.ndarray
    wpc: np.ndarray
    wgc: np.ndarray
    stable: np.ndarray
    pole_max: np.ndarray

    @property
    def gm_db(self) -> np.ndarray:
        """Gain margin in dB, ``20·log10(gm)``."""
        return gain_margin_db(self.gm)

    def __len__(self) -> int:
        return int(self.gm.size)

    def to_dict(self) -> dict[str, Any]:
        """Distribution summary: counts, stable fraction, GM [dB] and PM [deg] statistics.

        Statistics are over the loops where the margin is finite; ``count`` says how many.
        """
        return {
            "loop": self.loop,
            "n": len(self),
            "stable_fraction": float(np.mean(self.stable)) if len(self) else math.nan,
            "gm_db": _summary(self.gm_db),
            "pm_deg": _summary(self.pm_deg),
            "wpc": _summary(self.wpc),
            "wgc": _summary(self.wgc),
        }

    def plot(self) -> Figure:
        """Histograms of the gain margin [dB] and phase margin [deg]."""
        return margins_figure(self.loop, self.gm_db, self.pm_deg, self.stable)


def gain_margin_db(gm: np.ndarray) -> np.ndarray:
    """Gain margins in dB, ``20·log10(gm)`` (``inf`` where there is no phase crossover)."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(gm)


def margins_figure(loop: str, gm_db: np.ndarray, pm_deg: np.ndarray, stable: np.ndarray) -> Figure:
    """Histograms of the gain margin [dB] and phase margin [deg] of N loops
    (:meth:`MarginsBatch.plot`; from the three columns it draws, for a campaign that reads
    them one at a time). Each axis counts the loops it does not draw (an infinite
    margin: no crossover; or a margin not finite or beyond
    :data:`~depth_design.core.drawable.DRAW_LIMIT`)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6), layout="constrained")
    ax_gm, ax_pm = fig.subplots(1, 2)
    dropped = False
    for ax, values, label in (
        (ax_gm, gm_db, "gain margin [dB]"),
        (ax_pm, pm_deg, "phase margin [deg]"),
    ):
        shown, off = drawable(values)
        finite = shown[~off]
        if finite.size:
            ax.hist(finite, bins=min(50, max(5, finite.size // 20)), color="C0")
        ax.axvline(0.0, color="k", lw=0.8)
        note = off_scale_note(off, "loops", reason=False)
        dropped |= bool(note)
        ax.set(xlabel=with_note(label, note), ylabel="loops")
        ax.grid(True, alpha=0.3)
    n = int(gm_db.size)
    fraction = float(np.mean(stable)) if n else math.nan
    why = f"not drawn: {off_scale_reason()} (an infinite margin: no crossover)" if dropped else ""
    fig.suptitle(with_note(f"Margins of {n} {loop} loops (stable fraction {fraction:.3f})", why))
    return fig


def _summary(values: np.ndarray) -> dict[str, float | int]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"count": 0}
    p5, p50, p95 = np.percentile(finite, [5, 50, 95])
    return {
        "count": int(finite.size),
        "mean": float(np.mean(finite)),
        "std": float(np.std(finite, ddof=1)) if finite.size > 1 else 0.0,
        "min": float(np.min(finite)),
        "p5": float(p5),
        "p50": float(p50),
        "p95": float(p95),
        "max": float(np.max(finite)),
    }


def loop_polynomials(
    vehicles: np.ndarray, gains: np.ndarray, loop: str = "continuous", ts: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of each loop ``L = N/D`` (highest power first).

    Polynomials in ``s`` for the continuous loop, in ``δ = (z − 1)/ts`` for the
    discrete ones.

    Parameters
    ----------
    vehicles : ndarray, shape (N, 5)
        Rows ``[u0, a1, a2, b1, tau_act]`` (:data:`~depth_design.model.stacked.VEHICLE_FIELDS`).
    gains : ndarray, shape (N, 3)
        Rows ``[kp, ki, kd]``.
    loop : {"continuous", "euler", "zoh"}
    ts : float
        Sampling time [s], needed by the discrete loops.

    Returns
    -------
    num, den : ndarray, shape (N, 6) (continuous) or (N, 7) (discrete)
    """
    if loop not in LOOPS:
        raise ConfigError(f"loop must be one of {', '.join(map(repr, LOOPS))}; got {loop!r}")
    V = np.atleast_2d(np.asarray(vehicles, dtype=float))
    K = np.atleast_2d(np.asarray(gains, dtype=float))
    if K.ndim != 2 or K.shape[1] != 3:
        raise ConfigError(f"gains must have shape (N, 3) for kp, ki, kd; got shape {K.shape}")
    N = max(V.shape[0], K.shape[0])
    V = np.broadcast_to(V, (N, V.shape[1]))
    K = np.broadcast_to(K, (N, 3))
    A, B = vehicle_matrices(V)
    kp, ki, kd = K[:, 0:1], K[:, 1:2], K[:, 2:3]
    cz = np.array([1.0, 0.0, 0.0, 0.0])
    if loop == "continuous":
        num_g, den_g = ss2tf_stack(A, B[:, :, :1], cz)
        num_c = np.hstack([kd, kp, ki])  # (kd s² + kp s + ki) / s
        den_c = np.tile([1.0, 0.0], (N, 1))
    else:
        if ts is None or not (math.isfinite(ts) and ts > 0):
            raise ConfigError(f"ts must be a float in the range (0, inf); got {ts!r}")
        Adl, Bdl = delta_stack(A, B, ts, loop)
        num_g, den_g = ss2tf_stack(Adl, Bdl[:, :, :1], cz)
        # kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z) with z = 1 + ts·δ, over δ·(1 + ts·δ):
        # kp·δ(1 + ts·δ) + ki·(1 + ts·δ)² + kd·δ²
        num_c = np.hstack([kp * ts + ki * ts**2 + kd, kp + 2 * ki * ts, ki])
        den_c = np.tile([ts, 1.0, 0.0], (N, 1))
    num = polymul_stack(num_c, num_g)
    den = polymul_stack(den_c, den_g)
    width = max(num.shape[1], den.shape[1])
    num = np.pad(num, ((0, 0), (width - num.shape[1], 0)))
    den = np.pad(den, ((0, 0), (width - den.shape[1], 0)))
    # drop the leading powers that are zero in every numerator and denominator
    used = np.flatnonzero(np.any(num != 0, axis=0) | np.any(den != 0, axis=0))
    start = int(used[0]) if used.size else 0
    return num[:, start:], den[:, start:]


def _iw_parts(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real polynomials ``Re c(jω)`` and ``Im c(jω)`` in ω (highest power first)."""
    m = c.shape[1] - 1
    powers = m - np.arange(m + 1)
    unit = 1j**powers
    re = c * unit.real
    im = c * unit.imag
    return re, im


def _positive_root_bounds(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cauchy's bounds ``lo ≤ |r| ≤ hi`` on the non-zero roots of each row."""
    mag = np.abs(p)
    scale = mag.max(axis=1, keepdims=True)
    tiny = mag <= 1e-13 * scale
    mag = np.where(tiny, 0.0, mag)
    cols = np.arange(p.shape[1])
    has = mag > 0
    first = np.where(has.any(axis=1), np.argmax(has, axis=1), 0)
    last = np.where(has.any(axis=1), p.shape[1] - 1 - np.argmax(has[:, ::-1], axis=1), 0)
    lead = mag[np.arange(p.shape[0]), first]
    trail = mag[np.arange(p.shape[0]), last]
    inner = (cols[None, :] > first[:, None]) & (cols[None, :] <= last[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = 1.0 + np.max(np.where(inner, mag, 0.0), axis=1) / lead
        inner_lo = (cols[None, :] >= first[:, None]) & (cols[None, :] < last[:, None])
        lo = trail / (trail + np.max(np.where(inner_lo, mag, 0.0), axis=1))
    degenerate = last <= first
    lo = np.where(degenerate | ~np.isfinite(lo), 1.0, lo)
    hi = np.where(degenerate | ~np.isfinite(hi), 1.0, hi)
    return lo, hi


def _frequency_grid(
    num: np.ndarray, den: np.ndarray, loop: str, ts: float | None, points: int
) -> np.ndarray:
    """Log-spaced frequencies (N, points) covering every crossing [rad/s]."""
    if loop != "continuous":
        assert ts is not None
        nyquist = math.pi / ts
        grid = np.geomspace(1e-6 * nyquist, nyquist * (1 - 1e-9), points)
        return np.broadcast_to(grid, (num.shape[0], points))
    nr, ni = _iw_parts(num)
    dr, di = _iw_parts(den)
    gain = polymul_stack(nr, nr) + polymul_stack(ni, ni) - polymul_stack(dr, dr)
    gain -= polymul_stack(di, di)
    phase = polymul_stack(ni, dr) - polymul_stack(nr, di)
    lo_g, hi_g = _positive_root_bounds(gain)
    lo_p, hi_p = _positive_root_bounds(phase)
    lo = 0.5 * np.minimum(lo_g, lo_p)
    hi = 2.0 * np.maximum(hi_g, hi_p)
    u = np.linspace(0.0, 1.0, points)
    return np.exp(np.log(lo)[:, None] + np.log(hi / lo)[:, None] * u[None, :])


def _response(
    num: np.ndarray, den: np.ndarray, w: np.ndarray, loop: str, ts: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """``N`` and ``D`` at ``s = jω`` (or ``δ = (e^{jω·ts} − 1)/ts``), row by row against ``w``."""
    x = 1j * w if loop == "continuous" or ts is None else np.expm1(1j * w * ts) / ts
    return polyval_stack(num, x), polyval_stack(den, x)


def _crossing_values(
    kind: str, num: np.ndarray, den: np.ndarray, w: np.ndarray, loop: str, ts: float | None
) -> np.ndarray:
    n, d = _response(num, den, w, loop, ts)
    if kind == "gain":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(np.abs(n)) - np.log(np.abs(d))
    prod = n * np.conj(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        return prod.imag / np.abs(prod)


def _refine(
    f: Callable[[np.ndarray], np.ndarray], w_lo: np.ndarray, w_hi: np.ndarray
) -> np.ndarray:
    """Roots of ``f`` inside each bracket ``[w_lo, w_hi]`` (Illinois iteration in log ω).

    ``f`` maps an array of frequencies, one per bracket, to the crossing function's
    values there; its sign differs at the two ends of every bracket. The iteration
    stops when every bracket is narrower than ``1e-14`` in log ω, or the secant through
    its ends falls within that of one of them (that end is the root to rounding, and the
    other one would only follow it by halvings); the end with the smaller ``|f|`` is
    returned.
    """
    a, b = np.log(w_lo), np.log(w_hi)
    fa = f(w_lo)
    fb = f(w_hi)
    side = np.zeros(a.shape, dtype=int)
    done = np.zeros(a.shape, dtype=bool)
    for _ in range(_ITERATIONS):
        denom = fb - fa
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(denom != 0, b - fb * (b - a) / denom, 0.5 * (a + b))
        tol = 1e-14 * np.maximum(1.0, np.abs(b))
        done |= (np.abs(b - a) < tol) | (np.abs(c - a) < tol) | (np.abs(c - b) < tol)
        if np.all(done):
            break
        bad = ~np.isfinite(c) | (c <= np.minimum(a, b)) | (c >= np.maximum(a, b))
        c = np.where(bad, 0.5 * (a + b), c)
        fc = f(np.exp(c))
        same = np.sign(fc) == np.sign(fb)
        # fc and fb of one sign: the root is in [a, c]; keep a and halve fa if it stays twice
        a_new = np.where(same, a, b)
        fa_new = np.where(same, np.where(side == -1, fa / 2, fa), fb)
        side = np.where(same, -1, 1)
        # a bracket already done keeps its ends (its root is found)
        a, fa = np.where(done, a, a_new), np.where(done, fa, fa_new)
        b, fb = np.where(done, b, c), np.where(done, fb, fc)
    return np.exp(np.where(np.abs(fa) < np.abs(fb), a, b))


def _critical(
    rows: np.ndarray, score: np.ndarray, values: np.ndarray, w: np.ndarray, n: int, empty: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per loop, the value (and frequency) of the crossing with the smallest score."""
    out = np.full(n, empty)
    out_w = np.full(n, np.nan)
    if rows.size:
        order = np.lexsort((w, score, rows))
        first = np.unique(rows[order], return_index=True)[1]
        pick = order[first]
        out[rows[pick]] = values[pick]
        out_w[rows[pick]] = w[pick]
    return out, out_w


def _refined_crossings(
    kind: str,
    num: np.ndarray,
    den: np.ndarray,
    w: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    loop: str,
    ts: float | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``kind`` crossovers of the loops ``rows`` between grid points ``cols`` and
    ``cols + 1``, refined: their frequencies and the numerator and denominator there."""
    num_r, den_r = num[rows], den[rows]
    wx = _refine(
        lambda x: _crossing_values(kind, num_r, den_r, x, loop, ts),
        w[rows, cols], w[rows, cols + 1],
    )  # fmt: skip
    n, d = _response(num_r, den_r, wx, loop, ts)
    return wx, n, d


def _margins_chunk(
    num: np.ndarray, den: np.ndarray, loop: str, ts: float | None, points: int
) -> tuple[np.ndarray, ...]:
    N = num.shape[0]
    w = _frequency_grid(num, den, loop, ts, points)
    n, d = _response(num, den, w, loop, ts)
    prod = n * np.conj(d)
    gain_sign = np.sign(np.abs(n) ** 2 - np.abs(d) ** 2)
    phase_sign = np.sign(prod.imag)
    # gain crossovers: |L| − 1 changes sign between neighbours
    r_g, c_g = np.nonzero(gain_sign[:, :-1] * gain_sign[:, 1:] < 0)
    wg, ng, dg = _refined_crossings("gain", num, den, w, r_g, c_g, loop, ts)
    pm = np.remainder(np.angle(ng / dg, deg=True), 360.0) - 180.0
    pm_loop, wgc = _critical(r_g, np.abs(pm), pm, wg, N, math.inf)
    # phase crossovers: Im L changes sign where Re L < 0
    neg = (prod.real[:, :-1] < 0) | (prod.real[:, 1:] < 0)
    r_p, c_p = np.nonzero((phase_sign[:, :-1] * phase_sign[:, 1:] < 0) & neg)
    wp, npc, dpc = _refined_crossings("phase", num, den, w, r_p, c_p, loop, ts)
    lp = npc / dpc
    keep = lp.real < 0
    r_p, wp, lp = r_p[keep], wp[keep], lp[keep]
    with np.errstate(divide="ignore"):
        gm_all = 1.0 / np.abs(lp)
        score = np.abs(np.log(gm_all))
    gm_loop, wpc = _critical(r_p, score, gm_all, wp, N, math.inf)
    # closed-loop poles: roots of D + N
    poles = roots_stack(den + num)
    if loop == "continuous":
        pole_max = poles.real.max(axis=1)
    else:
        assert ts is not None
        pole_max = np.abs(1.0 + ts * poles).max(axis=1)  # z = 1 + ts·δ
    stable = pole_max < 0 if loop == "continuous" else pole_max < 1
    return gm_loop, pm_loop, wpc, wgc, stable, pole_max


def batch_margins(
    vehicles: np.ndarray,
    gains: np.ndarray,
    *,
    loop: str = "continuous",
    ts: float | None = None,
    grid_points: int = _GRID,
) -> MarginsBatch:
    """Margins and stability of the PID loop on each sampled vehicle.

    Parameters
    ----------
    vehicles : ndarray, shape (N, 5) or (5,)
        Rows ``[u0, a1, a2, b1, tau_act]``.
    gains : ndarray, shape (N, 3) or (3,)
        Rows ``[kp, ki, kd]`` (broadcast against ``vehicles``).
    loop : {"continuous", "euler", "zoh"}
        The continuous loop, or the discrete loop with that plant discretisation.
    ts : float, optional
        Sampling time [s] of the discrete loops.
    grid_points : int
        Frequencies of the search grid per loop.

    Returns
    -------
    MarginsBatch

    Examples
    --------
    >>> import numpy as np
    >>> m = batch_margins(np.array([10.0, 0.8, 1.2, 2.5, 0.5]), np.array([0.01, 0.0005, 0.07]))
    >>> bool(m.stable[0]), round(float(m.gm_db[0]), 2), round(float(m.pm_deg[0]), 2)
    (True, 2.58, 12.15)
    """
    if not (isinstance(grid_points, int) and grid_points >= 16):
        raise ConfigError(f"grid_points must be an integer ≥ 16; got {grid_points!r}")
    num, den = loop_polynomials(vehicles, gains, loop, ts)
    parts = [
        _margins_chunk(num[i : i + _CHUNK], den[i : i + _CHUNK], loop, ts, grid_points)
        for i in range(0, num.shape[0], _CHUNK)
    ]
    gm, pm, wpc, wgc, stable, pole_max = (np.concatenate(p) for p in zip(*parts, strict=True))
    return MarginsBatch(
        loop=loop, gm=gm, pm_deg=pm, wpc=wpc, wgc=wgc, stable=stable, pole_max=pole_max
    )


def config_margins(
    config: Config,
    vehicles: np.ndarray | None = None,
    gains: np.ndarray | None = None,
    *,
    loop: str = "continuous",
) -> MarginsBatch:
    """Margins of ``config``'s PID on its vehicle, or on sampled ``vehicles`` / ``gains``.

    ``loop="discrete"`` means the scenario's discretisation at its ``ts``.
    """
    v = vehicle_params(config.vehicle) if vehicles is None else vehicles
    c = config.controller
    g = np.array([c.kp, c.ki, c.kd]) if gains is None else gains
    if loop == "discrete":
        loop = config.scenario.discretization
    return batch_margins(v, g, loop=loop, ts=config.scenario.ts)


def reference_margins(
    vehicles: np.ndarray,
    gains: np.ndarray,
    *,
    loop: str = "continuous",
    ts: float | None = None,
    method: str = "best",
) -> dict[str, np.ndarray]:
    """The same loops through :func:`control.stability_margins`, one at a time.

    The loop is built with python-control: the continuous plant is
    :func:`~depth_design.model.vehicle.depth_tf` (closed form), the discrete one
    ``control.ss2tf(control.c2d(vehicle_ss(...)))``, the PID a transfer function;
    closed-loop stability from ``control.feedback(L, 1).poles()`` (for the
    discrete loops, of the state-space series of ``c2d`` and
    :func:`~depth_design.control.pid.pid_law_ss`). Used to check
    :func:`batch_margins` and as the benchmark's reference. ``method`` is passed
    to ``stability_margins``.
    """
    if loop != "continuous" and ts is None:
        raise ConfigError(f"ts must be a float in the range (0, inf); got {ts!r}")
    dt = 0.0 if ts is None else float(ts)
    V = np.atleast_2d(np.asarray(vehicles, dtype=float))
    K = np.atleast_2d(np.asarray(gains, dtype=float))
    N = max(V.shape[0], K.shape[0])
    V = np.broadcast_to(V, (N, 5))
    K = np.broadcast_to(K, (N, 3))
    out = {k: np.empty(N) for k in ("gm", "pm_deg", "wpc", "wgc", "pole_max")}
    stable = np.empty(N, dtype=bool)
    with warnings.catch_warnings():
        # ss2tf leaves round-off numerator terms that scipy calls "badly conditioned"
        warnings.simplefilter("ignore")
        for i in range(N):
            vehicle = Vehicle(**dict(zip(VEHICLE_FIELDS, V[i].tolist(), strict=True)))
            kp, ki, kd = K[i]
            if loop == "continuous":
                G = depth_tf(vehicle)
                C = ct.tf([kd, kp, ki], [1.0, 0.0])
            else:
                G_ss = ct.c2d(vehicle_ss(vehicle), dt, method=loop)[0, 0]
                G = ct.ss2tf(G_ss)
                num_c = [kp * dt + ki * dt**2 + kd, -kp * dt - 2 * kd, kd]
                C = ct.tf(num_c, [dt, -dt, 0.0], dt)
            L = C * G
            gm, pm, _sm, wpc, wgc, _wms = ct.stability_margins(L, method=method)
            if loop == "continuous":
                poles = ct.feedback(L, 1).poles()
            else:
                # in state space: the transfer function's z-polynomials lose digits near z = 1
                law = pid_law_ss(Controller(kp=kp, ki=ki, kd=kd), dt)[0, 0]
                poles = ct.feedback(ct.series(G_ss, law), 1).poles()
            pmax = poles.real.max() if loop == "continuous" else np.abs(poles).max()
            out["gm"][i], out["pm_deg"][i] = gm, pm
            out["wpc"][i], out["wgc"][i], out["pole_max"][i] = wpc, wgc, pmax
            stable[i] = pmax < 0 if loop == "continuous" else pmax < 1
    return {**out, "stable": stable}


def law_loop_stable(
    law: ct.StateSpace, vehicles: np.ndarray, ts: float, method: str
) -> np.ndarray:
    """Closed-loop stability of a fixed discrete law on each of many sampled plants.

    The loop of :func:`~depth_design.system.loops.discrete_loop` (the law fed the
    plant's outputs directly, no saturation) for any structure: ``law`` is the
    design's linear part (inputs ``z_ref, z, theta, q`` and, for a law that feeds it
    back, ``delta_act``; ``z_ref`` at rest), each plant is discretised with
    ``method`` at ``ts`` over the stack (:func:`~depth_design.model.stacked.discretize_stack`),
    and the closed loop's state matrix

    ``[[A_d + B_d D_k C_y, B_d C_k], [B_k C_y, A_k]]``

    has its eigenvalues inside the unit circle. The tests check the spectral radius
    against ``control.feedback`` of the same loop built with python-control.

    Parameters
    ----------
    law : control.StateSpace
        The law's linear part (``dt = ts``).
    vehicles : ndarray, shape (N, 5)
        Rows ``[u0, a1, a2, b1, tau_act]`` of the true plants.
    ts : float
        Sampling time [s].
    method : {"euler", "zoh"}
        The plants' discretisation.

    Returns
    -------
    ndarray of bool, shape (N,)

    Examples
    --------
    >>> from depth_design.config import Config
    >>> from depth_design.system import build_models
    >>> m = build_models(Config())
    >>> law_loop_stable(m.law_ss(), vehicle_params(Config().vehicle)[None], 0.02, "euler")
    array([False])
    """
    V = np.atleast_2d(np.asarray(vehicles, dtype=float))
    A, B = vehicle_matrices(V)
    Ad, Bd = discretize_stack(A, B, ts, method)
    Bu = Bd[:, :, :1]  # the command's column
    Ak, Bk = np.asarray(law.A, dtype=float), np.asarray(law.B, dtype=float)[:, 1:]
    Ck, Dk = np.asarray(law.C, dtype=float), np.asarray(law.D, dtype=float)[:, 1:]
    Cy = np.eye(Bk.shape[1], 4)  # [z, θ, q] (and δ_act) of the plant's state
    nk, N = Ak.shape[0], V.shape[0]
    Acl = np.zeros((N, 4 + nk, 4 + nk))
    Acl[:, :4, :4] = Ad + Bu @ (Dk @ Cy)
    Acl[:, :4, 4:] = Bu @ Ck
    Acl[:, 4:, :4] = Bk @ Cy
    Acl[:, 4:, 4:] = Ak
    return np.max(np.abs(np.linalg.eigvals(Acl)), axis=1) < 1.0
