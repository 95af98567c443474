"""The scenario (``[scenario]``): sampling, reference and disturbance, and its signals.

:class:`Scenario` holds the parameters of a run; :func:`scenario_signals`
samples its time grid, reference depth and disturbance.

An event at time ``t`` (a reference step, a disturbance window's start or end)
takes effect at the first sample with ``t_k ≥ t``, compared with a tolerance
of ``1e-9·ts``: its index is ``ceil(t/ts − 1e-9)``.

Examples
--------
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

from ..core.errors import ConfigError
from ..core.params import param
from ..core.validation import (
    Events,
    InstanceOf,
    Interval,
    OneOf,
    Vector,
    checked,
    validate_dataclass,
)

__all__ = ["DISCRETIZATIONS", "Scenario", "ScenarioSignals", "event_index", "scenario_signals"]

#: The discretisations of the simulated plant, by their names in ``[scenario]``.
DISCRETIZATIONS = ("euler", "zoh")

_POSITIVE = Interval(0.0, None, "neither")
_NON_NEGATIVE = Interval(0.0, None, "left")
_REAL = Interval()


@dataclass(frozen=True)
class Scenario:
    """The simulated run: sampling, reference and disturbance.

    Attributes
    ----------
    ts : float
        Sampling time [s].
    duration : float
        Length of the run [s]; steps ``k = 0 … round(duration/ts)``.
    discretization : str
        ``"euler"`` (the paper's eq. 8) or ``"zoh"``.
    steps : tuple of (t, level)
        The reference base level becomes ``level`` [m] from time ``t`` [s]; 0 before the first.
    sine_amplitude : float
        Amplitude [m] of the sine added to the reference for the whole run.
    sine_frequency_hz : float
        Its frequency [Hz] (not given by the paper, NOTES 4).
    disturbance : tuple of (t_start, t_end, w)
        Vertical velocity ``w`` [m/s] added to ``dz/dt`` for ``t_start ≤ t < t_end``.
    x0 : tuple of 4 floats
        True initial state [m, rad, rad/s, rad].
    process_noise_std : tuple of 4 floats
        Standard deviations of the discrete process noise ``w_k`` added to
        ``x_{k+1}`` each step (z [m], θ [rad], q [rad/s], δ_act [rad]); eq. (12)'s
        ``w(k) ~ N(0, diag(process_noise_std²))``, so ``sqrt(kalman.q_diag)`` is the
        filter-matched case. Default zeros (the paper's run has none).
    """

    ts: float = param(0.02, _POSITIVE, "sampling time", "s")
    duration: float = param(80.0, _POSITIVE, "length of the run", "s")
    discretization: str = param("euler", OneOf(DISCRETIZATIONS), "discretisation of the plant")
    steps: tuple[tuple[float, ...], ...] = param(
        ((2.0, 10.0), (40.0, 5.0)), Events(2, ("t", "level")), "reference steps", "s, m"
    )
    sine_amplitude: float = param(0.2, _NON_NEGATIVE, "reference sine amplitude", "m")
    sine_frequency_hz: float = param(0.05, _NON_NEGATIVE, "reference sine frequency", "Hz")
    disturbance: tuple[tuple[float, ...], ...] = param(
        ((15.0, 17.0, 1.2),),
        Events(3, ("t_start", "t_end", "w")),
        "vertical-velocity disturbance windows",
        "s, s, m/s",
    )
    x0: tuple[float, ...] = param((0.0, 0.0, 0.0, 0.0), Vector(4, _REAL), "true initial state")
    process_noise_std: tuple[float, ...] = param(
        (0.0, 0.0, 0.0, 0.0),
        Vector(4, _NON_NEGATIVE),
        "process noise std added to x_{k+1}",
        "m, rad, rad/s, rad",
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "scenario")
        if self.duration < self.ts:
            raise ConfigError(
                f"scenario.duration must be ≥ scenario.ts ({self.ts!r} s); got {self.duration!r}"
            )
        if self.duration / self.ts > 5e7:
            raise ConfigError(
                "scenario.duration must be at most 5e7 sampling times; got "
                f"{self.duration!r} s at ts = {self.ts!r} s"
            )
        for t, _level in self.steps:
            if t > self.duration:
                raise ConfigError(
                    f"scenario.steps must have times inside the run [0, {self.duration:g}] s; "
                    f"got a step at t = {t!r}"
                )
        for t0, _t1, _w in self.disturbance:
            if t0 > self.duration:
                raise ConfigError(
                    f"scenario.disturbance must start inside the run [0, {self.duration:g}] s; "
                    f"got a window starting at t = {t0!r}"
                )

    @property
    def n_steps(self) -> int:
        """Number of samples, both ends included: ``round(duration/ts) + 1``."""
        return round(self.duration / self.ts) + 1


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
