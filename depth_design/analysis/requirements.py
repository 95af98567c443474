"""What every loop must meet, and by how much a loop misses it.

:class:`MarginRequirements` is the one statement of the margin requirements — the
closed loop stable, the gain margin both ways, the phase margin and, optionally,
the peak sensitivity ``Ms`` and the balanced disk margin ``α`` — with their
defaults (:data:`DEFAULT_MIN_GM_DB`, :data:`DEFAULT_MIN_PM_DEG`). The CI gate
(:mod:`.gate`), the worst case over a box (:mod:`.worst_case`), the tuner's
constraints and its robust rounds (:mod:`depth_design.tuning`) all take it; the
time-domain requirements of a tuned design are
:class:`~depth_design.tuning.requirements.StepRequirements`, found beside it in
:mod:`depth_design.tuning.requirements`.

:func:`margin_shortfalls` is the one evaluator: given a loop's measured figures (one
loop or a whole stack, as floats or arrays) it gives by how much each requirement is
missed, ``> 0`` missed and ``≤ 0`` met:

========== =============================================
stable     ``index − bound`` (the largest ``Re p`` against 0, ``|p|`` against 1)
gm_upper   ``min_gm_db − GM_upper``
gm_lower   ``GM_lower + min_gm_db``
pm         ``min_pm_deg − PM``
ms         ``Ms − max_ms`` (when bounded)
disk       ``min_disk_margin − α`` (when bounded)
========== =============================================

The gate's one gain criterion is the worse of the two gain rows
(:attr:`Shortfalls.gain`: ``min_gm_db − min |GM|``). :func:`criteria` and
:func:`stacked_criteria` give the rows as the tuner's constraints, finite and
clipped to ``±1e6``, for one loop and for a stack.

Examples
--------
>>> req = MarginRequirements()
>>> req.describe()
'GM ≥ 6 dB both ways, PM ≥ 45° on every loop (continuous, discrete, estimator_loop)'
>>> s = margin_shortfalls(req, stability_excess=-0.1, gm_upper_db=9.0, gm_lower_db=-4.0,
...                       pm_deg=50.0)
>>> float(s.gm_upper), float(s.gm_lower), float(s.gain), float(s.pm)
(-3.0, 2.0, 2.0, -5.0)
>>> MarginRequirements(min_disk_margin=2.5)
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: requirements.min_disk_margin must be unset or a float in ...
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..core.params import param
from ..core.validation import Interval, OptionalInterval, validate_dataclass

if TYPE_CHECKING:
    from collections.abc import Mapping

    from .margins import LoopMargins
    from .stacked_margins import StackedMargins
    from .worst_case import WorstCase

__all__ = [
    "DEFAULT_MIN_GM_DB",
    "DEFAULT_MIN_PM_DEG",
    "MarginRequirements",
    "Shortfalls",
    "clipped",
    "criteria",
    "criteria_names",
    "loop_shortfalls",
    "margin_shortfalls",
    "stacked_criteria",
    "worst_shortfalls",
]

#: The smallest gain margin asked of every loop by default, both ways [dB].
DEFAULT_MIN_GM_DB = 6.0
#: The smallest phase margin asked of every loop by default [deg].
DEFAULT_MIN_PM_DEG = 45.0
#: How far a constraint value is clipped either way (and what NaN counts as).
_BIG = 1e6
#: The tuner's stability row asks for a pole index this far inside its bound.
_STRICT = 1e-9


@dataclass(frozen=True)
class MarginRequirements:
    """What every loop must meet: stable in closed loop, and its margins.

    Attributes
    ----------
    min_gm_db : float
        Smallest gain margin both ways [dB], ≥ 0 (default :data:`DEFAULT_MIN_GM_DB`):
        the nearest upper margin ≥ ``min_gm_db`` and, where the loop has a lower
        one, the nearest lower margin ≤ ``−min_gm_db``.
    min_pm_deg : float
        Smallest phase margin [deg], in [0, 180) (default :data:`DEFAULT_MIN_PM_DEG`).
    max_ms : float or None
        Largest peak sensitivity ``Ms = max |1/(1 + L)|``, ≥ 1 (``None``, the default:
        not bounded; ``Ms < 1`` is out of reach of any loop of relative degree ≥ 1).
    min_disk_margin : float or None
        Smallest balanced disk margin ``α``, in [0, 2] (``None``, the default: not
        bounded). The range is the range of ``α`` itself: ``α = 1/‖S − 1/2‖∞`` is
        ≥ 0, and ≤ 2 because ``S → 1`` at high frequency for a strictly proper loop;
        both ends are reached (``α = 2`` by a loop whose Nyquist curve keeps to
        ``Re L ≥ 0``, an integrator ``k/s``), so both are allowed as thresholds.

    Examples
    --------
    >>> MarginRequirements(min_gm_db=10.0, max_ms=1.6).describe()
    'GM ≥ 10 dB both ways, PM ≥ 45°, Ms ≤ 1.6 on every loop (continuous, discrete, estimator_loop)'
    >>> MarginRequirements(min_pm_deg=190.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: requirements.min_pm_deg must be a float in the range ...
    """

    min_gm_db: float = param(
        DEFAULT_MIN_GM_DB, Interval(0.0, None, "left"), "smallest gain margin, both ways", "dB"
    )
    min_pm_deg: float = param(
        DEFAULT_MIN_PM_DEG, Interval(0.0, 180.0, "left"), "smallest phase margin", "deg"
    )
    max_ms: float | None = param(
        None, OptionalInterval(1.0, None, "left"), "largest peak sensitivity Ms"
    )
    min_disk_margin: float | None = param(
        None, OptionalInterval(0.0, 2.0, "both"), "smallest balanced disk margin α"
    )

    #: What a bad value's error names the fields under (``requirements.min_gm_db``).
    section: ClassVar[str] = "requirements"

    def __post_init__(self) -> None:
        validate_dataclass(self, self.section)

    def describe(self) -> str:
        """One line: ``GM ≥ 6 dB both ways, PM ≥ 45°`` and the optional bounds."""
        parts = [f"GM ≥ {self.min_gm_db:g} dB both ways", f"PM ≥ {self.min_pm_deg:g}°"]
        if self.max_ms is not None:
            parts.append(f"Ms ≤ {self.max_ms:g}")
        if self.min_disk_margin is not None:
            parts.append(f"disk margin ≥ {self.min_disk_margin:g}")
        return ", ".join(parts) + " on every loop (" + ", ".join(_loops()) + ")"

    def to_dict(self) -> dict[str, Any]:
        """The four bounds and the loops they apply to."""
        return asdict(self) | {"loops": list(_loops())}

    def shortfalls(self, margins: dict[str, LoopMargins]) -> list[tuple[float, str]]:
        """``(amount, text)`` for every criterion a loop misses (amount > 0), worst first."""
        out: list[tuple[float, str]] = []
        for key in _loops():
            for amount, text in criteria(margins[key], self):
                if amount > 0:
                    out.append((amount, f"{key}: {text}"))
        return sorted(out, key=lambda a: -a[0])


@dataclass(frozen=True)
class Shortfalls:
    """By how much a loop, or each loop of a stack, misses each requirement.

    Each is a float, or an array with one entry a loop; ``> 0`` missed, ``≤ 0`` met
    (NaN where a figure is NaN: neither).

    Attributes
    ----------
    stable : float or ndarray
        ``index − bound``: the largest ``Re p`` (``|p|`` of a discrete loop) past 0 (1).
    gm_upper, gm_lower : float or ndarray
        ``min_gm_db − GM_upper`` and ``GM_lower + min_gm_db`` [dB].
    pm : float or ndarray
        ``min_pm_deg − PM`` [deg].
    ms : float or ndarray or None
        ``Ms − max_ms``; ``None`` when Ms is not bounded.
    disk : float or ndarray or None
        ``min_disk_margin − α``; ``None`` when the disk margin is not bounded.
    """

    stable: Any
    gm_upper: Any
    gm_lower: Any
    pm: Any
    ms: Any = None
    disk: Any = None

    @property
    def gain(self) -> Any:
        """The worse of the two gain rows: ``min_gm_db − min |GM|`` [dB]."""
        return np.maximum(self.gm_upper, self.gm_lower)

    def rows(self) -> list[Any]:
        """The rows in the order of :func:`criteria_names`, the tuner's constraint form:
        the stability row asks for the index ``1e-9`` inside its bound."""
        out = [self.stable + _STRICT, self.gm_upper, self.gm_lower, self.pm]
        return out + [v for v in (self.ms, self.disk) if v is not None]


def margin_shortfalls(
    req: MarginRequirements,
    *,
    stability_excess: Any,
    gm_upper_db: Any,
    gm_lower_db: Any,
    pm_deg: Any,
    ms: Any = None,
    disk_margin: Any = None,
) -> Shortfalls:
    """By how much a loop's figures (floats, or arrays one entry a loop) miss ``req``.

    Parameters
    ----------
    req : MarginRequirements
        The requirements.
    stability_excess : float or ndarray
        The pole index past its bound (largest ``Re p``, or ``|p| − 1`` of a discrete loop).
    gm_upper_db, gm_lower_db : float or ndarray
        The nearest upper (``inf`` if none) and lower (``−inf`` if none) gain margins [dB].
    pm_deg : float or ndarray
        The phase margin the requirement is held to [deg].
    ms, disk_margin : float or ndarray, optional
        Needed when ``req`` bounds them.

    Returns
    -------
    Shortfalls

    Raises
    ------
    ValueError
        When ``req`` bounds Ms or the disk margin and it is not given.

    Examples
    --------
    >>> req = MarginRequirements(min_disk_margin=0.5)
    >>> s = margin_shortfalls(req, stability_excess=np.array([-0.2, 0.1]),
    ...                       gm_upper_db=np.array([8.0, np.inf]),
    ...                       gm_lower_db=np.array([-np.inf, -3.0]),
    ...                       pm_deg=np.array([60.0, 40.0]), disk_margin=np.array([0.7, 0.3]))
    >>> [r.round(3).tolist() for r in s.rows()]
    [[-0.2, 0.1], [-2.0, -inf], [-inf, 3.0], [-15.0, 5.0], [-0.2, 0.2]]
    """
    ms_row = disk_row = None
    if req.max_ms is not None:
        if ms is None:
            raise ValueError("the requirements bound Ms: the margins must include it")
        ms_row = ms - req.max_ms
    if req.min_disk_margin is not None:
        if disk_margin is None:
            raise ValueError("the requirements bound the disk margin: the margins must "
                             "include it")  # fmt: skip
        disk_row = req.min_disk_margin - disk_margin
    return Shortfalls(
        stable=stability_excess,
        gm_upper=req.min_gm_db - gm_upper_db,
        gm_lower=gm_lower_db + req.min_gm_db,
        pm=req.min_pm_deg - pm_deg,
        ms=ms_row,
        disk=disk_row,
    )


def loop_shortfalls(m: LoopMargins | StackedMargins, req: MarginRequirements) -> Shortfalls:
    """:func:`margin_shortfalls` of a loop's margins (one loop, or a stack of loops).

    Parameters
    ----------
    m : LoopMargins or StackedMargins
        The margins (with ``Ms`` and the disk margin when ``req`` bounds them).
    req : MarginRequirements
        The requirements; the phase margin is held to them signed, as the tuner's
        constraints hold it.

    Returns
    -------
    Shortfalls

    Examples
    --------
    >>> from depth_design.analysis.summary import design_margins
    >>> from depth_design.config import load_config
    >>> m = design_margins(load_config("examples/passing_pid.toml"))["continuous"]
    >>> s = loop_shortfalls(m, MarginRequirements())
    >>> bool(s.stable < 0), bool(s.gain < 0), bool(s.pm < 0)
    (True, True, True)
    """
    idx = m.stability_index
    return margin_shortfalls(
        req, stability_excess=idx - 1.0 if m.dt is not None else idx,
        gm_upper_db=m.gm_upper_db, gm_lower_db=m.gm_lower_db, pm_deg=m.pm_deg,
        ms=m.ms, disk_margin=m.disk_margin,
    )  # fmt: skip


def worst_shortfalls(
    crits: Mapping[str, WorstCase], req: MarginRequirements, discrete: bool
) -> Shortfalls:
    """:func:`margin_shortfalls` of one loop's worst case over a box
    (:attr:`~.worst_case.WorstCaseMargins.worst`).

    Parameters
    ----------
    crits : mapping of str to WorstCase
        The loop's worst case of each criterion (``gm_db``, ``gm_lower_db``, ``pm_deg``,
        ``disk_margin``, ``stability_index``).
    req : MarginRequirements
        The requirements (``Ms`` is not sought over a box: leave it unbounded).
    discrete : bool
        Whether the loop is discrete (its pole index bound is 1).

    Returns
    -------
    Shortfalls

    Examples
    --------
    >>> from depth_design.analysis.uncertainty import UncertainBox
    >>> from depth_design.analysis.worst_case import worst_case_margins
    >>> from depth_design.config import load_config
    >>> cfg = load_config("examples/passing_pid.toml")
    >>> wc = worst_case_margins(cfg, UncertainBox.parse("b1=±20%", cfg), n_samples=0,
    ...                         scale=False, loops=["continuous"])
    >>> s = worst_shortfalls(wc.worst["continuous"], MarginRequirements(), discrete=False)
    >>> round(float(s.gm_upper), 3)  # the worst upper GM is 6.17 dB, at b1 = 3
    -0.17

    The figures are the sizes of the worst upper and lower gain margins (the lower one
    negated), the worst ``|PM|`` and the worst disk margin, each ``inf`` (``−inf`` for
    the lower gain margin) where it has no crossing or its worst plant is unstable (the
    criterion then fails as unstable, not by a shortfall), and the largest pole index
    over the box past its bound (1 for a ``discrete`` loop, else 0).
    """

    def size(criterion: str) -> float:
        w = crits[criterion]
        return math.inf if not w.stable or w.value is None else abs(w.value)

    return margin_shortfalls(
        req,
        stability_excess=crits["stability_index"].stability_index - (1.0 if discrete else 0.0),
        gm_upper_db=size("gm_db"), gm_lower_db=-size("gm_lower_db"), pm_deg=size("pm_deg"),
        disk_margin=size("disk_margin"),
    )  # fmt: skip


def criteria_names(req: MarginRequirements) -> list[str]:
    """The names of the constraints :func:`criteria` gives, in its order.

    Examples
    --------
    >>> criteria_names(MarginRequirements(min_disk_margin=0.5))
    ['stable', 'gm_upper', 'gm_lower', 'pm', 'disk']
    """
    names = ["stable", "gm_upper", "gm_lower", "pm"]
    if req.max_ms is not None:
        names.append("ms")
    if req.min_disk_margin is not None:
        names.append("disk")
    return names


def criteria(m: LoopMargins, req: MarginRequirements) -> list[tuple[float, str]]:
    """Each criterion as ``(violation, text)``; violation ≤ 0 when met (finite, clipped).

    Examples
    --------
    >>> from depth_design.analysis.summary import design_margins
    >>> from depth_design.config import Config
    >>> rows = criteria(design_margins(Config())["continuous"], MarginRequirements())
    >>> [round(v, 3) for v, _ in rows][:1], rows[0][1]
    ([1.273], 'closed loop unstable (pole index 1.273)')
    """
    s = loop_shortfalls(m, req)
    texts = [
        f"closed loop unstable (pole index {m.stability_index:.4g})",
        f"upper GM {m.gm_upper_db:.2f} dB < {req.min_gm_db:g} dB",
        f"lower GM {m.gm_lower_db:.2f} dB > −{req.min_gm_db:g} dB",
        f"PM {m.pm_deg:.2f}° < {req.min_pm_deg:g}°",
    ]
    if req.max_ms is not None:
        texts.append(f"Ms {m.ms:.3f} > {req.max_ms:g}")
    if req.min_disk_margin is not None:
        texts.append(f"disk margin {m.disk_margin:.3f} < {req.min_disk_margin:g}")
    out = []
    for v, text in zip(s.rows(), texts, strict=True):
        v = float(v)
        v = _BIG if math.isnan(v) else min(max(v, -_BIG), _BIG)
        out.append((v, text))
    return out


def stacked_criteria(m: StackedMargins, req: MarginRequirements) -> np.ndarray:
    """:func:`criteria`'s violations for every loop of a stack, shape ``(N, len(criteria))``.

    Examples
    --------
    >>> from depth_design.analysis.stacked_margins import stacked_design_margins
    >>> from depth_design.analysis.summary import design_margins
    >>> from depth_design.config import Config
    >>> req = MarginRequirements()
    >>> one = [v for v, _ in criteria(design_margins(Config())["discrete"], req)]
    >>> many = stacked_criteria(stacked_design_margins([Config()])["discrete"], req)
    >>> bool(np.allclose(many[0], one, rtol=1e-9))
    True
    """
    return clipped(np.column_stack(loop_shortfalls(m, req).rows()))


def clipped(v: Any) -> np.ndarray:
    """``v`` as floats, NaN counted as ``1e6`` and every value clipped to ``±1e6``.

    Examples
    --------
    >>> clipped([np.nan, -np.inf, 2.0]).tolist()
    [1000000.0, -1000000.0, 2.0]
    """
    v = np.asarray(v, dtype=float)
    return np.clip(np.where(np.isnan(v), _BIG, v), -_BIG, _BIG)


def _loops() -> tuple[str, ...]:
    """The loops every design is held to (imported on use: the loops' module brings in
    python-control, which the command line's parsers do not need)."""
    from ..system.loops import LOOP_KEYS

    return LOOP_KEYS
