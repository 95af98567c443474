"""``depth-design identify``: fit the design model to a trial log and write what it found."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core.errors import ConfigError
from ..core.files import check_output_dir, staged_output_dir, write_bytes_atomic, write_text_atomic
from ._common import add_config_argument, checked_number, command_parser, config_from_args

if TYPE_CHECKING:
    from ..identification.result import Identification


_fraction = checked_number(float, lambda v: 0.0 < v <= 1.0, "in (0, 1]")


def _segment(text: str) -> float | None:
    """``auto`` (None), ``single`` (inf) or a length > 0 [s]."""
    word = text.strip().lower()
    if word == "auto":
        return None
    if word == "single":
        return math.inf
    try:
        value = float(word)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be 'auto', 'single' or a length in seconds; got {text!r}"
        ) from None
    if not value > 0.0 or math.isnan(value):
        raise argparse.ArgumentTypeError(f"must be > 0 s; got {value:g}")
    return value


HELP = "identify the design model (u0, a1, a2, b1, tau_act) and the sensor noise from a trial log"
DESCRIPTION = """
Fit the 4-state design model to a trial log (CSV with columns t, delta_cmd, z,
theta, q in SI units and the marine convention; empty cells are missing
samples) by output error, with each output weighted by its noise estimated
from the residuals; a model unstable in pitch is fitted by multiple shooting
(segments of --segment seconds, each from its own state). Writes
identified.toml (a complete configuration for 'depth-design tune --config'),
identification.json (estimates with 95 % intervals, NRMSE fits, whiteness
tests) and the figures.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "identify", run, help=HELP, description=DESCRIPTION)
    p.add_argument("--data", type=Path, required=True, metavar="LOG.csv", help="the trial log")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--estimation-fraction", type=_fraction, default=0.7, metavar="F",
                   help="first fraction of the samples fitted; the rest validates "
                        "(default 0.7)")  # fmt: skip
    p.add_argument("--segment", type=_segment, default=None, metavar="S|auto|single",
                   help="multiple shooting: segments of S seconds, each simulated from its "
                        "own state (for a model unstable in pitch); 'single': one "
                        "simulation of the whole segment; default 'auto': multiple "
                        "shooting in 10 s segments when the model's unstable mode would "
                        "grow more than tenfold over the estimation segment")  # fmt: skip
    add_config_argument(p)
    p.add_argument("--force", action="store_true", help="replace a non-empty output folder")


def _header(ident: Identification, data: Path) -> str:
    v = ident.parameters
    fit = ident.fit["validation_pct"]
    shown = ", ".join(f"{k} {x:.1f} %" for k, x in fit.items() if x is not None) or "none"
    if ident.multiple_shooting:
        shown += f" (multiple shooting, {ident.info.segment_s:g} s segments)"
    return (
        f"# written by depth-design identify --data {data}\n"
        f"# [vehicle] identified: u0 {v['u0'].value:.5g}, a1 {v['a1'].value:.5g}, a2 "
        f"{v['a2'].value:.5g}, b1 {v['b1'].value:.5g}, tau_act {v['tau_act'].value:.5g}\n"
        f"# [sensor] noise_std and [kalman] r_diag from the residuals; [scenario] ts of "
        f"the log; validation fit: {shown}\n"
    )


def write_outputs(
    ident: Identification, out: Path, base: Any, data: Path, *, force: bool = False
) -> None:
    """``identified.toml``, ``identification.json`` and the figures as PNG, all or none."""
    from ..config.toml import config_to_toml
    from ..reporting.outputs import figure_png

    config = ident.config(base)
    with staged_output_dir(out, force=force) as stage:
        write_text_atomic(stage / "identified.toml", _header(ident, data) + config_to_toml(config))
        write_text_atomic(stage / "identification.json", ident.to_json())
        for name, fig in ident.plot().items():
            write_bytes_atomic(stage / f"identification_{name}.png", figure_png(fig))


def run(args: argparse.Namespace) -> int:
    check_output_dir(args.out, args.force)  # fail before the fit, not after it
    base = config_from_args(args)
    if not 0.0 < args.estimation_fraction <= 1.0:
        raise ConfigError(
            f"--estimation-fraction must be in (0, 1]; got {args.estimation_fraction:g}"
        )
    from ..identification.fit import identify
    from ..identification.log import read_log

    log = read_log(args.data)
    ident = identify(log, estimation_fraction=args.estimation_fraction, segment_s=args.segment)
    write_outputs(ident, args.out, base, args.data, force=args.force)
    print(ident.summary())
    print(f"wrote {args.out}")
    return 0
