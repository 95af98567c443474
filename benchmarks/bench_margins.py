"""Benchmark of the tuner's margin constraints: one candidate at a time against a population.

Prints, for the PID, the cascade and the LQI, measured in this run on a population of
the size the tuner evaluates per generation by default (popsize × parameters: 30, 64
and 72 candidates drawn uniformly from the structure's search space, seeded):

1. :func:`depth_design.analysis.summary.design_margins` one candidate at a time on the
   search's grid (the three loops built with python-control, then
   :func:`~depth_design.analysis.margins.loop_margins` each): ms per candidate;
2. the path the tuner takes now: the loops' matrices composed with numpy
   (:func:`depth_design.system.loop_matrices.loop_matrices`) and
   :func:`~depth_design.analysis.stacked_margins.stack_margins` of each loop for the
   whole population at once: ms per candidate, and its two parts;
3. the ratio of the two.

Each is repeated on candidates built afresh for the repeat (their models' caches empty,
as a tuner's new candidates are) and printed as the median and the spread (min–max) of
the repeats. The machine's other load shows in the spread.

Usage::

    python benchmarks/bench_margins.py            # populations of the default size, 3 repeats
    python benchmarks/bench_margins.py --quick    # 4 candidates, 2 repeats
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from depth_design.analysis.stacked_margins import stack_margins
from depth_design.analysis.summary import design_margins
from depth_design.config.toml import load_config
from depth_design.control.registry import STRUCTURES
from depth_design.model.faults import Faults
from depth_design.system.loop_matrices import loop_matrices
from depth_design.system.loops import LOOP_KEYS
from depth_design.system.models import LoopModels, build_models
from depth_design.tuning import SEARCH_POINTS_PER_DECADE

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DESIGNS = {"pid": "passing_pid.toml", "cascade": "cascade.toml", "lqi": "lqi.toml"}


def population(structure: str, n: int, seed: int = 0) -> tuple[LoopModels, np.ndarray]:
    """The base design's models and ``n`` candidates of the structure's search space whose
    law can run (the ones a tuner analyses)."""
    base = build_models(replace(load_config(EXAMPLES / DESIGNS[structure]), faults=Faults()))
    st = STRUCTURES[structure]
    space = st.search_space()
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    while len(kept) < n:
        x = rng.uniform(space.lower, space.upper)
        try:
            base.with_config(st.apply(base.config, space.values(x))).law.validate()
        except ValueError:
            continue
        kept.append(x)
    return base, np.array(kept)


def fresh(base: LoopModels, structure: str, X: np.ndarray) -> list[LoopModels]:
    """The candidates' models, built now (nothing of a previous repeat's is reused)."""
    st = STRUCTURES[structure]
    space = st.search_space()
    return [base.with_config(st.apply(base.config, space.values(x))) for x in X]


def one_at_a_time(models: list[LoopModels]) -> float:
    """Seconds for ``design_margins`` of every candidate, one after the other."""
    t0 = time.perf_counter()
    for m in models:
        design_margins(m, SEARCH_POINTS_PER_DECADE)
    return time.perf_counter() - t0


def batched(models: list[LoopModels]) -> tuple[float, float]:
    """Seconds to compose every candidate's loops, and to analyse them as three stacks."""
    t0 = time.perf_counter()
    mats = [loop_matrices(m) for m in models]
    t1 = time.perf_counter()
    for key in LOOP_KEYS:
        stack_margins([m[key] for m in mats], SEARCH_POINTS_PER_DECADE)
    return t1 - t0, time.perf_counter() - t1


def _ms(values: list[float], n: int) -> str:
    per = [1e3 * v / n for v in values]
    return f"{statistics.median(per):.2f} ms/candidate ({min(per):.2f}–{max(per):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 candidates, 2 repeats")
    parser.add_argument("--repeat", type=int, default=None, help="repeats (default 3)")
    args = parser.parse_args()
    repeats = args.repeat or (2 if args.quick else 3)
    warnings.simplefilter("ignore")
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    print(f"grid: {SEARCH_POINTS_PER_DECADE} points a decade (the search's); {repeats} repeats; "
          f"OPENBLAS_NUM_THREADS {threads}, {os.cpu_count()} CPUs")  # fmt: skip
    for structure in DESIGNS:
        space = STRUCTURES[structure].search_space()
        n = 4 if args.quick else space.popsize * len(space.names)
        base, X = population(structure, n)
        batched(fresh(base, structure, X[:2]))  # imports and first-call costs, not timed
        one_at_a_time(fresh(base, structure, X[:2]))
        before, compose, stacks = [], [], []
        for _ in range(repeats):
            before.append(one_at_a_time(fresh(base, structure, X)))
            c, s = batched(fresh(base, structure, X))
            compose.append(c)
            stacks.append(s)
        after = [c + s for c, s in zip(compose, stacks, strict=True)]
        ratio = statistics.median(before) / statistics.median(after)
        print(
            f"{structure} ({n} candidates, 3 loops each): design_margins one at a time "
            f"{_ms(before, n)} | batched {_ms(after, n)}: matrices "
            f"{1e3 * statistics.median(compose) / n:.2f}, stacked margins "
            f"{1e3 * statistics.median(stacks) / n:.2f} | ratio {ratio:.0f}×"
        )


if __name__ == "__main__":
    main()
