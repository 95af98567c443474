"""Figures of the tuning layer's measurements, drawn on :class:`matplotlib.figure.Figure`.

* :func:`step_response_figure` — a design's reference step
  (:class:`~depth_design.tuning.evaluation.StepResponse`): the depth against the
  reference and the settling band, and the command against its limits; the samples of
  a diverging run that cannot be drawn are counted in the title
  (:mod:`depth_design.core.drawable`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.drawable import off_scale_note, plot_drawable, with_note

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .evaluation import StepResponse

__all__ = ["step_response_figure"]


def step_response_figure(response: StepResponse) -> Figure:
    """The depth against the reference and the band, and the command (the title counts
    the samples of a diverging run not drawn)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax, ax_u = fig.subplots(2, 1, sharex=True)
    r, rep = response.run, response.report
    ax.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
    off = [plot_drawable(ax, r.t, r.x[:, 0], label="z")]
    level = r.signals.z_base[-1]
    ax.axhspan(level - rep.band_m, level + rep.band_m, color="C2", alpha=0.2,
               label=f"±{rep.band_m:g} m")  # fmt: skip
    off.append(plot_drawable(ax_u, r.t, r.delta_cmd, label="δ_cmd"))
    note = off_scale_note(np.concatenate(off), "samples")
    ax.set(ylabel="depth [m]", title=with_note(f"{rep.size_m:g} m step", note))
    ax.invert_yaxis()
    lim = r.config.controller.u_limit
    for s in (-lim, lim):
        ax_u.axhline(s, color="C3", ls=":", lw=1)
    ax_u.set(xlabel="time [s]", ylabel="command [rad]")
    for a in (ax, ax_u):
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize="small")
    return fig
