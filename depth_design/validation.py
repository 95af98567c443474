"""Constraints on parameter values, declared as data.

Each dataclass field of the configuration carries a constraint in its
metadata (``field(metadata={"constraint": Interval(0, None, "neither")})``).
The same declarations validate values at construction and generate invalid
values for the tests, so no key can be left out of either.

Messages have one form: ``section.key must be <what is allowed>; got <value>``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from .errors import ConfigError

__all__ = [
    "Constraint",
    "Events",
    "IntInterval",
    "Interval",
    "OneOf",
    "OptionalInterval",
    "Vector",
    "validate_dataclass",
]

Closed = Literal["both", "left", "right", "neither"]


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return repr(value) if not isinstance(value, float) else f"{value!r}"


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


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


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
        if not _is_real(value) or not math.isfinite(value) or not self.contains(float(value)):
            raise self.fail(name, value)
        return float(value)

    def invalid_examples(self) -> list[Any]:
        out: list[Any] = ["1.0", None, True, math.nan, math.inf, [1.0]]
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
        if not all(
            _is_real(v) and math.isfinite(v) and self.element.contains(float(v)) for v in value
        ):
            raise self.fail(name, tuple(value))
        return tuple(float(v) for v in value)

    def invalid_examples(self) -> list[Any]:
        ok = self._valid_element()
        out: list[Any] = [ok, [ok] * (self.length + 1), [ok] * (self.length - 1), "x"]
        out.append([ok] * (self.length - 1) + [math.nan])
        out.append([ok] * (self.length - 1) + ["1"])
        for bad in self.element.invalid_examples():
            if _is_real(bad) and not isinstance(bad, bool) and math.isfinite(bad):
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
        if isinstance(value, str) or not isinstance(value, Sequence):
            raise self.fail(name, value)
        rows: list[tuple[float, ...]] = []
        for row in value:
            if (
                isinstance(row, str)
                or not isinstance(row, Sequence)
                or len(row) != self.width
                or not all(_is_real(v) and math.isfinite(v) for v in row)
            ):
                raise self.fail(name, value)
            rows.append(tuple(float(v) for v in row))
        for i, row in enumerate(rows):
            if row[0] < 0:
                raise self.fail(name, tuple(rows))
            if self.width == 3 and row[1] <= row[0]:
                raise self.fail(name, tuple(rows))
            if i and row[0] < rows[i - 1][self.width - 2 if self.width == 3 else 0]:
                raise self.fail(name, tuple(rows))
        return tuple(rows)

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
