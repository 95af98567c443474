"""The ``depth-design`` command: a thin shell that parses arguments and delegates.

Each subcommand lives in its own module of this package with ``add_parser`` (its
options, on the parser :func:`~._common.command_parser` makes, most from the module's
``HELP`` and ``DESCRIPTION``) and ``run``; errors the user can fix
(:class:`~depth_design.core.errors.ConfigError`, an existing output folder, a bad
argument) print one line on stderr and exit 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from ..core.errors import ConfigError, OutputExistsError, SimulationDivergedError
from ..system.warnings import DepthDesignWarning
from . import (
    compare,
    experiment,
    export,
    identify,
    linearize,
    margins,
    montecarlo,
    report,
    schedule,
    simulate,
    tune,
)

__all__ = ["main"]

SUBCOMMANDS = [
    simulate, margins, report, montecarlo, tune, compare, linearize, experiment, identify,
    schedule, export,
]  # fmt: skip


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line, exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="depth-design",
        description="Depth-loop design toolkit: simulate, analyse and check a design.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``depth-design`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            # The design's warnings are stated once, below, not at every simulation.
            warnings.simplefilter("ignore", DepthDesignWarning)
            status = int(args.run(args))
        for w in getattr(args, "design_warnings", []):
            sys.stderr.write(f"depth-design {args.command}: warning: {w.code}: {w.message}\n")
        return status
    except (ConfigError, OutputExistsError, SimulationDivergedError) as exc:
        if args.debug:
            raise
        sys.stderr.write(f"depth-design {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        sys.stderr.write(f"depth-design {args.command}: interrupted; nothing was written\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
