"""The whole loop analysis of one design: margins of every loop, limit cycle, discretisation.

:func:`analyse_design` is what ``depth-design margins`` prints: the margins of
the continuous loop, the discrete loop and the loop with the filter in it, the
describing-function prediction against the simulated oscillation, and the
discretisation study. :class:`DesignAnalysis` renders it as a table, as JSON and
as figures.

Examples
--------
>>> from depth_design.config import Config
>>> a = analyse_design(Config(), simulate_run=False, discretization=False)
>>> sorted(a.loops)
['continuous', 'discrete', 'estimator_loop']
>>> a.loops["continuous"].stable
False
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..config.config import Config
from ..core.html import Mark, fmt_number, html_table
from ..system.loops import LOOP_KEYS, design_loops
from ..system.models import LoopModels, as_models
from . import plots
from .discretization_study import DiscretizationStudy, discretization_study
from .frequency import frequency_grid
from .gate import GateResult, check_margins
from .limitcycle import LimitCycle, limit_cycle
from .margins import LoopMargins, loop_margins
from .requirements import MarginRequirements

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["LOOP_KEYS", "DesignAnalysis", "analyse_design", "design_margins"]


@dataclass(frozen=True)
class DesignAnalysis:
    """Loop analysis of one configuration.

    Attributes
    ----------
    config : Config
        The design analysed.
    loops : dict of str to LoopMargins
        ``continuous``, ``discrete``, ``estimator_loop``.
    limit_cycle : LimitCycle or None
        Describing-function prediction and, when simulated, the measured oscillation.
    discretization : DiscretizationStudy or None
        Euler, ZOH and Tustin side by side.
    """

    config: Config
    loops: dict[str, LoopMargins]
    limit_cycle: LimitCycle | None = None
    discretization: DiscretizationStudy | None = None
    models: LoopModels | None = field(default=None, compare=False, repr=False)

    def gate(self, thresholds: MarginRequirements | None = None) -> GateResult:
        """:func:`~.gate.check_margins` on every loop."""
        return check_margins(self.loops, thresholds)

    def to_dict(self) -> dict[str, Any]:
        """One JSON object: the three loops, ``limit_cycle``, ``discretization``, ``design``."""
        c, sc = self.config.controller, self.config.scenario
        out: dict[str, Any] = {k: m.to_dict() for k, m in self.loops.items()}
        out["limit_cycle"] = None if self.limit_cycle is None else self.limit_cycle.to_dict()
        out["discretization"] = (
            None if self.discretization is None else self.discretization.to_dict()
        )
        out["design"] = {
            "structure": c.structure,  # kp, ki, kd are the PID's: used by structure "pid" only
            "kp": c.kp,
            "ki": c.ki,
            "kd": c.kd,
            "u_limit_deg": c.u_limit_deg,
            "feedback": c.feedback,
            "ts": sc.ts,
            "discretization": sc.discretization,
        }
        return out

    def _models(self) -> LoopModels:
        return self.models if self.models is not None else as_models(self.config)

    def _repr_html_(self) -> str:
        rows = []
        for key, m in self.loops.items():
            rows.append([
                key, Mark("yes" if m.stable else "NO", m.stable), m.gm_db, m.wpc_rad_s,
                m.pm_deg, m.wgc_rad_s, m.delay_margin_s, m.disk_margin,
                m.ms if m.stable else "undefined", m.stability_index,
            ])  # fmt: skip
        c = self.config.controller
        caption = (
            f"Margins of {self._models().law.summary()}, limit ±{c.u_limit_deg:g}°, "
            f"feedback {c.feedback} (GM dB, PM °, ω rad/s; pole: largest Re(p) or |p|)"
        )
        out = html_table(
            ["loop", "stable", "GM", "ω_pc", "PM", "ω_gc", "delay s", "disk α", "Ms", "pole"],
            rows, caption=caption,
        )  # fmt: skip
        if self.limit_cycle is not None and self.limit_cycle.predicted:
            p = self.limit_cycle.prediction
            out += html_table(
                ["limit cycle", "amplitude [rad]", "ω [rad/s]", "z [m]", "θ [rad]"],
                [[p.model, p.amplitude, p.frequency_rad_s, fmt_number(p.amplitudes["z"]),
                  fmt_number(p.amplitudes["theta"])]],
            )  # fmt: skip
        return out

    def plot(self) -> Figure:
        """The Bode plot of every loop with its margins marked."""
        return plots.bode_figure(list(self.loops.values()))

    def table(self) -> str:
        """A readable table of every loop's margins, then the limit cycle and discretisation."""
        c, sc = self.config.controller, self.config.scenario
        gains = self._models().law.summary()
        lines = [
            f"design: {gains}, limit ±{c.u_limit_deg:g}°, "
            f"ts {sc.ts:g} s ({sc.discretization}), feedback {c.feedback}",
            "",
            f"{'loop':<15}{'stable':>7}{'GM dB':>9}{'ω_pc':>9}{'PM deg':>9}{'ω_gc':>9}"
            f"{'delay s':>9}{'disk α':>8}{'Ms':>8}{'pole':>9}",
        ]
        for key, m in self.loops.items():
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
        for key, m in self.loops.items():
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
        for key, m in self.loops.items():
            lines.append(f"  {key}: {_poles(m)}")
        if self.limit_cycle is not None:
            lines += ["", *self._limit_cycle_lines(self.limit_cycle)]
        if self.discretization is not None:
            lines += ["", *self._discretization_lines(self.discretization)]
        return "\n".join(lines)

    @staticmethod
    def _limit_cycle_lines(lc: LimitCycle) -> list[str]:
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

    @staticmethod
    def _discretization_lines(st: DiscretizationStudy) -> list[str]:
        out = [f"discretisation at ts = {st.ts:g} s (plant poles vs exp(s·ts); depth loop):"]
        for name, comp in st.methods.items():
            m = comp.margins
            out.append(
                f"  {name:<7} max pole error {comp.max_pole_error:.2e}; GM {_f(m.gm_db, 2)} dB, "
                f"PM {_f(m.pm_deg, 2)}°, stable {'yes' if m.stable else 'NO'}"
            )
        e = st.euler_stability
        if e is not None:
            ts_max = "none" if e.ts_max is None else f"{e.ts_max:.4g} s"
            out.append(f"  largest stable Euler ts: {ts_max} ({e.note})")
        return out

    def figures(self) -> dict[str, Figure]:
        """The loop-shaping figures by file stem (a state-feedback design has the
        sensitivities at the plant input, ``input_sensitivity``, for the gang of four)."""
        m = self._models()
        ms = list(self.loops.values())
        loops = design_loops(m)
        figs: dict[str, Figure] = {
            "bode": plots.bode_figure(ms),
            "nyquist": plots.nyquist_figure(ms),
            "root_locus": plots.root_locus_figure(loops["continuous"]),
            "root_locus_discrete": plots.root_locus_figure(loops["discrete"]),
        }
        if m.law.error_law() is not None:
            figs["gang_of_four"] = plots.gang_of_four_figure(m)
        else:
            figs["input_sensitivity"] = plots.input_sensitivity_figure(ms)
        if self.limit_cycle is not None and self.limit_cycle.predicted:
            figs["describing_function"] = plots.describing_function_figure(
                self.limit_cycle.prediction
            )
        if self.discretization is not None:
            figs["discretization"] = plots.discretization_figure(self.discretization)
        return figs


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


def design_margins(
    design: Config | LoopModels, points_per_decade: float | None = None
) -> dict[str, LoopMargins]:
    """The margins of the design's three loops (:data:`LOOP_KEYS`), on the default grid or
    on ``points_per_decade``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> sorted(design_margins(Config()))
    ['continuous', 'discrete', 'estimator_loop']
    """
    out = {}
    for key, L in design_loops(design).items():
        w = None if points_per_decade is None else frequency_grid(L, int(points_per_decade))
        out[key] = loop_margins(L, w, name=key)
    return out


def analyse_design(
    design: Config | LoopModels,
    *,
    simulate_run: bool = True,
    discretization: bool = True,
    limit_cycle_prediction: bool = True,
) -> DesignAnalysis:
    """Analyse a design: margins of the three loops, limit cycle, discretisation.

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    simulate_run : bool
        Simulate the scenario to measure the oscillation (about a second for the
        paper's 80 s run).
    discretization : bool
        Include the Euler/ZOH/Tustin study.
    limit_cycle_prediction : bool
        Include the describing-function prediction (and, with ``simulate_run``, the
        measured oscillation); without it the analysis is the loops' margins alone.

    Returns
    -------
    DesignAnalysis
    """
    m = as_models(design)
    loops = {key: loop_margins(L) for key, L in design_loops(m).items()}
    lc = limit_cycle(m, simulate_run=simulate_run) if limit_cycle_prediction else None
    study = discretization_study(m) if discretization else None
    return DesignAnalysis(
        config=m.config, loops=loops, limit_cycle=lc, discretization=study, models=m
    )
