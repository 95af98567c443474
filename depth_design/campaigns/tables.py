"""A campaign's results as text and notebook HTML.

:func:`montecarlo_summary` is the few lines ``depth-design montecarlo`` prints;
:func:`montecarlo_html` the table a notebook shows for a
:class:`~depth_design.campaigns.results.MonteCarloResult`. Both read the result's
fields and compute nothing; a metric no run defines, or one a diverged run made
infinite, is shown as such (``nan``, ``inf``; ``—`` and ``∞`` in HTML).

Examples
--------
>>> from depth_design.campaigns.results import MetricSummary
>>> import numpy as np
>>> metric_line("tracking.z.rmse", MetricSummary.of(np.array([1.0, 2.0, np.inf])))
... # doctest: +NORMALIZE_WHITESPACE
'tracking.z.rmse mean 1.5 ± 0.707 (95 % CI -4.853 … 7.853); p5 1.05, p50 1.5, p95 1.95'
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.html import Mark, html_table

if TYPE_CHECKING:  # pragma: no cover
    from .results import MetricSummary, MonteCarloResult

__all__ = ["diverged_line", "metric_line", "montecarlo_html", "montecarlo_summary"]

#: The metrics of the printed summary, in its order.
SUMMARY_METRICS = (
    "tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
    "estimation.theta.rmse", "control.saturated_fraction",
)  # fmt: skip

#: The metrics of the notebook table, in its order.
HTML_METRICS = (
    "tracking.z.rmse", "tracking.z.max_abs", "estimation.z.rmse",
    "control.saturated_fraction", "filter.mean_nees", "filter.mean_nis",
)  # fmt: skip


def metric_line(name: str, s: MetricSummary) -> str:
    """One metric's line of :func:`montecarlo_summary`: mean ± std, the CI, percentiles."""
    return (
        f"{name:28s} mean {s.mean:.4g} ± {s.std:.3g} (95 % CI {s.ci_low:.4g} … "
        f"{s.ci_high:.4g}); p5 {s.p5:.4g}, p50 {s.p50:.4g}, p95 {s.p95:.4g}"
    )


def diverged_line(result: MonteCarloResult) -> str:
    """The summary's line on the runs that diverged (only when some did)."""
    return (
        f"diverged  {result.diverged_runs} of {result.n} runs (the simulated state left the "
        "floating-point range): kept, their metrics not finite where the divergence reached "
        "them and left out of the statistics above"
    )


def montecarlo_summary(result: MonteCarloResult) -> str:
    """A few lines a person reads after a campaign (what ``depth-design montecarlo`` prints)."""
    d = result.to_dict()
    vary = ", ".join(d["vary"]) or "noise seeds only"
    lines = [
        f"{result.n} runs ({vary}), engine {result.engine}"
        + (f" on Dask ({result.scheduler})" if result.scheduler else "")
        + (
            f", {result.recomputed_chunks} chunks recomputed (a lost worker's)"
            if result.recomputed_chunks
            else ""
        )
        + (f", {result.resumed_runs} runs resumed" if result.resumed_runs else "")
        + f", {result.elapsed_s:.2f} s of simulation",
    ]
    for name in SUMMARY_METRICS:
        s = result.metrics.get(name)
        if s is not None:
            lines.append(metric_line(name, s))
    st = d["stability"]
    lines.append(
        f"stable fraction {st['stable_fraction']:.3f} (linear discrete loop); bounded fraction "
        f"{st['bounded_fraction']:.3f} ({st['bounded_definition']})"
    )
    if result.diverged_runs:
        lines.append(diverged_line(result))
    gm, pm = d["margins"]["gm_db"], d["margins"]["pm_deg"]
    if gm["count"]:
        lines.append(
            f"GM [dB] p5 {gm['percentiles']['p5']:.2f}, p50 {gm['percentiles']['p50']:.2f}, "
            f"p95 {gm['percentiles']['p95']:.2f}; PM [deg] p5 {pm['percentiles']['p5']:.2f}, "
            f"p50 {pm['percentiles']['p50']:.2f}, p95 {pm['percentiles']['p95']:.2f}"
        )
    for name, t in result.consistency.items():
        lines.append(f"{name.upper():4s} {t}")
    runs = result.per_run
    if "filter.diverging" in runs:
        flags = runs["filter.diverging"]
        defined = np.isfinite(flags)  # not where the reference loop stopped a diverged run
        diverging = 100 * np.mean(flags[defined]) if defined.any() else np.nan
        of = "" if defined.all() else f" that define it ({int(defined.sum())})"
        lines.append(
            f"filter    diverging (windowed NIS test) in {diverging:.1f} % of the runs{of}"
        )
    if result.config.faults.any and "faults.filter.longest_prediction_only_s" in runs:
        longest = runs["faults.filter.longest_prediction_only_s"]
        healthy = runs["faults.gate.rejected_healthy"]
        lines.append(
            f"faults    prediction only for up to {np.median(longest):.2f} s (median over the "
            f"runs; longest {np.max(longest):.2f} s); healthy measurements rejected by the gate: "
            f"mean {np.mean(healthy):.1f} a run; no NIS ensemble test (with faults the run "
            "average is not χ²(3N)/N)"
        )
    return "\n".join(lines)


def montecarlo_html(result: MonteCarloResult) -> str:
    """The metrics' statistics, then the stable and bounded fractions and the filter's
    consistency verdicts (``MonteCarloResult._repr_html_``)."""
    rows: list[list[Any]] = []
    for name in HTML_METRICS:
        s = result.metrics.get(name)
        if s is not None:
            rows.append([name, s.mean, s.std, s.p5, s.p50, s.p95])
    vary = ", ".join(i.describe() for i in result.vary) or "seeds"
    out = html_table(
        ["metric", "mean", "std", "p5", "p50", "p95"], rows, caption=f"{result.n} runs ({vary})"
    )
    checks: list[list[Any]] = [
        ["stable fraction", Mark(f"{result.stable_fraction:.3f}", result.stable_fraction == 1.0)],
        ["bounded fraction", f"{result.bounded_fraction:.3f}"],
    ]
    if result.diverged_runs:
        checks.append(["diverged runs", Mark(f"{result.diverged_runs}", False)])
    checks += [
        [f"{k.upper()} consistency", Mark(t.verdict, t.passed)]
        for k, t in result.consistency.items()
    ]
    return out + html_table(["", "value"], checks)
