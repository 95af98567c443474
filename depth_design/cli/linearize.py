"""``depth-design linearize``: trim the nonlinear vehicle, linearise it, reduce it to a design.

The vehicle of ``--config`` (``[plant] model`` must be a nonlinear plant) is
trimmed at ``--speed`` (level flight at constant depth), linearised there
(:func:`control.linearize`, the 5-state Jacobian) and reduced to the 4-state
design form ``(u0, a1, a2, b1, tau_act)``
(:func:`~depth_design.model.design_reduction.reduce_to_design`). ``--out`` receives the
vehicle's configuration with ``[vehicle]`` replaced by the design model and
``[plant] speed`` set to ``--speed`` (the nonlinear vehicle stays the truth), and
beside it a figure of the two models' frequency and step responses
(``<out>.png``) and their numbers (``<out>.json``).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError, OutputExistsError
from ._common import command_parser, config_from_args

HELP = "trim and linearise the nonlinear vehicle; write its 4-state design model"
DESCRIPTION = """
Trim the vehicle of --config at --speed, linearise it (control.linearize) and
reduce the linearisation to the 4-state design model; write the design's
config, a figure of both models and their numbers.
"""


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "linearize", run, help=HELP, description=DESCRIPTION)
    p.add_argument("--config", type=Path, required=True, metavar="VEHICLE.toml",
                   help="configuration whose [plant] is a nonlinear vehicle")  # fmt: skip
    p.add_argument("--speed", type=float, default=None, metavar="U",
                   help="speed through the water [m/s] (default: [plant] speed)")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, metavar="DESIGN.toml",
                   help="the design's configuration (figure and numbers beside it)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace existing outputs")


def _outputs(out: Path) -> tuple[Path, Path, Path]:
    return out, out.with_suffix(".png"), out.with_suffix(".json")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    if config.plant.linear:
        raise ConfigError(
            f"linearize: {args.config}: plant.model is 'linear' (the design model itself); "
            "linearize needs a nonlinear vehicle, e.g. plant.model = 'remus100'"
        )
    speed = config.plant.speed if args.speed is None else args.speed
    if not (isinstance(speed, float) and math.isfinite(speed) and speed > 0):
        raise ConfigError(f"linearize: --speed must be a float in the range (0, inf); got {speed}")
    paths = _outputs(args.out)
    if not args.force:
        for path in paths:
            if path.exists():
                raise OutputExistsError(f"{path} exists; use --force to replace it")
    from ..config.toml import config_to_toml
    from ..core.files import write_bytes_atomic, write_text_atomic
    from ..core.version import __version__
    from ..model.design_reduction import reduce_to_design
    from ..model.remus100 import linearize

    lin = linearize(config.remus100, speed, config.plant.current_w)
    red = reduce_to_design(lin)
    v, t = red.to_vehicle(), lin.trim
    design = replace(config, vehicle=v, plant=replace(config.plant, speed=speed))
    numbers = {
        "speed_m_s": speed,
        "current_w_m_s": config.plant.current_w,
        "trim": {"w_m_s": t.w, "theta_rad": t.theta, "delta_rad": t.delta},
        "linearisation": {
            "states": list(lin.ss.state_labels),
            "A": lin.ss.A.tolist(),
            "B": lin.ss.B.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in lin.poles()],
        },
        "design_model": {k: getattr(v, k) for k in ("u0", "a1", "a2", "b1", "tau_act")},
        "first_guess": {k: getattr(red.guess, k) for k in ("u0", "a1", "a2", "b1", "tau_act")},
        "band_rad_s": list(red.band),
        "relative_error": {out: {"max": e[0], "rms": e[1]} for out, e in red.errors.items()},
        "version": __version__,
    }
    header = (
        f"# written by depth-design linearize --speed {speed:g} from {args.config}\n"
        f"# trim: θ = {math.degrees(t.theta):.3f}°, δ = {math.degrees(t.delta):.3f}°, "
        f"w = {t.w:.4f} m/s\n"
        f"# design model fitted over {red.band[0]:.3g}–{red.band[1]:.3g} rad/s: δ→z error max "
        f"{red.errors['z'][0]:.1%}, δ→θ max {red.errors['theta'][0]:.1%} (full linearisation "
        "as reference)\n"
    )
    import io

    fig = red.figure()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    # every output is made before any is written; each is written whole
    text = header + config_to_toml(design)
    write_text_atomic(paths[2], json.dumps(numbers, indent=2) + "\n")
    write_bytes_atomic(paths[1], buf.getvalue())
    write_text_atomic(paths[0], text)
    print(repr(t))
    print(repr(red))
    print(f"wrote {paths[0]} ({paths[1].name}, {paths[2].name})")
    return 0
