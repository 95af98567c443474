"""``depth-design experiment``: fly the identification experiment and write its log.

Open loop (a PRBS or doublets on the fin) or closed loop (the configuration's controller
flying a PRBS of depth-reference levels), by default as the truth plant's open-loop
stability says (:mod:`depth_design.identification.closed_loop`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError, OutputExistsError
from ._common import command_parser, config_from_args

HELP = (
    "fly the identification experiment (open loop, or closed loop for a vehicle "
    "unstable in pitch) and write the trial log"
)
DESCRIPTION = """
Fly the configuration's truth plant from its trim and write the log (CSV: t,
delta_cmd, z, theta, q; SI units, marine convention) that 'depth-design
identify --data' reads. Open loop the fin is commanded a PRBS (clock
1.2/sqrt(a2) s of [vehicle] by default) or repeated doublets about the trim
(--amplitude DEG). Closed loop the vehicle is flown by the configuration's own
controller and the depth reference is a PRBS of levels +-M metres about the
initial depth (--reference-amplitude M, clock 3/bandwidth of the closed loop);
the log holds the command the controller sent. By default the experiment is
closed loop when the truth plant is unstable open loop (the REMUS 100's
linearisation, or the linear plant's [vehicle]). Sampled at [scenario] ts with
the [sensor] noise; the same config and seed give the same file.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "experiment", run, help=HELP, description=DESCRIPTION, config=True)
    p.add_argument("--out", type=Path, required=True, metavar="LOG.csv", help="the log to write")
    loop = p.add_mutually_exclusive_group()
    loop.add_argument("--closed-loop", dest="closed_loop", action="store_const", const=True,
                      default=None, help="fly the vehicle by its controller (default when "
                      "the truth plant is unstable open loop)")  # fmt: skip
    loop.add_argument("--open-loop", dest="closed_loop", action="store_const", const=False,
                      help="command the fin directly (default when the truth plant is "
                      "stable open loop)")  # fmt: skip
    p.add_argument("--signal", choices=("prbs", "doublet"), default=None,
                   help="open loop: the fin's excitation (default prbs)")  # fmt: skip
    p.add_argument("--amplitude", type=float, default=None, metavar="DEG",
                   help="open loop: the fin excitation's amplitude [deg] (default 3)")  # fmt: skip
    p.add_argument("--reference-amplitude", type=float, default=None, metavar="M",
                   help="closed loop: the depth reference's PRBS amplitude [m] (default "
                        "0.5)")  # fmt: skip
    p.add_argument("--clock", type=float, default=None, metavar="S",
                   help="the PRBS's clock period (doublet: half-width) [s] (default: from "
                        "the vehicle open loop, from the closed loop's bandwidth closed "
                        "loop)")  # fmt: skip
    p.add_argument("--duration", type=float, default=60.0, metavar="S",
                   help="length of the run [s] (default 60)")  # fmt: skip
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the noise (default [sensor] seed)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace an existing log")


def _check(args: argparse.Namespace) -> None:
    if args.amplitude is not None and not 0.0 < args.amplitude < 90.0:
        raise ConfigError(f"--amplitude must be in (0, 90) deg; got {args.amplitude:g}")
    if args.reference_amplitude is not None and not args.reference_amplitude > 0.0:
        raise ConfigError(f"--reference-amplitude must be > 0 m; got {args.reference_amplitude:g}")
    if args.clock is not None and not args.clock > 0.0:
        raise ConfigError(f"--clock must be > 0 s; got {args.clock:g}")
    if not args.duration > 0.0:
        raise ConfigError(f"--duration must be > 0 s; got {args.duration:g}")
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be ≥ 0; got {args.seed}")
    if args.closed_loop is True and (args.amplitude is not None or args.signal == "doublet"):
        raise ConfigError(
            "--closed-loop excites through the depth reference: give --reference-amplitude "
            "M, not --amplitude or --signal doublet"
        )
    if args.closed_loop is False and args.reference_amplitude is not None:
        raise ConfigError("--open-loop excites the fin: give --amplitude DEG, not "
                          "--reference-amplitude")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    if out.is_dir():
        raise OutputExistsError(f"--out {str(out)!r} is a folder; give the log's file name")
    if out.exists() and not args.force:
        raise OutputExistsError(f"--out {str(out)!r} exists; pass --force to replace it")
    _check(args)
    config = config_from_args(args)
    from ..identification.closed_loop import open_loop_unstable
    from ..identification.experiment import run_experiment

    closed = args.closed_loop
    if closed is None:
        closed = open_loop_unstable(config)
        wrong = "--amplitude" if args.amplitude is not None else "--signal doublet"
        if closed and (args.amplitude is not None or args.signal == "doublet"):
            raise ConfigError(
                f"the truth plant is unstable open loop, so the experiment is closed loop "
                f"(excited through the depth reference, --reference-amplitude M); {wrong} is "
                "for --open-loop"
            )
        if not closed and args.reference_amplitude is not None:
            raise ConfigError(
                "the truth plant is stable open loop, so the experiment is open loop; "
                "--reference-amplitude is for --closed-loop"
            )
    if closed:
        log = run_experiment(config, closed_loop=True, duration=args.duration, seed=args.seed,
                             reference_amplitude=args.reference_amplitude,
                             clock_period=args.clock)  # fmt: skip
    else:
        log = run_experiment(config, closed_loop=False, signal=args.signal or "prbs",
                             amplitude_deg=args.amplitude, duration=args.duration,
                             seed=args.seed, clock_period=args.clock)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    log.write(out)
    print(log.summary())
    print(f"wrote {out}")
    return 0
