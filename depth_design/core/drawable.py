"""Values as a figure can draw them, and the values it cannot, marked as such.

A run that diverges leaves values that are infinite, NaN, or finite but far past
what an axis can scale and label (an ensemble NEES of 1e287 on a log axis makes
matplotlib's tick locator overflow). A figure of depth_design draws the values
:func:`drawable` keeps, breaks its curves where it drops one, and says how many it
dropped (:func:`off_scale_note`, :func:`with_note`) or marks where
(:func:`mark_off_scale`): a diverged run is a result the figure shows, not a reason
for it to fail. A figure of finite values within range is drawn as it would be
without these helpers: nothing is dropped, noted or marked.

Nothing here imports matplotlib; :func:`mark_off_scale` takes the axes it draws on.

Examples
--------
>>> import numpy as np
>>> shown, off = drawable(np.array([1.0, np.inf, np.nan, 3e200, -2.0]))
>>> shown.tolist()[::4], off.tolist()
([1.0, -2.0], [False, True, True, True, False])
>>> off_scale_note(off, "runs"), off_scale_note(np.zeros(3, bool), "runs")
('3 of 5 runs not drawn: not finite or beyond ±1e+100', '')
>>> with_note("Depth", off_scale_note(off, "samples"))
'Depth\\n3 of 5 samples not drawn: not finite or beyond ±1e+100'
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "DRAW_LIMIT",
    "drawable",
    "mark_off_scale",
    "off_scale_note",
    "off_scale_reason",
    "plot_drawable",
    "with_note",
]

#: The largest magnitude a figure draws: far above any physical value of the loop, and far
#: enough below the float range that an axis's margins and decade ticks stay finite.
DRAW_LIMIT = 1e100


def drawable(
    values: Any, limit: float = DRAW_LIMIT, *, log: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The values a figure can draw, and the mask of those it cannot.

    Parameters
    ----------
    values : array_like
        Values to draw (any shape).
    limit : float
        The largest magnitude drawn.
    log : bool
        For a log axis: values below ``1 / limit`` (zero and negative ones among them)
        are not drawn either.

    Returns
    -------
    shown : ndarray of float
        ``values`` with every value that is not finite or beyond ``±limit`` (or, with
        ``log``, below ``1 / limit``) made NaN: a gap in a curve, left out of a histogram.
    off : ndarray of bool
        Where ``shown`` is NaN because of that (a NaN of ``values`` is off too).

    Examples
    --------
    >>> shown, off = drawable([1e-120, 0.5, 2e150], log=True)
    >>> shown.tolist()[1], off.tolist()
    (0.5, [True, False, True])
    """
    v = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore"):
        off = ~(np.abs(v) <= limit)
        if log:
            off |= ~(v >= 1.0 / limit)
    return np.where(off, np.nan, v), off


def off_scale_note(
    off: np.ndarray, what: str, limit: float = DRAW_LIMIT, *, reason: bool = True
) -> str:
    """How many values a figure did not draw.

    Parameters
    ----------
    off : ndarray of bool
        The mask of :func:`drawable`.
    what : str
        What the values are (``"runs"``, ``"steps"``), plural.
    limit : float
        The limit :func:`drawable` was given.
    reason : bool
        Say why (``": not finite or beyond ±limit"``); without, for a small axis whose
        figure says it once (:func:`off_scale_reason`).

    Returns
    -------
    str
        ``"k of n <what> not drawn: …"`` when ``off`` (``n`` values) holds ``k > 0``,
        else ``""``.

    Examples
    --------
    >>> off_scale_note(np.array([True, False]), "loops")
    '1 of 2 loops not drawn: not finite or beyond ±1e+100'
    >>> off_scale_note(np.array([True, False]), "loops", reason=False)
    '1 of 2 loops not drawn'
    """
    off = np.asarray(off, dtype=bool)
    k = int(np.count_nonzero(off))
    if not k:
        return ""
    note = f"{k} of {off.size} {what} not drawn"
    return f"{note}: {off_scale_reason(limit)}" if reason else note


def off_scale_reason(limit: float = DRAW_LIMIT) -> str:
    """Why a value is not drawn, for a figure whose axes count them without saying.

    Examples
    --------
    >>> off_scale_reason()
    'not finite or beyond ±1e+100'
    """
    return f"not finite or beyond ±{limit:.0e}"


def with_note(title: str, *notes: str) -> str:
    """``title`` followed by the notes that are not empty, one a line.

    Examples
    --------
    >>> with_note("Margins", "", "2 of 9 loops not drawn")
    'Margins\\n2 of 9 loops not drawn'
    >>> with_note("Margins", "")
    'Margins'
    """
    return "\n".join([title, *(n for n in notes if n)])


def mark_off_scale(ax: Any, x: Any, off: np.ndarray, label: str) -> None:
    """Mark the abscissae ``x[off]`` with a triangle on the upper edge of ``ax``.

    The axes' limits as they stand are kept (the marks do not rescale them); nothing is
    drawn when ``off`` holds no value. Call it once the curves are drawn.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes drawn on.
    x : array_like
        Abscissae of the values, the shape of ``off``.
    off : ndarray of bool
        The mask of :func:`drawable`.
    label : str
        The marks' label in the legend (e.g. :func:`off_scale_note`'s text).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> ax = Figure().subplots()
    >>> _ = ax.plot([0.0, 1.0, 2.0], [1.0, np.nan, 3.0])
    >>> mark_off_scale(ax, [0.0, 1.0, 2.0], np.array([False, True, False]), "1 not drawn")
    >>> [line.get_label() for line in ax.get_lines()][1]
    '1 not drawn'
    """
    off = np.asarray(off, dtype=bool)
    if not np.any(off):
        return
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi)
    xs = np.asarray(x, dtype=float)[off]
    ax.plot(xs, np.full(xs.size, hi), "^", color="C3", ms=3, clip_on=False, label=label)


def plot_drawable(ax: Any, x: Any, y: Any, *args: Any, **kwargs: Any) -> np.ndarray:
    """``ax.plot(x, y, *args, **kwargs)`` of the values of ``y`` that :func:`drawable`
    keeps (a gap where it drops one); the mask of those it drops.

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> ax = Figure().subplots()
    >>> plot_drawable(ax, [0, 1, 2], [1.0, 1e300, 2.0], lw=1.0).tolist()
    [False, True, False]
    """
    shown, off = drawable(y)
    ax.plot(x, shown, *args, **kwargs)
    return off
