"""Soak: a long Monte Carlo campaign in chunks, its throughput over time and its memory.

Runs ``depth-design montecarlo -n N --out DIR`` on the paper's scenario (80 s at 50 Hz)
in a fresh process for each N, and prints, measured in this run:

1. the throughput over time: runs per second in each tenth of the campaign, from the
   times its chunks reach the checkpoint (the times of ``.<DIR>.checkpoint/chunk-*.npz``);
2. the resident memory of the process (``VmRSS``, sampled every 0.2 s) at each tenth of
   the chunks, and its peak (``ru_maxrss`` of the process, read by itself as it ends),
   so that the memory's growth with N shows;
3. the wall time of the whole command and the size of its ``runs.csv``.

Usage::

    python benchmarks/bench_soak.py                 # 10^5 and 10^6 runs
    python benchmarks/bench_soak.py --quick         # 2,000 and 20,000 runs of a 10 s scenario
    python benchmarks/bench_soak.py --runs 300000   # one campaign of that size
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = r"""
import resource, sys
from depth_design.cli import main
status = main(sys.argv[1:])
print(f"peak_rss_kb {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}", file=sys.stderr)
sys.exit(status)
"""

SHORT = "[scenario]\nduration = 10.0\nsteps = [[1.0, 5.0]]\ndisturbance = []\n"


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def soak(n: int, chunk: int, root: Path, config: Path | None) -> None:
    out = root / f"soak-{n}"
    cp = out.parent / f".{out.name}.checkpoint"
    args = ["montecarlo", "-n", str(n), "--chunk-size", str(chunk), "--out", str(out),
            "--no-progress", "--json"]  # fmt: skip
    if config is not None:
        args += ["--config", str(config)]
    t0, t0_wall = time.monotonic(), time.time()
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD, *args], stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    chunks = -(-n // chunk)
    done_at: dict[str, float] = {}
    rss: list[tuple[int, int]] = []  # (chunks done, kB)
    while proc.poll() is None:
        if cp.is_dir():
            for f in cp.glob("chunk-*.npz"):
                if f.name not in done_at:
                    try:  # when the chunk was written (its file's time), not when seen here
                        done_at[f.name] = f.stat().st_mtime - t0_wall
                    except FileNotFoundError:  # the finished campaign removed it
                        pass
        kb = _rss_kb(proc.pid)
        if kb is not None:
            rss.append((len(done_at), kb))
        time.sleep(0.2)
    wall = time.monotonic() - t0
    err = proc.stderr.read() if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"the campaign of {n} runs failed: {err[-500:]}")
    peak = next(int(x.split()[1]) for x in err.splitlines() if x.startswith("peak_rss_kb"))
    times = sorted(done_at.values())
    tenths = []
    for i in range(10):
        lo, hi = i * len(times) // 10, (i + 1) * len(times) // 10
        if hi > lo:
            t_lo = times[lo - 1] if lo > 0 else times[0] - (times[1] - times[0])
            tenths.append((hi - lo) * chunk / max(times[hi - 1] - t_lo, 1e-9))
    mem = []
    for i in range(1, 11):
        target = i * chunks // 10
        at = [kb for k, kb in rss if k <= target]
        if at:
            mem.append(at[-1] / 1024)
    size = (out / "runs.csv").stat().st_size / 1e6
    print(
        f"soak {n} runs ({chunks} chunks of {chunk}): {wall:.1f} s wall; throughput per tenth "
        f"[runs/s]: {', '.join(f'{r:.0f}' for r in tenths)}"
    )
    print(
        f"memory {n} runs: RSS at each tenth of the chunks [MB]: "
        f"{', '.join(f'{m:.0f}' for m in mem)}; peak {peak / 1024:.0f} MB; runs.csv "
        f"{size:.0f} MB"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--runs", type=int, nargs="*")
    parser.add_argument("--chunk-size", type=int, default=None)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_soak-"))
    config = None
    if args.quick:
        config = root / "short.toml"
        config.write_text(SHORT)
    sizes = args.runs or ([2_000, 20_000] if args.quick else [100_000, 1_000_000])
    chunk = args.chunk_size or (500 if args.quick else 10_000)
    for n in sizes:
        soak(n, chunk, root, config)


if __name__ == "__main__":
    main()
