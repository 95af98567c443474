"""The design model at a forward speed, and the speeds of a schedule.

The design model of a configuration at speed ``U`` (:func:`at_speed`):

* **nonlinear truth** (``[plant] model = "remus100"``): the vehicle trimmed at ``U``
  through the water, linearised there and reduced to the design form
  (:func:`~depth_design.model.remus100.linearize`,
  :func:`~depth_design.model.design_reduction.reduce_to_design`, as ``depth-design
  linearize`` does), with ``[plant] speed = U``; a speed at which the vehicle cannot
  trim within its stern-plane limit is a one-line :class:`ConfigError`;
* **linear truth**: the configuration's ``[vehicle]`` (its speed is ``u0``) scaled to
  ``U`` by :func:`scale_vehicle`.

The configuration's own speed (:func:`config_speed`) is ``[plant] speed`` for a
nonlinear truth and ``[vehicle] u0`` for the linear one.

Examples
--------
>>> from depth_design.model.vehicle import Vehicle
>>> v = scale_vehicle(Vehicle(), 5.0)  # the paper's 10 m/s model at half its speed
>>> v.u0, v.a1, v.a2, v.b1, v.tau_act
(5.0, 0.4, 1.2, 0.625, 0.5)
>>> parse_speeds("1:2:0.25").tolist()
[1.0, 1.25, 1.5, 1.75, 2.0]
>>> parse_speeds("1.5,1,2")
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: --speeds must be increasing speeds > 0 ...; got '1.5,1,2'
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import replace

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.validation import InstanceOf, Interval, IntInterval, checked
from ..model.remus100 import Remus100
from ..model.vehicle import Vehicle

__all__ = [
    "at_speed",
    "config_speed",
    "design_vehicle",
    "parse_speeds",
    "refine_speeds",
    "scale_vehicle",
]

_CONFIG = InstanceOf(Config, "a Config")
_SPEED = Interval(0.0, None, "neither")
_SPEEDS_FORM = "increasing speeds > 0 as START:STOP:STEP or a comma-separated list"


@checked(vehicle=InstanceOf(Vehicle, "a Vehicle"), speed=_SPEED)
def scale_vehicle(vehicle: Vehicle, speed: float) -> Vehicle:
    """The linear design model ``vehicle`` (at its speed ``u0``) moved to ``speed``.

    With ``s = speed / u0``: ``u0 → speed``; ``b1 → b1·s²`` (the fin's lift and moment grow
    with the dynamic pressure, ∝ U²); ``a1 → a1·s`` (the pitch damping comes from the lift
    of the body and the fins on the pitch rate, ∝ U·q); ``a2`` kept (the restoring
    moment of the paper's model is gravity and buoyancy, ``z_g·W``, which does not depend on
    the speed; a hull whose Munk moment mattered would add a term ∝ U²); ``tau_act`` kept
    (the actuator's own lag).
    """
    s = speed / vehicle.u0
    return replace(vehicle, u0=speed, a1=vehicle.a1 * s, b1=vehicle.b1 * s * s)


@functools.lru_cache(maxsize=512)
def _remus_design(remus: Remus100, speed: float, current_w: float) -> Vehicle:
    from ..model.design_reduction import reduce_to_design
    from ..model.remus100 import linearize

    return reduce_to_design(linearize(remus, speed, current_w)).to_vehicle()


@checked(config=_CONFIG)
def config_speed(config: Config) -> float:
    """The configuration's speed [m/s]: ``[plant] speed`` (nonlinear truth) or ``[vehicle]
    u0`` (linear truth)."""
    return float(config.vehicle.u0 if config.plant.linear else config.plant.speed)


@checked(config=_CONFIG, speed=_SPEED)
def design_vehicle(config: Config, speed: float) -> Vehicle:
    """The design model ``[vehicle]`` of ``config`` at ``speed`` (see the module).

    Raises
    ------
    ConfigError
        When the nonlinear vehicle cannot trim at ``speed``.
    """
    if config.plant.linear:
        return scale_vehicle(config.vehicle, speed)
    if config.plant.model != "remus100":  # pragma: no cover - the registry's other plants
        raise ConfigError(
            f"schedule: no design model at speed for plant.model = {config.plant.model!r}"
        )
    return _remus_design(config.remus100, float(speed), float(config.plant.current_w))


@checked(config=_CONFIG, speed=_SPEED)
def at_speed(config: Config, speed: float) -> Config:
    """``config`` with its design model at ``speed`` (and, for a nonlinear truth, ``[plant]
    speed = speed``); its controller is left as it is.

    Examples
    --------
    >>> cfg = at_speed(Config(), 8.0)
    >>> cfg.vehicle.u0, round(cfg.vehicle.b1, 6)
    (8.0, 1.6)
    """
    v = design_vehicle(config, speed)
    if config.plant.linear:
        return replace(config, vehicle=v)
    return replace(config, vehicle=v, plant=replace(config.plant, speed=float(speed)))


def parse_speeds(text: str) -> np.ndarray:
    """The speeds of ``--speeds``: ``START:STOP:STEP`` (both ends included) or a list
    ``U1,U2,...``; at least one speed, all > 0 and strictly increasing.

    Raises
    ------
    ConfigError
        One line naming the value and the allowed form.
    """
    bad = ConfigError(f"--speeds must be {_SPEEDS_FORM}; got {text!r}")
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise bad
            start, stop, step = parts
            if not all(math.isfinite(p) for p in parts) or step <= 0 or stop < start:
                raise bad
            n = (stop - start) / step
            if abs(n - round(n)) > 1e-6 or round(n) > 10_000:
                raise ConfigError(
                    f"--speeds: STOP - START must be a whole number of STEPs (at most 10000); "
                    f"got {text!r}"
                )
            speeds = start + step * np.arange(round(n) + 1)
            speeds[-1] = stop
            speeds = np.round(speeds, 12)
        else:
            speeds = np.array([float(p) for p in text.split(",")])
    except ValueError:
        raise bad from None
    if speeds.size == 0 or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise bad
    if np.any(np.diff(speeds) <= 0):
        raise bad
    return speeds


@checked(refine=IntInterval(1, 1000))
def refine_speeds(speeds: np.ndarray, refine: int = 10) -> np.ndarray:
    """``speeds`` with ``refine − 1`` evenly spaced speeds added in each interval: the grid
    ``refine`` times finer (``(n − 1)·refine + 1`` speeds, the design points among them).

    Examples
    --------
    >>> refine_speeds(np.array([1.0, 2.0]), 4).tolist()
    [1.0, 1.25, 1.5, 1.75, 2.0]
    """
    s = np.asarray(speeds, dtype=float)
    if s.size < 2:
        return s.copy()
    parts = [np.linspace(a, b, refine + 1)[:-1] for a, b in itertools.pairwise(s)]
    return np.concatenate([*parts, s[-1:]])
