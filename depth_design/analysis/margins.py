"""Stability margins of a loop transfer function: :class:`LoopMargins`, :func:`loop_margins`.

For a SISO loop ``L`` in negative unity feedback this computes the gain margin
and its phase-crossover frequency, the phase margin and its gain-crossover
frequency, the delay margin, the disk margin (:func:`control.disk_margins`),
the peak sensitivity ``Ms = max |1/(1+L)|``, and the closed-loop poles of
``feedback(L, 1)``, from which stability is decided (continuous: every real
part < 0; discrete: every ``|p| < 1``). An unstable closed loop is reported
unstable whatever the margins say: a margin is a distance to instability and
means nothing once the loop is past it.

Crossings are found on the exact frequency response (``L(jω)`` or
``L(e^{jω·ts})``): bracketed on a dense logarithmic grid and refined with
:func:`scipy.optimize.brentq`. :func:`control.stability_margins` does this job
for well-conditioned continuous loops, but on this toolkit's discrete loops
(poles clustered near ``z = 1``: a type-2 loop sampled at 50 Hz) its polynomial
method is badly conditioned and its fallback, an interpolated FRD, reports
spurious crossings at low frequency; the tests check both methods agree on the
continuous loops.

Which crossing is reported, when there are several:

* ``gm_db``/``wpc_rad_s``: the phase crossover whose gain margin is nearest
  0 dB (``min |GM_dB|``), python-control's choice: the crossing the loop is
  closest to. ``gm_upper_db`` is the smallest positive one (how much the gain
  may rise) and ``gm_lower_db`` the largest negative one (how much it may fall;
  a type-2 loop like the depth PID's can have one).
* ``pm_deg``/``wgc_rad_s``: the gain crossover with the smallest ``|PM|``, PM
  wrapped to (−180°, 180°].
* ``delay_margin_s``: the smallest delay that turns any gain crossover onto
  −1, ``min (PM mod 360°)/ω_gc``; in seconds for discrete loops too (a delay
  of whole samples rounds it down to ``floor(dm/ts)`` samples).
* Every crossing is kept in ``phase_crossings`` and ``gain_crossings``.
* Only ``ω > 0`` counts: a type-2 loop's phase starts at −180° as ``ω → 0``
  (where ``|L| → ∞``), which is not a crossing of the negative real axis; a
  discrete loop's curve ends on the real axis at ``π/ts``, which is one when
  ``L(−1) < 0``.

Examples
--------
>>> import control as ct
>>> m = loop_margins(ct.tf([4.0], [1, 3, 2, 0]))  # K/(s(s+1)(s+2)), K = 4
>>> round(m.gm_db, 6), round(m.wpc_rad_s, 6)  # GM = 6/K at ω = √2
(3.521825, 1.414214)
>>> m.stable
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from ..core.errors import ConfigError
from ..core.records import json_number
from . import tables
from .frequency import frequency_grid, frequency_response, is_discrete, nyquist_frequency
from .plots import bode_figure

__all__ = ["LoopMargins", "frequency_grid", "frequency_response", "loop_margins"]


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of one loop.

    Attributes
    ----------
    name : str
        Name of the loop (the python-control system's name).
    dt : float or None
        Sampling time [s] of a discrete loop; ``None`` for a continuous one.
    gm_db : float
        Gain margin [dB] at the critical phase crossover; ``inf`` when the
        Nyquist curve never crosses the negative real axis.
    wpc_rad_s : float
        Its phase-crossover frequency [rad/s]; ``nan`` when there is none.
    pm_deg : float
        Phase margin [deg] at the critical gain crossover; ``inf`` when ``|L|``
        never crosses 1.
    wgc_rad_s : float
        Its gain-crossover frequency [rad/s]; ``nan`` when there is none.
    delay_margin_s : float
        Smallest extra loop delay [s] that destabilises the loop; 0 when the
        closed loop is already unstable, ``inf`` without a gain crossover.
    disk_margin : float
        Balanced disk margin ``α`` (python-control's ``disk_margins``, skew 0).
    disk_gm_db, disk_pm_deg : float
        The gain [dB] and phase [deg] variations the disk margin guarantees.
    ms : float
        Peak sensitivity ``max_ω |1/(1+L)|``.
    wms_rad_s : float
        Frequency [rad/s] of the peak sensitivity.
    gm_upper_db, gm_lower_db : float
        Nearest gain margin above 0 dB (``inf`` if none) and below 0 dB (``-inf`` if none).
    phase_crossings : tuple of (ω [rad/s], GM [dB])
        Every phase crossover found.
    gain_crossings : tuple of (ω [rad/s], PM [deg])
        Every gain crossover found.
    poles : tuple of complex
        Poles of the closed loop ``feedback(L, 1)``.
    stable : bool
        Whether the closed loop is stable (continuous: all Re < 0; discrete: all |p| < 1).
    notes : dict of str to str
        Why a value is infinite or undefined, and other remarks, by field name.
    system : control.LTI, optional
        The loop itself (not serialised), for :meth:`plot`.
    """

    name: str
    dt: float | None
    gm_db: float
    wpc_rad_s: float
    pm_deg: float
    wgc_rad_s: float
    delay_margin_s: float
    disk_margin: float
    disk_gm_db: float
    disk_pm_deg: float
    ms: float
    wms_rad_s: float
    gm_upper_db: float
    gm_lower_db: float
    phase_crossings: tuple[tuple[float, float], ...]
    gain_crossings: tuple[tuple[float, float], ...]
    poles: tuple[complex, ...]
    stable: bool
    notes: dict[str, str] = field(default_factory=dict)
    system: Any = field(default=None, compare=False, repr=False)

    @property
    def stability_index(self) -> float:
        """The largest real part of the poles (continuous) or largest ``|p|`` (discrete)."""
        p = np.asarray(self.poles, dtype=complex)
        if p.size == 0:
            return -math.inf if self.dt is None else 0.0
        return float(np.max(p.real)) if self.dt is None else float(np.max(np.abs(p)))

    @property
    def gm_min_abs_db(self) -> float:
        """``min |GM_dB|`` over every phase crossover: the gain change, either way, that
        reaches instability (``inf`` without a crossover)."""
        return min((abs(g) for _, g in self.phase_crossings), default=math.inf)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: non-finite numbers as ``None`` (the reason is in ``notes``),
        poles as ``[re, im]`` pairs."""
        keys = (
            "gm_db",
            "wpc_rad_s",
            "pm_deg",
            "wgc_rad_s",
            "delay_margin_s",
            "disk_margin",
            "disk_gm_db",
            "disk_pm_deg",
            "ms",
            "wms_rad_s",
            "gm_upper_db",
            "gm_lower_db",
        )
        out: dict[str, Any] = {"name": self.name, "dt": self.dt}
        out.update({k: json_number(getattr(self, k)) for k in keys})
        out["stable"] = bool(self.stable)
        out["stability_index"] = json_number(self.stability_index)
        out["poles"] = [[float(p.real), float(p.imag)] for p in self.poles]
        out["phase_crossings"] = [[w, g] for w, g in self.phase_crossings]
        out["gain_crossings"] = [[w, p] for w, p in self.gain_crossings]
        out["notes"] = dict(self.notes)
        return out

    def _repr_html_(self) -> str:
        return tables.loop_margins_html(self)

    def plot(self, **kwargs: Any) -> Any:
        """Bode plot of the loop with these margins marked (:func:`~.plots.bode_figure`)."""
        if self.system is None:
            raise ConfigError(f"LoopMargins {self.name!r} holds no system to plot")
        return bode_figure([self], **kwargs)


def _refine_roots(f: Any, omega: np.ndarray, values: np.ndarray, ok: np.ndarray) -> list[float]:
    """Roots of ``f`` bracketed by sign changes of ``values`` on ``omega`` where ``ok``."""
    roots = []
    for i in np.flatnonzero(ok):
        a, b = omega[i], omega[i + 1]
        fa, fb = values[i], values[i + 1]
        if fa == 0.0:
            roots.append(float(a))
        elif fa * fb < 0.0:
            roots.append(float(brentq(f, a, b, xtol=1e-14 * b, rtol=1e-15, maxiter=200)))
    if values.size and values[-1] == 0.0 and ok.size and ok[-1]:
        roots.append(float(omega[-1]))
    return sorted(set(roots))


def loop_margins(
    L: ct.LTI, omega: np.ndarray | None = None, *, name: str | None = None
) -> LoopMargins:
    """Every margin of a SISO loop, and whether its closed loop is stable.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO loop transfer function, continuous or discrete, for negative
        unity feedback.
    omega : array_like, optional
        Frequency grid [rad/s] used to bracket crossings and extrema; default
        :func:`frequency_grid`. Crossings are refined to machine precision
        between grid points.
    name : str, optional
        Name to report; default ``L.name``.

    Returns
    -------
    LoopMargins

    Raises
    ------
    ConfigError
        When ``L`` is not a SISO linear system.

    Examples
    --------
    >>> import control as ct
    >>> m = loop_margins(ct.tf([1.0], [1.0, 1.0]))  # |L| < 1: no crossing at all
    >>> m.gm_db, m.pm_deg, m.notes["gm_db"]
    (inf, inf, 'no phase crossover: the Nyquist curve never crosses the negative real axis')
    >>> m.to_dict()["gm_db"] is None
    True
    """
    if not isinstance(L, ct.TransferFunction | ct.StateSpace) or not L.issiso():
        raise ConfigError(f"L must be a SISO control.TransferFunction or StateSpace; got {L!r}")
    discrete = is_discrete(L)
    dt = float(L.dt) if discrete else None
    w = frequency_grid(L) if omega is None else np.unique(np.asarray(omega, dtype=float))
    if w.size < 2 or np.any(w <= 0) or (discrete and w[-1] * L.dt > math.pi + 1e-12):
        raise ConfigError(
            "omega must hold at least 2 positive frequencies"
            + (" up to π/dt" if discrete else "")
            + f"; got {w.size} in [{w.min() if w.size else 0:g}, {w.max() if w.size else 0:g}]"
        )
    if discrete:
        w = np.minimum(w, nyquist_frequency(float(L.dt)))
    Lw = frequency_response(L, w)
    notes: dict[str, str] = {}

    def resp(x: float) -> complex:
        return complex(frequency_response(L, np.array([x]))[0])

    # phase crossovers: angle(−L) through 0 with Re L < 0 (|angle(−L)| < 90° both sides)
    ang = np.angle(-Lw)
    near = np.abs(ang) < math.pi / 2
    w180 = _refine_roots(lambda x: float(np.angle(-resp(x))), w, ang, near[:-1] & near[1:])
    if discrete and w[-1] >= nyquist_frequency(float(L.dt)) * (1 - 1e-12):
        # L(e^{jπ}) = L(−1) is real: a negative value is a crossing at the Nyquist frequency,
        # where the curve ends on the axis and need not change sign on the grid
        if abs(ang[-1]) < 1e-9 and not any(abs(x - w[-1]) <= 1e-9 * w[-1] for x in w180):
            w180.append(float(w[-1]))
    phase_crossings = tuple(
        (x, float(-20.0 * math.log10(abs(resp(x))))) for x in w180 if abs(resp(x)) > 0
    )
    # gain crossovers: log|L| through 0
    with np.errstate(divide="ignore"):
        logmag = np.log(np.abs(Lw))
    finite = np.isfinite(logmag)
    wc = _refine_roots(
        lambda x: float(math.log(abs(resp(x)))), w, logmag, finite[:-1] & finite[1:]
    )
    gain_crossings = tuple((x, float(np.degrees(np.angle(-resp(x))))) for x in wc)

    wpc, gm_db = _reported(
        phase_crossings, notes, "gm_db",
        "{} phase crossovers; reported the one nearest 0 dB",
        "no phase crossover: the Nyquist curve never crosses the negative real axis",
    )  # fmt: skip
    uppers = [g for _, g in phase_crossings if g > 0]
    lowers = [g for _, g in phase_crossings if g < 0]
    gm_upper = min(uppers, default=math.inf)
    gm_lower = max(lowers, default=-math.inf)
    if not uppers:
        notes["gm_upper_db"] = "no phase crossover with |L| < 1: the gain may rise without bound"
    if not lowers:
        notes["gm_lower_db"] = "no phase crossover with |L| > 1: the gain may fall to zero"

    wgc, pm_deg = _reported(
        gain_crossings, notes, "pm_deg",
        "{} gain crossovers; reported the one with the smallest |PM|",
        "no gain crossover: |L| never crosses 1",
    )  # fmt: skip

    # closed loop
    poles = np.atleast_1d(ct.feedback(L, 1).poles()).astype(complex)
    if discrete:
        stable = bool(np.all(np.abs(poles) < 1.0))
    else:
        stable = bool(np.all(poles.real < 0.0))
    if not stable:
        notes["stable"] = (
            "closed loop unstable (a pole "
            + ("with |p| ≥ 1" if discrete else "with Re(p) ≥ 0")
            + "): the margins describe a loop already past instability"
        )

    if not stable:
        delay_margin = 0.0
        notes["delay_margin_s"] = "closed loop already unstable"
    elif not gain_crossings:
        delay_margin = math.inf
        notes["delay_margin_s"] = "no gain crossover: no delay can bring the loop onto −1"
    else:
        delay_margin = min(math.radians(p % 360.0) / x for x, p in gain_crossings)
        if discrete:
            notes["delay_margin_s"] = (
                "in seconds; a delay of whole samples must stay below floor(dm/ts) samples"
            )

    ms, wms = _peak_sensitivity(resp, w, Lw)
    dm, dgm, dpm = _disk_margin(L, w, Lw)
    if math.isinf(dgm):
        notes["disk_gm_db"] = "the disk of gain variation is unbounded"
    if math.isinf(dpm):
        notes["disk_pm_deg"] = "the disk covers every phase variation"

    return LoopMargins(
        name=name or str(L.name),
        dt=dt,
        gm_db=float(gm_db),
        wpc_rad_s=float(wpc),
        pm_deg=float(pm_deg),
        wgc_rad_s=float(wgc),
        delay_margin_s=float(delay_margin),
        disk_margin=dm,
        disk_gm_db=dgm,
        disk_pm_deg=dpm,
        ms=ms,
        wms_rad_s=wms,
        gm_upper_db=float(gm_upper),
        gm_lower_db=float(gm_lower),
        phase_crossings=phase_crossings,
        gain_crossings=gain_crossings,
        poles=tuple(complex(p) for p in poles),
        stable=stable,
        notes=notes,
        system=L,
    )


def _reported(
    crossings: tuple[tuple[float, float], ...],
    notes: dict[str, str],
    key: str,
    several: str,
    none: str,
) -> tuple[float, float]:
    """The crossover ``(ω, margin)`` of smallest ``|margin|``, or ``(nan, inf)`` without
    one; ``notes[key]`` says so (``several`` formatted with their number) when there are
    several or none."""
    if not crossings:
        notes[key] = none
        return math.nan, math.inf
    if len(crossings) > 1:
        notes[key] = several.format(len(crossings))
    return crossings[int(np.argmin([abs(m) for _, m in crossings]))]


def _peak_sensitivity(resp: Any, w: np.ndarray, Lw: np.ndarray) -> tuple[float, float]:
    """``max |1/(1+L)|`` and where, refined between the grid neighbours of the grid peak."""
    dist = np.abs(1.0 + Lw)
    i = int(np.argmin(dist))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    best_w, best = float(w[i]), float(dist[i])
    if hi > lo:
        res = minimize_scalar(
            lambda x: abs(1.0 + resp(x)),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12 * hi},
        )
        if res.fun < best:
            best_w, best = float(res.x), float(res.fun)
    return (math.inf if best == 0.0 else 1.0 / best), best_w


def _disk_margin(L: ct.LTI, w: np.ndarray, Lw: np.ndarray) -> tuple[float, float, float]:
    """Balanced disk margin with :func:`control.disk_margins` (skew 0).

    For a SISO loop the disk margin is ``1/max_ω |S − 1/2|``; the worst frequency
    is located on the whole grid from ``Lw``, and ``disk_margins`` is evaluated
    on a fine grid around it (it evaluates one frequency at a time).
    """
    with np.errstate(all="ignore"):
        balanced = np.abs(1.0 / (1.0 + Lw) - 0.5)
    balanced = np.where(np.isfinite(balanced), balanced, np.inf)
    i = int(np.argmax(balanced))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    fine = np.unique(np.concatenate([np.linspace(lo, hi, 201), w[i : i + 1]]))
    dm, dgm, dpm = ct.disk_margins(L, fine)
    return float(dm), float(dgm), float(dpm)
