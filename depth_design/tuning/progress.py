"""What a search shows while it runs: :class:`SearchProgress`.

After each generation the search reports the generation, the best cost of a
*feasible* candidate so far (none until one meets the constraints) and how many
candidates it has evaluated: on a :mod:`tqdm` bar on stderr, or as one line to a
callable. The bar follows ``depth-design montecarlo``'s rule: shown when stderr is a
terminal, unless told otherwise.

Examples
--------
>>> lines = []
>>> p = SearchProgress(lines.append, total=40, label="tune pid")
>>> p.update(1, None, 30)
>>> p.update(2, 135.7, 60)
>>> p.close()
>>> lines  # doctest: +NORMALIZE_WHITESPACE
['generation 1: no feasible design yet, 30 candidates',
 'generation 2: best cost 135.7, 60 candidates']
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

__all__ = ["SearchProgress"]


class SearchProgress:
    """The progress of one search.

    Parameters
    ----------
    progress : bool, callable or None
        ``True``: a tqdm bar on stderr; ``False``: nothing; ``None``: the bar when stderr
        is a terminal; a callable: called with one line after each generation.
    total : int
        The most generations the search runs (the bar's length).
    label : str
        The bar's description.
    """

    def __init__(
        self, progress: bool | Callable[[str], None] | None, total: int, label: str
    ) -> None:
        self._line = progress if callable(progress) else None
        show = sys.stderr.isatty() if progress is None else progress is True
        self._bar: Any = None
        if show and self._line is None:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="gen", desc=label, file=sys.stderr, leave=False)

    def update(self, generation: int, best: float | None, candidates: int) -> None:
        """Generation ``generation`` is done; ``best`` is the best feasible cost (or None)."""
        cost = "no feasible design yet" if best is None else f"best cost {best:.4g}"
        if self._line is not None:
            self._line(f"generation {generation}: {cost}, {candidates} candidates")
        if self._bar is not None:
            self._bar.set_postfix_str(f"{cost}, {candidates} candidates", refresh=False)
            self._bar.update(generation - self._bar.n)
            self._bar.refresh()  # every generation shown (tqdm would skip those < 0.1 s apart)

    def close(self) -> None:
        """Remove the bar (the search is over)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
