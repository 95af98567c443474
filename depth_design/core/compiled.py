"""Plain Python functions the batch engine compiles with numba, and the shared ``clip``.

A function marked with :func:`compiled_helper` is written in the subset of
Python that numba compiles, and stays a plain function: importing the package
does not import numba. The batch engine (:mod:`depth_design.simulation.kernel`)
registers every marked function with numba the first time it runs, so that its
compiled loop can call them; their source files are part of the key of the
engine's on-disk cache.

Examples
--------
>>> clip(2.0, 1.5), clip(-2.0, 1.5), clip(0.5, 1.5)
(1.5, -1.5, 0.5)
>>> clip in COMPILED_HELPERS
True
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["COMPILED_HELPERS", "clip", "compiled_helper"]

F = TypeVar("F", bound=Callable[..., Any])

#: The functions marked with :func:`compiled_helper`, in the order they were marked.
COMPILED_HELPERS: list[Callable[..., Any]] = []


def compiled_helper(fn: F) -> F:
    """Mark ``fn`` (numba-compilable Python) as callable from the compiled engine, which
    inlines it where it is called. A helper must not write into the arrays of a tuple it
    is given but take them as arguments: numba's parallel loop drops stores made through a
    tuple's fields."""
    COMPILED_HELPERS.append(fn)
    return fn


@compiled_helper
def clip(u: float, lim: float) -> float:
    """``u`` limited to ``±lim``; NaN stays NaN, as with :func:`numpy.clip`."""
    if u > lim:
        return lim
    if u < -lim:
        return -lim
    return u
