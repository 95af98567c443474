"""What the package's result records share: their JSON form, and their truth as verdicts.

* :class:`Record` — a frozen dataclass whose ``to_dict()`` is its fields by name
  (:func:`dataclasses.asdict`), the form ``--json`` and the written files take;
* :class:`Verdict` — a pass/fail result, true when it passed, so that
  ``assert result`` in a user's own test suite fails when the result does;
* :func:`json_number` — a figure as JSON writes it: ``None`` where it is not finite
  (an infinite margin, a diverged run's error), since JSON has no ``inf`` or ``NaN``.

The two classes are mixins for dataclasses and hold no fields of their own.

Examples
--------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Check(Record, Verdict):
...     value: float
...     passed: bool
>>> Check(1.5, False).to_dict(), bool(Check(1.5, False)), bool(Check(2.0, True))
({'value': 1.5, 'passed': False}, False, True)
>>> json_number(2.5), json_number(float("inf")), json_number(None)
(2.5, None, None)
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

__all__ = ["Record", "Verdict", "json_number"]


class Record:
    """A dataclass whose :meth:`to_dict` is its fields by name, nested records as dicts."""

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (:func:`dataclasses.asdict`)."""
        return asdict(self)  # type: ignore[call-overload]


class Verdict:
    """A pass/fail result with a ``passed`` field or property: true when it passed."""

    if TYPE_CHECKING:  # what a verdict has; each result defines it, as a field or a property

        @property
        def passed(self) -> bool: ...

    def __bool__(self) -> bool:
        return bool(self.passed)


def json_number(x: float | None) -> float | None:
    """``x`` as a JSON number: ``None`` when it is None or not finite."""
    return None if x is None or not math.isfinite(x) else float(x)
