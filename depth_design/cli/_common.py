"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config.config import Config
from ..config.toml import load_config
from ..system.models import LoopModels, build_models
from ..system.warnings import design_warnings

__all__ = ["add_config_argument", "config_from_args", "models_from_args"]


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML configuration (default: the paper's values)",
    )


def config_from_args(args: argparse.Namespace) -> Config:
    """The configuration named by ``--config``, or the paper's defaults (no warnings)."""
    args.design_warnings = []
    return Config() if args.config is None else load_config(args.config)


def models_from_args(args: argparse.Namespace) -> LoopModels:
    """The models of the configuration named by ``--config`` (or the paper's), built once;
    a configuration with a ``[schedule]`` is frozen at its own speed first
    (:func:`~depth_design.scheduling.frozen.frozen_config`: ``[plant] speed`` for a
    nonlinear truth, ``[vehicle] u0`` for the linear one).

    Its stated warnings (:func:`~depth_design.system.warnings.design_warnings`) are
    kept on ``args.design_warnings``; the command prints them on stderr when it ends.
    """
    config = config_from_args(args)
    if config.schedule.active:
        from ..scheduling.frozen import frozen_config

        config = frozen_config(config)
    models = build_models(config)
    args.design_warnings = design_warnings(models)
    return models
