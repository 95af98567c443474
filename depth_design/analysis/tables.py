"""The analysis results as text tables and notebook HTML.

The results of :mod:`depth_design.analysis` (a loop's margins, a stack of loops'
margins, the CI gate's verdicts, the limit cycle, the discretisation study, a
design's whole analysis, the worst case over a box) compute and hold numbers; how
they read is written here, once, and their ``__str__``, ``table()`` and
``_repr_html_`` call these functions. Nothing here computes: every number shown is
a field of the result, and a non-finite one is shown as such (``inf``, ``-``,
``∞``, ``—``, ``unstable``), never dropped.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.analysis.summary import analyse_design
>>> a = analyse_design(Config(), simulate_run=False, discretization=False,
...                    limit_cycle_prediction=False)
>>> print(design_table(a).splitlines()[3])  # doctest: +NORMALIZE_WHITESPACE
continuous          NO   -31.61    0.884   -91.25    2.866    0.000   1.847   1.000   1.2731
>>> gate_summary(a.gate()).splitlines()[0]
'gate: FAILED (9 checks, 9 failed)'
>>> loop_margins_html(a.loops["continuous"]).startswith("<table")
True
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from ..core.html import Mark, fmt_number, html_table

if TYPE_CHECKING:  # pragma: no cover
    from .discretization_study import DiscretizationStudy, StableSampling
    from .gate import GateResult
    from .limitcycle import LimitCycle
    from .margins import LoopMargins
    from .stacked_margins import StackedMargins
    from .summary import DesignAnalysis
    from .worst_case import WorstCase, WorstCaseMargins

__all__ = [
    "design_html",
    "design_table",
    "discretization_html",
    "discretization_lines",
    "gate_html",
    "gate_summary",
    "limit_cycle_html",
    "limit_cycle_lines",
    "loop_margins_html",
    "stacked_margins_html",
    "worst_case_html",
    "worst_case_table",
]


# ------------------------------------------------------------------------- one loop


def loop_margins_html(m: LoopMargins) -> str:
    """One loop's margins as a two-column HTML table (``LoopMargins._repr_html_``)."""
    rows: list[list[Any]] = [
        ["stable", Mark("yes" if m.stable else "NO", m.stable)],
        ["gain margin [dB] (critical; upper, lower)",
         f"{fmt_number(m.gm_db)} ({fmt_number(m.gm_upper_db)}, "
         f"{fmt_number(m.gm_lower_db)}) at {fmt_number(m.wpc_rad_s)} rad/s"],
        ["phase margin [°]",
         f"{fmt_number(m.pm_deg)} at {fmt_number(m.wgc_rad_s)} rad/s"],
        ["delay margin [s]", m.delay_margin_s],
        ["disk margin α", m.disk_margin],
        ["peak sensitivity Ms", m.ms if m.stable else "undefined (unstable)"],
    ]  # fmt: skip
    return html_table(["", m.name], rows)


def stacked_margins_html(sm: StackedMargins) -> str:
    """The first 20 loops of a stack (``StackedMargins._repr_html_``)."""
    rows = [
        [i, "yes" if sm.stable[i] else "NO", sm.gm_upper_db[i], sm.gm_lower_db[i],
         sm.pm_deg[i], sm.stability_index[i]]
        for i in range(min(len(sm), 20))
    ]  # fmt: skip
    more = f" (the first 20 of {len(sm)})" if len(sm) > 20 else ""
    return html_table(
        ["loop", "stable", "GM up dB", "GM down dB", "PM °", "pole"], rows,
        caption=f"Margins of {len(sm)} loops{more}",
    )  # fmt: skip


# ------------------------------------------------------------------------- the gate


def gate_summary(g: GateResult) -> str:
    """``gate: PASSED`` or ``gate: FAILED`` and one line per failed criterion (what
    ``depth-design margins --check`` prints; ``GateResult.summary``)."""
    head = f"gate: {'PASSED' if g.passed else 'FAILED'} ({len(g.checks)} checks, " + (
        f"{len(g.failures)} failed)"
    )
    return "\n".join([head, *(f"  {c.message}" for c in g.failures)])


def gate_html(g: GateResult) -> str:
    """Every criterion with its value, threshold and verdict (``GateResult._repr_html_``)."""
    rows = [
        [c.loop, c.criterion, fmt_number(c.shown), fmt_number(c.threshold),
         Mark("PASS" if c.passed else "FAIL", c.passed), c.message]
        for c in g.checks
    ]  # fmt: skip
    verdict = "PASSED" if g.passed else f"FAILED ({len(g.failures)} checks)"
    return html_table(
        ["loop", "criterion", "value", "threshold", "result", "detail"], rows,
        caption=f"CI gate: {verdict}",
    )  # fmt: skip


# ---------------------------------------------------- the limit cycle, the discretisation


def limit_cycle_lines(lc: LimitCycle) -> list[str]:
    """The limit cycle's lines of :func:`design_table`: predicted, alternative, simulated."""
    p = lc.prediction
    out = [f"limit cycle (describing function, {p.model}):"]
    if p.predicted:
        a = p.amplitudes
        out.append(
            f"  predicted: a = {p.amplitude:.4g} rad at the saturation input, "
            f"ω = {p.frequency_rad_s:.4g} rad/s "
            f"(period {2 * math.pi / p.frequency_rad_s:.3g} s); "
            f"z {a['z']:.3g} m, θ {a['theta']:.3g} rad, q {a['q']:.3g} rad/s "
            f"(command unclipped {100 * p.unsaturated_fraction:.1f} % of the cycle)"
        )
    else:
        out.append(f"  predicted: none ({p.notes.get('predicted', '')})")
    alt = lc.alternative
    if alt is not None:
        what = (
            f"a = {alt.amplitude:.4g} rad, ω = {alt.frequency_rad_s:.4g} rad/s"
            if alt.predicted
            else "none"
        )
        out.append(f"  {alt.model}: {what}")
    m = lc.measured
    if m is not None:
        if m.periodic:
            h = m.first_harmonic
            out.append(
                f"  simulated (t ≥ {m.t_from:g} s): ω = {m.frequency_rad_s:.4g} rad/s "
                f"(period {m.period_s:.3g} s, {m.n_cycles} cycles); first harmonic z "
                f"{h['z']:.3g} m, θ {h['theta']:.3g} rad, q {h['q']:.3g} rad/s, u "
                f"{h['u']:.4g} rad; half peak-to-peak z−z_ref "
                f"{m.amplitudes['z_error']:.3g} m, "
                f"θ {m.amplitudes['theta']:.3g} rad; command clipped "
                f"{100 * m.saturated_fraction:.0f} % of the tail"
            )
            diff = lc.comparison()
            if diff:
                out.append(
                    "  simulated/predicted − 1: "
                    + ", ".join(f"{k} {100 * v:+.1f} %" for k, v in diff.items())
                )
        else:
            out.append(
                f"  simulated (t ≥ {m.t_from:g} s): no sustained oscillation "
                f"(θ half peak-to-peak {m.amplitudes['theta']:.3g} rad)"
            )
    return out


def limit_cycle_html(lc: LimitCycle) -> str:
    """Prediction beside the simulated first harmonic (``LimitCycle._repr_html_``)."""
    p, m = lc.prediction, lc.measured
    harmonic = m.first_harmonic if m is not None and m.periodic else {}
    rows: list[list[Any]] = [
        ["frequency [rad/s]", p.frequency_rad_s,
         m.frequency_rad_s if harmonic and m is not None else None],
        ["amplitude at the saturation input [rad]", p.amplitude, harmonic.get("u")],
    ]  # fmt: skip
    for key, unit in (("z", "m"), ("theta", "rad"), ("q", "rad/s")):
        rows.append([f"amplitude of {key} [{unit}]", p.amplitudes[key], harmonic.get(key)])
    verdict = "a limit cycle predicted" if p.predicted else "no limit cycle predicted"
    return html_table(
        ["", f"describing function ({p.model})", "simulated (first harmonic)"], rows,
        caption=verdict,
    )  # fmt: skip


def discretization_lines(st: DiscretizationStudy) -> list[str]:
    """The discretisation study's lines of :func:`design_table`."""
    out = [f"discretisation at ts = {st.ts:g} s (plant poles vs exp(s·ts); depth loop):"]
    for name, comp in st.methods.items():
        m = comp.margins
        out.append(
            f"  {name:<7} max pole error {comp.max_pole_error:.2e}; GM {_f(m.gm_db, 2)} dB, "
            f"PM {_f(m.pm_deg, 2)}°, stable {'yes' if m.stable else 'NO'}"
        )
    e = st.euler_stability
    if e is not None:
        out.append(f"  largest stable Euler ts: {_ts_max(e)} ({e.note})")
    return out


def discretization_html(st: DiscretizationStudy) -> str:
    """The methods side by side (``DiscretizationStudy._repr_html_``)."""
    rows: list[list[Any]] = [
        [name, c.max_pole_error, c.max_pole_modulus, c.margins.gm_db, c.margins.pm_deg,
         Mark("yes" if c.margins.stable else "NO", c.margins.stable)]
        for name, c in st.methods.items()
    ]  # fmt: skip
    e = st.euler_stability
    caption = f"Discretisations at ts = {st.ts:g} s (depth loop)"
    if e is not None:
        caption += f"; largest stable Euler ts: {_ts_max(e)}"
    return html_table(
        ["method", "max pole error", "max |pole|", "GM dB", "PM °", "stable"], rows,
        caption=caption,
    )  # fmt: skip


def _ts_max(e: StableSampling) -> str:
    return "none" if e.ts_max is None else f"{e.ts_max:.4g} s"


# ------------------------------------------------------------------ a design's analysis


def design_table(a: DesignAnalysis) -> str:
    """Every loop's margins, then the limit cycle and the discretisation (what
    ``depth-design margins`` prints; ``DesignAnalysis.table``)."""
    c, sc = a.config.controller, a.config.scenario
    gains = a._models().law.summary()
    lines = [
        f"design: {gains}, limit ±{c.u_limit_deg:g}°, "
        f"ts {sc.ts:g} s ({sc.discretization}), feedback {c.feedback}",
        "",
        f"{'loop':<15}{'stable':>7}{'GM dB':>9}{'ω_pc':>9}{'PM deg':>9}{'ω_gc':>9}"
        f"{'delay s':>9}{'disk α':>8}{'Ms':>8}{'pole':>9}",
    ]
    for key, m in a.loops.items():
        lines.append(
            f"{key:<15}{'yes' if m.stable else 'NO':>7}{_f(m.gm_db, 2):>9}"
            f"{_f(m.wpc_rad_s, 3):>9}{_f(m.pm_deg, 2):>9}{_f(m.wgc_rad_s, 3):>9}"
            f"{_f(m.delay_margin_s, 3):>9}{_f(m.disk_margin, 3):>8}{_f(m.ms, 3):>8}"
            f"{_f(m.stability_index, 4):>9}"
        )
    lines.append(
        "(ω in rad/s; GM/PM at the critical crossover; pole: largest Re(p) continuous, "
        "largest |p| discrete)"
    )
    for key, m in a.loops.items():
        extra = []
        if len(m.phase_crossings) > 1:
            extra.append(
                "phase crossovers "
                + ", ".join(f"{g:.2f} dB @ {w:.3g}" for w, g in m.phase_crossings)
            )
        if math.isfinite(m.gm_lower_db) and math.isfinite(m.gm_upper_db):
            extra.append(f"GM up {m.gm_upper_db:.2f} dB, down {m.gm_lower_db:.2f} dB")
        if extra:
            lines.append(f"  {key}: " + "; ".join(extra))
    lines += ["", "closed-loop poles:"]
    for key, m in a.loops.items():
        lines.append(f"  {key}: {_poles(m)}")
    if a.limit_cycle is not None:
        lines += ["", *limit_cycle_lines(a.limit_cycle)]
    if a.discretization is not None:
        lines += ["", *discretization_lines(a.discretization)]
    return "\n".join(lines)


def design_html(a: DesignAnalysis) -> str:
    """Every loop's margins, then the predicted limit cycle (``DesignAnalysis._repr_html_``)."""
    rows = []
    for key, m in a.loops.items():
        rows.append([
            key, Mark("yes" if m.stable else "NO", m.stable), m.gm_db, m.wpc_rad_s,
            m.pm_deg, m.wgc_rad_s, m.delay_margin_s, m.disk_margin,
            m.ms if m.stable else "undefined", m.stability_index,
        ])  # fmt: skip
    c = a.config.controller
    caption = (
        f"Margins of {a._models().law.summary()}, limit ±{c.u_limit_deg:g}°, "
        f"feedback {c.feedback} (GM dB, PM °, ω rad/s; pole: largest Re(p) or |p|)"
    )
    out = html_table(
        ["loop", "stable", "GM", "ω_pc", "PM", "ω_gc", "delay s", "disk α", "Ms", "pole"],
        rows, caption=caption,
    )  # fmt: skip
    if a.limit_cycle is not None and a.limit_cycle.predicted:
        p = a.limit_cycle.prediction
        out += html_table(
            ["limit cycle", "amplitude [rad]", "ω [rad/s]", "z [m]", "θ [rad]"],
            [[p.model, p.amplitude, p.frequency_rad_s, fmt_number(p.amplitudes["z"]),
              fmt_number(p.amplitudes["theta"])]],
        )  # fmt: skip
    return out


def _f(x: float, digits: int) -> str:
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}f}"


def _poles(m: LoopMargins) -> str:
    seen: list[str] = []
    for p in sorted(m.poles, key=lambda p: (-abs(p) if m.dt is not None else -p.real, p.imag)):
        if p.imag < 0:
            continue
        if abs(p.imag) > 1e-12:
            seen.append(f"{p.real:.4g}±{p.imag:.4g}j")
        else:
            seen.append(f"{p.real:.4g}")
    return ", ".join(seen)


# ------------------------------------------------------------------- the worst case


def _where(parameters: dict[str, float], sep: str = "=") -> str:
    return ", ".join(f"{k}{sep}{v:.4g}" for k, v in parameters.items())


def _worst_rows(
    wc: WorstCaseMargins,
) -> Iterator[tuple[str, str, WorstCase, WorstCase | None, float | None]]:
    """``(loop, criterion, worst, sampled worst, gap)`` of each row of the worst-case
    tables; the sampled worst is ``None`` without a sample."""
    for loop, crits in wc.worst.items():
        for c, w in crits.items():
            s = None if wc.sampled_worst is None else wc.sampled_worst[loop][c]
            yield loop, c, w, s, wc.gap(loop, c)


def worst_case_table(wc: WorstCaseMargins) -> str:
    """Per loop and criterion: nominal, worst case and where, sampled worst, the gap;
    then the robust stability scale (``WorstCaseMargins.table``)."""
    lines = [
        f"worst case over {wc.box.describe()} (search: vertices, Sobol fill, compass; "
        f"{wc.evaluations} plants analysed)",
        "",
        f"{'loop':<15}{'criterion':<17}{'nominal':>10}{'worst':>11}{'sampled':>11}"
        f"{'worse by':>10}  at",
    ]
    for loop, c, w, s, gap in _worst_rows(wc):
        lines.append(
            f"{loop:<15}{c:<17}{wc.nominal[loop][c].cell(c):>10}{w.cell(c):>11}"
            f"{'' if s is None else s.cell(c):>11}"
            f"{'' if gap is None else f'{gap:.3g}':>10}  {_where(w.parameters)}"
        )
    rs = wc.robust_stability
    if rs:
        lines.append("")
        for loop, r in rs.items():
            more = f" (≥: {r.limit_reason} bounds the box)" if r.reached_limit else ""
            lines.append(
                f"robust stability scale {loop}: {r.value:.4g}{more}; at {_where(r.parameters)}"
            )
    if wc.beaten_by_sample:
        pairs = ", ".join(f"{a}/{b}" for a, b in wc.beaten_by_sample)
        lines.append(f"the sample found worse plants than the search first did: {pairs}")
    return "\n".join(lines)


def worst_case_html(wc: WorstCaseMargins) -> str:
    """The worst case and the robust stability scale (``WorstCaseMargins._repr_html_``)."""
    rows = [
        [loop, c, wc.nominal[loop][c].cell(c), Mark(w.cell(c), w.stable),
         "" if s is None else s.cell(c), "" if gap is None else f"{gap:.3g}",
         _where(w.parameters, " = ")]
        for loop, c, w, s, gap in _worst_rows(wc)
    ]  # fmt: skip
    out = html_table(
        ["loop", "criterion", "nominal", "worst case", "sampled worst", "worse by",
         "worst plant"],
        rows, caption=f"Worst case over {wc.box.describe()} ({wc.n_samples} sampled)",
    )  # fmt: skip
    if wc.robust_stability:
        out += html_table(
            ["loop", "robust stability scale", "destabilising plant"],
            [[k, ("≥ " if r.reached_limit else "") + f"{r.value:.4g}", _where(r.parameters, " = ")]
             for k, r in wc.robust_stability.items()],
        )  # fmt: skip
    return out
