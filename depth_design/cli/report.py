"""``depth-design report``: write the self-contained HTML loop-shaping report of a design."""

from __future__ import annotations

import argparse
from typing import Any

from ..core.files import check_output_dir
from ._common import (
    add_output_arguments,
    add_threshold_arguments,
    command_parser,
    models_from_args,
    thresholds_from_args,
)

HELP = "write the self-contained HTML loop-shaping report of a design"
DESCRIPTION = """
Write DIR/report.html (one file, figures embedded): the configuration, a pass/fail
summary against the margin thresholds, margins of every loop, Bode, Nyquist, root
locus, gang of four, the closed-loop time response and metrics, the filter's
consistency and, when the loop is unstable, the limit-cycle prediction; and
DIR/config.toml, the resolved configuration.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "report", run, help=HELP, description=DESCRIPTION, config=True)
    add_output_arguments(p)
    add_threshold_arguments(
        p,
        (
            "gain-margin threshold of the summary [dB] (default %(default)s)",
            "phase-margin threshold of the summary [deg] (default %(default)s)",
            "disk-margin threshold α of the summary (default: not checked)",
        ),
    )
    p.add_argument(
        "--uncertain",
        metavar="SPEC",
        help="a box of true-plant and filter parameters ('a2=±20%%,b1=±20%%'): adds the "
        "section on the worst-case margins over it",
    )


def run(args: argparse.Namespace) -> int:
    models = models_from_args(args)
    thresholds = thresholds_from_args(args)
    if args.uncertain is not None:  # a bad box fails before the analysis
        from ..analysis.uncertainty import UncertainBox

        UncertainBox.parse(args.uncertain, models.config)
    check_output_dir(args.out, args.force)  # fail before the analysis, not after it
    from ..reporting.design_report import design_report, write_design_report

    report = design_report(models, thresholds=thresholds, uncertain=args.uncertain)
    written = write_design_report(report, models.config, args.out, force=args.force)
    summary = report.sections[0]
    verdict = (summary.status or "").upper()
    counts = f"{len(report.sections)} sections, {len(report.figures)} figures"
    print(f"{summary.title}: {verdict}; {counts}")
    print(f"wrote {written}")
    return 0
