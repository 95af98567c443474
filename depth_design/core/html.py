"""The small HTML tables that result objects show in a notebook (``_repr_html_``).

Jupyter displays an object that ends a cell with its ``_repr_html_``; the
results of depth_design (a simulation's metrics, the margins of a design's
loops, the CI gate's verdicts, a tuning result) render themselves as one table
built here: escaped text, numbers to four significant digits, right-aligned,
and a pass/fail colour where a cell says so.

Examples
--------
>>> html = html_table(["loop", "stable"], [["continuous", Mark("NO", False)]], caption="Margins")
>>> html.startswith("<table") and "NO" in html and "Margins" in html
True
>>> fmt_number(1234.5678), fmt_number(float("nan")), fmt_number(float("inf"))
('1235', '—', '∞')
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Mark", "fmt_number", "html_table"]

_STYLE = {
    True: "color:#176f2c;font-weight:600",
    False: "color:#b3261e;font-weight:600",
    None: "",
}


@dataclass(frozen=True)
class Mark:
    """A cell's text with a verdict: ``True`` (pass, green), ``False`` (fail, red), ``None``."""

    text: str
    passed: bool | None = None


def fmt_number(x: Any, digits: int = 4) -> str:
    """A number as a table shows it: four significant digits, ``—`` for NaN or None."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "—"
        if math.isinf(x):
            return "∞" if x > 0 else "−∞"
        return f"{x:.{digits}g}"
    return str(x)


def _cell(value: Any) -> str:
    if isinstance(value, Mark):
        style = _STYLE[value.passed]
        return f'<td style="{style}">{html.escape(value.text)}</td>'
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f'<td style="text-align:right">{html.escape(fmt_number(value))}</td>'
    return f"<td>{html.escape(fmt_number(value))}</td>"


def html_table(header: Sequence[str], rows: Sequence[Sequence[Any]], caption: str = "") -> str:
    """One HTML table: ``header`` then ``rows`` (numbers formatted, text escaped)."""
    out = ['<table style="border-collapse:collapse">']
    if caption:
        out.append(f'<caption style="text-align:left">{html.escape(caption)}</caption>')
    out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>")
    for row in rows:
        out.append("<tr>" + "".join(_cell(v) for v in row) + "</tr>")
    out.append("</table>")
    return "".join(out)
