"""The sensors (``[sensor]``): their noise, and the noise of a run drawn from its seed.

``y_k = C x_k + v_k`` with ``v_k ~ N(0, diag(noise_std²))``. The noise of a
whole run is drawn before it starts from ``numpy.random.default_rng(seed)``:
first the measurement noise as one ``(n_steps, 3)`` array of standard normals
scaled by ``noise_std``, then the process noise as one ``(n_steps, 4)`` array
scaled by ``scenario.process_noise_std`` (always drawn, so that the measurement
noise of a seed does not depend on it).

Examples
--------
>>> from depth_design.model.scenario import Scenario
>>> v, w = draw_noise(Sensor(), Scenario())
>>> v.shape, w.shape, float(abs(w).max())
((4001, 3), (4001, 4), 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.params import param
from ..core.validation import (
    InstanceOf,
    Interval,
    IntInterval,
    Optional,
    Vector,
    checked,
    validate_dataclass,
)
from .scenario import Scenario

__all__ = ["Sensor", "draw_measurement_noise", "draw_noise"]


@dataclass(frozen=True)
class Sensor:
    """Sensor noise of the simulated measurements (``[sensor]``).

    Attributes
    ----------
    noise_std : tuple of 3 floats
        Standard deviations of the depth [m], pitch [rad] and pitch-rate
        [rad/s] measurement noise.
    seed : int
        Seed of ``numpy.random.default_rng`` for the run.
    """

    noise_std: tuple[float, ...] = param(
        (0.02, math.radians(0.5), 0.01),
        Vector(3, Interval(0.0, None, "left")),
        "measurement noise std",
        "m, rad, rad/s",
    )
    seed: int = param(0, IntInterval(0, 2**63 - 1), "random seed")

    def __post_init__(self) -> None:
        validate_dataclass(self, "sensor")


_SENSOR = InstanceOf(Sensor, "a Sensor")


@checked(
    sensor=_SENSOR,
    n=IntInterval(1, None),
    rng=Optional(InstanceOf(np.random.Generator, "a numpy Generator")),
)
def draw_measurement_noise(
    sensor: Sensor, n: int, rng: np.random.Generator | None = None
) -> np.ndarray:
    """A run's measurement noise, ``(n, 3)``, from ``rng`` (default ``default_rng(seed)``)."""
    rng = rng if rng is not None else np.random.default_rng(sensor.seed)
    return rng.standard_normal((n, 3)) * np.asarray(sensor.noise_std)


@checked(sensor=_SENSOR, scenario=InstanceOf(Scenario, "a Scenario"))
def draw_noise(sensor: Sensor, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The run's measurement noise ``(n_steps, 3)`` and process noise ``(n_steps, 4)``.

    Both come from one ``default_rng(sensor.seed)``: first the measurement noise
    (:func:`draw_measurement_noise`), then ``(n_steps, 4)`` standard normals
    scaled by ``scenario.process_noise_std`` (drawn even when it is zero).
    """
    n = scenario.n_steps
    rng = np.random.default_rng(sensor.seed)
    v = draw_measurement_noise(sensor, n, rng)
    w = rng.standard_normal((n, 4)) * np.asarray(scenario.process_noise_std)
    return v, w
