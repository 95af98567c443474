"""The paper's seven figures of a run, as matplotlib figures.

Each function takes a :class:`~depth_design.simulation.result.SimulationResult` and returns
a :class:`matplotlib.figure.Figure` (titled, axes labelled with units); they
draw on figures created with :class:`matplotlib.figure.Figure` directly, so no
pyplot state or GUI backend is involved. Samples no axis can draw (beyond
:data:`~depth_design.core.drawable.DRAW_LIMIT`: a run on its way to diverging) are
left out of the curves and counted in the title.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.simulation.loop import simulate
>>> short = {"duration": 2.0, "steps": [[0.5, 1.0]], "disturbance": []}
>>> r = simulate(Config().with_(scenario=short))
>>> sorted(paper_figures(r))[:3]
['fig1_depth', 'fig2_pitch', 'fig3_pitch_rate']
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.drawable import drawable, off_scale_note, plot_drawable, with_note
from ..core.errors import ConfigError
from ..core.validation import HasAttributes, checked
from .metrics import estimation_errors, result_fault_spans, running_stats, tracking_errors
from .tables import SIGNAL_UNITS

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .batch_result import BatchResult
    from .result import SimulationResult

__all__ = ["PAPER_FIGURES", "batch_depth_figure", "paper_figures", "run_figure"]


def _figure(nrows: int = 1, height: float = 3.6) -> tuple[Figure, np.ndarray]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, height * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0])
    return fig, axes


#: Shading of the sensor-fault spans (:func:`~depth_design.model.faults.fault_spans`).
FAULT_STYLE = {
    "missing": {"color": "C1", "label": "measurement missing"},
    "stuck": {"color": "C4", "label": "sensor stuck"},
    "rejected": {"color": "C2", "label": "rejected by NIS gate"},
}


def _mark_faults(ax: Any, r: SimulationResult) -> None:
    """Shade the spans in which the sensors failed or the gate rejected a measurement."""
    for kind, spans in result_fault_spans(r).items():
        style = FAULT_STYLE[kind]
        for i, (t0, t1) in enumerate(spans):
            label = style["label"] if i == 0 else None
            ax.axvspan(t0, t1, color=style["color"], alpha=0.15, lw=0, label=label)


def _state_figure(
    r: SimulationResult, idx: int, name: str, unit: str, title: str, ref: np.ndarray | None
) -> Figure:
    fig, (ax,) = _figure()
    off = [plot_drawable(ax, r.t, r.y[:, idx], color="0.7", lw=0.6, label=f"{name} measured")]
    if ref is not None:
        ax.plot(r.t, ref, "k--", lw=1.0, label=f"{name} reference")
    else:
        ax.axhline(0.0, color="k", ls="--", lw=1.0, label=f"{name} reference = 0")
    off.append(plot_drawable(ax, r.t, r.x[:, idx], color="C0", lw=1.2, label=f"{name} true"))
    off.append(
        plot_drawable(
            ax, r.t, r.x_hat[:, idx], color="C3", lw=0.9, ls=":", label=f"{name} estimated"
        )
    )
    _mark_faults(ax, r)
    note = off_scale_note(np.concatenate(off), "samples")
    ax.set(xlabel="time [s]", ylabel=f"{name} [{unit}]", title=with_note(title, note))
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def fig_depth(r: SimulationResult) -> Figure:
    """Fig. 1: reference, true, measured and estimated depth."""
    return _state_figure(r, 0, "z", "m", "Fig. 1 — depth response", r.z_ref)


def fig_pitch(r: SimulationResult) -> Figure:
    """Fig. 2: true, measured and estimated pitch against θ_ref = 0."""
    return _state_figure(r, 1, "θ", "rad", "Fig. 2 — pitch angle response", None)


def fig_pitch_rate(r: SimulationResult) -> Figure:
    """Fig. 3: true, measured and estimated pitch rate against q_ref = 0."""
    return _state_figure(r, 2, "q", "rad/s", "Fig. 3 — pitch rate response", None)


def fig_command(r: SimulationResult) -> Figure:
    """Fig. 4: the rudder command with its limits and the saturated samples."""
    fig, (ax,) = _figure()
    lim = r.config.controller.u_limit
    off = [plot_drawable(ax, r.t, r.delta_cmd, color="C0", lw=1.0, label="δ_cmd")]
    off.append(
        plot_drawable(
            ax, r.t, r.u_unsat, color="C1", lw=0.6, alpha=0.6, label="PID output before saturation"
        )
    )
    for sign in (1, -1):
        ax.axhline(sign * lim, color="k", ls="--", lw=0.8)
    ax.fill_between(
        r.t, -lim, lim, where=r.saturated, color="C3", alpha=0.12, step="mid", label="saturated"
    )
    ax.set_ylim(-2.5 * lim, 2.5 * lim)
    title = (f"Fig. 4 — control signal (limit ±{r.config.controller.u_limit_deg:g}°, "
             f"saturated {100 * np.mean(r.saturated):.0f} % of the run)")  # fmt: skip
    note = off_scale_note(np.concatenate(off), "samples")
    ax.set(xlabel="time [s]", ylabel="δ_cmd [rad]", title=with_note(title, note))
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def fig_normalized_errors(r: SimulationResult) -> Figure:
    """Fig. 5: tracking errors of z, θ, q, each divided by its maximum |·|."""
    fig, (ax,) = _figure()
    off = []
    for name, e in tracking_errors(r).items():
        peak = float(np.max(np.abs(e))) or 1.0
        with np.errstate(invalid="ignore"):  # an infinite peak: not drawn, counted below
            curve = e / peak
        off.append(
            plot_drawable(
                ax, r.t, curve, lw=0.9, label=f"e_{name} / {peak:.3g} {SIGNAL_UNITS[name]}"
            )
        )
    title = "Fig. 5 — normalised tracking errors (divided by their maxima)"
    note = off_scale_note(np.concatenate(off), "samples")
    ax.set(xlabel="time [s]", ylabel="normalised error [–]", title=with_note(title, note))
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig


def _error_panels(
    r: SimulationResult,
    errors: dict[str, np.ndarray],
    height: float,
    title: str,
    draw: Callable[[Any, str, np.ndarray], list[np.ndarray]],
) -> tuple[Figure, np.ndarray]:
    """One panel per error signal, stacked: ``draw(ax, name, e)`` draws a signal and returns
    the off-scale masks of its curves; the title (with the samples not drawn) above the
    first panel, time below the last."""
    fig, axes = _figure(len(errors), height)
    off = []
    for ax, (name, e) in zip(axes, errors.items(), strict=True):
        off += draw(ax, name, e)
        ax.grid(True, alpha=0.3)
    note = off_scale_note(np.concatenate(off), "samples")
    axes[0].set_title(with_note(title, note))
    axes[-1].set_xlabel("time [s]")
    return fig, axes


def fig_running_indices(r: SimulationResult) -> Figure:
    """Fig. 6: running MAE, RMSE, bias and STD of the tracking errors."""

    def draw(ax: Any, name: str, e: np.ndarray) -> list[np.ndarray]:
        off = [
            plot_drawable(ax, r.t, curve, lw=1.0, label=index.upper())
            for index, curve in running_stats(e).items()
        ]
        ax.set(ylabel=f"e_{name} [{SIGNAL_UNITS[name]}]")
        ax.legend(loc="upper right", fontsize="small", ncols=4)
        return off

    title = "Fig. 6 — running error indices over [0, t]"
    return _error_panels(r, tracking_errors(r), 2.6, title, draw)[0]


def fig_estimation_errors(r: SimulationResult) -> Figure:
    """Fig. 7: estimation errors ``x − x̂`` of z, θ, q."""

    def draw(ax: Any, name: str, e: np.ndarray) -> list[np.ndarray]:
        off = [plot_drawable(ax, r.t, e, lw=0.7)]
        _mark_faults(ax, r)
        ax.set(ylabel=f"{name} − {name}̂ [{SIGNAL_UNITS[name]}]")
        return off

    title = "Fig. 7 — estimation errors (true − estimated)"
    fig, axes = _error_panels(r, estimation_errors(r), 2.4, title, draw)
    if any(result_fault_spans(r).values()):
        axes[0].legend(loc="upper right", fontsize="small")
    return fig


PAPER_FIGURES: dict[str, Callable[[SimulationResult], Figure]] = {
    "fig1_depth": fig_depth,
    "fig2_pitch": fig_pitch,
    "fig3_pitch_rate": fig_pitch_rate,
    "fig4_command": fig_command,
    "fig5_normalized_errors": fig_normalized_errors,
    "fig6_error_indices": fig_running_indices,
    "fig7_estimation_errors": fig_estimation_errors,
}


@checked(result=HasAttributes(("config", "signals", "x", "x_hat", "y"), "a SimulationResult"))
def paper_figures(result: SimulationResult) -> dict[str, Figure]:
    """All seven figures, by file stem."""
    return {name: make(result) for name, make in PAPER_FIGURES.items()}


@checked(r=HasAttributes(("t", "z_ref", "x", "delta_cmd", "config"), "a SimulationResult"))
def run_figure(r: SimulationResult) -> Figure:
    """Depth against its reference, the command against its limit, and the pitch (the
    title counts the samples not drawn: beyond
    :data:`~depth_design.core.drawable.DRAW_LIMIT`; ``SimulationResult.plot``)."""
    from matplotlib.figure import Figure

    from .tables import run_caption

    fig = Figure(figsize=(9, 7.5), layout="constrained")
    ax_z, ax_u, ax_th = fig.subplots(3, 1, sharex=True)
    t = r.t
    ax_z.plot(t, r.z_ref, "k--", lw=1, label="z_ref")
    off = [
        plot_drawable(ax_z, t, r.x[:, 0], label="z"),
        plot_drawable(ax_z, t, r.x_hat[:, 0], lw=0.8, label="ẑ"),
    ]
    lim = r.config.controller.u_limit
    off.append(plot_drawable(ax_u, t, r.delta_cmd, label="δ_cmd"))
    for s in (-lim, lim):
        ax_u.axhline(s, color="C3", ls=":", lw=1)
    ax_u.set(ylabel="command [rad]")
    off.append(plot_drawable(ax_th, t, r.x[:, 1], label="θ"))
    off.append(plot_drawable(ax_th, t, r.x_hat[:, 1], lw=0.8, label="θ̂"))
    ax_th.set(xlabel="time [s]", ylabel="pitch [rad]")
    note = off_scale_note(np.concatenate(off), "samples")
    ax_z.set(ylabel="depth [m]", title=with_note(run_caption(r), note))
    ax_z.invert_yaxis()
    for ax in (ax_z, ax_u, ax_th):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return fig


@checked(b=HasAttributes(("signals", "trajectories", "depth_samples"), "a BatchResult"))
def batch_depth_figure(b: BatchResult) -> Figure:
    """The depth of every run of a batch against the reference (needs trajectories or
    samples); a diverged run's curve stops where its depth is no longer drawable, and
    the title counts the samples not drawn (``BatchResult.plot``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6), layout="constrained")
    ax = fig.subplots()
    t = b.signals.t
    if b.trajectories is not None:
        tz, z = t, b.trajectories.x[:, :, 0]
    elif b.depth_samples is not None:
        tz, z = t[b.sample_index], b.depth_samples
    else:
        raise ConfigError(
            "plot needs trajectories or depth samples; run with keep= or sample_every="
        )
    z, off = drawable(z)
    for row in z:
        ax.plot(tz, row, color="C0", lw=0.5, alpha=max(0.05, 1.0 / math.sqrt(len(z))))
    ax.plot(t, b.signals.z_ref, "k--", lw=1.0, label="z reference")
    note = off_scale_note(off, "samples of the runs' depth")
    ax.set(xlabel="time [s]", ylabel="z [m]", title=with_note(f"Depth of {len(z)} runs", note))
    ax.invert_yaxis()
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return fig
