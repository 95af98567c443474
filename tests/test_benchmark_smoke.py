"""The benchmark script runs (its --quick version): it prints every figure it promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_batch.py"


def test_quick_benchmark_prints_each_figure() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCH), "--quick"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for start in ("scenario:", "reference loop (simulate):", "batch engine:", "margins:",
                  "memory:"):  # fmt: skip
        assert any(line.startswith(start) for line in lines), (start, out.stdout)
    batch = next(line for line in lines if line.startswith("batch engine:"))
    assert "ratio" in batch and "reference for 50 runs" in batch
