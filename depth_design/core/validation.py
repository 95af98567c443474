"""Constraints on parameter values, declared as data.

Each dataclass field of the configuration carries a constraint in its
metadata (``field(metadata={"constraint": Interval(0, None, "neither")})``).
The same declarations validate values at construction and generate invalid
values for the tests, so no key can be left out of either.

Public functions declare the constraints on their arguments the same way,
with the :func:`checked` decorator; their messages name the function and the
argument: ``discretize: ts must be a float in the range (0, inf); got -1.0``.

Messages have one form: ``<name> must be <what is allowed>; got <value>``,
where the name is ``section.key`` for a configuration key and
``function: argument`` for a function argument.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib
import inspect
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, ParamSpec, TypeVar

import numpy as np

from .errors import ConfigError

__all__ = [
    "ANY",
    "Array",
    "Constraint",
    "Covariance",
    "Events",
    "Flag",
    "HasAttributes",
    "InstanceOf",
    "IntInterval",
    "Interval",
    "OneOf",
    "Optional",
    "OptionalInterval",
    "PathLike",
    "Vector",
    "Windows",
    "checked",
    "format_value",
    "suggest",
    "validate_dataclass",
]

Closed = Literal["both", "left", "right", "neither"]


#: Longest rendering of a value in a message (a fuzzed value may be megabytes long).
MAX_VALUE_CHARS = 80


def _article(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def _fmt(value: Any) -> str:
    """A value as a message shows it: on one line, at most :data:`MAX_VALUE_CHARS` long."""
    if isinstance(value, _Rendered):
        text = str(value)
    elif isinstance(value, str):
        text = repr(value)
    elif isinstance(value, tuple):
        text = "[" + ", ".join(_fmt(v) for v in value) + "]"
    elif isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        text = f"an integer of {len(str(abs(value)))} digits"
    elif isinstance(value, np.ndarray):
        kind = "" if value.dtype.kind in "biuf" else f" of {value.dtype}"
        text = f"an array{kind} of shape {value.shape}"
    elif value is None or isinstance(value, bool | int | float | list | dict):
        text = repr(value)
    else:
        text = _article(type(value).__name__)
    text = " ".join(text.split())  # one line, whatever the value holds
    return text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 1] + "…"


def suggest(word: str, allowed: list[str], fmt: str = "{}") -> str:
    """``", did you mean X?"`` for the closest name of ``allowed`` (empty when none is close).

    Examples
    --------
    >>> suggest("controler", ["vehicle", "controller"], "[{}]")
    ', did you mean [controller]?'
    """
    close = difflib.get_close_matches(word, allowed, n=1)
    return f", did you mean {fmt.format(close[0])}?" if close else ""


def format_value(value: Any) -> str:
    """A value as the messages show it: one line, at most :data:`MAX_VALUE_CHARS` characters.

    Examples
    --------
    >>> format_value(10**400), format_value((1.0, 2.0)), len(format_value("x" * 500))
    ('an integer of 401 digits', '[1.0, 2.0]', 80)
    """
    return _fmt(value)


class _Rendered(str):
    """A description that stands in for a value in a message (printed as is)."""


class Constraint:
    """Base class: ``check`` returns the normalised value or raises ConfigError."""

    def check(self, name: str, value: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def invalid_examples(self) -> list[Any]:  # pragma: no cover - abstract
        """Values this constraint must reject (used by the tests)."""
        raise NotImplementedError

    def fail(self, name: str, value: Any) -> ConfigError:
        return ConfigError(f"{name} must be {self.describe()}; got {_fmt(value)}")

    def float_rows(
        self, name: str, value: Any, fits: Callable[[int], bool]
    ) -> tuple[tuple[float, ...], ...]:
        """``value`` as rows of floats: a list (not a string) of lists of finite reals, each
        of a length that ``fits``; otherwise this constraint's error (:meth:`fail`).

        Examples
        --------
        >>> Windows().float_rows("w", [[0, 1.5]], lambda n: n == 2)
        ((0.0, 1.5),)
        >>> Windows().float_rows("w", [[0, 1.5, 2]], lambda n: n == 2)
        Traceback (most recent call last):
        ...
        depth_design.core.errors.ConfigError: w must be a list of [t_start, t_end] rows of ...
        """
        if isinstance(value, str) or not isinstance(value, Sequence):
            raise self.fail(name, value)
        rows: list[tuple[float, ...]] = []
        for row in value:
            if (
                isinstance(row, str)
                or not isinstance(row, Sequence)
                or not fits(len(row))
                or not all(_is_finite_real(v) for v in row)
            ):
                raise self.fail(name, value)
            rows.append(tuple(float(v) for v in row))
        return tuple(rows)


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_finite_real(value: Any) -> bool:
    """A real number that converts to a finite float (a TOML integer may have 400 digits)."""
    if not _is_real(value):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


@dataclass(frozen=True)
class Interval(Constraint):
    """A finite real number in an interval; ``None`` bounds are infinite."""

    lo: float | None = None
    hi: float | None = None
    closed: Closed = "both"

    def _bounds(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "[" if self.closed in ("both", "left") and self.lo is not None else "("
        right = "]" if self.closed in ("both", "right") and self.hi is not None else ")"
        return f"{left}{lo}, {hi}{right}"

    def describe(self) -> str:
        return f"a float in the range {self._bounds()}"

    def contains(self, x: float) -> bool:
        if self.lo is not None:
            if x < self.lo or (x == self.lo and self.closed in ("right", "neither")):
                return False
        if self.hi is not None:
            if x > self.hi or (x == self.hi and self.closed in ("left", "neither")):
                return False
        return True

    def check(self, name: str, value: Any) -> float:
        if not _is_finite_real(value) or not self.contains(float(value)):
            raise self.fail(name, value)
        return float(value)

    def invalid_examples(self) -> list[Any]:
        out: list[Any] = ["1.0", None, True, math.nan, math.inf, -math.inf, 10**400, [1.0]]
        if self.lo is not None:
            out.append(self.lo - 1.0 if self.closed in ("both", "left") else self.lo)
        if self.hi is not None:
            out.append(self.hi + 1.0 if self.closed in ("both", "right") else self.hi)
        return out


@dataclass(frozen=True)
class OptionalInterval(Constraint):
    """Like :class:`Interval`, but ``None`` (not set) is allowed."""

    lo: float | None = None
    hi: float | None = None
    closed: Closed = "both"

    @property
    def interval(self) -> Interval:
        return Interval(self.lo, self.hi, self.closed)

    def describe(self) -> str:
        return f"unset or {self.interval.describe()}"

    def check(self, name: str, value: Any) -> float | None:
        if value is None:
            return None
        try:
            return self.interval.check(name, value)
        except ConfigError:
            raise self.fail(name, value) from None

    def invalid_examples(self) -> list[Any]:
        return [v for v in self.interval.invalid_examples() if v is not None]


@dataclass(frozen=True)
class IntInterval(Constraint):
    """An integer in a closed range; ``None`` bounds are infinite."""

    lo: int | None = None
    hi: int | None = None

    def describe(self) -> str:
        lo = "-inf" if self.lo is None else str(self.lo)
        hi = "inf" if self.hi is None else str(self.hi)
        return f"an integer in the range [{lo}, {hi}]"

    def check(self, name: str, value: Any) -> int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.fail(name, value)
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise self.fail(name, value)
        return value

    def invalid_examples(self) -> list[Any]:
        out: list[Any] = [1.5, "1", None, True]
        if self.lo is not None:
            out.append(self.lo - 1)
        if self.hi is not None:
            out.append(self.hi + 1)
        return out


@dataclass(frozen=True)
class OneOf(Constraint):
    """One of a fixed set of strings."""

    options: tuple[str, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def check(self, name: str, value: Any) -> str:
        if not isinstance(value, str) or value not in self.options:
            raise self.fail(name, value)
        return value

    def invalid_examples(self) -> list[Any]:
        return ["no-such-option", 1, None, self.options[0].upper() + "x"]


@dataclass(frozen=True)
class Vector(Constraint):
    """A fixed-length list of reals, each in ``element``."""

    length: int
    element: Interval = Interval()

    def describe(self) -> str:
        return f"a list of {self.length} floats, each in the range {self.element._bounds()}"

    def check(self, name: str, value: Any) -> tuple[float, ...]:
        if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != self.length:
            raise self.fail(name, value)
        if not all(_is_finite_real(v) and self.element.contains(float(v)) for v in value):
            raise self.fail(name, tuple(value))
        return tuple(float(v) for v in value)

    def invalid_examples(self) -> list[Any]:
        ok = self._valid_element()
        out: list[Any] = [ok, [ok] * (self.length + 1), [ok] * (self.length - 1), "x"]
        out.append([ok] * (self.length - 1) + [math.nan])
        out.append([ok] * (self.length - 1) + ["1"])
        for bad in self.element.invalid_examples():
            if _is_finite_real(bad):
                out.append([ok] * (self.length - 1) + [bad])
        return out

    def _valid_element(self) -> float:
        lo, hi = self.element.lo, self.element.hi
        if lo is None:
            return 0.0 if hi is None or hi > 0 else hi - 1.0
        return lo + 1.0 if hi is None else (lo + hi) / 2


@dataclass(frozen=True)
class Events(Constraint):
    """A list of fixed-width rows of reals: ``[[t, level], ...]`` or ``[[t0, t1, w], ...]``.

    The first column is a time; rows must be ordered by it. When ``width`` is 3
    the second column is an end time that must exceed the first.
    """

    width: int
    column_names: tuple[str, ...]

    def describe(self) -> str:
        cols = ", ".join(self.column_names)
        order = "ordered by time, t_end > t_start" if self.width == 3 else "ordered by time"
        return f"a list of [{cols}] rows of finite floats, times ≥ 0, {order}"

    def check(self, name: str, value: Any) -> tuple[tuple[float, ...], ...]:
        rows = self.float_rows(name, value, lambda n: n == self.width)
        for i, row in enumerate(rows):
            if row[0] < 0:
                raise self.fail(name, rows)
            if self.width == 3 and row[1] <= row[0]:
                raise self.fail(name, rows)
            if i and row[0] < rows[i - 1][self.width - 2 if self.width == 3 else 0]:
                raise self.fail(name, rows)
        return rows

    def invalid_examples(self) -> list[Any]:
        row = [1.0] + [2.0] * (self.width - 1)
        out: list[Any] = [1.0, "x", [row[:-1]], [[math.nan] * self.width], [[-1.0, *row[1:]]]]
        out.append(
            [[5.0, *row[1:]], [1.0, *row[1:]]] if self.width == 2 else [[5, 6, 1], [1, 2, 1]]
        )
        if self.width == 3:
            out.append([[2.0, 1.0, 1.0]])
        return out


def validate_dataclass(obj: Any, section: str) -> None:
    """Validate and normalise every field of a frozen dataclass in place.

    Fields with a ``"constraint"`` in their metadata are checked; the checked
    (normalised) value replaces the original, so lists become tuples and ints
    become floats where a float is asked for.
    """
    for f in dataclasses.fields(obj):
        constraint = f.metadata.get("constraint")
        if constraint is None:
            continue
        value = getattr(obj, f.name)
        object.__setattr__(obj, f.name, constraint.check(f"{section}.{f.name}", value))


@dataclass(frozen=True)
class Windows(Constraint):
    """A list of time windows ``[[t_start, t_end], ...]`` [s].

    Times are finite and ≥ 0, ``t_end > t_start``, and the windows are ordered
    and do not overlap (each starts at or after the previous one's end).
    """

    def describe(self) -> str:
        return (
            "a list of [t_start, t_end] rows of finite floats, times ≥ 0, t_end > t_start, "
            "ordered and not overlapping"
        )

    def check(self, name: str, value: Any) -> tuple[tuple[float, ...], ...]:
        rows = self.float_rows(name, value, lambda n: n == 2)
        for i, (t0, t1) in enumerate(rows):
            if t0 < 0 or t1 <= t0 or (i and t0 < rows[i - 1][1]):
                raise self.fail(name, rows)
        return rows

    def invalid_examples(self) -> list[Any]:
        return [
            1.0, "x", [1.0, 2.0], [[1.0]], [[1.0, 2.0, 3.0]], [[math.nan, 1.0]],
            [[1.0, math.inf]], [[-1.0, 1.0]], [[2.0, 1.0]], [[1.0, 1.0]],
            [[3.0, 4.0], [1.0, 2.0]], [[1.0, 3.0], [2.0, 4.0]], [["1", 2.0]],
        ]  # fmt: skip


@dataclass(frozen=True)
class Optional(Constraint):
    """``None``, or a value ``inner`` allows."""

    inner: Constraint

    def describe(self) -> str:
        return f"None or {self.inner.describe()}"

    def check(self, name: str, value: Any) -> Any:
        if value is None:
            return None
        try:
            return self.inner.check(name, value)
        except ConfigError:
            raise self.fail(name, value) from None

    def invalid_examples(self) -> list[Any]:
        return [v for v in self.inner.invalid_examples() if v is not None]


@functools.cache
def _class_at(path: str) -> type:
    """The class named by a dotted path, ``"package.module.Class"`` (its module imported)."""
    module, _, name = path.rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    if not isinstance(cls, type):
        raise TypeError(f"{path} is not a class")
    return cls


@dataclass(frozen=True)
class InstanceOf(Constraint):
    """An instance of one of ``classes``, described as ``label``.

    A class may be given by its dotted path (``"control.StateSpace"``): its module is
    imported when a value is first checked, not when the constraint is declared.

    Examples
    --------
    >>> from fractions import Fraction
    >>> InstanceOf("fractions.Fraction", "a Fraction").check("x", Fraction(1, 3))
    Fraction(1, 3)
    >>> InstanceOf(("fractions.Fraction", int), "a Fraction or an int").check("x", 0.5)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: x must be a Fraction or an int; got 0.5
    """

    classes: type | str | tuple[type | str, ...]
    label: str

    def _resolved(self) -> tuple[type, ...]:
        classes = self.classes if isinstance(self.classes, tuple) else (self.classes,)
        return tuple(_class_at(c) if isinstance(c, str) else c for c in classes)

    def describe(self) -> str:
        return self.label

    def check(self, name: str, value: Any) -> Any:
        if not isinstance(value, self._resolved()):
            raise self.fail(name, value)
        return value

    def invalid_examples(self) -> list[Any]:
        candidates: list[Any] = [None, "x", 1.5, object()]
        return [v for v in candidates if not isinstance(v, self._resolved())]


@dataclass(frozen=True)
class HasAttributes(Constraint):
    """An object with every attribute of ``names`` (a section read by name), described as
    ``label``: for a function of a lower layer that reads a section defined above it."""

    names: tuple[str, ...]
    label: str

    def describe(self) -> str:
        return self.label

    def check(self, name: str, value: Any) -> Any:
        if not all(hasattr(value, n) for n in self.names):
            raise self.fail(name, value)
        return value

    def invalid_examples(self) -> list[Any]:
        return [None, "x", 1.5, object()]


@dataclass(frozen=True)
class Flag(Constraint):
    """``True`` or ``False`` (not 0, 1 or a string)."""

    def describe(self) -> str:
        return "True or False"

    def check(self, name: str, value: Any) -> bool:
        if not isinstance(value, bool | np.bool_):
            raise self.fail(name, value)
        return bool(value)

    def invalid_examples(self) -> list[Any]:
        return [None, 1, "yes"]


@dataclass(frozen=True)
class PathLike(Constraint):
    """A file-system path: ``str`` or :class:`os.PathLike`, not empty."""

    def describe(self) -> str:
        return "a path (str or os.PathLike), not empty"

    def check(self, name: str, value: Any) -> Any:
        if not isinstance(value, str | os.PathLike) or str(value) == "":
            raise self.fail(name, value)
        return value

    def invalid_examples(self) -> list[Any]:
        return [None, 1, 1.5, ""]


@dataclass(frozen=True)
class Array(Constraint):
    """An array of reals of a given shape (``None`` for any size along an axis).

    ``finite=False`` lets NaN and infinities through (e.g. measurement noise that
    models a sensor returning garbage, which the loop treats as missing).
    ``min_len`` is the least size of the first axis; ``stack=True`` also accepts
    a stack of such arrays (one more leading axis, of any size ≥ 1).
    """

    shape: tuple[int | None, ...]
    finite: bool = True
    min_len: int = 1
    stack: bool = False

    def _shape(self) -> str:
        names = iter("nmkl")
        dims = [str(d) if d is not None else next(names) for d in self.shape]
        text = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
        return f"{text} or (B, {text[1:]}" if self.stack else text

    def describe(self) -> str:
        kind = "finite floats" if self.finite else "floats"
        least = f", at least {self.min_len} along the first axis" if self.min_len > 1 else ""
        return f"an array of {kind} with shape {self._shape()}{least}"

    def check(self, name: str, value: Any) -> np.ndarray:
        if value is None or isinstance(value, str | bytes):
            raise self.fail(name, value)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise self.fail(name, value) from None
        core = arr.shape[1:] if self.stack and arr.ndim == len(self.shape) + 1 else arr.shape
        if (
            len(core) != len(self.shape)
            or any(
                want is not None and got != want
                for got, want in zip(core, self.shape, strict=True)
            )
            or (arr.ndim and min(arr.shape[:1]) < 1)
        ):
            raise self.fail(name, _Rendered(f"an array of shape {arr.shape}"))
        if core and core[0] < self.min_len:
            raise self.fail(name, _Rendered(f"an array of shape {arr.shape}"))
        if self.finite and not np.all(np.isfinite(arr)):
            raise self.fail(name, _Rendered("an array with non-finite values"))
        return arr

    def invalid_examples(self) -> list[Any]:
        ok = [d if d is not None else max(self.min_len, 2) for d in self.shape]
        out: list[Any] = ["x", None, np.zeros([2, 2, *ok]), np.zeros(ok[:-1]) if ok[1:] else 1.0]
        if any(d is not None for d in self.shape):
            out.append(np.zeros([d + 1 for d in ok]))
        if self.min_len > 1:
            out.append(np.zeros([self.min_len - 1, *ok[1:]]))
        if self.finite:
            bad = np.zeros(ok)
            bad.flat[0] = math.nan
            out.append(bad)
        out.append(np.full(ok, "a"))
        return out


@dataclass(frozen=True)
class Covariance(Constraint):
    """A ``size × size`` covariance: finite, symmetric, positive (semi)definite.

    Symmetry is checked to ``1e-12`` relative to the largest entry; definiteness
    by Cholesky (``definite="positive"``) or by the smallest eigenvalue being
    ≥ ``−1e-12·max|λ|`` (``"semi"``).
    """

    size: int
    definite: Literal["positive", "semi"] = "positive"

    def describe(self) -> str:
        kind = "positive definite" if self.definite == "positive" else "positive semidefinite"
        return f"a symmetric {kind} {self.size}×{self.size} matrix of finite floats"

    def check(self, name: str, value: Any) -> np.ndarray:
        try:
            arr = Array((self.size, self.size)).check(name, value)
        except ConfigError:
            raise self.fail(name, value) from None
        scale = float(np.max(np.abs(arr))) or 1.0
        if np.max(np.abs(arr - arr.T)) > 1e-12 * scale:
            raise self.fail(name, _Rendered("a non-symmetric matrix"))
        if self.definite == "positive":
            try:
                np.linalg.cholesky(arr)
            except np.linalg.LinAlgError:
                raise self.fail(
                    name, _Rendered("a matrix that is not positive definite")
                ) from None
        else:
            eig = np.linalg.eigvalsh(arr)
            if eig[0] < -1e-12 * max(float(np.max(np.abs(eig))), 1e-300):
                raise self.fail(name, _Rendered("a matrix with a negative eigenvalue"))
        return arr

    def invalid_examples(self) -> list[Any]:
        n = self.size
        asym = np.eye(n)
        asym[0, -1] = 0.5
        negative = np.eye(n)
        negative[-1, -1] = -1.0
        nan = np.eye(n)
        nan[0, 0] = math.nan
        out: list[Any] = ["x", np.eye(n + 1), np.ones(n), asym, negative, nan]
        if self.definite == "positive":
            out.append(np.zeros((n, n)))
        return out


@dataclass(frozen=True)
class _Any(Constraint):
    """Any value (declared explicitly, so a reader sees the argument was considered)."""

    def describe(self) -> str:
        return "any value"

    def check(self, name: str, value: Any) -> Any:
        return value

    def invalid_examples(self) -> list[Any]:
        return []


#: The constraint of an argument that takes any value (e.g. data to serialise).
ANY = _Any()

_P = ParamSpec("_P")
_R = TypeVar("_R")


def checked(**constraints: Constraint) -> Callable[[Callable[_P, _R]], Callable[_P, _R]]:
    """Validate a public function's arguments against declared constraints.

    Every argument passed is checked before the function runs, and the
    normalised value (a float for an int, an array for a list) is what the
    function receives; defaults are not checked. A bad value raises
    :class:`~depth_design.core.errors.ConfigError` naming the function, the
    argument, what is allowed and the value; an unknown keyword raises
    ``TypeError`` as Python does. The declarations are kept on the function as
    ``__constraints__`` so the tests can generate invalid values from them.

    Examples
    --------
    >>> @checked(ts=Interval(0.0, None, "neither"))
    ... def half(ts: float) -> float:
    ...     return ts / 2
    >>> half(1)
    0.5
    >>> half(-1.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: half: ts must be a float in the range (0, inf); got -1.0
    >>> half(tss=1.0)
    Traceback (most recent call last):
    ...
    TypeError: half() got an unexpected keyword argument 'tss'
    """

    def decorate(func: Callable[_P, _R]) -> Callable[_P, _R]:
        sig = inspect.signature(func)
        unknown = set(constraints) - set(sig.parameters)
        if unknown:
            raise TypeError(f"{func.__qualname__} has no argument(s) {sorted(unknown)}")
        label = func.__name__
        keywords = {
            n
            for n, p in sig.parameters.items()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
        }
        takes_any_keyword = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())

        @functools.wraps(func)
        def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
            if not takes_any_keyword:
                for key in kwargs:
                    if key not in keywords:  # reported first, as Python does
                        raise TypeError(f"{label}() got an unexpected keyword argument {key!r}")
            try:
                bound = sig.bind(*args, **kwargs)
            except TypeError as exc:
                raise TypeError(f"{label}() {exc}") from None
            for name, constraint in constraints.items():
                if name in bound.arguments:
                    bound.arguments[name] = constraint.check(
                        f"{label}: {name}", bound.arguments[name]
                    )
            return func(*bound.args, **bound.kwargs)

        wrapper.__constraints__ = dict(constraints)  # type: ignore[attr-defined]
        return wrapper

    return decorate
