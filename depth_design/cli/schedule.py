"""``depth-design schedule``: design over forward speed, interpolate, check, fly a ramp.

At each speed of ``--speeds`` the design model at that speed is designed
(:func:`~depth_design.scheduling.design.design_schedule`); the designs make a
``[schedule]``, checked by frozen-speed margins on a grid ``--refine`` times finer
against the fixed-gain design (:func:`~depth_design.scheduling.check.check_schedule`) and
flown through a speed ramp (:func:`~depth_design.scheduling.ramp.fly_ramp`). ``--out``
receives, all or nothing, ``schedule.toml`` (loadable by every command), ``schedule.json``
and the figures ``gains.png``, ``margins.png`` and ``ramp.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from ._common import add_margin_arguments, add_output_arguments, command_parser, config_from_args

__all__ = ["add_parser", "run"]


HELP = "design at several forward speeds, interpolate the gains, check and fly a ramp"
DESCRIPTION = """
Design the structure at each speed of --speeds on the design model at that speed,
tabulate the gains as a [schedule], check the frozen-speed margins between the
design points against the fixed-gain design, fly a speed ramp, and write it all.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "schedule", run, help=HELP, description=DESCRIPTION, config=True)
    p.add_argument(
        "--speeds",
        required=True,
        metavar="START:STOP:STEP",
        help="design speeds [m/s]: START:STOP:STEP (ends included) or U1,U2,...",
    )
    p.add_argument(
        "--structure", default=None, help="pid, cascade or lqi (default: [controller] structure)"
    )
    p.add_argument(
        "--design",
        choices=("tune", "lqr"),
        default="tune",
        help="tune at each speed, or (lqi) keep the weights and recompute K by "
        "dlqr at each speed (default: tune)",
    )
    p.add_argument(
        "--interpolation",
        choices=("linear", "nearest"),
        default="linear",
        help="between design points: linear in speed on each gain, or the nearest point's "
        "(default: linear)",
    )
    p.add_argument(
        "--refine",
        type=int,
        default=10,
        metavar="N",
        help="the check's grid is N times finer than the design points (default 10)",
    )
    p.add_argument(
        "--fixed-speed",
        type=_fixed_speed,
        default="best",
        metavar="U|best",
        help="the fixed-gain design compared with the schedule: the design point nearest U, "
        "or (default) the best one, whose gains held at every speed keep the best worst case "
        "(stable everywhere, then the largest lowest |PM|, then the largest lowest GM)",
    )
    add_margin_arguments(
        p,
        "the tuner's gain-margin requirement at each speed [dB] (default %(default)g)",
        "the tuner's phase-margin requirement at each speed [deg] (default %(default)g)",
    )
    p.add_argument("--seed", type=int, default=0, help="the tuner's seed (default 0)")
    p.add_argument(
        "--maxiter", type=int, default=40, help="the tuner's generations a speed (default 40)"
    )
    p.add_argument(
        "--popsize",
        type=int,
        default=None,
        help="the tuner's population multiplier (default the structure's)",
    )
    p.add_argument(
        "--ramp",
        default=None,
        metavar="FIRST:LAST",
        help="the ramp's speeds [m/s] (default: the first and last design point)",
    )
    p.add_argument(
        "--ramp-duration",
        type=float,
        default=None,
        metavar="S",
        help="the ramp's length [s] (default: the scenario's duration)",
    )
    p.add_argument("--no-ramp", action="store_true", help="do not fly the ramp")
    add_output_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _ramp_speeds(text: str | None) -> tuple[float, float] | None:
    from ..core.errors import ConfigError

    if text is None:
        return None
    try:
        lo, hi = (float(p) for p in text.split(":"))
    except ValueError:
        raise ConfigError(f"--ramp must be FIRST:LAST speeds [m/s]; got {text!r}") from None
    if not (math.isfinite(hi) and 0.0 < lo <= hi):
        raise ConfigError(f"--ramp must be FIRST:LAST with 0 < FIRST ≤ LAST; got {text!r}")
    return lo, hi


def _fmt(x: float | None, unit: str) -> str:
    return "none" if x is None else f"{x:.2f} {unit}"


def summary(design: Any, check: Any, ramp: Any) -> str:
    """The lines a person reads after the command."""
    lines = []
    for p in design.points:
        extra = f" ({p.reason})" if p.reason else ""
        lines.append(f"{p.speed:g} m/s: {p.status} in {p.wall_time_s:.2f} s{extra}")
    worst = check.worst()
    lines.append(
        f"frozen-speed margins over {check.fine[0]:g}–{check.fine[-1]:g} m/s "
        f"({check.fine.size} speeds); fixed-gain design: {check.fixed_speed:g} m/s"
    )
    for d in ("scheduled", "fixed"):
        for key, w in worst[d].items():
            up, dn, pm = w["gm_upper_db"], w["gm_lower_db"], w["pm_deg"]
            lines.append(
                f"  {d:9s} {key:14s} stable {'everywhere' if w['stable_everywhere'] else 'NOT at ' + str(w['unstable_speeds'][:3])}; "  # noqa: E501
                f"GM up {_fmt(up['value'], 'dB')} @ {up['speed_m_s']}, GM down "
                f"{_fmt(dn['value'], 'dB')} @ {dn['speed_m_s']}, PM {_fmt(pm['value'], '°')} @ "
                f"{pm['speed_m_s']}"
            )
    if ramp is not None:
        for d, r in ramp.runs.items():
            m = r.metrics
            lines.append(
                f"ramp {ramp.speeds[0]:g}→{ramp.speeds[1]:g} m/s {d:9s}: depth RMSE "
                f"{m.rmse_m:.3f} m (holding {m.hold_rmse_m:.3f} m), overshoot max "
                f"{m.max_overshoot_pct:.1f} %, fin rms {m.fin_rms_deg:.2f}°, travel "
                f"{m.fin_travel_deg:.0f}°, clipped {100 * m.saturated_fraction:.1f} %"
            )
    return "\n".join(lines)


def _fixed_speed(text: str) -> float | str:
    if text == "best":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be 'best' or a speed > 0; got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be 'best' or a speed > 0; got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    config = config_from_args(args)
    from ..core.errors import ConfigError
    from ..core.files import check_output_dir
    from ..scheduling.speed import parse_speeds

    speeds = parse_speeds(args.speeds)
    ramp_speeds = _ramp_speeds(args.ramp)
    if not (isinstance(args.refine, int) and 1 <= args.refine <= 1000):
        raise ConfigError(f"--refine must be an integer in 1…1000; got {args.refine}")
    check_output_dir(args.out, args.force)  # fail before the designs, not after them
    from ..config.toml import config_to_toml
    from ..core.files import staged_output_dir, write_bytes_atomic, write_text_atomic
    from ..core.version import __version__
    from ..reporting.outputs import figure_png
    from ..scheduling.check import best_fixed_speed, check_schedule, frozen_grid
    from ..scheduling.design import design_schedule
    from ..scheduling.frozen import fixed_schedule, schedule_speeds
    from ..scheduling.ramp import fly_ramp

    def progress(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"depth-design schedule: {line}\n")

    design = design_schedule(
        config,
        speeds,
        structure=args.structure,
        design=args.design,
        interpolation=args.interpolation,
        min_gm_db=args.min_gm_db,
        min_pm_deg=args.min_pm_deg,
        seed=args.seed,
        maxiter=args.maxiter,
        popsize=args.popsize,
        progress=progress,
    )
    sched = design.config
    if args.fixed_speed == "best":
        args.fixed_speed = best_fixed_speed(sched, args.refine)
        progress(f"best fixed-gain design: the one made at {args.fixed_speed:g} m/s")
    t_grid = time.perf_counter()
    _, fine = schedule_speeds(sched, args.refine)
    grids = {
        "scheduled": frozen_grid(sched, fine),
        "fixed": frozen_grid(sched, fine, fixed_schedule(sched, args.fixed_speed)),
    }
    t_grid = time.perf_counter() - t_grid
    check = check_schedule(sched, args.refine, args.fixed_speed, grids=grids)
    progress(f"margins checked on {fine.size} speeds in {check.wall_time_s + t_grid:.2f} s")
    ramp = None
    if not args.no_ramp:
        ramp = fly_ramp(
            sched,
            speeds=ramp_speeds,
            duration=args.ramp_duration,
            refine=args.refine,
            fixed_speed=args.fixed_speed,
            grids=grids,
        )
        progress(f"ramp flown in {ramp.wall_time_s:.2f} s")
    figures = {"gains": design.plot(), "margins": check.plot()}
    if ramp is not None:
        figures["ramp"] = ramp.plot()
    pngs = {name: figure_png(fig) for name, fig in figures.items()}
    skipped = [p for p in design.points if p.status != "designed"]
    header = (
        f"# written by depth-design schedule --speeds {args.speeds} --structure "
        f"{design.structure} --design {design.design} from "
        f"{args.config if args.config is not None else 'the paper defaults'}\n"
        f"# [schedule]: {len(design.designed)} design points; every other section is the "
        "design frozen at the configuration's speed\n"
        + "".join(f"# skipped {p.speed:g} m/s: {p.reason}\n" for p in skipped)
    )
    total = time.perf_counter() - t0
    numbers = {
        "design": design.to_dict(),
        "check": check.to_dict(),
        "ramp": None if ramp is None else ramp.to_dict(),
        "timings_s": {
            "design": design.wall_time_s,
            "frozen_grid": t_grid,
            "margins": check.wall_time_s,
            "ramp": None if ramp is None else ramp.wall_time_s,
            "total": total,
        },
        "version": __version__,
    }
    text = json.dumps(numbers, indent=2, allow_nan=False) + "\n"
    with staged_output_dir(args.out, force=args.force) as stage:
        write_text_atomic(stage / "schedule.toml", header + config_to_toml(sched))
        write_text_atomic(stage / "schedule.json", text)
        for name, data in pngs.items():
            write_bytes_atomic(stage / f"{name}.png", data)
    print(summary(design, check, ramp))
    print(f"wrote {args.out} in {total:.1f} s")
    return 0
