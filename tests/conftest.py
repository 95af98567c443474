"""Shared fixtures: short scenarios so the reference loop runs fast in tests."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import pytest

from depth_design import Config


def short_config(duration: float = 6.0, **scenario: object) -> Config:
    """The paper's configuration over a shorter run (steps and windows kept inside it)."""
    cfg = Config()
    defaults: dict[str, object] = {
        "duration": duration,
        "steps": ((0.5, 10.0), (4.0, 5.0)),
        "disturbance": ((1.0, 1.5, 1.2),),
    }
    defaults.update(scenario)
    return replace(cfg, scenario=replace(cfg.scenario, **defaults))  # type: ignore[arg-type]


@pytest.fixture
def short_cfg() -> Config:
    return short_config()


def run_command(*args: str) -> subprocess.CompletedProcess[str]:
    """Run ``python -m depth_design ARGS`` in a fresh interpreter, capturing its text output."""
    return subprocess.run(
        [sys.executable, "-m", "depth_design", *args], capture_output=True, text=True
    )
