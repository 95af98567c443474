"""``depth-design tune``: gains under margin constraints (PID, cascade, LQI), or the analytic PID.

Exit status: 0 with a design that meets the constraints; 1 when the request is
infeasible (no candidate met it: one line on stderr saying by how much the
closest missed); 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..config.toml import config_to_toml
from ..control.registry import STRUCTURES
from ..core.errors import ConfigError, OutputExistsError
from ..core.files import write_text_atomic
from ..system.warnings import design_warnings
from ._common import add_config_argument, add_margin_arguments, command_parser, config_from_args

if TYPE_CHECKING:
    from ..tuning.result import TuningResult


HELP = "tune a PID, cascade or LQI under margin constraints (or place a PID's crossover)"
DESCRIPTION = """
Search the design that minimises the nonlinear loop's cost (ITAE of noise-free
steps of 0.2-30 m, of a hold run with a persistent offset and of the scenario,
plus saturated time) subject to stability, gain and phase margins on the
continuous, discrete and estimator loops and the structure's time-domain
requirements (PID: the hold run ends within 0.03 m; cascade, LQI: every step of
0.2-20 m settles within 6 s with at most 5 %% overshoot), with scipy's
differential evolution (seeded). --crossover/--target-pm places a PID's gain
crossover analytically instead. Exit 1 when the request is infeasible.
"""

#: The numeric options after the margins, in the order of ``--help``: flag, type,
#: default, metavar and help.
_NUMBERS: tuple[tuple[str, type, float | None, str, str], ...] = (
    ("--max-ms", float, None, "M", "largest peak sensitivity Ms (default: not constrained)"),
    ("--min-disk-margin", float, None, "D", "smallest disk margin α (default: not constrained)"),
    ("--seed", int, 0, "S", "seed of the search"),
    ("--maxiter", int, None, "N", "generations of the evolution (default 40)"),
    ("--popsize", int, None, "P", "population multiplier (default 10 for pid, 8 otherwise)"),
    ("--crossover", float, None, "W", "analytic PID: gain crossover [rad/s] (with --target-pm)"),
    ("--target-pm", float, None, "P", "analytic PID: phase margin at the crossover [deg]"),
    ("--budget", float, None, "SECONDS",
     "stop the search after SECONDS and keep the best feasible design found so far (default: "
     "no limit)"),
)  # fmt: skip


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "tune", run, help=HELP, description=DESCRIPTION)
    p.add_argument("--structure", choices=sorted(STRUCTURES), default="pid",
                   help="control structure to tune (default pid)")  # fmt: skip
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--write-config", type=Path, metavar="OUT.toml",
                   help="write the complete tuned configuration")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace an existing --write-config file")
    add_margin_arguments(p, "smallest gain margin both ways [dB] (default %(default)g)",
                         "smallest phase margin [deg] (default %(default)g)")  # fmt: skip
    for flag, kind, default, metavar, text in _NUMBERS:
        p.add_argument(flag, type=kind, default=default, metavar=metavar, help=text)
    p.add_argument("--resume", action="store_true",
                   help="go on with the interrupted search of the same command (its state is "
                        "kept beside --write-config after each generation) and give the design "
                        "the uninterrupted search gives")  # fmt: skip
    p.add_argument("--uncertain", metavar="SPEC",
                   help="a box of true-plant and filter parameters ('a2=±20%%,b1=±20%%', the "
                        "syntax of montecarlo --vary): the margins must hold over its worst "
                        "case, not only on the nominal plant")  # fmt: skip
    p.add_argument("--no-time-domain", action="store_true",
                   help="tune on the margins alone, without the structure's time-domain "
                        "requirements (steps, hold run, scenario RMSE)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.add_argument("--progress", action="store_true",
                   help="show the progress bar on stderr even when it is not a terminal or "
                        "with --json (default: on a terminal, without --json)")  # fmt: skip


def _f(x: float | None, digits: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}f}"


def summary(result: TuningResult) -> str:
    """The lines a person reads after a tuning."""
    from ..tuning.requirements import LOOPS
    from ..tuning.time_scale import step_duration

    g = result.gains()
    shown = {k: v for k, v in g.items() if k not in ("reference", "structure")}
    lines = [f"{result.structure} ({result.method}): " + ", ".join(
        f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in shown.items()
    )]  # fmt: skip
    if "reference" in g:
        ref = g["reference"]
        lines.append(
            f"reference model: bandwidth {ref['bandwidth_rad_s']:.3g} rad/s, pitch limit "
            f"{ref['theta_limit_deg']:.3g}°, rudder share {ref['u_fraction']:.3g}"
        )
    lines.append(f"{'loop':<15}{'stable':>7}{'GM up dB':>10}{'GM dn dB':>10}{'PM deg':>9}"
                 f"{'disk α':>8}{'Ms':>7}")  # fmt: skip
    for key in LOOPS:
        m = result.margins[key]
        lines.append(
            f"{key:<15}{'yes' if m.stable else 'NO':>7}{m.gm_upper_db:>10.2f}"
            f"{m.gm_lower_db:>10.2f}{m.pm_deg:>9.2f}{m.disk_margin:>8.3f}{m.ms:>7.3f}"
        )
    s = result.step
    settle = "never" if s.settling_time_s is None else f"{s.settling_time_s:.2f} s"
    lines.append(
        f"10 m step: settles (±{s.band_m:g} m) {settle}, overshoot {s.overshoot_pct:.1f} %, "
        f"saturated {100 * s.saturation_fraction:.1f} %"
    )
    sc = result.scenario
    lines.append(
        f"scenario: rmse_z_30_40 {_f(sc.rmse_z_30_40, 4)} m, depth RMSE "
        f"{sc.tracking.z.rmse:.3f} m, saturated "
        f"{100 * sc.control.saturated_fraction:.1f} %"
    )
    lines.append(
        f"hold (0.1 m/s offset): largest error {result.hold.max_abs_error_m:.3f} m, "
        f"left after {step_duration(result.config):g} s {result.hold.final_error_m:+.4f} m"
    )
    lines.append(
        f"cost J {result.cost:.4g} (search {_f(result.cost_fast, 4)}); "
        f"{result.n_candidates} candidates evaluated, {result.n_simulated} simulated, "
        f"{result.wall_time_s:.1f} s"
    )
    return "\n".join(lines)


def _header(args: argparse.Namespace, result: TuningResult) -> str:
    from ..tuning.settings import SearchSettings

    s = result.settings
    how = (
        f"--seed {args.seed} --maxiter {s.maxiter} --popsize {s.popsize} "
        f"({result.n_candidates} candidates)"
        if isinstance(s, SearchSettings)
        else f"--crossover {args.crossover:g} --target-pm {args.target_pm:g}"
    )
    m = result.margins["estimator_loop"]
    td = result.step_requirements
    return (
        f"# written by depth-design tune --structure {result.structure} {how}\n"
        f"# requirements: {result.requirements.describe()}\n"
        f"# time-domain requirements: {'none' if td is None else td.describe()}\n"
        + _box_line(result)
        + f"# estimator loop: GM up {m.gm_upper_db:.2f} dB, PM {m.pm_deg:.2f}°; "
        f"10 m step settles in {_f(result.step.settling_time_s)} s; cost J {result.cost:.4g}\n"
    )


def _box_line(result: TuningResult) -> str:
    """The header's line on the box a design was tuned over (none without one)."""
    from ..tuning.settings import SearchSettings

    s = result.settings
    robust = s.robust if isinstance(s, SearchSettings) else None
    if robust is None:
        return ""
    w = robust.worst_case.estimator_loop
    return (
        f"# over the box {robust.uncertain}: estimator loop worst GM up "
        f"{_f(w.gm_db)} dB, worst PM {_f(w.pm_deg)}° "
        f"({len(robust.rounds)} rounds of worst-case search)\n"
    )


def run(args: argparse.Namespace) -> int:
    analytic = args.crossover is not None or args.target_pm is not None
    if analytic and (args.crossover is None or args.target_pm is None):
        raise ConfigError("--crossover and --target-pm go together; got only one of them")
    if analytic and args.uncertain is not None:
        raise ConfigError(
            "--uncertain needs the search: --crossover/--target-pm place one PID on the "
            "nominal plant"
        )
    if analytic and args.structure != "pid":
        raise ConfigError(
            f"--crossover/--target-pm place a PID's crossover; got --structure {args.structure}"
        )
    if args.write_config is not None and args.write_config.exists() and not args.force:
        raise OutputExistsError(
            f"--write-config {str(args.write_config)!r} exists; pass --force to replace it"
        )
    from ..tuning.checkpoint import SearchCheckpoint

    checkpoint = None
    if args.resume and (args.write_config is None or analytic or args.budget is not None):
        raise ConfigError(
            "--resume needs the search of --write-config OUT.toml, without --budget (a "
            "wall-time budget cannot be repeated) and without --crossover/--target-pm"
        )
    if args.write_config is not None and not analytic and args.budget is None:
        checkpoint = SearchCheckpoint(args.write_config)
        if checkpoint.exists() and not (args.resume or args.force):
            raise OutputExistsError(
                f"an interrupted search for --write-config {str(args.write_config)!r} is kept "
                f"in {checkpoint.path}; pass --resume to continue it, or --force to start again"
            )
    config = config_from_args(args)  # its gains are replaced: its warnings do not apply
    # the bar: forced by --progress, else on a terminal unless --quiet or --json
    progress = True if args.progress else (False if args.quiet or args.json else None)

    from ..tuning.analytic import pid_from_crossover
    from ..tuning.requirements import InfeasibleTuningError
    from ..tuning.search import tune

    try:
        if analytic:
            result = pid_from_crossover(
                config, args.crossover, args.target_pm, min_gm_db=args.min_gm_db,
                max_ms=args.max_ms, min_disk_margin=args.min_disk_margin,
            )  # fmt: skip
        else:
            options: dict[str, Any] = {
                "seed": args.seed, "progress": progress, "budget_s": args.budget,
            }  # fmt: skip
            if args.maxiter is not None:
                options["maxiter"] = args.maxiter
            if args.popsize is not None:
                options["popsize"] = args.popsize
            if args.uncertain is not None:
                options["uncertain"] = args.uncertain
            if args.no_time_domain:
                from ..tuning.requirements import StepRequirements

                options["time_domain"] = StepRequirements()
            result = tune(
                config, args.min_gm_db, args.min_pm_deg, args.max_ms, args.min_disk_margin,
                structure=args.structure, checkpoint=checkpoint, resume=args.resume, **options,
            )  # fmt: skip
    except InfeasibleTuningError as exc:
        sys.stderr.write(f"depth-design tune: infeasible: {exc}\n")
        if checkpoint is not None:
            checkpoint.discard()  # the search ended: there is nothing to resume
        return 1
    except KeyboardInterrupt:
        if checkpoint is None or not checkpoint.exists():
            raise
        sys.stderr.write(
            f"depth-design tune: interrupted; the search's last finished generation is kept "
            f"in {checkpoint.path}: run the same command with --resume to finish it\n"
        )
        return 130
    # printed when the command ends
    args.design_warnings = design_warnings(result.models or result.config)
    if args.write_config is not None:
        write_text_atomic(args.write_config, _header(args, result) + config_to_toml(result.config))
        if checkpoint is not None:
            checkpoint.discard()  # the design is written
    if args.json:
        print(json.dumps(result.to_dict(), indent=2, allow_nan=False))
    else:
        print(summary(result))
        if args.write_config is not None:
            print(f"wrote {args.write_config}")
    return 0
