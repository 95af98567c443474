"""``depth-design report``: write the self-contained HTML loop-shaping report of a design."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..analysis.gate import GateThresholds
from ..core.files import check_output_dir
from ._common import add_config_argument, models_from_args


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "report",
        help="write the self-contained HTML loop-shaping report of a design",
        description=(
            "Write DIR/report.html (one file, figures embedded): the configuration, a pass/fail "
            "summary against the margin thresholds, margins of every loop, Bode, Nyquist, root "
            "locus, gang of four, the closed-loop time response and metrics, the filter's "
            "consistency and, when the loop is unstable, the limit-cycle prediction; and "
            "DIR/config.toml, the resolved configuration."
        ),
    )
    add_config_argument(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    defaults = GateThresholds()
    for flag, default, metavar, what in (
        ("--min-gm-db", defaults.min_gm_db, "X", "gain-margin threshold of the summary [dB]"),
        ("--min-pm-deg", defaults.min_pm_deg, "Y", "phase-margin threshold of the summary [deg]"),
        ("--min-disk-margin", None, "Z", "disk-margin threshold α of the summary"),
    ):
        shown = ": not checked" if default is None else " %(default)s"
        p.add_argument(
            flag, type=float, default=default, metavar=metavar, help=f"{what} (default{shown})"
        )
    p.add_argument(
        "--uncertain",
        metavar="SPEC",
        help="a box of true-plant and filter parameters ('a2=±20%%,b1=±20%%'): adds the "
        "section on the worst-case margins over it",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    models = models_from_args(args)
    thresholds = GateThresholds(
        min_gm_db=args.min_gm_db, min_pm_deg=args.min_pm_deg, min_disk_margin=args.min_disk_margin
    )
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
