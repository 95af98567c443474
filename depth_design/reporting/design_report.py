"""The loop-shaping report of a design: :func:`design_report`.

Built from the library's analysis — the CI gate's verdicts, the margins and
critical poles of every loop, Bode, Nyquist, root loci and the gang of four,
the closed-loop time response and its metrics, the Kalman filter's
consistency over a Monte Carlo campaign, and, when a loop is unstable, the
describing-function limit cycle beside the simulated one — into a
:class:`~depth_design.reporting.report.Report`.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
from matplotlib.figure import Figure
from scipy.stats import chi2

from ..analysis.gate import GateResult, GateThresholds, check_margins
from ..analysis.limitcycle import limit_cycle
from ..analysis.margins import LoopMargins, loop_margins
from ..analysis.plots import (
    bode_figure,
    gang_of_four_figure,
    input_sensitivity_figure,
    nyquist_figure,
    root_locus_figure,
)
from ..analysis.requirements import MarginRequirements
from ..campaigns.montecarlo import run_montecarlo
from ..config.config import Config
from ..config.toml import config_to_toml
from ..core.drawable import drawable, off_scale_note, with_note
from ..core.files import staged_output_dir, write_text_atomic
from ..core.validation import Flag, InstanceOf, PathLike, checked
from ..estimation.nis import FilterHealth
from ..simulation.figures import fig_command, fig_depth, fig_estimation_errors, fig_pitch
from ..simulation.loop import simulate
from ..simulation.metrics import RunMetrics
from ..simulation.result import SimulationResult
from ..simulation.tables import SIGNAL_UNITS
from ..system.loops import design_loops
from ..system.models import LoopModels, as_models
from ..system.warnings import DepthDesignWarning, design_warnings
from .report import Cell, Report, Section
from .vehicle_check import SECTION_TITLE, check_on_vehicle

__all__ = [
    "CONSISTENCY_RUNS",
    "DESIGN_SECTIONS",
    "LOOP_TITLES",
    "OPTIONAL_SECTIONS",
    "REPORT_NAME",
    "VEHICLE_RUNS",
    "design_report",
    "write_design_report",
]

#: The report's file name in its output folder.
REPORT_NAME = "report.html"

#: Monte Carlo runs of the filter's NEES/NIS consistency test.
CONSISTENCY_RUNS = 50

#: Monte Carlo runs of the section "On the vehicle" (a design whose truth is nonlinear).
VEHICLE_RUNS = 100


#: The sections of :func:`design_report`, in order, with what each shows.
DESIGN_SECTIONS = {
    "Summary": "pass or fail against the margin thresholds, every check of the CI gate with "
    "its value and threshold, the headline figures of the run and the design's stated "
    "warnings",
    "Configuration": "the main parameters, and the whole resolved configuration (config.toml)",
    "Margins of every loop": "stability, gain margins (critical, upper and lower), phase "
    "margin, delay margin, disk margin and peak sensitivity of the continuous loop, the "
    "discrete loop and the loop with the Kalman filter inside, and the closed-loop poles "
    "nearest instability",
    "Bode and Nyquist": "the frequency responses of every loop with the margins marked, and "
    "their Nyquist curves with the −1 point and the 1/Ms circles",
    "Root locus": "the closed-loop poles against the overall loop gain, continuous and "
    "discrete, with the design point",
    "Gang of four": "|S|, |PS|, |CS| and |T|, continuous and discrete (for a state-feedback "
    "design: the sensitivity and complementary sensitivity at the plant input)",
    "Closed-loop time response": "the nonlinear loop simulated over the configuration's "
    "scenario: depth, command and pitch, tracking-error indices and step figures",
    "Filter consistency": "NEES and NIS of the Kalman filter averaged over a Monte Carlo "
    "campaign against their two-sided χ² bounds (consistent, conservative or optimistic), "
    "and the run's own windowed NIS, estimation errors and divergence check",
    "Limit cycle": "only when a loop is unstable: the describing-function prediction "
    "(frequency, amplitudes) beside the oscillation measured in the simulation",
}

#: The sections :func:`design_report` adds when asked for (a box) or when the design has
#: what they show (a schedule), after those of :data:`DESIGN_SECTIONS`.
OPTIONAL_SECTIONS = {
    "Over the speed range": "only for a gain-scheduled design: the frozen-speed margins of "
    "the scheduled design at its design points and on a grid ten times finer, beside the "
    "fixed-gain design's, with the thresholds applied over the grid",
    "Over the parameter box": "only with a box of uncertain parameters: every loop's "
    "worst-case margins over it with the plants that attain them, the worst of a uniform "
    "sample beside them, the robust stability scale, the thresholds applied to the worst "
    "case, and each margin against each parameter with the others at their worst",
}

#: The loops of a design, by the keys the gate uses, with how the report names them.
LOOP_TITLES = {
    "continuous": "continuous, L(s) = C(s)·G(s)",
    "discrete": "discrete, depth fed back",
    "estimator_loop": "discrete, Kalman filter inside (broken at the plant input)",
}


def _fmt(x: float | None, unit: str = "", digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}{unit}"


def _pole(p: complex) -> str:
    return f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g} {p.imag:+.4g}j"


def _critical_poles(m: LoopMargins, n: int = 4) -> list[complex]:
    """The ``n`` closed-loop poles nearest instability (largest Re, or largest ``|p|``)."""
    poles = np.asarray(m.poles, dtype=complex)
    key = poles.real if m.dt is None else np.abs(poles)
    order = np.argsort(-key, kind="stable")
    picked: list[complex] = []
    for p in poles[order]:
        if p.imag < -1e-12 and any(abs(q - np.conj(p)) < 1e-9 for q in picked):
            continue  # the conjugate is shown as ±
        picked.append(complex(p))
        if len(picked) == n:
            break
    return picked


def _pole_list(m: LoopMargins) -> str:
    parts = []
    for p in _critical_poles(m):
        if abs(p.imag) < 1e-12:
            parts.append(f"{p.real:.4g}")
        else:
            parts.append(f"{p.real:.4g} ± {abs(p.imag):.4g}j")
    what = "Re" if m.dt is None else "|p|"
    return ", ".join(parts) + f" (largest {what} = {m.stability_index:.4g})"


def design_report(
    design: Config | LoopModels,
    *,
    thresholds: MarginRequirements | None = None,
    title: str | None = None,
    consistency_runs: int = CONSISTENCY_RUNS,
    vehicle_runs: int = VEHICLE_RUNS,
    uncertain: str | None = None,
    uncertain_samples: int = 10_000,
) -> Report:
    """The loop-shaping report of a design, built from the library's analysis.

    Sections: a pass/fail summary against the margin thresholds (and the
    design's stated warnings), the configuration, the margins and critical
    closed-loop poles of every loop, Bode and Nyquist plots, root loci against
    the overall gain, the gang of four, the closed-loop time response over the
    configuration's scenario with its metrics, the Kalman filter's consistency
    (NEES/NIS over a Monte Carlo campaign against χ² bounds, the run's windowed
    NIS and estimation errors), and, when a loop is
    unstable, the describing-function prediction of the limit cycle beside the
    simulated oscillation. When the design's truth is nonlinear (``[plant] model``),
    a last section, "On the vehicle", sets the flights on the vehicle beside those on
    the design model (:func:`~depth_design.reporting.vehicle_check.check_on_vehicle`,
    with ``vehicle_runs`` Monte Carlo runs).

    Parameters
    ----------
    design : Config or LoopModels
        The design and the scenario it is simulated over.
    thresholds : MarginRequirements, optional
        Margin thresholds of the summary (default GM ≥ 6 dB, PM ≥ 45°).
    title : str, optional
        The report's title.
    consistency_runs : int
        Monte Carlo runs of the NEES/NIS consistency test (batch engine), ≥ 2.
    vehicle_runs : int
        Monte Carlo runs of the section "On the vehicle" (a nonlinear truth only), ≥ 2.
    uncertain : str, optional
        A box of uncertain parameters (``"a2=±20%,b1=±20%"``): adds the section "Over the
        parameter box" (:func:`~depth_design.analysis.worst_case.worst_case_margins`).
    uncertain_samples : int
        Plants of the uniform sample the worst case is checked against.

    Returns
    -------
    Report

    Examples
    --------
    >>> from depth_design.config import Config
    >>> cfg = Config().with_(scenario={"duration": 8.0, "steps": [[1.0, 10.0]], "disturbance": []})
    >>> report = design_report(cfg)
    >>> report.sections[0].title, report.sections[0].status
    ('Summary', 'fail')
    >>> [s.title for s in report.sections][-1]
    'Limit cycle'
    """
    thresholds = thresholds or GateThresholds()
    models = as_models(design)
    config = models.config
    loops = design_loops(models)
    margins = {key: loop_margins(L) for key, L in loops.items()}
    gate = check_margins(margins, thresholds)
    warned = design_warnings(models)
    with warnings.catch_warnings():
        # the design's warnings are stated in the summary; not printed again by the run
        warnings.simplefilter("ignore", DepthDesignWarning)
        result = simulate(models)
    metrics = result.metrics()
    unstable = [key for key, m in margins.items() if not m.stable]

    c = config.controller
    gains = models.law.heading()
    report = Report(
        title or "Depth-loop design report",
        subtitle=(
            f"{gains}, "
            f"limit ±{c.u_limit_deg:g}°; ts = {config.scenario.ts:g} s "
            f"({config.scenario.discretization}); feedback: {c.feedback}"
        ),
    )
    _summary_section(report, gate, margins, warned, metrics, unstable)
    _configuration_section(report, config)
    _margins_section(report, margins)
    _frequency_sections(report, models, loops, margins)
    _time_response_section(report, result, metrics)
    _filter_section(report, models, result, metrics.filter, consistency_runs)
    if unstable:
        _limit_cycle_section(report, models, result, unstable)
    if config.schedule.active:
        _schedule_section(report, config, thresholds)
    if uncertain is not None:
        _box_section(report, models, uncertain, uncertain_samples, thresholds)
    if not config.plant.linear:
        _vehicle_section(report, models, vehicle_runs)
    return report


def _box_section(
    report: Report, models: LoopModels, spec: str, samples: int, thresholds: MarginRequirements
) -> None:
    from ..analysis.worst_case import worst_case_margins

    wc = worst_case_margins(models, spec, n_samples=samples)
    gate = wc.gate(thresholds)
    s = _gated_section(report, "Over the parameter box", gate)
    s.add_text(
        f"The design as built (law and filter held) on every plant of the box {wc.box.describe()}"
        f": the worst case of each margin, found by optimisation over the box (its vertices, a "
        f"Sobol fill, compass searches from the worst of them), and the worst of {wc.n_samples} "
        f"plants sampled uniformly, through the same margins. {wc.evaluations} plants were "
        f"analysed in {sum(wc.seconds.values()):.1f} s."
    )
    rows = []
    for loop, crits in wc.worst.items():
        for c, w in crits.items():
            sw = None if wc.sampled_worst is None else wc.sampled_worst[loop][c]
            gap = wc.gap(loop, c)
            rows.append([
                LOOP_TITLES.get(loop, loop), c, wc.nominal[loop][c].cell(c),
                Cell(w.cell(c), "pass" if w.stable else "fail"),
                "" if sw is None else sw.cell(c), "" if gap is None else f"{gap:.3g}",
                ", ".join(f"{k} = {v:.4g}" for k, v in w.parameters.items()),
            ])  # fmt: skip
    s.add_table(
        ["loop", "criterion", "nominal", "worst case", "sampled worst",
         "worse than the sample by", "worst plant"], rows,
        caption="gm_db: the upper gain margin [dB]; gm_lower_db: the lower one [dB]; pm_deg: "
        "the phase margin [°]; disk_margin: α; stability_index: the largest Re(p), or |p| "
        "of a discrete loop. ∞: no crossing.",
    )  # fmt: skip
    if wc.robust_stability:
        s.add_table(
            ["loop", "robust stability scale", "destabilising plant"],
            [[LOOP_TITLES.get(k, k), ("≥ " if r.reached_limit else "") + f"{r.value:.4g}",
              ", ".join(f"{n} = {v:.4g}" for n, v in r.parameters.items())]
             for k, r in wc.robust_stability.items()],
            caption="The largest factor on the box's half-widths with every plant stable.",
        )  # fmt: skip
    _gate_table(s, gate)
    s.add_figure(
        wc.plot(),
        "Each margin against each parameter of the box, the others at that margin's worst "
        "plant (dots: the worst case).",
    )


def _gated_section(report: Report, title: str, gate: GateResult) -> Section:
    """A new section whose status is the gate's verdict."""
    return report.add_section(title, status="pass" if gate.passed else "fail")


def _gate_table(s: Any, gate: GateResult) -> None:
    """Every check of ``gate``, one row each: what, pass or fail, the message."""
    s.add_table(
        ["check", "result", "detail"],
        [[f"{c.loop}: {c.criterion}", Cell("PASS", "pass") if c.passed else Cell("FAIL", "fail"),
          c.message] for c in gate.checks],
    )  # fmt: skip


def _schedule_section(report: Report, config: Config, thresholds: MarginRequirements) -> None:
    from ..scheduling.check import best_fixed_speed, check_schedule

    check = check_schedule(config, fixed_speed=best_fixed_speed(config))
    gate = check.gate(thresholds)
    s = _gated_section(report, "Over the speed range", gate)
    s.add_text(
        f"The design's gains are scheduled over forward speed ({check.speeds.size} design "
        f"points, {config.schedule.interpolation} in speed between them). Frozen at each of "
        f"{check.fine.size} speeds from {check.fine[0]:g} to {check.fine[-1]:g} m/s, on the "
        f"design model at that speed, the scheduled design beside the best fixed-gain one (the "
        f"design point at {check.fixed_speed:g} m/s, whose gains held at every speed keep "
        f"the best worst case)."
    )

    def cell(x: dict[str, Any]) -> str:
        return "none" if x["value"] is None else f"{x['value']:.2f} at {x['speed_m_s']:g} m/s"

    rows = [
        [design, LOOP_TITLES.get(k, k),
         Cell("yes", "pass") if r["stable_everywhere"] else Cell("NO", "fail"),
         cell(r["gm_upper_db"]), cell(r["gm_lower_db"]), cell(r["pm_deg"])]
        for design, loops in check.worst().items() for k, r in loops.items()
    ]  # fmt: skip
    s.add_table(["design", "loop", "stable at every speed", "lowest GM up [dB]",
                 "GM down nearest 0 [dB]", "lowest PM [°]"], rows)  # fmt: skip
    _gate_table(s, gate)
    s.add_figure(check.plot(), "Frozen-speed margins against speed, scheduled and fixed-gain.")


@checked(report=InstanceOf(Report, "a Report"), config=InstanceOf(Config, "a Config"),
         out=PathLike(), force=Flag())  # fmt: skip
def write_design_report(report: Report, config: Config, out: Path, *, force: bool = False) -> Path:
    """Write ``report`` as :data:`REPORT_NAME` beside the resolved ``config.toml`` into the
    folder ``out``, whole or not at all (staged, then renamed into place).

    Returns the path of the report.

    Raises
    ------
    OutputExistsError
        ``out`` is not empty and ``force`` is false.
    """
    out = Path(out)
    with staged_output_dir(out, force=force) as stage:
        report.save(stage / REPORT_NAME)
        write_text_atomic(stage / "config.toml", config_to_toml(config))
    return out / REPORT_NAME


def _summary_section(
    report: Report,
    gate: GateResult,
    margins: dict[str, LoopMargins],
    warned: list[Any],
    metrics: RunMetrics,
    unstable: list[str],
) -> None:
    t = gate.thresholds
    s = _gated_section(report, "Summary", gate)
    n_failed = len(gate.failures)
    if gate.passed:
        s.add_text(
            f"The design passes: every loop is stable, with gain margin ≥ {t.min_gm_db:g} dB and "
            f"phase margin ≥ {t.min_pm_deg:g}°"
            + (f" and disk margin ≥ {t.min_disk_margin:g}" if t.min_disk_margin else "")
            + f" ({len(gate.checks)} checks)."
        )
    else:
        verdict = f"The design fails {n_failed} of {len(gate.checks)} checks."
        if unstable:
            verdict += (
                f" {len(unstable)} of {len(margins)} loops are unstable "
                f"({', '.join(unstable)}): their margins are meaningless, and the saturated "
                "loop is examined for a limit cycle below."
            )
        s.add_text(verdict)
    rows = []
    for check in gate.checks:
        unit = {"gain_margin": " dB", "phase_margin": "°"}.get(check.criterion, "")
        # the signed margin: a gain margin of −31.6 dB (the gain must fall) is not a pass
        value = "—" if check.shown is None else _fmt(check.shown, unit)
        threshold = "—" if check.threshold is None else _fmt(check.threshold, unit)
        verdict_cell = Cell("PASS", "pass") if check.passed else Cell("FAIL", "fail")
        rows.append([check.loop, check.criterion, value, threshold, verdict_cell, check.message])
    s.add_table(
        ["loop", "criterion", "value", "threshold", "result", "detail"],
        rows,
        caption=(
            "The CI gate's checks (depth-design margins --check); a gain margin is shown "
            "signed, that of the crossing nearest 0 dB (the gate compares its magnitude)."
        ),
    )
    z, co = metrics.tracking.z, metrics.control
    s.add_text(
        f"Over the scenario: depth error max {z.max_abs:.3g} m, RMSE {z.rmse:.3g} m; command "
        f"saturated {100 * co.saturated_fraction:.1f} % of the run (longest "
        f"{co.longest_saturation_s:.2f} s)."
    )
    for w in warned:
        s.add_text(f"Warning ({w.code}): {w.message}", note=True)


def _configuration_section(report: Report, config: Config) -> None:
    s = report.add_section("Configuration", status="info")
    v, c, sc = config.vehicle, config.controller, config.scenario
    s.add_table(
        ["group", "values"],
        [
            ["vehicle", f"u0 = {v.u0:g} m/s, a1 = {v.a1:g} 1/s, a2 = {v.a2:g} 1/s², "
                        f"b1 = {v.b1:g} 1/s², tau_act = {v.tau_act:g} s"],
            ["controller", f"kp = {c.kp:g}, ki = {c.ki:g}, kd = {c.kd:g}, "
                           f"u_limit = ±{c.u_limit_deg:g}°, feedback = {c.feedback}"],
            ["filter", f"Q = diag{tuple(config.kalman.q_diag)}, "
                       f"R = diag{tuple(float(f'{r:.4g}') for r in config.kalman.r_diag)}, "
                       f"a2_est = {config.a2_est:g}"],
            ["scenario", f"ts = {sc.ts:g} s ({sc.discretization}), duration = {sc.duration:g} s, "
                         f"seed = {config.sensor.seed}"],
        ],
    )  # fmt: skip
    s.add_code(
        config_to_toml(config),
        summary="The whole resolved configuration (config.toml, written beside this report)",
    )


def _margins_section(report: Report, margins: dict[str, LoopMargins]) -> None:
    all_stable = all(m.stable for m in margins.values())
    s = report.add_section("Margins of every loop", status="pass" if all_stable else "fail")
    rows = []
    for key, m in margins.items():
        rows.append([
            LOOP_TITLES.get(key, key),
            Cell("yes", "pass") if m.stable else Cell("NO", "fail"),
            f"{_fmt(m.gm_db, ' dB')} at {_fmt(m.wpc_rad_s, ' rad/s')}",
            f"{_fmt(m.gm_upper_db, ' dB')} / {_fmt(m.gm_lower_db, ' dB')}",
            f"{_fmt(m.pm_deg, '°')} at {_fmt(m.wgc_rad_s, ' rad/s')}",
            _fmt(m.delay_margin_s, " s"),
            f"{_fmt(m.disk_margin)} (±{_fmt(m.disk_gm_db, ' dB', 3)}, "
            f"±{_fmt(m.disk_pm_deg, '°', 3)})",
            _fmt(m.ms) if m.stable else Cell("undefined (unstable)", "fail"),
        ])  # fmt: skip
    s.add_table(
        ["loop", "stable", "GM (critical)", "GM upper / lower", "PM", "delay margin",
         "disk margin α", "Ms"],
        rows,
        caption=(
            "" if all_stable
            else "Margins of an unstable loop are distances from a boundary already crossed; "
            "its peak sensitivity max |1/(1+L)| is not defined (the sensitivity is not a "
            "stable transfer function)."
        ),
    )  # fmt: skip
    s.add_table(
        ["loop", "closed-loop poles nearest instability"],
        [[LOOP_TITLES.get(k, k), _pole_list(m)] for k, m in margins.items()],
    )
    notes = sorted({f"{k}: {field_}: {text}" for k, m in margins.items()
                    for field_, text in m.notes.items()})  # fmt: skip
    for note in notes:
        s.add_text(note, note=True)


def _frequency_sections(
    report: Report,
    models: LoopModels,
    loops: dict[str, ct.LTI],
    margins: dict[str, LoopMargins],
) -> None:
    config = models.config
    ms = list(margins.values())
    # one grid for every loop: two decades below the slowest plant mode to the Nyquist frequency
    nyquist = math.pi / config.scenario.ts
    omega = np.logspace(-2, math.log10(0.999 * nyquist), 800)
    s = report.add_section("Bode and Nyquist")
    s.add_figure(bode_figure(ms, omega), "Bode plot of every loop, gain and phase margins marked.")
    s.add_figure(
        nyquist_figure(ms),
        "Nyquist plot with the unit circle, the −1 point and the 1/Ms circle of each loop.",
    )
    s = report.add_section("Root locus")
    s.add_figure(
        root_locus_figure(loops["continuous"]),
        "Closed-loop poles of k·L(s) against the overall gain k; the design (k = 1) marked.",
    )
    s.add_figure(
        root_locus_figure(loops["discrete"]),
        "The same for the discrete loop, against the unit circle.",
    )
    s = report.add_section("Gang of four")
    if models.law.error_law() is not None:
        s.add_figure(
            gang_of_four_figure(models),
            "|S|, |PS|, |CS| and |T| of the depth PID loop, continuous and discrete.",
        )
    else:
        s.add_text(
            "The gang of four of a one-degree-of-freedom loop (P and C from the depth error) "
            "does not describe a state-feedback design; shown instead are the sensitivity and "
            "complementary sensitivity at the plant input, where every loop above is broken."
        )
        s.add_figure(
            input_sensitivity_figure(list(margins.values()), omega),
            "|S| = |1/(1+L)| and |T| = |L/(1+L)| at the plant input, every loop.",
        )


def _time_response_section(report: Report, result: SimulationResult, metrics: RunMetrics) -> None:
    s = report.add_section("Closed-loop time response")
    sc = result.config.scenario
    s.add_text(
        f"The nonlinear loop (saturation, anti-windup, Kalman filter) simulated over the "
        f"configuration's scenario: {sc.duration:g} s at ts = {sc.ts:g} s, seed "
        f"{result.config.sensor.seed}."
    )
    s.add_figure(fig_depth(result), "Reference, true, measured and estimated depth.")
    s.add_figure(fig_command(result), "The rudder command, its limits and the saturated samples.")
    s.add_figure(fig_pitch(result), "Pitch angle: true, measured and estimated.")
    rows = [
        [name, SIGNAL_UNITS[name], st.mae, st.rmse, st.bias, st.std, st.max_abs]
        for name, st in metrics.tracking.items()
    ]
    s.add_table(
        ["tracking error", "unit", "MAE", "RMSE", "bias", "STD", "max |e|"],
        rows,
        caption="Over the whole run; the pitch and rate references are 0.",
    )
    steps = [
        [f"{st.t_step:g} s", f"{st.size:+g} m", _fmt(st.rise_time, " s"),
         "never" if st.settling_time is None else _fmt(st.settling_time, " s"),
         f"{st.overshoot_pct:.1f} %", f"±{st.band:.3g} m"]
        for st in metrics.steps
    ]  # fmt: skip
    if steps:
        s.add_table(
            ["step at", "size", "rise time 10–90 %", "settling time", "overshoot", "band"],
            steps,
        )
    co = metrics.control
    s.add_text(
        f"Command saturated {100 * co.saturated_fraction:.1f} % of the run, longest stretch "
        f"{co.longest_saturation_s:.2f} s; max |δ_cmd| = {co.max_abs_delta_cmd:.3f} rad "
        f"(limit {co.u_limit:.3f} rad)."
    )


def _filter_section(
    report: Report, models: LoopModels, result: SimulationResult, health: FilterHealth, runs: int
) -> None:
    config = result.config
    engine = "batch"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        mc = run_montecarlo(models, runs, engine=engine, progress=False)
    tests = mc.consistency
    verdicts = {t.verdict for t in tests.values()}
    if all(t.passed for t in tests.values()):
        status = "pass"
    elif "optimistic" in verdicts:
        status = "fail"
    else:
        status = "info"
    if health.diverging:
        status = "fail"
    s = report.add_section("Filter consistency", status=status)
    first = next(iter(tests.values()))  # the batch engine always gives the NEES
    s.add_text(
        f"Monte Carlo over {mc.n} runs of the scenario ({engine} engine; independent noise "
        f"seeds derived from seed {config.sensor.seed}): for a consistent filter the "
        "run-averaged NEES (x − x̂)ᵀP⁻¹(x − x̂) is χ²(4N)/N and the NIS rᵀS⁻¹r χ²(3N)/N "
        "at every step. Tested "
        f"from t = {mc.signals.t[first.first_step]:g} s (after the start-up transient) "
        f"against two-sided bounds at {100 * first.confidence:g} % confidence; the filter "
        f"passes when at least {100 * first.required_inside:g} % of the steps fall inside."
    )
    if "nis" not in tests:
        s.add_text(
            "The NIS is not tested over the runs: with sensor faults the measurements the "
            "filter uses differ from run to run and the spikes are not Gaussian, so its "
            "run average is not χ²(3N)/N (the run's own windowed NIS test is below)."
        )
    rows = []
    for name, t in tests.items():
        verdict = Cell(t.verdict, "pass" if t.passed else "fail")
        rows.append([name.upper(), t.dof, t.mean, f"[{t.lower:.4g}, {t.upper:.4g}]",
                     f"{100 * t.inside_fraction:.1f} %", f"{100 * t.below_fraction:.1f} %",
                     f"{100 * t.above_fraction:.1f} %", verdict])  # fmt: skip
    s.add_table(
        ["statistic", "dof", "mean", "interval of the run average", "steps inside", "below",
         "above", "verdict"],
        rows,
    )  # fmt: skip
    s.add_text(
        "Below the interval the covariance is larger than the errors (a conservative filter: "
        "its Q covers process noise the simulated plant does not have); above it, smaller "
        "(an optimistic filter, whose estimates are trusted more than they deserve)."
    )
    for name, t in tests.items():
        s.add_figure(t.plot(mc.signals.t), f"Run-averaged {name.upper()} and its interval.")
    if health.diverging:
        s.add_text(f"The run's filter is diverging: {_divergence_text(health)}")
    else:
        s.add_text(f"In the run of the scenario itself: {_divergence_text(health)}")
    s.add_figure(fig_estimation_errors(result), "Estimation errors of z, θ and q in the run.")
    s.add_figure(_nis_figure(result, health), "The run's NIS per sample and its windowed mean.")


def _divergence_text(health: FilterHealth) -> str:
    mean = "—" if health.mean_nis is None else f"{health.mean_nis:.3g}"
    return (
        f"mean NIS {mean} (3 expected); of its {health.windows} windows of "
        f"{health.window_s:g} s, {100 * health.above_fraction:.0f} % lie above and "
        f"{100 * health.below_fraction:.0f} % below the {100 * health.confidence:g} % bounds of "
        f"a window's mean; longest stretch above {health.longest_above_s:g} s."
    )


def _nis_figure(result: SimulationResult, health: FilterHealth) -> Figure:
    """NIS per step and its windowed mean, with the windows' χ² bounds (scipy.stats.chi2);
    the title counts the samples the log axis cannot draw (a diverging filter's)."""
    ts = result.config.scenario.ts
    m = max(1, round(health.window_s / ts))
    nis = np.asarray(result.nis, dtype=float)
    n_win = nis.size // m
    fig = Figure(figsize=(9, 3.6), layout="constrained")
    ax = fig.subplots()
    # a NIS of zero or NaN (no measurement) is not drawn on the log axis, nor counted
    shown, off = drawable(np.where(nis == 0, np.nan, nis), log=True)
    off &= ~np.isnan(nis) & (nis != 0)
    ax.semilogy(result.t, shown, ".", ms=1.5, color="0.6",
                label="NIS per sample")  # fmt: skip
    if n_win:
        windows = nis[: n_win * m].reshape(n_win, m)
        centres = (np.arange(n_win) + 0.5) * m * ts
        with warnings.catch_warnings():  # a window of NaN (no measurement): a gap
            warnings.simplefilter("ignore", RuntimeWarning)
            window_mean, _ = drawable(np.nanmean(windows, axis=1), log=True)
        ax.semilogy(centres, window_mean, "o-", color="C0", ms=3,
                    label=f"mean over {health.window_s:g} s windows")  # fmt: skip
        lo_q, hi_q = (1 - health.confidence) / 2, 1 - (1 - health.confidence) / 2
        dof = 3 * m
        ax.axhline(chi2.ppf(hi_q, dof) / m, color="C3", ls="--", lw=1,
                   label=f"{100 * health.confidence:g} % bounds of the window mean")  # fmt: skip
        ax.axhline(chi2.ppf(lo_q, dof) / m, color="C3", ls="--", lw=1)
    ax.axhline(3.0, color="k", lw=0.8, label="expected mean (3)")
    title = with_note("Normalised innovation squared", off_scale_note(off, "samples"))
    ax.set(xlabel="time [s]", ylabel="NIS [–]", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")
    return fig


def _limit_cycle_section(
    report: Report, models: LoopModels, result: SimulationResult, unstable: list[str]
) -> None:
    lc = limit_cycle(models, result)
    p, meas = lc.prediction, lc.measured
    s = report.add_section("Limit cycle", status="fail" if p.predicted else "info")
    s.add_text(
        f"The linear loop is unstable ({', '.join(unstable)}), so the small-signal response "
        "grows until the rudder saturates. A describing-function analysis of the saturation "
        f"against the linear part it sees ({p.model}) predicts whether the saturated loop "
        "settles into a sustained oscillation, and with which amplitude and frequency."
    )
    rows = [["predicted", "yes" if p.predicted else "no", "—"]]
    if p.predicted:
        period = 2 * math.pi / p.frequency_rad_s
        m_freq = meas.frequency_rad_s if meas is not None and meas.periodic else math.nan
        rows += [
            ["frequency", f"{p.frequency_rad_s:.4g} rad/s (period {period:.3g} s)",
             _fmt(m_freq, " rad/s") + ("" if math.isnan(m_freq)
                                       else f" (period {2 * math.pi / m_freq:.3g} s)")],
            ["amplitude at the saturation input", f"{p.amplitude:.4g} rad",
             _fmt(meas.first_harmonic["u"], " rad") if meas is not None else "—"],
        ]  # fmt: skip
        for key, unit in SIGNAL_UNITS.items():
            measured = meas.first_harmonic.get(key, math.nan) if meas is not None else math.nan
            rows.append([f"amplitude of {key}", _fmt(p.amplitudes.get(key, math.nan), f" {unit}"),
                         _fmt(measured, f" {unit}")])  # fmt: skip
    s.add_table(
        ["", "describing function", "simulated (first harmonic over the tail)"],
        rows,
    )
    if meas is not None:
        s.add_text(
            f"The simulation's tail from {meas.t_from:g} s holds {meas.n_cycles} cycles, "
            f"{'regular' if meas.periodic else 'not regular'}; the command is saturated "
            f"{100 * meas.saturated_fraction:.0f} % of it"
            + (" — a saturation limit cycle." if meas.is_limit_cycle else ".")
        )
    diff = lc.comparison()
    if diff:
        s.add_text(
            "Simulated relative to predicted: "
            + ", ".join(f"{k} {100 * v:+.1f} %" for k, v in diff.items() if v is not None)
            + "."
        )
    for key, text in sorted(p.notes.items()):
        s.add_text(f"{key}: {text}", note=True)
    s.add_figure(lc.plot(), "H(jω) of the loop seen by the saturation against −1/N(a).")


def _vehicle_section(report: Report, models: LoopModels, runs: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)  # stated in the summary
        check = check_on_vehicle(models, mc_runs=runs)
    check.add_to_report(report)
    report.section(SECTION_TITLE).add_text(
        f"The Monte Carlo campaigns of this section have {runs} runs each "
        "(depth_design.reporting.check_on_vehicle runs 200 by default).",
        note=True,
    )
