"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import Config
from ..configio import load_config
from ..diagnostics import design_warnings

__all__ = ["add_config_argument", "config_from_args"]


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML configuration (default: the paper's values)",
    )


def config_from_args(args: argparse.Namespace) -> Config:
    """The configuration named by ``--config``, or the paper's defaults.

    Its stated warnings (:func:`~depth_design.diagnostics.design_warnings`) are
    kept on ``args.design_warnings``; the command prints them on stderr when it ends.
    """
    config = Config() if args.config is None else load_config(args.config)
    args.design_warnings = design_warnings(config)
    return config
