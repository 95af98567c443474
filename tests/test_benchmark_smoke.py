"""The benchmark scripts run (their short versions): each prints every figure it promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_batch.py"
BENCH_CLI = BENCH.with_name("bench_cli.py")


def test_quick_benchmark_prints_each_figure() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCH), "--quick"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for start in ("scenario:", "reference loop (simulate):", "batch engine:",
                  "batch engine with sensor faults", "depth-design montecarlo -n 50 --json:",
                  "margins:", "memory: 200-run", "memory: 2000-run", "compile:"):  # fmt: skip
        assert any(line.startswith(start) for line in lines), (start, out.stdout)
    batch = next(line for line in lines if line.startswith("batch engine:"))
    assert "ratio" in batch and "reference for 50 runs" in batch and "median" in batch


def test_cli_benchmark_times_each_command_once() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCH_CLI), "--repeat", "1", "--warmup", "0"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("command:") and lines[-1].startswith("targets:")
    for start in ("depth-design --help:", "depth-design tune --help:",
                  "missing config file (simulate):", "montecarlo -n -3:",
                  "value out of range (margins):", "unknown key (margins):",
                  "depth-design margins:"):  # fmt: skip
        line = next((x for x in lines if x.startswith(start)), None)
        assert line is not None, (start, out.stdout)
        assert "median" in line and "over 1 runs" in line and "target <" in line


def test_margins_benchmark_times_both_paths_for_every_structure() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCH.with_name("bench_margins.py")), "--quick"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("grid: 40 points a decade")
    for structure in ("pid", "cascade", "lqi"):
        line = next((x for x in lines if x.startswith(f"{structure} (")), None)
        assert line is not None, (structure, out.stdout)
        assert "design_margins one at a time" in line and "batched" in line
        assert line.count("ms/candidate") == 2 and "ratio" in line


def test_export_benchmark_prints_each_figure() -> None:
    from depth_design.export.check import c_compiler

    if c_compiler() is None:
        import pytest

        pytest.skip("no C compiler on this machine (make setup installs gcc)")
    out = subprocess.run(
        [sys.executable, str(BENCH.with_name("bench_export.py")), "--quick"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for start in ("compiler:", "replay, pid with faults:", "closed loop, pid with faults:",
                  "step time, C double:", "step time, C float:",
                  "step time, Python:"):  # fmt: skip
        assert any(line.startswith(start) for line in lines), (start, out.stdout)
    replay = next(line for line in lines if line.startswith("replay"))
    assert "C double" in replay and "steady-state gain" in replay


def test_soak_benchmark_prints_throughput_and_memory() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCH.with_name("bench_soak.py")), "--quick"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for n in ("2000", "20000"):
        soak = next(line for line in lines if line.startswith(f"soak {n} runs"))
        memory = next(line for line in lines if line.startswith(f"memory {n} runs"))
        assert "throughput per tenth" in soak and "peak" in memory and "runs.csv" in memory
