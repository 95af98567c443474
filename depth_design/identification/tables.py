"""An identification's results as text tables and notebook HTML.

The estimates with their standard errors and intervals, then each output's noise,
fit and residual whiteness, as ``depth-design identify`` prints them
(:func:`identification_summary`) and as a notebook shows them
(:func:`identification_html`); a fit that is not finite is shown as ``—``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.html import Mark, fmt_number, html_table

if TYPE_CHECKING:  # pragma: no cover
    from .result import Identification

__all__ = ["identification_html", "identification_summary"]


def identification_summary(ident: Identification) -> str:
    """The tables a person reads: the estimates, then the fit of each output
    (``Identification.summary``, what ``depth-design identify`` prints)."""
    log = ident.log
    where = f" of {log.path}" if log.path else ""
    lines = [
        f"identification{where}: {log.n} samples at {log.ts:g} s, estimation "
        f"{ident.n_estimation}, validation {log.n - ident.n_estimation}; {ident._shooting()}",
        f"{'parameter':<11}{'value':>12}{'std':>11}{'95 % interval':>26}  unit",
    ]
    for name, value, std, lo, hi, unit in ident._rows():
        interval = f"[{lo:.5g}, {hi:.5g}]"
        lines.append(f"{name:<11}{value:>12.5g}{std:>11.3g}{interval:>26}  {unit}")
    lines.append(
        f"{'output':<8}{'noise std':>11}{'':7}{'fit est %':>10}{'fit val %':>10}"
        f"{'Ljung-Box p':>13}  white"
    )
    for name, sigma, unit, fe, fv, p, ok in ident._output_rows():
        lines.append(
            f"{name:<8}{sigma:>11.4g} {unit:<6}{fmt_number(fe, 4):>10}"
            f"{fmt_number(fv, 4):>10}{p:>13.3g}  {'yes' if ok else 'NO'}"
        )
    bounds = ident.info.at_bounds
    if bounds:
        lines.append(f"on a bound of [vehicle] (interval not meaningful): {', '.join(bounds)}")
    return "\n".join(lines)


def identification_html(ident: Identification) -> str:
    """The estimates and the fit of each output (``Identification._repr_html_``)."""
    params = html_table(
        ["parameter", "value", "std", "95 % low", "95 % high", "unit"],
        ident._rows(),
        caption=f"Identified parameters ({ident.log.n} samples at {ident.log.ts:g} s; "
        f"{ident._shooting()})",
    )
    outputs = html_table(
        ["output", "noise std", "unit", "fit estimation %", "fit validation %",
         "Ljung–Box p", "white"],
        [[*row[:-1], Mark("yes" if row[-1] else "NO", bool(row[-1]))]
         for row in ident._output_rows()],
        caption="Fit of each output (NRMSE) and whiteness of its residuals",
    )  # fmt: skip
    return params + outputs
