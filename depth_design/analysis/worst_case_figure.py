"""The figure of a worst case over a box: each margin swept along each parameter.

:func:`worst_case_figure` draws what
:meth:`~depth_design.analysis.worst_case.WorstCaseMargins.sweep` computes: one panel a
margin and a parameter, one line a loop, the search's worst plant marked; a stable
plant's infinite margin is left out of its line and counted in the title
(:mod:`depth_design.core.drawable`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.drawable import drawable, off_scale_note, with_note

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .worst_case import WorstCaseMargins

__all__ = ["worst_case_figure"]

_LABELS = {"gm_db": "GM up [dB]", "gm_lower_db": "GM down [dB]", "pm_deg": "|PM| [°]",
           "disk_margin": "disk α"}  # fmt: skip


def worst_case_figure(wc: WorstCaseMargins, points: int = 41) -> Figure:
    """Each margin against each parameter, the others at that margin's worst plant (one
    line per loop; the search's worst point marked; infinite margins counted in the title)."""
    from matplotlib.figure import Figure

    box, d = wc.box, wc.box.dim
    shown = wc.shown_criteria()
    fig = Figure(figsize=(3.2 * d + 1, 2.4 * len(shown) + 0.6), layout="constrained")
    axes = fig.subplots(len(shown), d, squeeze=False)
    off = list[np.ndarray]()
    for r, c in enumerate(shown):
        for j in range(d):
            ax = axes[r, j]
            for i, (loop, crits) in enumerate(wc.worst.items()):
                w = crits[c]
                if w.u.size == 0:
                    continue
                x, y, stable = wc.sweep(loop, c, j, points)
                y, off_y = drawable(y)
                off.append(off_y & stable)  # a stable plant's infinite margin
                ax.plot(x, y, color=f"C{i}", lw=1.2, label=loop)
                if w.stable and w.value is not None:
                    ax.plot(box.absolute(w.u[None])[0, j], w.value, "o", color=f"C{i}", ms=4)
            ax.grid(alpha=0.3)
            if r == len(shown) - 1:
                ax.set_xlabel(box.names[j])
            if j == 0:
                ax.set_ylabel(_LABELS[c])
    axes[0, 0].legend(fontsize=7)
    note = off_scale_note(np.concatenate(off), "stable plants' margins") if off else ""
    title = f"Margins over {box.describe()}: each parameter swept, the others at the margin's"
    fig.suptitle(with_note(f"{title} worst plant (gaps: unstable)", note), fontsize=9)
    return fig
