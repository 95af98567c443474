"""Benchmark of what a tuner's candidate costs: the batch loop against the reference loop.

Prints, measured in this run:

1. the reference loop (:func:`depth_design.simulate`) on the paper scenario, per run,
   for the PID, the cascade and the LQI;
2. :func:`depth_design.simulation.batch.simulate_batch` on a batch of designs of each
   structure (the size of one generation of the tuner), per design, and the
   ratio of the two;
3. the margins of one candidate on every loop (:func:`depth_design.analysis.summary.design_margins`
   with the search's grid), which the tuner computes for every candidate.

Usage::

    python benchmarks/bench_tuning.py           # batch of 64
    python benchmarks/bench_tuning.py --quick   # batch of 4, one reference run
"""

from __future__ import annotations

import argparse
import time
import warnings
from dataclasses import replace

from depth_design import Config, simulate
from depth_design.analysis.summary import design_margins
from depth_design.simulation import simulate_batch
from depth_design.tuning import SEARCH_POINTS_PER_DECADE


def _designs(structure: str, n: int) -> list[Config]:
    base = Config()
    base = replace(base, controller=replace(base.controller, structure=structure))
    out = []
    for i in range(n):
        s = 1.0 + 0.01 * i
        out.append(
            replace(
                base,
                controller=replace(base.controller, kp=0.016 * s, ki=1e-4, kd=0.006),
                cascade=replace(base.cascade, kz=0.05 * s),
                lqi=replace(base.lqi, r=100.0 * s),
            )
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small batch, one reference run")
    args = parser.parse_args()
    n = 4 if args.quick else 64
    warnings.simplefilter("ignore")
    print(f"paper scenario: {Config().n_steps} steps; batch of {n} designs")
    for structure in ("pid", "cascade", "lqi"):
        designs = _designs(structure, n)
        t0 = time.perf_counter()
        simulate(designs[0])
        ref = time.perf_counter() - t0
        t0 = time.perf_counter()
        simulate_batch(designs, sample_every=1)  # what the tuner's cost asks for
        batch = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        design_margins(designs[0], SEARCH_POINTS_PER_DECADE)
        marg = time.perf_counter() - t0
        print(
            f"{structure:<8} reference loop {ref:7.3f} s/run | batch loop "
            f"{batch * 1e3:7.2f} ms/run ({ref / batch:6.0f}× faster) | margins of 3 loops "
            f"{marg * 1e3:6.1f} ms"
        )


if __name__ == "__main__":
    main()
