"""What a tuned design must meet on every loop: :class:`MarginRequirements`.

Each loop of :data:`LOOPS` must be stable, have its nearest upper gain margin
≥ ``min_gm_db`` and, where it has a lower one, its nearest lower gain margin
≤ ``−min_gm_db``, a phase margin ≥ ``min_pm_deg`` and, optionally, ``Ms ≤ max_ms``
and a disk margin ≥ ``min_disk_margin``. :func:`criteria` gives each as a
violation (≤ 0 when met), the form the tuner's constraints take.

Examples
--------
>>> req = MarginRequirements(min_gm_db=6.0, min_pm_deg=45.0)
>>> req.describe()
'GM ≥ 6 dB both ways, PM ≥ 45° on every loop (continuous, discrete, estimator_loop)'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..analysis.margins import LoopMargins
from ..core.validation import Interval, OptionalInterval
from ..system.loops import LOOP_KEYS

__all__ = [
    "LOOPS",
    "InfeasibleTuningError",
    "MarginRequirements",
    "criteria",
    "criteria_names",
]

#: The loops every design is constrained and reported on.
LOOPS = LOOP_KEYS
_BIG = 1e6


class InfeasibleTuningError(ValueError):
    """No design within the search bounds meets the margin constraints.

    The message is one line naming the requirement and the closest candidate's
    worst shortfall; ``depth-design tune`` prints it and exits 1.
    """


@dataclass(frozen=True)
class MarginRequirements:
    """What every loop must meet.

    Attributes
    ----------
    min_gm_db : float
        Smallest gain margin both ways [dB]: upper ≥ ``min_gm_db``, lower (where
        the loop has one) ≤ ``−min_gm_db``.
    min_pm_deg : float
        Smallest phase margin [deg], in [0, 180).
    max_ms : float or None
        Largest peak sensitivity ``Ms``, ≥ 1 (``None``: not constrained).
    min_disk_margin : float or None
        Smallest balanced disk margin ``α``, in (0, 2] (``None``: not constrained).

    Examples
    --------
    >>> MarginRequirements(min_pm_deg=190.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: tune: min_pm_deg must be a float in the range ...
    """

    min_gm_db: float = 6.0
    min_pm_deg: float = 45.0
    max_ms: float | None = None
    min_disk_margin: float | None = None

    def __post_init__(self) -> None:
        checks = {
            "min_gm_db": Interval(0.0, None, "left"),
            "min_pm_deg": Interval(0.0, 180.0, "left"),
            "max_ms": OptionalInterval(1.0, None, "left"),
            "min_disk_margin": OptionalInterval(0.0, 2.0, "right"),
        }
        for name, constraint in checks.items():
            object.__setattr__(self, name, constraint.check(f"tune: {name}", getattr(self, name)))

    def describe(self) -> str:
        """One line: ``GM ≥ 6 dB both ways, PM ≥ 45°`` and the optional bounds."""
        parts = [f"GM ≥ {self.min_gm_db:g} dB both ways", f"PM ≥ {self.min_pm_deg:g}°"]
        if self.max_ms is not None:
            parts.append(f"Ms ≤ {self.max_ms:g}")
        if self.min_disk_margin is not None:
            parts.append(f"disk margin ≥ {self.min_disk_margin:g}")
        return ", ".join(parts) + " on every loop (" + ", ".join(LOOPS) + ")"

    def to_dict(self) -> dict[str, Any]:
        return {
            "min_gm_db": self.min_gm_db,
            "min_pm_deg": self.min_pm_deg,
            "max_ms": self.max_ms,
            "min_disk_margin": self.min_disk_margin,
            "loops": list(LOOPS),
        }

    def shortfalls(self, margins: dict[str, LoopMargins]) -> list[tuple[float, str]]:
        """``(amount, text)`` for every criterion a loop misses (amount > 0), worst first."""
        out: list[tuple[float, str]] = []
        for key in LOOPS:
            for amount, text in criteria(margins[key], self):
                if amount > 0:
                    out.append((amount, f"{key}: {text}"))
        return sorted(out, key=lambda a: -a[0])


def criteria(m: LoopMargins, req: MarginRequirements) -> list[tuple[float, str]]:
    """Each criterion as ``(violation, text)``; violation ≤ 0 when met (finite, clipped)."""
    idx = m.stability_index
    stab = (idx - 1.0) if m.dt is not None else idx
    rows = [
        (stab + 1e-9, f"closed loop unstable (pole index {idx:.4g})"),
        (req.min_gm_db - m.gm_upper_db, f"upper GM {m.gm_upper_db:.2f} dB < {req.min_gm_db:g} dB"),
        (
            m.gm_lower_db + req.min_gm_db,
            f"lower GM {m.gm_lower_db:.2f} dB > −{req.min_gm_db:g} dB",
        ),
        (req.min_pm_deg - m.pm_deg, f"PM {m.pm_deg:.2f}° < {req.min_pm_deg:g}°"),
    ]
    if req.max_ms is not None:
        rows.append((m.ms - req.max_ms, f"Ms {m.ms:.3f} > {req.max_ms:g}"))
    if req.min_disk_margin is not None:
        rows.append(
            (req.min_disk_margin - m.disk_margin, f"disk margin {m.disk_margin:.3f} < "
             f"{req.min_disk_margin:g}")
        )  # fmt: skip
    out = []
    for v, text in rows:
        v = float(v)
        v = _BIG if math.isnan(v) else min(max(v, -_BIG), _BIG)
        out.append((v, text))
    return out


def criteria_names(req: MarginRequirements) -> list[str]:
    """The names of the constraints :func:`criteria` gives, in its order."""
    names = ["stable", "gm_upper", "gm_lower", "pm"]
    if req.max_ms is not None:
        names.append("ms")
    if req.min_disk_margin is not None:
        names.append("disk")
    return names
