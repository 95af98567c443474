"""Compile the batch loop of every structure and plant the suite flies, once each, side by side.

``make test`` runs this before pytest. The compiled loop is cached on disk, one entry
for each control structure and plant (:mod:`depth_design.simulation.kernel`); on a cold
cache each of pytest-xdist's workers, and each notebook's kernel, would compile the
entries it meets itself, about a minute each and the same ones as the others. Here each
is compiled once, a process per core, and the suite loads them. On a warm cache this
takes a few seconds (each process loads what is cached).

Usage: ``python tests/compile_kernels.py [-j JOBS]`` (default: a process per core).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
# one design of each structure on each kind of plant that the suite and the notebooks fly
# (the linear plant: PID, cascade, LQI; REMUS 100 as the truth plant: PID and LQI), and the
# loop compiled for tests/test_filter_model.py's five-state filter
DESIGNS = ("cascade", "lqi", "remus100_lqi", "five_state", "paper", "remus100")


def compile_one(name: str) -> tuple[str, float]:
    """Fly one run of ``examples/NAME.toml`` (or the five-state filter's case) through the
    batch engine; the time it took."""
    start = time.perf_counter()
    from depth_design.config.toml import load_config
    from depth_design.simulation.batch import simulate_batch

    if name == "five_state":
        os.chdir(ROOT)  # the case reads examples/ from the checkout's root, as pytest runs it
        sys.path.insert(0, str(ROOT))
        from depth_design.model.faults import Faults
        from tests.test_filter_model import _case

        spec, model, noise = _case(Faults())
        simulate_batch(spec, noise=noise, filter_model=model, threads=False)
    else:
        simulate_batch([load_config(EXAMPLES / f"{name}.toml")], threads=False)
    return name, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1,
                        help="processes side by side (default: the cores)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs: {args.jobs} is not allowed; give 1 or more")
    start = time.perf_counter()
    jobs = min(args.jobs, len(DESIGNS))
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        for name, seconds in pool.map(compile_one, DESIGNS):
            print(f"batch loop of {name} ready in {seconds:.1f} s", flush=True)
    print(f"compiled loops ready in {time.perf_counter() - start:.1f} s ({jobs} processes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
