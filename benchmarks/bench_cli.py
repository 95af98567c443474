"""Benchmark of the command line's response time: help, bad input, ``margins``.

Runs each command below as a fresh process (the ``depth-design`` script of this
interpreter's environment, or ``python -m depth_design`` without it), once to warm
the file-system caches and then ``--repeat`` times, and prints the median, the
fastest and the slowest wall time of each, with its target:

1. ``depth-design --help`` and ``depth-design <command> --help`` for every
   subcommand (target < 0.5 s);
2. input the user can fix, which exits 2 with one line: a configuration file that
   does not exist, ``montecarlo -n -3``, a TOML file with a value out of its range
   (``[vehicle] u0 = -1``) and one with an unknown key (target < 0.5 s);
3. ``depth-design margins`` on the paper's defaults (target < 2 s).

Each run's exit status is checked against the one expected, so that a command that
fails early cannot pass for a fast one.

Usage::

    python benchmarks/bench_cli.py              # 5 timed runs of each command
    python benchmarks/bench_cli.py --repeat 1   # a short version that checks it runs
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: The subcommands whose ``--help`` is timed.
SUBCOMMANDS = ("simulate", "margins", "report", "montecarlo", "tune", "compare")
#: Target wall time of a help or an input error, and of ``margins`` [s].
FAST_TARGET_S = 0.5
MARGINS_TARGET_S = 2.0


@dataclass(frozen=True)
class Case:
    """One command line timed: its label, its arguments, its exit status and target."""

    label: str
    args: tuple[str, ...]
    status: int
    target_s: float


def command() -> list[str]:
    """How to start ``depth-design`` with this interpreter's environment."""
    script = Path(sys.executable).with_name("depth-design")
    return [str(script)] if script.exists() else [sys.executable, "-m", "depth_design"]


def cases(folder: Path) -> list[Case]:
    """The command lines timed; their input files are written into ``folder``."""
    out_of_range = folder / "out_of_range.toml"
    out_of_range.write_text("[vehicle]\nu0 = -1\n")
    unknown_key = folder / "unknown_key.toml"
    unknown_key.write_text("[vehicle]\ntau_ac = 0.4\n")
    missing = folder / "missing.toml"
    fast = FAST_TARGET_S
    return [
        Case("depth-design --help", ("--help",), 0, fast),
        *(Case(f"depth-design {c} --help", (c, "--help"), 0, fast) for c in SUBCOMMANDS),
        Case(
            "missing config file (simulate)",
            ("simulate", "--config", str(missing), "--out", str(folder / "out")),
            2,
            fast,
        ),
        Case("montecarlo -n -3", ("montecarlo", "-n", "-3"), 2, fast),
        Case("value out of range (margins)", ("margins", "--config", str(out_of_range)), 2, fast),
        Case("unknown key (margins)", ("margins", "--config", str(unknown_key)), 2, fast),
        Case("depth-design margins", ("margins",), 0, MARGINS_TARGET_S),
    ]


def wall_time(argv: list[str], status: int) -> float:
    """Wall time of one run of ``argv`` [s]; raises when it exits with another status."""
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != status:
        raise RuntimeError(
            f"{' '.join(argv)} exited {proc.returncode}, expected {status}:\n{proc.stderr}"
        )
    return elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, metavar="N",
                        help="timed runs of each command (default 5)")  # fmt: skip
    parser.add_argument("--warmup", type=int, default=1, metavar="N",
                        help="untimed runs of each command before them (default 1)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.warmup < 0:
        parser.error("--repeat must be ≥ 1 and --warmup ≥ 0")
    base = command()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"command: {' '.join(base)}; {os.cpu_count()} CPUs, load average {load}")
    missed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases(Path(tmp)):
            full = [*base, *case.args]
            for _ in range(args.warmup):
                wall_time(full, case.status)
            times = [wall_time(full, case.status) for _ in range(args.repeat)]
            median = statistics.median(times)
            met = median < case.target_s
            missed += not met
            print(
                f"{case.label}: median {median:.3f} s (min {min(times):.3f}, max "
                f"{max(times):.3f}) over {len(times)} runs, exit {case.status}; target "
                f"< {case.target_s:g} s {'met' if met else 'NOT met'}"
            )
    print(f"targets: {'all met' if not missed else f'{missed} not met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
