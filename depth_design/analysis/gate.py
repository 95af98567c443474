"""The CI gate: every loop stable and inside its margin requirements, with a JUnit XML report.

Criteria, for each loop (``continuous``, ``discrete``, ``estimator_loop``), against
:class:`~.requirements.MarginRequirements` and judged by its evaluator
(:func:`~.requirements.margin_shortfalls`):

``stable``
    the closed loop is stable (checked first; the margins of an unstable loop
    cannot pass, whatever their values);
``gain_margin``
    ``min |GM_dB| ≥ min_gm_db`` over every phase crossover: the gain may rise
    by ``min_gm_db`` (the nearest upper margin) and, where the loop has a lower
    margin, fall by as much;
``phase_margin``
    ``|PM| ≥ min_pm_deg`` at the critical gain crossover (the smallest ``|PM|``);
``peak_sensitivity``
    ``Ms ≤ max_ms``, when a bound is given;
``disk_margin``
    ``α ≥ min_disk_margin``, when a threshold is given.

A :class:`GateResult` is a verdict: true when every criterion passed, and its
``str`` is what ``depth-design margins --check`` prints.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.analysis import continuous_loop, loop_margins
>>> result = check_margins({"continuous": loop_margins(continuous_loop(Config()))})
>>> bool(result)
False
>>> print(result.failures[0].message)
continuous: stable FAILED: closed loop unstable (largest Re(p) = 1.273, needs Re(p) < 0)
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core.files import write_text_atomic
from ..core.records import Verdict, json_number
from . import tables
from .requirements import MarginRequirements, margin_shortfalls

if TYPE_CHECKING:
    from .margins import LoopMargins

__all__ = ["CriterionResult", "GateResult", "GateThresholds", "check_margins", "junit_error_xml"]


class GateThresholds(MarginRequirements):
    """The margin requirements under the gate's name: the same fields, defaults, ranges
    and evaluator; a bad value's error names the field ``gate.<field>``.

    Examples
    --------
    >>> GateThresholds(min_gm_db=-3.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: gate.min_gm_db must be a float in the range [0, inf)...
    """

    section = "gate"


@dataclass(frozen=True)
class CriterionResult(Verdict):
    """One criterion on one loop.

    Attributes
    ----------
    loop : str
        The loop's key (``continuous``, ``discrete``, ``estimator_loop``).
    criterion : str
        ``stable``, ``gain_margin``, ``phase_margin``, ``peak_sensitivity`` or
        ``disk_margin``.
    passed : bool
        Whether it is met.
    value : float or None
        The measured value (dB, deg, α; for ``stable`` the largest ``Re(p)`` or ``|p|``).
    threshold : float or None
        The threshold it is compared with (for ``stable``: 0, or 1 for a discrete loop).
    shortfall : float
        By how much it misses (``threshold − value``; for ``stable`` how far the worst
        pole lies past the bound), 0 when met, ``inf`` for a margin of an unstable
        loop (meaningless).
    message : str
        One line saying what was checked and the outcome.
    signed : float or None
        The value as a table shows it: for ``gain_margin`` the critical crossing's
        signed margin (negative: the gain must fall by that much, or the loop is past
        instability), whose magnitude ``value`` is; otherwise ``value``.
    """

    loop: str
    criterion: str
    passed: bool
    value: float | None
    threshold: float | None
    shortfall: float
    message: str
    signed: float | None = None

    @property
    def shown(self) -> float | None:
        """:attr:`signed` when set, else :attr:`value`."""
        return self.value if self.signed is None else self.signed

    def __str__(self) -> str:
        return self.message

    def to_dict(self) -> dict[str, Any]:
        return {
            "loop": self.loop,
            "criterion": self.criterion,
            "passed": self.passed,
            "value": json_number(self.value),
            "threshold": self.threshold,
            "shortfall": json_number(self.shortfall),
            "message": self.message,
        }


@dataclass(frozen=True)
class GateResult(Verdict):
    """Every criterion on every loop.

    Attributes
    ----------
    checks : tuple of CriterionResult
        In loop order, each loop's criteria in the order stable, gain, phase, peak
        sensitivity, disk.
    thresholds : MarginRequirements
        What was checked against.

    A result is true when every criterion passed (``assert design.check()`` fails for a
    design that does not), and its ``str`` is :meth:`summary`, what
    ``depth-design margins --check`` prints.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> from depth_design.analysis import continuous_loop, loop_margins
    >>> result = check_margins({"continuous": loop_margins(continuous_loop(Config()))})
    >>> bool(result), result.passed
    (False, False)
    >>> print(result)  # doctest: +ELLIPSIS
    gate: FAILED (3 checks, 3 failed)
      continuous: stable FAILED: closed loop unstable (largest Re(p) = 1.273, needs Re(p) < 0)
      continuous: gain_margin FAILED: ...
    """

    checks: tuple[CriterionResult, ...]
    thresholds: MarginRequirements = field(default_factory=GateThresholds)

    @property
    def passed(self) -> bool:
        """Every criterion passed."""
        return all(c.passed for c in self.checks)

    def __str__(self) -> str:
        return self.summary()

    @property
    def failures(self) -> tuple[CriterionResult, ...]:
        return tuple(c for c in self.checks if not c.passed)

    def _repr_html_(self) -> str:
        return tables.gate_html(self)

    def summary(self) -> str:
        """``gate: PASSED`` or ``gate: FAILED`` and one line per failed criterion
        (:func:`~.tables.gate_summary`)."""
        return tables.gate_summary(self)

    def to_dict(self) -> dict[str, Any]:
        """``passed``, the thresholds (``max_ms`` only when it is bounded), every check
        and the failures' messages."""
        t = self.thresholds
        thresholds: dict[str, Any] = {"min_gm_db": t.min_gm_db, "min_pm_deg": t.min_pm_deg}
        if t.max_ms is not None:
            thresholds["max_ms"] = t.max_ms
        thresholds["min_disk_margin"] = t.min_disk_margin
        return {
            "passed": self.passed,
            "thresholds": thresholds,
            "checks": [c.to_dict() for c in self.checks],
            "failures": [c.message for c in self.failures],
        }

    def to_junit_xml(self, suite: str = "depth-design margins") -> str:
        """A JUnit XML report: one ``testcase`` per loop × criterion.

        Examples
        --------
        >>> from depth_design.config import Config
        >>> from depth_design.analysis import continuous_loop, loop_margins
        >>> xml = check_margins({"continuous": loop_margins(continuous_loop(Config()))}
        ...                     ).to_junit_xml()
        >>> xml.count("<testcase"), xml.count("<failure")
        (3, 3)
        """
        root = ET.Element("testsuites", name=suite)
        ts = ET.SubElement(
            root,
            "testsuite",
            name=suite,
            tests=str(len(self.checks)),
            failures=str(len(self.failures)),
            errors="0",
            skipped="0",
        )
        for c in self.checks:
            case = ET.SubElement(
                ts, "testcase", classname=f"margins.{c.loop}", name=c.criterion, time="0"
            )
            if not c.passed:
                fail = ET.SubElement(case, "failure", message=c.message, type="MarginFailure")
                fail.text = (
                    f"value: {_text(c.value)}\nthreshold: {_text(c.threshold)}\n"
                    f"shortfall: {_text(c.shortfall)}\n"
                )
            else:
                ET.SubElement(case, "system-out").text = c.message
        ET.indent(root)
        return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, "unicode") + "\n"

    def write_junit(self, path: str | Path) -> None:
        """Write :meth:`to_junit_xml` to ``path`` whole."""
        write_text_atomic(Path(path), self.to_junit_xml())


def junit_error_xml(message: str, suite: str = "depth-design margins") -> str:
    """A JUnit XML report of a gate that could not run (bad input): one test case in error.

    Examples
    --------
    >>> xml = junit_error_xml("controller.kp must be a float; got 'x'")
    >>> 'errors="1"' in xml and "<error" in xml
    True
    """
    root = ET.Element("testsuites", name=suite)
    ts = ET.SubElement(
        root, "testsuite", name=suite, tests="1", failures="0", errors="1", skipped="0"
    )
    case = ET.SubElement(
        ts, "testcase", classname="margins.config", name="configuration", time="0"
    )
    err = ET.SubElement(case, "error", message=message, type="ConfigError")
    err.text = message
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def _text(x: float | None) -> str:
    return "none" if x is None else f"{x:.6g}"


def _threshold_check(
    key: str,
    criterion: str,
    stable: bool,
    shortfall: float,
    recorded: float,
    threshold: float,
    unit: str,
    measured: str,
    needs: str,
) -> CriterionResult:
    """One margin criterion: passes when the loop is stable and ``shortfall ≤ 0``.

    The shortfall reported is the evaluator's, 0 when met and infinite for an
    unstable loop (whose margins are meaningless).
    """
    ok = stable and shortfall <= 0
    short = 0.0 if ok else (math.inf if not stable else shortfall)
    msg = (
        f"{key}: {criterion} {'ok' if ok else 'FAILED'}: {measured}, needs {needs}"
        + ("" if ok or not stable else f", short by {short:.3g}{unit}")
        + ("" if stable else " (closed loop unstable: the margin is meaningless)")
    )
    return CriterionResult(key, criterion, ok, recorded, threshold, short, msg)


def _loop_checks(key: str, m: LoopMargins, t: MarginRequirements) -> list[CriterionResult]:
    out = []
    index = m.stability_index
    what = "|p|" if m.dt is not None else "Re(p)"
    bound = 1.0 if m.dt is not None else 0.0
    need = f"needs {what} < {bound:g}"
    s = margin_shortfalls(
        t, stability_excess=index - bound, gm_upper_db=m.gm_upper_db,
        gm_lower_db=m.gm_lower_db, pm_deg=abs(m.pm_deg), ms=m.ms, disk_margin=m.disk_margin,
    )  # fmt: skip
    if m.stable:
        out.append(
            CriterionResult(
                key,
                "stable",
                True,
                index,
                bound,
                0.0,
                f"{key}: stable ok (largest {what} = {index:.4g}, {need})",
            )
        )
    else:
        out.append(
            CriterionResult(
                key,
                "stable",
                False,
                index,
                bound,
                s.stable,
                f"{key}: stable FAILED: closed loop unstable (largest {what} "
                f"= {index:.4g}, {need})",
            )
        )
    gm = m.gm_min_abs_db
    gain = _threshold_check(
        key, "gain_margin", m.stable, float(s.gain), gm, t.min_gm_db, " dB",
        f"min |GM| = {_fmt(gm, ' dB')} (GM {_fmt(m.gm_db, ' dB')} at {m.wpc_rad_s:.4g} rad/s)",
        f"≥ {t.min_gm_db:g} dB",
    )  # fmt: skip
    out.append(replace(gain, signed=m.gm_db))
    out.append(
        _threshold_check(
            key, "phase_margin", m.stable, s.pm, m.pm_deg, t.min_pm_deg, "°",
            f"PM = {_fmt(m.pm_deg, '°')} at {m.wgc_rad_s:.4g} rad/s",
            f"|PM| ≥ {t.min_pm_deg:g}°",
        )
    )  # fmt: skip
    if t.max_ms is not None:
        out.append(
            _threshold_check(
                key, "peak_sensitivity", m.stable, s.ms, m.ms, t.max_ms, "",
                f"Ms = {m.ms:.4g}", f"≤ {t.max_ms:g}",
            )
        )  # fmt: skip
    if t.min_disk_margin is not None:
        dm = m.disk_margin
        out.append(
            _threshold_check(
                key, "disk_margin", m.stable, s.disk, dm, t.min_disk_margin, "",
                f"α = {dm:.4g}", f"≥ {t.min_disk_margin:g}",
            )
        )  # fmt: skip
    return out


def _fmt(x: float, unit: str) -> str:
    return ("∞" if x > 0 else "−∞") if math.isinf(x) else f"{x:.4g}{unit}"


def check_margins(
    margins: Mapping[str, LoopMargins], thresholds: MarginRequirements | None = None
) -> GateResult:
    """Check every loop against the requirements.

    Parameters
    ----------
    margins : mapping of str to LoopMargins
        The loops to check, by key (their order is kept).
    thresholds : MarginRequirements, optional
        Default ``GateThresholds()``: GM ≥ 6 dB, PM ≥ 45°, Ms and the disk margin not
        bounded.

    Returns
    -------
    GateResult
        True when every loop passed.

    Examples
    --------
    >>> from depth_design.config import load_config
    >>> from depth_design.analysis.summary import design_margins
    >>> passing = check_margins(design_margins(load_config("examples/passing_pid.toml")))
    >>> bool(passing), len(passing.checks)
    (True, 9)
    """
    t = thresholds or GateThresholds()
    checks: list[CriterionResult] = []
    for key, m in margins.items():
        checks.extend(_loop_checks(key, m, t))
    return GateResult(checks=tuple(checks), thresholds=t)
