"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ..config.config import Config
from ..config.toml import load_config
from ..system.models import LoopModels, build_models
from ..system.warnings import design_warnings

if TYPE_CHECKING:
    from ..analysis.gate import GateThresholds

__all__ = [
    "add_config_argument",
    "add_margin_arguments",
    "add_output_arguments",
    "add_threshold_arguments",
    "checked_number",
    "command_parser",
    "config_from_args",
    "models_from_args",
    "thresholds_from_args",
]

_N = TypeVar("_N", int, float)


def command_parser(
    sub: Any,
    name: str,
    run: Callable[[argparse.Namespace], int],
    *,
    help: str,
    description: str,
    config: bool = False,
) -> argparse.ArgumentParser:
    """The parser of the subcommand ``name``, registered on ``sub``; parsing it selects ``run``.

    With ``config``, its first option is :func:`add_config_argument`'s ``--config``.

    Examples
    --------
    >>> sub = argparse.ArgumentParser(prog="depth-design").add_subparsers(dest="command")
    >>> p = command_parser(sub, "hello", lambda args: 0, help="say hello", description="Hello.")
    >>> p.prog, p.parse_args([]).run(None)
    ('depth-design hello', 0)
    """
    parser: argparse.ArgumentParser = sub.add_parser(name, help=help, description=description)
    parser.set_defaults(run=run)
    if config:
        add_config_argument(parser)
    return parser


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML configuration (default: the paper's values)",
    )


def add_output_arguments(
    parser: argparse.ArgumentParser, *, help: str = "output folder", required: bool = True
) -> None:
    """``--out DIR`` (the folder a command writes) and ``--force`` (replace it when not empty)."""
    parser.add_argument("--out", type=Path, required=required, metavar="DIR", help=help)
    parser.add_argument("--force", action="store_true", help="replace a non-empty output folder")


def add_margin_arguments(parser: argparse.ArgumentParser, gm_help: str, pm_help: str) -> None:
    """``--min-gm-db X`` and ``--min-pm-deg Y``, the smallest gain and phase margins, with
    the requirements' defaults (:data:`~depth_design.analysis.requirements.DEFAULT_MIN_GM_DB`,
    :data:`~depth_design.analysis.requirements.DEFAULT_MIN_PM_DEG`); each help may show the
    default as ``%(default)g``.

    Examples
    --------
    >>> p = argparse.ArgumentParser()
    >>> add_margin_arguments(p, "gain margin (default %(default)g)", "phase margin")
    >>> p.parse_args(["--min-pm-deg", "30"])
    Namespace(min_gm_db=6.0, min_pm_deg=30.0)
    """
    from ..analysis.requirements import DEFAULT_MIN_GM_DB, DEFAULT_MIN_PM_DEG

    parser.add_argument(
        "--min-gm-db", type=float, default=DEFAULT_MIN_GM_DB, metavar="X", help=gm_help
    )
    parser.add_argument(
        "--min-pm-deg", type=float, default=DEFAULT_MIN_PM_DEG, metavar="Y", help=pm_help
    )


def add_threshold_arguments(parser: argparse.ArgumentParser, helps: tuple[str, str, str]) -> None:
    """:func:`add_margin_arguments`' ``--min-gm-db X`` and ``--min-pm-deg Y``, then
    ``--min-disk-margin Z`` (no disk margin by default): the thresholds of
    :class:`~depth_design.analysis.gate.GateThresholds`, each with its help in ``helps``."""
    gm_help, pm_help, disk_help = helps
    add_margin_arguments(parser, gm_help, pm_help)
    parser.add_argument("--min-disk-margin", type=float, default=None, metavar="Z", help=disk_help)


def thresholds_from_args(args: argparse.Namespace) -> GateThresholds:
    """The thresholds of :func:`add_threshold_arguments`' options."""
    from ..analysis.gate import GateThresholds

    return GateThresholds(
        min_gm_db=args.min_gm_db, min_pm_deg=args.min_pm_deg, min_disk_margin=args.min_disk_margin
    )


def checked_number(
    kind: Callable[[str], _N], ok: Callable[[_N], bool], requirement: str
) -> Callable[[str], _N]:
    """An argparse ``type``: the text read as ``kind`` (``int`` or ``float``), refused unless
    ``ok``, with a message that says what was required and what was given.

    Examples
    --------
    >>> fraction = checked_number(float, lambda v: 0.0 < v <= 1.0, "in (0, 1]")
    >>> fraction("0.5")
    0.5
    >>> fraction("1.5")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be in (0, 1]; got 1.5
    >>> checked_number(int, lambda v: v >= 1, "≥ 1")("x")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be an integer; got 'x'
    """
    noun = "an integer" if kind is int else "a number"

    def parse(text: str) -> _N:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {noun}; got {text!r}") from None
        if not ok(value):
            shown = f"{value:g}" if isinstance(value, float) else str(value)
            raise argparse.ArgumentTypeError(f"must be {requirement}; got {shown}")
        return value

    return parse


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
