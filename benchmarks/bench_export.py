"""The exported controller against simulate: its largest differences, its size, its speed.

Prints, all measured in this run:

1. the compiler and the flags the C is compiled under;
2. for each structure (the paper's PID, ``examples/cascade.toml``,
   ``examples/lqi.toml``), without and with every sensor fault and the NIS gate:
   the largest ``|δ_export − δ_simulate|`` over the paper's scenario (80 s at 50 Hz,
   4,001 steps) of the Python module, the C in double and the C in float, replaying
   ``simulate``'s references and readings; and the steady-state-gain export's (the
   largest, and the largest from t = 1 s on);
3. the closed loop: each export flown against the plant, the largest difference of
   its true state from ``simulate``'s;
4. the generated code's size (lines and bytes of each file);
5. the time of one step of the paper's PID (every reading valid: the whole update and
   prediction each step): the C (double, float) from a timing harness compiled beside it
   (one million steps in C, no Python in the loop), the Python module from Python; each
   repeated, best / median / largest of the repeats (the machine is shared), and as a
   share of the 20 ms period.

Usage::

    python benchmarks/bench_export.py           # the figures of the issue
    python benchmarks/bench_export.py --quick   # the PID with faults, fewer repeats
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from depth_design import Config
from depth_design.config.toml import load_config
from depth_design.export import C_FLAGS, write_export
from depth_design.export.check import (
    c_compiler,
    check_export,
    closed_loop,
    compile_c,
    load_python,
)
from depth_design.model.faults import Faults
from depth_design.simulation.loop import simulate
from depth_design.system import build_models

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
FAULTS = Faults(
    dropout_probability=0.05, dropout_windows=((20.0, 21.0),), outlier_rate=0.01,
    nis_gate=16.27, stuck_windows=((40.0, 41.0),), gate_max_rejections=5,
)  # fmt: skip

_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "depth_controller.h"
int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000L;
    depth_controller_state s;
    depth_controller_real y[3] = {0.0, 0.0, 0.0};
    int valid[3] = {1, 1, 1};
    volatile depth_controller_real sink = 0;
    depth_controller_init(&s);
    clock_t t0 = clock();
    for (long k = 0; k < n; ++k) {
        y[0] = (depth_controller_real)(0.001 * (double)(k % 1000));
        sink += depth_controller_step(&s, 10.0, y, valid);
    }
    clock_t t1 = clock();
    printf("%.6f\n", (double)(t1 - t0) / CLOCKS_PER_SEC / (double)n * 1e9);
    return sink != sink;
}
"""


def _spread(values: list[float], unit: str, scale: float = 1.0) -> str:
    v = sorted(x * scale for x in values)
    return (
        f"best {v[0]:.3g} {unit}, median {statistics.median(v):.3g} {unit}, largest "
        f"{v[-1]:.3g} {unit} over {len(v)} repeats"
    )


def _configs(quick: bool) -> dict[str, Config]:
    out = {"pid": Config()}
    if not quick:
        out["cascade"] = load_config(EXAMPLES / "cascade.toml")
        out["lqi"] = load_config(EXAMPLES / "lqi.toml")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    cc = c_compiler()
    if cc is None:
        raise SystemExit("no C compiler: the C figures need one (make setup installs gcc)")
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    print(f"compiler: {cc} ({version.splitlines()[0]}); flags {' '.join(C_FLAGS)} -O2")
    root = Path(tempfile.mkdtemp(prefix="bench_export-"))
    repeats = 3 if args.quick else 5
    for name, base in _configs(args.quick).items():
        for faults in (True,) if args.quick else (False, True):
            cfg = replace(base, faults=FAULTS) if faults else base
            tag = f"{name}{' with faults' if faults else ''}"
            models = build_models(cfg)
            result = simulate(models)
            d = root / tag.replace(" ", "_")
            write_export(models, "python", d / "py")
            write_export(models, "c", d / "c")
            write_export(models, "c", d / "cf", single=True)
            write_export(models, "python", d / "ss", steady_state_gain=True)
            steps = {
                "Python": load_python(d / "py" / "depth_controller.py"),
                "C double": compile_c(d / "c"),
                "C float": compile_c(d / "cf", single=True),
            }
            diffs = {k: check_export(s, models, result) for k, s in steps.items()}
            ss = check_export(load_python(d / "ss" / "depth_controller.py"), models, result)
            print(
                f"replay, {tag}: max |Δδ_cmd| "
                + ", ".join(f"{k} {c.max_abs_diff:.3g} rad" for k, c in diffs.items())
                + f"; steady-state gain {ss.max_abs_diff:.3g} rad (at {ss.at_s:g} s), "
                f"{ss.max_after_1s:.3g} rad from 1 s on "
                f"({diffs['Python'].missing} steps missing, {diffs['Python'].saturated} "
                "saturated)"
            )
            flown = {k: closed_loop(s, models) for k, s in steps.items()}
            print(
                f"closed loop, {tag}: max |Δx| "
                + ", ".join(f"{k} {np.max(np.abs(f.x - result.x)):.3g}" for k, f in flown.items())
            )
            if faults:
                continue
            sizes = []
            for sub, files in (("c", ("depth_controller.h", "depth_controller.c")),
                               ("cf", ("depth_controller.c",)),
                               ("py", ("depth_controller.py",))):  # fmt: skip
                for f in files:
                    text = (d / sub / f).read_text()
                    sizes.append(f"{sub}/{f} {text.count(chr(10))} lines {len(text)} B")
            print(f"size, {tag}: " + "; ".join(sizes))
    # the time of one step: the paper's PID, no gate, so every step runs the whole update
    models = build_models(Config())
    d = root / "timing"
    n = 200_000 if args.quick else 1_000_000
    for single in (False, True):
        out = d / ("cf" if single else "c")
        write_export(models, "c", out, single=single)
        (out / "harness.c").write_text(_HARNESS)
        exe = out / "harness"
        subprocess.run(
            [cc, "-std=c99", "-O2", str(out / "harness.c"), str(out / "depth_controller.c"),
             "-lm", "-o", str(exe)], check=True,
        )  # fmt: skip
        ns = [float(subprocess.run([str(exe), str(n)], capture_output=True, text=True,
                                   check=True).stdout) for _ in range(repeats)]  # fmt: skip
        label = "float" if single else "double"
        print(
            f"step time, C {label}: {_spread(ns, 'µs', 1e-3)} "
            f"({np.median(ns) / 20e6:.2e} of the 20 ms period)"
        )
    write_export(models, "python", d / "py")
    step = load_python(d / "py" / "depth_controller.py")
    y, valid = np.zeros(3), np.ones(3, dtype=bool)
    m = 2_000 if args.quick else 10_000
    times = []
    for _ in range(repeats):
        step.init()
        t0 = time.perf_counter()
        for k in range(m):
            y[0] = 0.001 * (k % 1000)
            step.step(10.0, y, valid)
        times.append((time.perf_counter() - t0) / m)
    print(f"step time, Python: {_spread(times, 'µs', 1e6)} "
          f"({statistics.median(times) / 0.02:.2e} of the 20 ms period)")  # fmt: skip


if __name__ == "__main__":
    main()
