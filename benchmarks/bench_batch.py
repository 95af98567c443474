"""Benchmark of the batch engine, the vectorised margins and the Monte Carlo memory.

Prints each figure with its reference beside it, all measured in this run, each
timing repeated (best, median and largest of the repeats: the machine is shared):

1. the reference loop (:func:`depth_design.simulate`, python-control + filterpy):
   seconds per paper-scenario run, from a few runs;
2. :func:`depth_design.simulation.batch.simulate_batch` (the compiled loop) on
   1,000 paper-scenario runs (4,001 steps, filter + PID + saturation, streamed
   metrics, the noise drawn from each run's seed): seconds, and the ratio of the
   reference's time for as many runs to it (target ≤ 0.3 s); the same with
   sensor faults (``FAULTS``: dropouts, outliers, the NIS gate, a stuck window),
   where every run keeps its own covariance (target ≤ 1 s);
3. ``depth-design montecarlo -n 1000 --json``: its ``elapsed_s`` (target ≤ 0.4 s);
4. :func:`depth_design.analysis.batch_margins.batch_margins` on 10,000 sampled loops
   against :func:`control.stability_margins` one loop at a time (timed on a
   sample and scaled to 10,000, as printed), with their largest disagreement;
5. the peak resident memory and the wall time of a fresh process running a
   10,000-run and a 100,000-run Monte Carlo campaign of the paper's scenario
   (targets: 100,000 runs ≤ 60 s, the peak not growing with N);
6. the compile: the first ``depth-design montecarlo`` of a process with an empty
   cache of compiled code (target ≤ 30 s), and the same command again once cached.

Usage::

    python benchmarks/bench_batch.py           # the figures of the issue
    python benchmarks/bench_batch.py --quick   # a short version that checks it runs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from dataclasses import replace

import numpy as np

from depth_design import Config, Faults, simulate
from depth_design.analysis.batch_margins import batch_margins, reference_margins
from depth_design.model.stacked import vehicle_params
from depth_design.simulation import BatchSpec, simulate_batch

#: Sensor faults of the fault-path figure: 10 % dropouts, 1 % spikes per channel, the
#: 99.9 % NIS gate and a stuck second.
FAULTS = Faults(
    dropout_probability=0.1, outlier_rate=0.01, nis_gate=16.27, stuck_windows=((2.0, 3.0),)
)


def _scenario(quick: bool) -> Config:
    cfg = Config()
    if not quick:
        return cfg
    short = replace(cfg.scenario, duration=4.0, steps=((0.5, 10.0), (2.0, 5.0)), disturbance=())
    return replace(cfg, scenario=short)


def reference_seconds_per_run(cfg: Config, runs: int) -> float:
    """Wall time of one :func:`simulate` run, the mean of ``runs`` runs [s]."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the design warnings, the same every run
        simulate(replace(cfg, sensor=replace(cfg.sensor, seed=10_000)))  # imports, caches
        t0 = time.perf_counter()
        for i in range(runs):
            simulate(replace(cfg, sensor=replace(cfg.sensor, seed=i)))
        return (time.perf_counter() - t0) / runs


def spread(times: list[float]) -> str:
    """``best / median / largest`` of repeated timings."""
    return (f"{min(times):.3f} / {float(np.median(times)):.3f} / {max(times):.3f} s "
            f"(best / median / largest of {len(times)})")  # fmt: skip


def batch_seconds(cfg: Config, runs: int, repeats: int) -> list[float]:
    """Wall times of ``simulate_batch`` on ``runs`` seeds, noise draw included [s]."""
    simulate_batch(BatchSpec.from_config(cfg, seeds=[0, 1]))  # compiled, filter gains cached
    spec = BatchSpec.from_config(cfg, seeds=np.arange(runs))
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate_batch(spec)
        out.append(time.perf_counter() - t0)
    return out


def cli_montecarlo(runs: int, repeats: int, env: dict[str, str] | None = None) -> list[dict]:
    """``depth-design montecarlo -n runs --json`` in fresh processes: their JSON, and the
    wall time of each process (``wall_s``)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-m", "depth_design", "montecarlo", "-n", str(runs), "--json"],
            check=True, capture_output=True, text=True, env={**os.environ, **(env or {})},
        )  # fmt: skip
        summary = json.loads(res.stdout)
        summary["wall_s"] = time.perf_counter() - t0
        out.append(summary)
    return out


def margins_figures(n: int, n_ref: int) -> dict[str, float]:
    """Vectorised margins of ``n`` sampled loops; ``control.stability_margins`` on ``n_ref``."""
    rng = np.random.default_rng(5)
    nominal = vehicle_params(Config().vehicle)
    vehicles = nominal * rng.uniform(0.7, 1.3, (n, 5))
    gains = np.column_stack(
        [rng.uniform(0.005, 1.5, n), rng.uniform(0.0, 0.5, n), rng.uniform(0.02, 0.6, n)]
    )
    batch_margins(vehicles[:10], gains[:10])  # imports
    t0 = time.perf_counter()
    fast = batch_margins(vehicles, gains)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = reference_margins(vehicles[:n_ref], gains[:n_ref])
    t_ref = time.perf_counter() - t0
    worst = 0.0
    for key in ("gm", "pm_deg", "wpc", "wgc"):
        a, b = getattr(fast, key)[:n_ref], ref[key]
        both = np.isfinite(a) & np.isfinite(b)
        worst = max(worst, float(np.max(np.abs(a[both] - b[both]) / np.abs(b[both]), initial=0.0)))
    return {
        "n": n,
        "fast_s": t_fast,
        "n_ref": n_ref,
        "ref_s": t_ref,
        "ref_scaled_s": t_ref / n_ref * n,
        "max_rel_diff": worst,
        "stable_agree": float(np.mean(fast.stable[:n_ref] == ref["stable"])),
        "stable_fraction": float(np.mean(fast.stable)),
    }


_MEMORY_CHILD = textwrap.dedent(
    """
    import json, resource, sys, time, warnings
    from dataclasses import replace
    from depth_design import Config
    from depth_design.campaigns import run_montecarlo
    n, quick = int(sys.argv[1]), sys.argv[2] == "1"
    cfg = Config()
    if quick:
        cfg = replace(cfg, scenario=replace(cfg.scenario, duration=4.0,
                      steps=((0.5, 10.0), (2.0, 5.0)), disturbance=()))
    def peak_kb():
        # VmHWM, this process's own high-water mark: ru_maxrss survives exec on Linux, so
        # a child started from a large parent would report the parent's size
        try:
            with open("/proc/self/status") as f:
                for line in f:
                    if line.startswith("VmHWM:"):
                        return int(line.split()[1])
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    base = peak_kb()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mc = run_montecarlo(cfg, n, progress=False)
    wall = time.perf_counter() - t0
    peak = peak_kb()
    print(json.dumps({"peak_kb": peak, "before_kb": base, "elapsed_s": mc.elapsed_s,
                      "wall_s": wall}))
    """
)


def memory_figures(n: int, quick: bool) -> dict[str, float]:
    """Peak RSS of a fresh process running an ``n``-run campaign (its ``VmHWM``)."""
    out = subprocess.run(
        [sys.executable, "-c", _MEMORY_CHILD, str(n), "1" if quick else "0"],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short scenario, few runs")
    args = parser.parse_args(argv)
    quick = args.quick
    cfg = _scenario(quick)
    n_ref_runs = 1 if quick else 3
    n_batch = 50 if quick else 1000
    repeats = 2 if quick else 5
    n_margins, n_margins_ref = (200, 20) if quick else (10_000, 200)
    n_memory = (200, 2000) if quick else (10_000, 100_000)

    print(f"scenario: {cfg.n_steps} steps of {cfg.scenario.ts:g} s"
          f"{' (quick)' if quick else ' (the paper)'}; {os.cpu_count()} CPUs")  # fmt: skip
    ref = reference_seconds_per_run(cfg, n_ref_runs)
    print(f"reference loop (simulate): {ref:.3f} s per run (mean of {n_ref_runs} runs)")
    walls = batch_seconds(cfg, n_batch, repeats)
    print(
        f"batch engine: {n_batch} runs in {spread(walls)} wall, noise draw included; "
        f"reference for {n_batch} runs: {ref * n_batch:.1f} s; ratio "
        f"{ref * n_batch / min(walls):.0f}x (target: 1000 runs <= 0.3 s)"
    )
    faulty = replace(cfg, faults=FAULTS)
    ref_f = reference_seconds_per_run(faulty, n_ref_runs)
    walls_f = batch_seconds(faulty, n_batch, max(2, repeats - 2))
    print(
        f"batch engine with sensor faults (per-run covariance): {n_batch} runs in "
        f"{spread(walls_f)} wall; reference with the faults {ref_f:.3f} s per run; ratio "
        f"{ref_f * n_batch / min(walls_f):.0f}x (target: 1000 runs <= 1 s)"
    )
    mc = cli_montecarlo(n_batch, 1 if quick else 3)
    print(
        f"depth-design montecarlo -n {n_batch} --json: elapsed_s "
        f"{spread([m['elapsed_s'] for m in mc])}; the process "
        f"{spread([m['wall_s'] for m in mc])} (target: elapsed_s <= 0.4 s)"
    )
    m = margins_figures(n_margins, n_margins_ref)
    print(
        f"margins: {m['n']} loops vectorised in {m['fast_s']:.3f} s; "
        f"control.stability_margins: {m['n_ref']} loops in {m['ref_s']:.3f} s, scaled to "
        f"{m['n']}: {m['ref_scaled_s']:.1f} s; ratio {m['ref_scaled_s'] / m['fast_s']:.0f}x "
        f"(target <= 2 s); largest relative difference on the sample {m['max_rel_diff']:.1e}, "
        f"stability agrees on {100 * m['stable_agree']:.0f} %"
    )
    for n_mem in n_memory:
        mem = memory_figures(n_mem, quick)
        print(
            f"memory: {n_mem}-run Monte Carlo campaign, streamed metrics: peak RSS "
            f"{mem['peak_kb'] / 1024:.0f} MB (the process before the campaign: "
            f"{mem['before_kb'] / 1024:.0f} MB); simulation {mem['elapsed_s']:.2f} s, "
            f"campaign {mem['wall_s']:.2f} s (targets: 100000 runs <= 60 s, the peak flat in N)"
        )
    if quick:
        # an empty cache compiles for a minute or more, which the suite already spends on a
        # structure of its own (tests/test_plugin_structure.py): the short version times the
        # command on the cache it finds
        warm = [m["wall_s"] for m in cli_montecarlo(20, 1)]
        print(f"compile: not measured with --quick; the command on this cache {spread(warm)}")
        return 0
    with tempfile.TemporaryDirectory() as cache:
        cold = cli_montecarlo(20, 1, {"NUMBA_CACHE_DIR": cache})[0]["wall_s"]
        warm = [m["wall_s"] for m in cli_montecarlo(20, 1 if quick else 3,
                                                    {"NUMBA_CACHE_DIR": cache})]  # fmt: skip
    print(
        f"compile: first depth-design montecarlo -n 20 with an empty cache {cold:.1f} s; "
        f"cached {spread(warm)} (target: the first command <= 30 s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
