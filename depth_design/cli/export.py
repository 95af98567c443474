"""``depth-design export``: the design's controller as C, Python or JSON for the vehicle.

``--format c`` writes ``depth_controller.h`` and ``depth_controller.c`` (C99, no
dynamic memory, nothing beyond ``<math.h>``; ``--float`` for single precision),
``--format python`` one dependency-free module, ``--format json`` every number
with its unit; all run the step of ``simulate`` (:mod:`depth_design.export`).
``--check`` compiles (or imports) what it wrote and replays the design's
``simulate`` run through it before the folder is put in place: a difference beyond
the tolerance is exit 1 and nothing is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import command_parser, models_from_args

HELP = "export the design's controller (filter, law, saturation) as C, Python or JSON"
DESCRIPTION = """
Write the design's controller — the Kalman update, the control law of its
structure with its anti-windup and shaped reference, the saturation and the
prediction, in simulate's order — as C99 (depth_controller.h/.c), a Python
module or JSON.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "export", run, help=HELP, description=DESCRIPTION, config=True)
    p.add_argument("--format", required=True, choices=("c", "python", "json"),
                   help="what to write")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--float", dest="single", action="store_true",
                   help="C only: float arithmetic and interface (default double)")  # fmt: skip
    p.add_argument("--steady-state-gain", action="store_true",
                   help="update the filter with its converged gain, no covariance (it "
                        "differs from simulate while the gain converges; --check says how "
                        "much)")  # fmt: skip
    p.add_argument("--check", action="store_true",
                   help="compile (or import) the export and replay simulate's run through "
                        "it first; exit 1, nothing written, if it differs beyond the "
                        "tolerance")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace a non-empty output folder")


def run(args: argparse.Namespace) -> int:
    from ..core.files import check_output_dir

    models = models_from_args(args)
    check_output_dir(args.out, args.force)  # fail before the work, not after it
    from ..export.check import ExportMismatchError, tolerance
    from ..export.writer import write_export

    try:
        written = write_export(
            models, args.format, args.out, force=args.force, single=args.single,
            steady_state_gain=args.steady_state_gain, source=args.config, check=args.check,
        )  # fmt: skip
    except ExportMismatchError as exc:
        sys.stderr.write(f"depth-design export: FAILED: {exc}; nothing was written\n")
        return 1
    print(repr(written))
    if written.check is not None:
        if args.steady_state_gain:
            print("(the steady-state gain differs from simulate's covariance recursion by design)")
        else:
            bound = tolerance(models, args.single)
            print(f"equal to simulate within {bound:.3g} rad")
    return 0
