"""``depth-design margins``: loop margins, limit cycle and discretisation; the CI gate.

Exit status: 0 when the analysis ran (and, with ``--check``, every loop passed),
1 when ``--check`` found a loop unstable or short of a threshold (each failure
listed, saying by how much: after the table, or on stderr with ``--json``), 2 on
bad input (with ``--junit``, the report then holds one test case in error).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..analysis.gate import GateResult, junit_error_xml
from ..config.toml import config_to_toml
from ..core.errors import ConfigError
from ..core.files import check_output_dir, staged_output_dir, write_bytes_atomic, write_text_atomic
from ._common import (
    add_threshold_arguments,
    command_parser,
    models_from_args,
    thresholds_from_args,
)

HELP = "stability margins of every loop, limit cycle, discretisation; --check gates CI"
DESCRIPTION = """
Margins of the continuous loop, the discrete loop and the loop with the Kalman
filter in it; the describing-function limit cycle against the simulation; Euler,
ZOH and Tustin side by side. --check exits 1 when a loop is unstable or short of
a threshold.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "margins", run, help=HELP, description=DESCRIPTION, config=True)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 unless every loop is stable and meets every threshold",
    )
    add_threshold_arguments(
        p,
        (
            "smallest gain margin [dB] (default %(default)g)",
            "smallest phase margin [deg] (default %(default)g)",
            "smallest disk margin α (default: not checked)",
        ),
    )
    p.add_argument(
        "--junit",
        type=Path,
        metavar="FILE",
        help="write the gate's result as JUnit XML (one test case per loop × criterion)",
    )
    p.add_argument(
        "--plots",
        type=Path,
        metavar="DIR",
        help="write the loop-shaping figures, margins.json and config.toml",
    )
    p.add_argument("--force", action="store_true", help="replace a non-empty --plots folder")
    p.add_argument(
        "--uncertain",
        metavar="SPEC",
        help="a box of true-plant and filter parameters, e.g. 'a2=±20%%,b1=±20%%,"
        "tau_act=±30%%,u0=±10%%' (the syntax of montecarlo --vary): the worst case of every "
        "loop's margins over it, checked against a sample, and its robust stability scale; "
        "with --check the thresholds apply to the worst case too",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=10_000,
        metavar="N",
        help="plants of the uniform sample the worst case is checked against (default 10000)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the box's fill and sample (default 0)"
    )
    p.add_argument(
        "--no-simulate",
        action="store_true",
        help="skip the simulation that measures the oscillation",
    )


def run(args: argparse.Namespace) -> int:
    if args.junit is not None and args.junit.is_dir():
        raise ConfigError(f"--junit must name a file; got the folder {str(args.junit)!r}")
    try:
        models = models_from_args(args)
        box = None
        if args.uncertain is not None:
            from ..analysis.uncertainty import UncertainBox

            box = UncertainBox.parse(args.uncertain, models.config)
            if args.samples < 0:
                raise ConfigError(f"--samples must be an integer ≥ 0; got {args.samples}")
            if args.seed < 0:
                raise ConfigError(f"--seed must be an integer ≥ 0; got {args.seed}")
        thresholds = thresholds_from_args(args)
    except ConfigError as exc:  # CI still gets a report, with the reason
        if args.junit is not None:
            args.junit.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(args.junit, junit_error_xml(str(exc)))
        raise
    if args.plots is not None:
        check_output_dir(args.plots, args.force)  # fail before the analysis, not after it
    from ..analysis.summary import analyse_design

    analysis = analyse_design(models, simulate_run=not args.no_simulate)
    gate = analysis.gate(thresholds)
    data = analysis.to_dict()
    schedule = None
    if models.config.schedule.active:  # every design point and a grid ten times finer
        from ..scheduling.check import best_fixed_speed, check_schedule

        schedule = check_schedule(models.config, fixed_speed=best_fixed_speed(models.config))
        gate = GateResult(gate.checks + schedule.gate(thresholds).checks, thresholds)
        data["schedule"] = schedule.to_dict()
    worst = None
    if box is not None:
        from ..analysis.worst_case import worst_case_margins

        worst = worst_case_margins(models, box, n_samples=args.samples, seed=args.seed)
        gate = GateResult(gate.checks + worst.gate(thresholds).checks, thresholds)
        wc = worst.to_dict()
        for key in ("worst_case", "sampled_worst", "robust_stability_scale"):
            data[key] = wc.pop(key)
        data["uncertainty"] = wc
    if args.check or args.junit is not None:
        data["gate"] = gate.to_dict()

    if args.json:
        print(json.dumps(data, indent=2, allow_nan=False))
    else:
        print(analysis.table())
        if schedule is not None:
            print()
            print(_schedule_table(schedule))
        if worst is not None:
            print()
            print(worst.table())
        if args.check or args.junit is not None:
            print()
            print(gate)
    if args.junit is not None:
        args.junit.parent.mkdir(parents=True, exist_ok=True)
        gate.write_junit(args.junit)
    if args.plots is not None:
        from ..reporting.outputs import figure_png

        with staged_output_dir(args.plots, force=args.force) as stage:
            for name, fig in analysis.figures().items():
                write_bytes_atomic(stage / f"{name}.png", figure_png(fig))
            if worst is not None:
                write_bytes_atomic(stage / "worst_case.png", figure_png(worst.plot()))
            if schedule is not None:
                write_bytes_atomic(stage / "schedule.png", figure_png(schedule.plot()))
            write_text_atomic(
                stage / "margins.json", json.dumps(data, indent=2, allow_nan=False) + "\n"
            )
            write_text_atomic(stage / "config.toml", config_to_toml(models.config))
        if not args.json:
            print(f"wrote {args.plots}")
    if args.check and not gate:
        if args.json:  # stdout holds the JSON only: say what failed on stderr
            sys.stderr.write(f"{gate}\n")
        return 1
    return 0


def _schedule_table(check: Any) -> str:
    """The schedule's frozen-speed margins over the grid, scheduled and fixed-gain."""
    lines = [
        f"schedule: {check.speeds.size} design points, frozen-speed margins on "
        f"{check.fine.size} speeds {check.fine[0]:g}–{check.fine[-1]:g} m/s "
        f"(fixed-gain design: {check.fixed_speed:g} m/s)",
        f"{'design':<11}{'loop':<16}{'stable':>7}{'GM up dB':>16}{'GM down dB':>17}{'PM deg':>16}",
    ]

    def cell(x: dict[str, Any]) -> str:
        v, u = x["value"], x["speed_m_s"]
        return "none" if v is None else f"{v:.2f} @ {u:g}"

    for design, loops in check.worst().items():
        for key, row in loops.items():
            lines.append(
                f"{design:<11}{key:<16}{'yes' if row['stable_everywhere'] else 'NO':>7}"
                f"{cell(row['gm_upper_db']):>16}{cell(row['gm_lower_db']):>17}"
                f"{cell(row['pm_deg']):>16}"
            )
    return "\n".join(lines)
