"""``depth-design montecarlo``: many seeded runs, sampled parameters, their statistics."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..campaigns.engines import ENGINES
from ..config.toml import config_to_toml
from ..core.errors import ConfigError, OutputExistsError
from ..core.files import check_output_dir, staged_output_dir, write_bytes_atomic, write_text_atomic
from ._common import (
    add_output_arguments,
    checked_number,
    command_parser,
    models_from_args,
)

if TYPE_CHECKING:
    from ..campaigns.results import MonteCarloResult


_positive_int = checked_number(int, lambda v: v >= 1, "≥ 1")


HELP = "Monte Carlo campaign: metric statistics, stability, margins, NEES/NIS"
DESCRIPTION = """
Run N closed loops with independent noise seeds derived from the config's seed
and, with --vary, parameters sampled uniformly within ± the given widths (vehicle
parameters of the true plant; the controller and filter keep the nominal design).
Reports each metric's mean, std, percentiles and 95 % CI on the mean, the stable
fraction, the gain/phase margins over the samples and the filter's NEES/NIS
consistency.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "montecarlo", run, help=HELP, description=DESCRIPTION, config=True)
    p.add_argument(
        "-n", "--runs", type=_positive_int, required=True, metavar="N", help="number of runs (≥ 2)"
    )
    p.add_argument(
        "--vary",
        metavar="SPEC",
        help="parameters to sample, e.g. 'u0=±10%%,a2=±20%%,b1=±20%%,tau_act=±30%%' "
        "(also kp, ki, kd, u_limit_deg; '+-' for '±'; no %% for an absolute width)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="batch",
        help="batch (vectorised, default) or reference (run by run, slow)",
    )
    p.add_argument(
        "--scheduler",
        metavar="local|ADDRESS",
        help="run the chunks on Dask: 'local' starts a LocalCluster, else a scheduler address",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=30.0,
        metavar="SECONDS",
        help="with --scheduler: how long a lost scheduler may stay away before the campaign "
        "stops, its finished chunks kept for --resume (default 30)",
    )
    p.add_argument(
        "--chunk-size",
        type=_positive_int,
        default=1000,
        metavar="M",
        help="runs per chunk / Dask task (default 1000)",
    )
    p.add_argument(
        "--tail-bound",
        type=float,
        default=1.0,
        metavar="METRES",
        help="bound on |z_ref - z| over the last quarter of a run (default 1 m)",
    )
    bar = p.add_mutually_exclusive_group()
    bar.add_argument(
        "--progress",
        dest="progress",
        action="store_true",
        default=None,
        help="show a progress bar (default: when stderr is a terminal)",
    )
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    add_output_arguments(
        p, help="write montecarlo.json, runs.csv, the figures and config.toml", required=False
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the campaign interrupted while writing to --out from its finished "
        "chunks (the same config, --vary, -n, seed, chunk size and engine)",
    )


def summary(result: MonteCarloResult) -> str:
    """A few lines a person reads after a campaign (:meth:`MonteCarloResult.summary`)."""
    return result.summary()


def write_outputs(result: MonteCarloResult, out: Path, *, force: bool = False) -> None:
    """``montecarlo.json``, ``runs.csv``, the figures as PNG and ``config.toml``, all or none."""
    from ..reporting.outputs import figure_png

    with staged_output_dir(out, force=force) as stage:
        text = json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n"
        write_text_atomic(stage / "montecarlo.json", text)
        result.write_runs_csv(stage / "runs.csv")  # the staged folder is put in place whole
        for name, fig in result.plot().items():
            write_bytes_atomic(stage / f"{name}.png", figure_png(fig))
        write_text_atomic(stage / "config.toml", config_to_toml(result.config))


def run(args: argparse.Namespace) -> int:
    models = models_from_args(args)
    from ..campaigns.checkpoint import Checkpoint

    checkpoint = None
    if args.resume and args.out is None:
        raise ConfigError("--resume needs --out DIR, the folder of the interrupted campaign")
    if args.out is not None:
        check_output_dir(args.out, args.force)  # fail before the campaign, not after it
        checkpoint = Checkpoint(args.out)
        if checkpoint.exists() and not (args.resume or args.force):
            raise OutputExistsError(
                f"an interrupted campaign for --out {str(args.out)!r} is kept in "
                f"{checkpoint.path}; pass --resume to continue it, or --force to start again"
            )
    from ..campaigns.montecarlo import run_montecarlo

    try:
        result = run_montecarlo(
            models,
            args.runs,
            vary=args.vary,
            engine=args.engine,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            progress=args.progress,
            tail_bound_m=args.tail_bound,
            checkpoint=checkpoint,
            resume=args.resume,
            scheduler_timeout=args.scheduler_timeout,
        )
    except KeyboardInterrupt:
        if checkpoint is None:
            raise
        chunks = -(-args.runs // args.chunk_size)
        sys.stderr.write(
            f"depth-design montecarlo: interrupted; {checkpoint.finished()} of {chunks} chunks "
            f"are kept in {checkpoint.path}: run the same command with --resume to finish "
            "the campaign\n"
        )
        return 130
    # the summary reads the table of runs, which is the checkpoint's files: before they go
    text = (
        json.dumps(result.to_dict(), indent=2, allow_nan=False) if args.json else summary(result)
    )
    if args.out is not None:
        write_outputs(result, args.out, force=args.force)
        assert checkpoint is not None
        checkpoint.discard()
    print(text)
    if args.out is not None and not args.json:
        print(f"wrote {args.out}")
    return 0
