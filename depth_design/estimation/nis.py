"""Is the filter diverging? The windowed NIS test of one run.

:func:`filter_divergence` judges the filter from its normalised innovations
over a run: in windows of :data:`NIS_WINDOW_S`, the mean NIS of the
measurements the filter used (3 degrees of freedom each) against its
two-sided χ² bounds at :data:`NIS_CONFIDENCE`. A window in which the NIS gate
rejected more measurements than it let through counts as above the bound (the
filter no longer agrees with its sensors: a gate lock-out). A filter whose
last :data:`DIVERGING_WINDOWS` windows all lie above the upper bound is
**diverging** (its covariance no longer covers its errors, and it is not
coming back). :func:`window_verdicts` is the same test for B runs from their
per-window sums, as the batch engine streams them.

Examples
--------
Two runs at once from their per-window sums, as the batch engine streams them: a
filter whose NIS has its χ² distribution, and one fifty times too confident.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> nis = np.column_stack([rng.chisquare(3, 4000), 50 * rng.chisquare(3, 4000)])
>>> m, edges = nis_window_edges(4000, ts=0.02)
>>> total = np.add.reduceat(nis, edges[:-1])  # (W, B): the NIS summed per window
>>> count = np.repeat(np.diff(edges)[:, None], 2, axis=1)
>>> v = window_verdicts(total, count, np.zeros_like(count), m * 0.02, NIS_CONFIDENCE)
>>> v["windows"].tolist(), v["diverging"].tolist()
([40, 40], [False, True])
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..core.errors import ConfigError
from ..core.records import Record
from ..core.validation import Array, Interval, Optional, checked

__all__ = [
    "DIVERGING_WINDOWS",
    "NIS_CONFIDENCE",
    "NIS_WINDOW_S",
    "FilterHealth",
    "filter_divergence",
    "nis_window_edges",
    "window_verdicts",
]

#: Length of the windows of the NIS test [s].
NIS_WINDOW_S = 2.0
#: Confidence level of the two-sided χ² bounds of the windowed NIS.
NIS_CONFIDENCE = 0.99
#: Number of final windows above the bound that make a filter "diverging".
DIVERGING_WINDOWS = 3


@dataclass(frozen=True)
class FilterHealth(Record):
    """The filter's NIS over a run, windowed, against its χ² bounds.

    Attributes
    ----------
    mean_nis : float or None
        Mean NIS over the measurements the filter used (None if there were none).
    window_s : float
        Window length [s].
    confidence : float
        Two-sided confidence level of the bounds.
    windows : int
        Number of windows with at least one measurement.
    above_fraction, below_fraction : float
        Fraction of those windows whose mean NIS is above / below its bounds.
    longest_above_s : float
        Longest stretch of consecutive windows above the upper bound [s].
    diverging : bool
        The last :data:`DIVERGING_WINDOWS` windows all lie above the upper bound.
    """

    mean_nis: float | None
    window_s: float
    confidence: float
    windows: int
    above_fraction: float
    below_fraction: float
    longest_above_s: float
    diverging: bool


@checked(
    nis=Array((None,), finite=False),
    ts=Interval(0.0, None, "neither"),
    rejected=Optional(Array((None,))),
    window_s=Interval(0.0, None, "neither"),
    confidence=Interval(0.0, 1.0, "neither"),
)
def filter_divergence(
    nis: np.ndarray,
    ts: float,
    rejected: np.ndarray | None = None,
    window_s: float = NIS_WINDOW_S,
    confidence: float = NIS_CONFIDENCE,
) -> FilterHealth:
    """Windowed NIS test of a run's normalised innovations (3 degrees of freedom).

    Parameters
    ----------
    nis : ndarray, shape (n,)
        NIS per step, NaN where no measurement was available.
    ts : float
        Sampling time [s].
    rejected : ndarray of bool, shape (n,), optional
        Steps whose measurement the NIS gate rejected (default: none).
    window_s : float
        Window length [s] (at least one sample); the run is cut into
        ``n // round(window_s/ts)`` windows of equal length to a sample.
    confidence : float
        Two-sided confidence level of the χ² bounds, in (0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> healthy = filter_divergence(rng.chisquare(3, 4000), ts=0.02)
    >>> healthy.diverging, healthy.windows
    (False, 40)
    >>> filter_divergence(50 * rng.chisquare(3, 4000), ts=0.02).diverging
    True
    """
    finite = np.isfinite(nis)
    if rejected is None:
        gated = np.zeros(nis.size, dtype=bool)
    elif rejected.shape != nis.shape:
        raise ConfigError(
            f"filter_divergence: rejected must have the shape of nis {nis.shape}; "
            f"got {rejected.shape}"
        )
    else:
        gated = rejected.astype(bool) & finite
    used = finite & ~gated
    m, edges = nis_window_edges(nis.size, ts, window_s)
    total = np.array([np.sum(nis[a:b][used[a:b]]) for a, b in itertools.pairwise(edges)])
    count = np.array([np.sum(used[a:b]) for a, b in itertools.pairwise(edges)])
    n_gated = np.array([np.sum(gated[a:b]) for a, b in itertools.pairwise(edges)])
    v = window_verdicts(total[:, None], count[:, None], n_gated[:, None], m * ts, confidence)
    return FilterHealth(
        mean_nis=float(np.mean(nis[used])) if np.any(used) else None,
        window_s=m * ts,
        confidence=confidence,
        windows=int(v["windows"][0]),
        above_fraction=float(v["above_fraction"][0]),
        below_fraction=float(v["below_fraction"][0]),
        longest_above_s=float(v["longest_above_s"][0]),
        diverging=bool(v["diverging"][0]),
    )


def nis_window_edges(n: int, ts: float, window_s: float = NIS_WINDOW_S) -> tuple[int, np.ndarray]:
    """Samples per window ``m`` and the window edges of an ``n``-step run.

    The run is cut into ``n // m`` windows (at least one), the remainder spread
    over them: no window is short, none empty. Shared with the batch engine,
    which sums the NIS window by window as it streams.
    """
    m = max(1, round(window_s / ts))
    return m, np.linspace(0, n, max(1, n // m) + 1).round().astype(int)


def window_verdicts(
    total: np.ndarray, count: np.ndarray, gated: np.ndarray, window_s: float, confidence: float
) -> dict[str, np.ndarray]:
    """The windowed NIS test of B runs from their per-window sums, each ``(W, B)``.

    ``total``: sum of the NIS of the measurements used; ``count``: how many were
    used; ``gated``: how many the gate rejected. A window with more rejected than
    used counts as above (a gate lock-out); one with neither is skipped. Returns
    ``windows``, ``above_fraction``, ``below_fraction``, ``longest_above_s`` and
    ``diverging``, each ``(B,)``.
    """
    lo_q, hi_q = (1 - confidence) / 2, 1 - (1 - confidence) / 2
    lock = gated > count
    measured = count > 0
    valid = lock | measured
    # the bounds depend on the count only, and the counts repeat: one ppf per distinct count
    counts, where = np.unique(np.where(measured, count, 1), return_inverse=True)
    where = where.reshape(count.shape)
    upper, lower = chi2.ppf(hi_q, 3 * counts)[where], chi2.ppf(lo_q, 3 * counts)[where]
    above = lock | (measured & (total > upper))
    below = ~lock & measured & (total < lower)
    n_win = valid.sum(axis=0)
    shown = np.maximum(n_win, 1)
    run = np.zeros(total.shape[1], dtype=np.int64)
    longest = run.copy()
    for w in range(total.shape[0]):  # runs of consecutive windows above, skipped ones left out
        run = np.where(valid[w], np.where(above[w], run + 1, 0), run)
        np.maximum(longest, run, out=longest)
    return {
        "windows": n_win,
        "above_fraction": np.where(n_win > 0, (above & valid).sum(axis=0) / shown, 0.0),
        "below_fraction": np.where(n_win > 0, (below & valid).sum(axis=0) / shown, 0.0),
        "longest_above_s": longest * window_s,
        "diverging": (n_win >= DIVERGING_WINDOWS) & (run >= DIVERGING_WINDOWS),
    }
