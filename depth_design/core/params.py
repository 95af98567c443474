"""The dataclass field of a parameter: its default, its constraint, its unit and its doc.

Every parameter section (``[vehicle]``, ``[controller]``, ``[cascade]``, …) is a
frozen dataclass whose fields are made with :func:`param`; the constraint in
each field's metadata validates the value at construction
(:func:`~depth_design.core.validation.validate_dataclass`) and generates the
invalid values of the tests, and the unit and doc feed the configuration
reference of the documentation.

Examples
--------
>>> from dataclasses import dataclass, fields
>>> from depth_design.core.validation import Interval, validate_dataclass
>>> @dataclass(frozen=True)
... class Tank:
...     level: float = param(1.0, Interval(0.0, None, "left"), "water level", "m")
...     def __post_init__(self) -> None:
...         validate_dataclass(self, "tank")
>>> fields(Tank)[0].metadata["unit"]
'm'
>>> Tank(level=-1.0)
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: tank.level must be a float in the range [0, inf); got -1.0
"""

from __future__ import annotations

from dataclasses import field
from typing import Any

__all__ = ["param"]


def param(default: Any, constraint: Any, doc: str, unit: str = "") -> Any:
    """A dataclass field with its constraint, unit and one-line doc in its metadata.

    A tuple or list default becomes a ``default_factory`` returning that tuple.
    """
    meta = {"constraint": constraint, "doc": doc, "unit": unit}
    if isinstance(default, tuple | list):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)
