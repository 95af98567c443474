"""Figures for loop shaping, drawn on :class:`matplotlib.figure.Figure` (no pyplot state).

* :func:`bode_figure` — Bode plot of one or more loops with the gain and phase
  margins marked at their crossover frequencies;
* :func:`nyquist_figure` — Nyquist curve with the unit circle, the −1 point and
  the circle of radius ``1/Ms`` around it; far-away parts are drawn on a
  compressed radius (``r ↦ R·(1 + ln(r/R))`` beyond ``R``) so that a type-2
  loop's large low-frequency values stay on the page;
* :func:`root_locus_figure` — closed-loop poles of ``k·L`` against the overall
  gain ``k`` (:func:`control.root_locus_map`), the design point ``k = 1`` marked;
* :func:`gang_of_four_figure` — ``|S|``, ``|PS|``, ``|CS|``, ``|T|`` of the depth
  PID loop, continuous and discrete (:func:`input_sensitivity_figure`, ``|S|`` and
  ``|T|`` at the plant input, for a state-feedback design);
* :func:`describing_function_figure` — ``H(jω)`` against ``−1/N(a)`` with the
  predicted limit cycle marked;
* :func:`discretization_figure` — discrete plant poles of each method against
  ``exp(s·ts)``.

The curves are computed with the toolkit's and python-control's frequency
responses and drawn here, so each figure is one ``Figure`` that the caller owns.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.analysis import continuous_loop, loop_margins
>>> fig = bode_figure([loop_margins(continuous_loop(Config()))])
>>> len(fig.axes)
2
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np

from ..config.config import Config
from ..core.drawable import drawable, off_scale_note, with_note
from ..core.errors import ConfigError
from ..system.models import LoopModels, as_models
from .frequency import frequency_grid, frequency_response

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .margins import LoopMargins

__all__ = [
    "bode_figure",
    "describing_function_figure",
    "discretization_figure",
    "gang_of_four_figure",
    "input_sensitivity_figure",
    "nyquist_figure",
    "root_locus_figure",
]

_COLORS = ("C0", "C1", "C2", "C3", "C4")


def _omega(m: LoopMargins, omega: np.ndarray | None) -> np.ndarray:
    return frequency_grid(m.system, points_per_decade=100, decades=1.5) if omega is None else omega


def _fmt(x: float, unit: str) -> str:
    return "∞" if math.isinf(x) else f"{x:.3g}{unit}"


def bode_figure(
    margins: Sequence[LoopMargins], omega: np.ndarray | None = None, *, title: str | None = None
) -> Figure:
    """Bode magnitude and phase of each loop, margins marked.

    An infinite margin (no crossover) is written ``∞`` in the legend; the points of the
    response no axis can draw (a pole on the frequency axis) are left out and counted in
    the title.

    Parameters
    ----------
    margins : sequence of LoopMargins
        Loops with their systems (``loop_margins`` keeps them).
    omega : array_like, optional
        Frequencies [rad/s]; default a grid per loop.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    off: list[np.ndarray] = []
    for m, color in zip(margins, _COLORS, strict=False):
        w = _omega(m, omega)
        Lw = frequency_response(m.system, w)
        with np.errstate(divide="ignore"):
            mag_db = 20 * np.log10(np.abs(Lw))
        phase = np.degrees(np.unwrap(np.angle(Lw)))
        # keep the unwrapped phase near −180° at the gain crossover, as in a textbook Bode plot
        if not math.isnan(m.wgc_rad_s):
            k = int(np.argmin(np.abs(w - m.wgc_rad_s)))
            phase -= 360.0 * np.round((phase[k] - (m.pm_deg - 180.0)) / 360.0)
        label = f"{m.name}: GM {_fmt(m.gm_db, ' dB')}, PM {_fmt(m.pm_deg, '°')}" + (
            "" if m.stable else " (UNSTABLE)"
        )
        mag_db, off_mag = drawable(mag_db)
        phase, off_ph = drawable(phase)
        off += [off_mag, off_ph]
        ax_mag.semilogx(w, mag_db, color=color, label=label)
        ax_ph.semilogx(w, phase, color=color)
        if not math.isnan(m.wpc_rad_s):
            ax_mag.vlines(m.wpc_rad_s, -m.gm_db, 0.0, colors=color, linestyles=":", lw=2)
            ax_mag.plot([m.wpc_rad_s], [-m.gm_db], "o", color=color, ms=4)
        if not math.isnan(m.wgc_rad_s):
            k = int(np.argmin(np.abs(w - m.wgc_rad_s)))
            ph0 = phase[k] - m.pm_deg
            ax_ph.vlines(m.wgc_rad_s, ph0, phase[k], colors=color, linestyles=":", lw=2)
            ax_ph.plot([m.wgc_rad_s], [phase[k]], "o", color=color, ms=4)
    ax_mag.axhline(0.0, color="0.4", lw=0.8)
    ax_ph.axhline(-180.0, color="0.4", lw=0.8)
    ax_mag.set_ylabel("|L| [dB]")
    ax_ph.set_ylabel("phase [deg]")
    ax_ph.set_xlabel("ω [rad/s]")
    ax_mag.legend(fontsize=8, loc="lower left")
    ax_mag.grid(True, which="major", alpha=0.3)
    ax_ph.grid(True, which="major", alpha=0.3)
    note = off_scale_note(np.concatenate(off), "points") if off else ""
    fig.suptitle(with_note(title or "Bode plot of the loop, margins marked", note))
    return fig


def _compress(z: np.ndarray, radius: float) -> np.ndarray:
    r = np.abs(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(r > radius, radius * (1.0 + np.log(r / radius)) / r, 1.0)
    return z * scale


def nyquist_figure(
    margins: Sequence[LoopMargins],
    omega: np.ndarray | None = None,
    *,
    radius: float = 3.0,
    title: str | None = None,
) -> Figure:
    """Nyquist curves with the unit circle, the −1 point and the ``1/Ms`` circle.

    Parameters
    ----------
    margins : sequence of LoopMargins
        Loops with their systems.
    omega : array_like, optional
        Frequencies [rad/s] (positive); the mirror image is drawn dashed.
    radius : float
        Beyond this radius the curve is drawn compressed (``r ↦ R·(1 + ln(r/R))``).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    ax = fig.subplots()
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.8, label="unit circle")
    ax.plot(
        radius * np.cos(t),
        radius * np.sin(t),
        color="0.85",
        lw=0.8,
        ls="--",
        label=f"|L| = {radius:g} (compressed beyond)",
    )
    for m, color in zip(margins, _COLORS, strict=False):
        w = _omega(m, omega)
        Lw = _compress(frequency_response(m.system, w), radius)
        ax.plot(Lw.real, Lw.imag, color=color, label=m.name + ("" if m.stable else " (UNSTABLE)"))
        ax.plot(Lw.real, -Lw.imag, color=color, ls="--", lw=0.8)
        if math.isfinite(m.ms):
            ax.plot(-1 + np.cos(t) / m.ms, np.sin(t) / m.ms, color=color, lw=0.6, ls=":")
    ax.plot([-1.0], [0.0], "r+", ms=14, mew=2, label="−1")
    lim = radius * (1.0 + math.log(50.0))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "Nyquist plot (dotted: circle of radius 1/Ms around −1)")
    return fig


def root_locus_figure(
    L: ct.LTI, gains: np.ndarray | None = None, *, title: str | None = None
) -> Figure:
    """Root locus of ``k·L`` against the overall gain ``k``, the design point ``k = 1`` marked.

    Parameters
    ----------
    L : control.LTI
        SISO loop (continuous or discrete).
    gains : array_like, optional
        Gains ``k``; default ``logspace(-3, 1.5, 400)`` with 1 included.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from matplotlib.figure import Figure

    if gains is None:
        gains = np.unique(np.concatenate([np.logspace(-3, 1.5, 400), [1.0]]))
    data = ct.root_locus_map(L, np.asarray(gains, dtype=float))
    loci = np.asarray(data.loci)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.subplots()
    discrete = bool(L.isdtime(strict=True))
    if discrete:
        t = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.8, label="unit circle")
    else:
        ax.axvline(0.0, color="0.6", lw=0.8)
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, color="C0", lw=1.0)
    ax.plot(np.real(data.poles), np.imag(data.poles), "x", color="k", ms=8, label="poles of L")
    zeros = np.asarray(data.zeros)
    if zeros.size:
        ax.plot(zeros.real, zeros.imag, "o", mfc="none", color="k", ms=7, label="zeros of L")
    design = np.atleast_1d(ct.feedback(L, 1).poles())
    ax.plot(design.real, design.imag, "s", color="C3", ms=7, label="design point (k = 1)")
    pts = np.concatenate([design, np.asarray(data.poles), zeros])
    span = max(np.max(np.abs(pts.real)), np.max(np.abs(pts.imag)), 1.0)
    if discrete:
        ax.set_xlim(-1.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
    else:
        ax.set_xlim(-1.3 * span, 0.5 * span)
        ax.set_ylim(-1.1 * span, 1.1 * span)
    ax.set_aspect("equal")
    ax.set_xlabel("Re" + (" z" if discrete else " s"))
    ax.set_ylabel("Im" + (" z" if discrete else " s"))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(
        title or f"Root locus of k·{L.name} (gain k from {gains[0]:.3g} to {gains[-1]:.3g})"
    )
    return fig


def gang_of_four_figure(design: Config | LoopModels, omega: np.ndarray | None = None) -> Figure:
    """``|S|``, ``|PS|``, ``|CS|``, ``|T|`` of the depth PID loop, continuous and discrete.

    ``P`` is ``z/δ_cmd`` and ``C`` the PID on the depth error; the discrete pair is
    the scenario's discretisation of the plant and the PID as it runs. The four
    are formed here from the responses of ``P`` and ``C``:
    :func:`control.gangof4_response` (0.10.2) evaluates discrete systems at
    ``z = jω`` instead of ``e^{jω·ts}``.

    Raises
    ------
    ConfigError
        For a structure whose law does not act on the depth error alone (the gang of
        four of a one-degree-of-freedom loop does not describe it).
    """

    from matplotlib.figure import Figure

    m = as_models(design)
    error_law = m.law.error_law()
    if error_law is None:
        raise ConfigError(
            f"gang_of_four_figure: the design's law must act on the depth error alone "
            f"(as the PID); got structure {m.structure.name!r}"
        )
    C, Cd = error_law
    G = m.depth_tf
    ts = m.ts
    Gd = m.plant_model.sys[0, 0]
    w = np.logspace(-3, math.log10(math.pi / ts) - 1e-9, 600) if omega is None else omega
    fig = Figure(figsize=(9.0, 7.0), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    names = (("S = 1/(1+PC)", "PS = P/(1+PC)"), ("CS = C/(1+PC)", "T = PC/(1+PC)"))
    for P_, C_, style, label in ((G, C, "-", "continuous"), (Gd, Cd, "--", "discrete")):
        Pw, Cw = frequency_response(P_, w), frequency_response(C_, w)
        S = 1.0 / (1.0 + Pw * Cw)
        four = ((S, Pw * S), (Cw * S, Pw * Cw * S))
        for i in range(2):
            for j in range(2):
                with np.errstate(divide="ignore"):
                    axes[i, j].semilogx(w, 20 * np.log10(np.abs(four[i][j])), style, label=label)
    for i in range(2):
        for j in range(2):
            axes[i, j].set_title(names[i][j], fontsize=10)
            axes[i, j].grid(True, which="major", alpha=0.3)
            axes[i, j].set_ylabel("dB")
        axes[1, i].set_xlabel("ω [rad/s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Gang of four of the depth PID loop")
    return fig


def input_sensitivity_figure(
    margins: Sequence[LoopMargins], omega: np.ndarray | None = None
) -> Figure:
    """``|S| = |1/(1+L)|`` and ``|T| = |L/(1+L)|`` of each loop at the plant input.

    For a state-feedback design, whose loops are broken at the plant input, these
    take the place of the gang of four (python-control's ``feedback`` and
    ``frequency_response``). ``omega`` defaults to 10⁻² rad/s up to just below the
    Nyquist frequency of the discrete loops.
    """

    from matplotlib.figure import Figure

    if omega is None:
        dts = [float(m.system.dt) for m in margins if m.system.isdtime(strict=True)]
        top = 0.999 * math.pi / min(dts) if dts else 1e3
        omega = np.logspace(-2, math.log10(top), 800)
    fig = Figure(figsize=(9, 3.8), layout="constrained")
    ax_s, ax_t = fig.subplots(1, 2, sharex=True)
    for m in margins:
        L = m.system
        w = omega if L.isctime() else omega[omega < math.pi / L.dt]
        for ax, sys in ((ax_s, ct.feedback(1, L)), (ax_t, ct.feedback(L, 1))):
            resp = np.asarray(sys.frequency_response(w).magnitude).reshape(-1)
            ax.semilogx(w, 20 * np.log10(resp), label=m.name)
    for ax, title in ((ax_s, "S = 1/(1+L)"), (ax_t, "T = L/(1+L)")):
        ax.set(xlabel="ω [rad/s]", ylabel="dB", title=title)
        ax.grid(True, which="both", alpha=0.3)
    ax_s.legend(fontsize=8)
    return fig


def describing_function_figure(prediction: Any, *, title: str | None = None) -> Figure:
    """``H(jω)`` of the loop seen by the saturation against ``−1/N(a)``.

    Parameters
    ----------
    prediction : DescribingFunctionPrediction
        From :func:`~.limitcycle.predict_limit_cycle` (holds ``H`` and the library response).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from matplotlib.figure import Figure

    H = prediction.linear_part
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.subplots()
    w = frequency_grid(H, points_per_decade=200)
    Hw = frequency_response(H, w)
    if prediction.predicted:
        scale = abs(frequency_response(H, np.array([prediction.frequency_rad_s]))[0])
    else:
        scale = 5.0
    lim = 1.6 * max(scale, 1.5)
    keep = np.abs(Hw) < 3 * lim
    ax.plot(Hw.real[keep], Hw.imag[keep], ".", ms=1.5, color="C0", label=f"{H.name}(jω)")
    nvals = np.asarray(prediction.response.N_vals) if prediction.response is not None else None
    if nvals is not None:
        ax.plot(nvals.real, nvals.imag, color="C3", lw=2, label="−1/N(a), saturation")
    for a, w_lc, stable in prediction.intersections:
        x = -1.0 / _saturation_df(prediction.u_limit, a)
        ax.plot([x], [0.0], "o" if stable else "s", color="k", mfc="k" if stable else "none")
        ax.annotate(
            f"a = {a:.3g} rad, ω = {w_lc:.3g} rad/s" + ("" if stable else " (unstable cycle)"),
            (x, 0.0),
            textcoords="offset points",
            xytext=(8, 12),
            fontsize=9,
        )
    ax.plot([-1.0], [0.0], "r+", ms=12, mew=2)
    ax.set_xlim(-lim, 0.4 * lim)
    ax.set_ylim(-0.7 * lim, 0.7 * lim)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or f"Describing function: {prediction.model}")
    return fig


def _saturation_df(d: float, a: float) -> float:
    return float(ct.saturation_nonlinearity(d).describing_function(a))


def discretization_figure(study: Any) -> Figure:
    """Discrete plant poles of each method against ``exp(s·ts)``, near ``z = 1``."""

    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.subplots()
    markers = {"euler": "x", "zoh": "+", "tustin": "1"}
    exact = np.array(next(iter(study.methods.values())).exact)
    ax.plot(exact.real, exact.imag, "o", mfc="none", color="k", ms=9, label="exp(s·ts)")
    for name, comp in study.methods.items():
        p = np.array(comp.poles)
        ax.plot(
            p.real,
            p.imag,
            markers.get(name, "."),
            ms=9,
            label=f"{name} (max error {comp.max_pole_error:.2g})",
        )
    t = np.linspace(-0.3, 0.3, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.8, label="unit circle")
    span = max(np.max(np.abs(exact - 1.0)), 1e-3) * 1.5
    ax.set_xlim(1.0 - span, 1.0 + 0.3 * span)
    ax.set_ylim(-span * 0.65, span * 0.65)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Plant poles at ts = {study.ts:g} s")
    return fig
