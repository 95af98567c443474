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
from typing import Any, TypeVar, overload

__all__ = ["CALLED_HELPERS", "COMPILED_HELPERS", "clip", "compiled_helper"]

F = TypeVar("F", bound=Callable[..., Any])

#: The functions marked with :func:`compiled_helper`, in the order they were marked.
COMPILED_HELPERS: list[Callable[..., Any]] = []
#: Those of them compiled once as functions of their own rather than inlined.
CALLED_HELPERS: list[Callable[..., Any]] = []


@overload
def compiled_helper(fn: F, *, inline: bool = True) -> F: ...
@overload
def compiled_helper(fn: None = None, *, inline: bool = True) -> Callable[[F], F]: ...
def compiled_helper(fn: F | None = None, *, inline: bool = True) -> F | Callable[[F], F]:
    """Mark ``fn`` (numba-compilable Python) as callable from the compiled engine.

    The engine inlines it where it is called, or, with ``inline=False``, compiles it
    once as a function of its own that every structure's loop calls: for the large
    helpers off the common path (the fault filter), whose inlining would make each
    structure's compile longer. A helper that is not inlined must not write into
    the arrays of a tuple it is given, but take them as arguments (numba's parallel
    loop does not store through a tuple's fields).
    """

    def mark(f: F) -> F:
        COMPILED_HELPERS.append(f)
        if not inline:
            CALLED_HELPERS.append(f)
        return f

    return mark if fn is None else mark(fn)


@compiled_helper
def clip(u: float, lim: float) -> float:
    """``u`` limited to ``±lim``; NaN stays NaN, as with :func:`numpy.clip`."""
    if u > lim:
        return lim
    if u < -lim:
        return -lim
    return u
