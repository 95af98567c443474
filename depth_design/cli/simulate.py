"""``depth-design simulate``: run the closed loop and write its outputs."""

from __future__ import annotations

import argparse
from typing import Any

from ..core.files import check_output_dir
from ._common import add_output_arguments, command_parser, models_from_args

HELP = "simulate the closed loop and write trajectories, metrics, figures and config"
DESCRIPTION = "Simulate plant, sensors, Kalman filter and PID over the scenario."


def add_parser(sub: Any) -> None:
    p = command_parser(sub, "simulate", run, help=HELP, description=DESCRIPTION, config=True)
    add_output_arguments(p)


def summary(metrics: dict[str, Any]) -> str:
    """A few lines a person reads after a run."""
    tr, es, co = metrics["tracking"], metrics["estimation"], metrics["control"]
    lines = [
        f"tracking  z: MAE {tr['z']['mae']:.3f} m, RMSE {tr['z']['rmse']:.3f} m, "
        f"max {tr['z']['max_abs']:.3f} m; θ max {tr['theta']['max_abs']:.3f} rad; "
        f"q max {tr['q']['max_abs']:.3f} rad/s",
        f"estimate  z: RMSE {es['z']['rmse']:.4f} m; θ: RMSE {es['theta']['rmse']:.4f} rad; "
        f"q: RMSE {es['q']['rmse']:.4f} rad/s",
        f"command   saturated {100 * co['saturated_fraction']:.1f} % of the run "
        f"(longest {co['longest_saturation_s']:.2f} s)",
    ]
    for s in metrics["steps"]:
        settle = "never" if s["settling_time"] is None else f"{s['settling_time']:.2f} s"
        lines.append(
            f"step      at {s['t_step']:g} s by {s['size']:+g} m: settles (±{s['band']:.2g} m) "
            f"{settle}, overshoot {s['overshoot_pct']:.0f} %"
        )
    fi, fa = metrics.get("filter", {}), metrics.get("faults", {})
    if "diverging" in fi:
        mean = "none" if fi["mean_nis"] is None else f"{fi['mean_nis']:.2f}"
        lines.append(
            f"filter    mean NIS {mean} (3 dof); {100 * fi['above_fraction']:.0f} % of "
            f"{fi['window_s']:g} s windows above the {100 * fi['confidence']:g} % bound; "
            f"diverging: {'YES' if fi['diverging'] else 'no'}"
        )
    if fa.get("configured"):
        g, f = fa["gate"], fa["filter"]
        lines.append(
            f"faults    missing {fa['dropout']['samples'] + fa['nonfinite']['samples']}, "
            f"stuck {fa['stuck']['samples']}, spikes {fa['outliers']['samples']} "
            f"({fa['outliers']['rejected']} rejected), healthy rejected {g['rejected_healthy']}; "
            f"prediction only {f['prediction_only']} of {fa['samples']} steps "
            f"(longest {f['longest_prediction_only_s']:.2f} s)"
            + (f"; the gate gave way {g['reacquired']} times" if g.get("max_rejections") else "")
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    models = models_from_args(args)
    check_output_dir(args.out, args.force)  # fail before the run, not after it
    from ..reporting.outputs import write_simulation
    from ..simulation.loop import simulate

    result = simulate(models)
    metrics = write_simulation(result, args.out, force=args.force)
    print(summary(metrics))
    print(f"wrote {args.out}")
    return 0
