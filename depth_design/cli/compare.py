"""``depth-design compare``: the paper's gains and the tuned designs side by side."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..config.toml import config_to_toml, load_config
from ..core.errors import ConfigError
from ..core.files import check_output_dir, staged_output_dir, write_bytes_atomic, write_text_atomic
from ._common import add_output_arguments, command_parser

HELP = "compare designs on the margins, steps of 0.2–30 m, the hold run and the scenario"
DESCRIPTION = """
Margins of every loop, the noise-free steps of 0.2–30 m, the hold run and the
paper scenario of each design: by default the paper's gains and the tuned PID,
cascade and LQI of examples/. Prints a table; --out also writes comparison.json,
comparison.md, depth_responses.png and each design's config.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "compare", run, help=HELP, description=DESCRIPTION)
    p.add_argument("--design", action="append", default=None, metavar="NAME=FILE",
                   help="compare this design instead of the defaults (repeatable)")  # fmt: skip
    p.add_argument("--examples", type=Path, default=None, metavar="DIR",
                   help="folder of the tuned designs (default: examples/ of the source tree)",
                   )  # fmt: skip
    add_output_arguments(p, required=False)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--markdown", action="store_true",
                   help="print the README's tables (summary, step sweep, hold run)")  # fmt: skip


def _designs(args: argparse.Namespace) -> dict[str, Any]:
    if not args.design:
        from ..tuning.compare import default_designs

        return default_designs(args.examples)
    out = {}
    for item in args.design:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ConfigError(f"--design must be NAME=FILE; got {item!r}")
        out[name] = load_config(path)
    return out


def _stem(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").lower() or "design"


def run(args: argparse.Namespace) -> int:
    designs = _designs(args)
    if args.out is not None:
        check_output_dir(args.out, args.force)  # fail before the runs, not after them
    from ..tuning.compare import compare_designs

    cmp = compare_designs(designs)
    data = cmp.to_dict()
    if args.json:
        print(json.dumps(data, indent=2, allow_nan=False))
    else:
        print(cmp.markdown() if args.markdown else cmp.table())
    if args.out is not None:
        from ..reporting.outputs import figure_png

        with staged_output_dir(args.out, force=args.force) as stage:
            write_text_atomic(
                stage / "comparison.json", json.dumps(data, indent=2, allow_nan=False) + "\n"
            )
            write_text_atomic(stage / "comparison.md", cmp.table() + "\n")
            write_bytes_atomic(stage / "depth_responses.png", figure_png(cmp.plot()))
            for name, cfg in designs.items():
                write_text_atomic(stage / f"{_stem(name)}.toml", config_to_toml(cfg))
        if not args.json:
            print(f"wrote {args.out}")
    return 0
