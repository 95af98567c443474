"""Parameter ranges written ``name=±X%`` or ``name=±X``: :class:`RangeItem`, :func:`range_items`.

One syntax for every option that names parameters with a half-width around their
nominal values: ``montecarlo --vary`` (the box a campaign samples) and
``margins --uncertain`` / ``tune --uncertain`` (the box a worst case is sought
over). ``±`` may be written ``+-`` or ``+/-``; ``%`` makes the width relative to
the nominal value, without it the width is in the parameter's unit. Which names
are allowed, and whether a range stays valid, is for the caller to say.

Examples
--------
>>> [i.describe() for i in range_items("u0=±10%, a2=+-20%,kd=±0.05", "--vary")]
['u0=±10%', 'a2=±20%', 'kd=±0.05']
>>> range_items("u0=10%", "--uncertain")
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: --uncertain item 'u0=10%' must look like 'name=±10%' ...
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from .errors import ConfigError

__all__ = ["RangeItem", "range_items"]

_ITEM = re.compile(
    r"^\s*(?P<name>[A-Za-z_0-9]+)\s*=\s*(?:±|\+-|\+/-)\s*(?P<num>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"
    r"\s*(?P<pct>%?)\s*$"
)


@dataclass(frozen=True)
class RangeItem:
    """One parameter's range: ``± half_width`` around its nominal value (× nominal if
    ``relative``)."""

    name: str
    half_width: float
    relative: bool
    #: The item as written (for messages).
    text: str = field(default="", compare=False, repr=False)

    def describe(self) -> str:
        return (
            f"{self.name}=±{self.half_width * 100:g}%"
            if self.relative
            else (f"{self.name}=±{self.half_width:g}")
        )

    def bounds(self, nominal: float, scale: float = 1.0) -> tuple[float, float]:
        """``(lo, hi)`` around ``nominal``, the half-width multiplied by ``scale``.

        Examples
        --------
        >>> RangeItem("a2", 0.2, True).bounds(1.2)
        (0.96, 1.44)
        """
        half = (abs(nominal) * self.half_width if self.relative else self.half_width) * scale
        return nominal - half, nominal + half


def range_items(spec: str | None, option: str) -> tuple[RangeItem, ...]:
    """Parse comma-separated ``name=±X%`` / ``name=±X`` items (names not checked).

    Parameters
    ----------
    spec : str or None
        The items; ``None`` or ``""`` gives none.
    option : str
        The option's name, for the messages (``"--vary"``).

    Raises
    ------
    ConfigError
        Naming the item, on a malformed item, a repeated parameter or a zero width.
    """
    if spec is None or not spec.strip():
        return ()
    items: list[RangeItem] = []
    for raw in spec.split(","):
        m = _ITEM.match(raw)
        if m is None:
            raise ConfigError(
                f"{option} item {raw.strip()!r} must look like 'name=±10%' or 'name=±0.5'"
            )
        name, num, pct = m["name"], float(m["num"]), m["pct"] == "%"
        if any(i.name == name for i in items):
            raise ConfigError(f"{option} item {raw.strip()!r} repeats the parameter {name!r}")
        width = num / 100 if pct else num
        if not (math.isfinite(width) and width > 0):
            raise ConfigError(f"{option} item {raw.strip()!r} must have a width > 0; got {num!r}")
        items.append(RangeItem(name, width, pct, raw.strip()))
    return tuple(items)
