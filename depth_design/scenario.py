"""The scenario's time grid, reference depth and disturbance, sample by sample.

An event at time ``t`` (a reference step, a disturbance window's start or end)
takes effect at the first sample with ``t_k ≥ t``, compared with a tolerance
of ``1e-9·ts``: its index is ``ceil(t/ts − 1e-9)``.

Examples
--------
>>> from depth_design import Scenario
>>> s = Scenario(ts=0.5, duration=3.0, steps=((1.0, 10.0),), sine_amplitude=0.0,
...              disturbance=((0.6, 1.6, 2.0),))
>>> signals = scenario_signals(s)
>>> signals.t.tolist()
[0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
>>> signals.z_ref.tolist()
[0.0, 0.0, 10.0, 10.0, 10.0, 10.0, 10.0]
>>> signals.w_z.tolist()
[0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import Scenario
from .validation import InstanceOf, Interval, checked

__all__ = ["ScenarioSignals", "event_index", "scenario_signals"]

EVENT_TOLERANCE = 1e-9


@checked(t=Interval(), ts=Interval(0.0, None, "neither"))
def event_index(t: float, ts: float) -> int:
    """Index of the first sample with ``t_k ≥ t − 1e-9·ts``."""
    return max(0, math.ceil(t / ts - EVENT_TOLERANCE))


@dataclass(frozen=True)
class ScenarioSignals:
    """Sampled scenario inputs.

    Attributes
    ----------
    t : ndarray
        Sample times ``k·ts`` [s], ``k = 0 … round(duration/ts)``.
    z_base : ndarray
        Reference base level (the steps alone) [m].
    z_ref : ndarray
        Reference depth, base level plus sine [m].
    w_z : ndarray
        Vertical-velocity disturbance [m/s].
    step_indices : tuple of int
        Sample index at which each reference step takes effect.
    """

    t: np.ndarray
    z_base: np.ndarray
    z_ref: np.ndarray
    w_z: np.ndarray
    step_indices: tuple[int, ...]


@checked(scenario=InstanceOf(Scenario, "a Scenario"))
def scenario_signals(scenario: Scenario) -> ScenarioSignals:
    """Sample the reference and disturbance of ``scenario`` on its time grid."""
    n = scenario.n_steps
    ts = scenario.ts
    t = np.arange(n) * ts
    z_base = np.zeros(n)
    step_indices = []
    for t_step, level in scenario.steps:
        k = event_index(t_step, ts)
        step_indices.append(k)
        z_base[k:] = level
    sine = scenario.sine_amplitude * np.sin(2 * np.pi * scenario.sine_frequency_hz * t)
    w_z = np.zeros(n)
    for t0, t1, w in scenario.disturbance:
        w_z[event_index(t0, ts) : event_index(t1, ts)] += w
    return ScenarioSignals(
        t=t, z_base=z_base, z_ref=z_base + sine, w_z=w_z, step_indices=tuple(step_indices)
    )
