"""Parameters of a design and its scenario, as frozen dataclasses.

The defaults are the paper's values (``depth-control-pid-kalman.md`` §3) with
the readings of its ``NOTES.md``: ``+b1`` in the pitch-rate equation,
``b1 = 2.5 s^-2``, ``a2_est = a2``, reference levels 10 m from 2 s and 5 m
from 40 s with a 0.2 m, 0.05 Hz sine, and a 1.2 m/s vertical velocity added to
``dz/dt`` for 15 ≤ t < 17 s.

Each field declares its constraint in its metadata; the constraint validates it
at construction (see :mod:`depth_design.validation`). A TOML file maps onto
these classes one to one (see :mod:`depth_design.configio`).

Examples
--------
>>> from dataclasses import replace
>>> from depth_design import Config
>>> cfg = Config()
>>> cfg.controller.kp, cfg.scenario.ts
(1.2, 0.02)
>>> replace(cfg.controller, kp=0.5).kp
0.5
>>> cfg.n_steps
4001
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .errors import ConfigError
from .faults import Faults
from .structures import STRUCTURES, Cascade, Lqi, ReferenceModel
from .validation import (
    Events,
    Interval,
    IntInterval,
    OneOf,
    OptionalInterval,
    Vector,
    validate_dataclass,
)

__all__ = [
    "DISCRETIZATIONS",
    "FEEDBACKS",
    "STRUCTURES",
    "Cascade",
    "Config",
    "Controller",
    "Faults",
    "Kalman",
    "Lqi",
    "ReferenceModel",
    "Scenario",
    "Sensor",
    "Vehicle",
]

FEEDBACKS = ("estimate", "measurement", "truth")
DISCRETIZATIONS = ("euler", "zoh")

POSITIVE = Interval(0.0, None, "neither")
NON_NEGATIVE = Interval(0.0, None, "left")
REAL = Interval()


def _f(default: Any, constraint: Any, doc: str, unit: str = "") -> Any:
    """A dataclass field with its constraint, unit and one-line doc in metadata."""
    meta = {"constraint": constraint, "doc": doc, "unit": unit}
    if isinstance(default, tuple | list):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Vehicle:
    """Linearised pitch/depth dynamics of the vehicle, eq. (4) with ``+b1``.

    Attributes
    ----------
    u0 : float
        Forward speed [m/s]; ``dz/dt = u0·θ``.
    a1 : float
        Pitch damping [1/s].
    a2 : float
        Pitch restoring coefficient (gravity and buoyancy) [1/s²].
    b1 : float
        Rudder effectiveness on pitch acceleration [1/s²] (NOTES 1 and 2).
    tau_act : float
        Rudder actuator time constant [s].
    """

    u0: float = _f(10.0, POSITIVE, "forward speed", "m/s")
    a1: float = _f(0.8, NON_NEGATIVE, "pitch damping", "1/s")
    a2: float = _f(1.2, REAL, "pitch restoring coefficient", "1/s²")
    b1: float = _f(2.5, REAL, "rudder effectiveness on pitch acceleration", "1/s²")
    tau_act: float = _f(0.5, POSITIVE, "actuator time constant", "s")

    def __post_init__(self) -> None:
        validate_dataclass(self, "vehicle")


@dataclass(frozen=True)
class Controller:
    """Depth PID of eq. (11) with conditional-integration anti-windup.

    Attributes
    ----------
    kp : float
        Proportional gain [rad/m].
    ki : float
        Integral gain [rad/(m·s)].
    kd : float
        Derivative gain [rad·s/m].
    u_limit_deg : float
        Symmetric limit on the rudder command ``delta_cmd`` [deg], in (0, 90).
    feedback : str
        Depth signal fed to the PID: ``"estimate"`` (Kalman posterior, the
        paper's integrated scheme), ``"measurement"`` or ``"truth"``.
    structure : str
        The control structure the loop runs: ``"pid"`` (this section's gains),
        ``"cascade"`` (``[cascade]``) or ``"lqi"`` (``[lqi]``); the last two
        track the shaped state reference of ``[reference]``. The LQI feeds back
        the actuator angle, which no sensor measures: it needs ``feedback``
        ``"estimate"`` or ``"truth"``. See :mod:`depth_design.structures`.
    """

    kp: float = _f(1.2, REAL, "proportional gain", "rad/m")
    ki: float = _f(0.4, REAL, "integral gain", "rad/(m·s)")
    kd: float = _f(0.35, REAL, "derivative gain", "rad·s/m")
    u_limit_deg: float = _f(
        20.0, Interval(0.0, 90.0, "neither"), "symmetric limit on delta_cmd", "deg"
    )
    feedback: str = _f("estimate", OneOf(FEEDBACKS), "depth signal fed to the PID")
    structure: str = _f("pid", OneOf(STRUCTURES), "control structure the loop runs")

    def __post_init__(self) -> None:
        validate_dataclass(self, "controller")
        if self.structure == "lqi" and self.feedback == "measurement":
            raise ConfigError(
                "controller.feedback must be 'estimate' or 'truth' with structure 'lqi' "
                "(it feeds back the actuator angle, which is not measured); got 'measurement'"
            )

    @property
    def u_limit(self) -> float:
        """The command limit in radians."""
        return math.radians(self.u_limit_deg)


@dataclass(frozen=True)
class Kalman:
    """Discrete Kalman filter of eqs. (13)–(20).

    Attributes
    ----------
    q_diag : tuple of 4 floats
        Diagonal of the process-noise covariance ``Q`` (z, θ, q, δ_act) [m², rad², rad²/s², rad²].
    r_diag : tuple of 3 floats
        Diagonal of the measurement-noise covariance ``R`` (z, θ, q) [m², rad², rad²/s²].
    p0_diag : tuple of 4 floats
        Diagonal of the initial covariance ``P0`` (not given by the paper, NOTES 9).
    x0 : tuple of 4 floats
        Initial estimate (the prior at k = 0) [m, rad, rad/s, rad].
    a2_est : float or None
        Restoring coefficient of the filter's model [1/s²]; ``None`` uses the
        vehicle's ``a2`` (NOTES 3).
    """

    q_diag: tuple[float, ...] = _f(
        (1e-4, 1e-5, 1e-5, 1e-6), Vector(4, POSITIVE), "diagonal of Q", "state units²"
    )
    r_diag: tuple[float, ...] = _f(
        (0.02**2, math.radians(0.5) ** 2, 0.01**2),
        Vector(3, POSITIVE),
        "diagonal of R",
        "m², rad², rad²/s²",
    )
    p0_diag: tuple[float, ...] = _f(
        (1.0, 0.01, 0.01, 0.01), Vector(4, POSITIVE), "diagonal of P0", "state units²"
    )
    x0: tuple[float, ...] = _f((0.0, 0.0, 0.0, 0.0), Vector(4, REAL), "initial estimate")
    a2_est: float | None = _f(None, OptionalInterval(), "a2 of the filter's model", "1/s²")

    def __post_init__(self) -> None:
        validate_dataclass(self, "kalman")


@dataclass(frozen=True)
class Sensor:
    """Sensor noise of the simulated measurements.

    Attributes
    ----------
    noise_std : tuple of 3 floats
        Standard deviations of the depth [m], pitch [rad] and pitch-rate
        [rad/s] measurement noise.
    seed : int
        Seed of ``numpy.random.default_rng`` for the run.
    """

    noise_std: tuple[float, ...] = _f(
        (0.02, math.radians(0.5), 0.01),
        Vector(3, NON_NEGATIVE),
        "measurement noise std",
        "m, rad, rad/s",
    )
    seed: int = _f(0, IntInterval(0, 2**63 - 1), "random seed")

    def __post_init__(self) -> None:
        validate_dataclass(self, "sensor")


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

    ts: float = _f(0.02, POSITIVE, "sampling time", "s")
    duration: float = _f(80.0, POSITIVE, "length of the run", "s")
    discretization: str = _f("euler", OneOf(DISCRETIZATIONS), "discretisation of the plant")
    steps: tuple[tuple[float, ...], ...] = _f(
        ((2.0, 10.0), (40.0, 5.0)), Events(2, ("t", "level")), "reference steps", "s, m"
    )
    sine_amplitude: float = _f(0.2, NON_NEGATIVE, "reference sine amplitude", "m")
    sine_frequency_hz: float = _f(0.05, NON_NEGATIVE, "reference sine frequency", "Hz")
    disturbance: tuple[tuple[float, ...], ...] = _f(
        ((15.0, 17.0, 1.2),),
        Events(3, ("t_start", "t_end", "w")),
        "vertical-velocity disturbance windows",
        "s, s, m/s",
    )
    x0: tuple[float, ...] = _f((0.0, 0.0, 0.0, 0.0), Vector(4, REAL), "true initial state")
    process_noise_std: tuple[float, ...] = _f(
        (0.0, 0.0, 0.0, 0.0),
        Vector(4, NON_NEGATIVE),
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


@dataclass(frozen=True)
class Config:
    """A whole design: vehicle, controller, filter, sensors, scenario and sensor faults.

    Examples
    --------
    >>> from depth_design import Config, Kalman
    >>> Config().a2_est
    1.2
    >>> Config(kalman=Kalman(a2_est=1.0)).a2_est
    1.0
    """

    vehicle: Vehicle = field(default_factory=Vehicle)
    controller: Controller = field(default_factory=Controller)
    kalman: Kalman = field(default_factory=Kalman)
    sensor: Sensor = field(default_factory=Sensor)
    scenario: Scenario = field(default_factory=Scenario)
    faults: Faults = field(default_factory=Faults)
    reference: ReferenceModel = field(default_factory=ReferenceModel)
    cascade: Cascade = field(default_factory=Cascade)
    lqi: Lqi = field(default_factory=Lqi)

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(
                    f"Config.{name} must be a {cls.__name__}; got {type(value).__name__}"
                )
        self.faults.check_inside(self.scenario.duration)

    @property
    def a2_est(self) -> float:
        """``a2`` of the filter's model: ``kalman.a2_est``, or ``vehicle.a2`` when unset."""
        return self.vehicle.a2 if self.kalman.a2_est is None else self.kalman.a2_est

    @property
    def n_steps(self) -> int:
        """Number of samples of the run."""
        return self.scenario.n_steps


SECTIONS: dict[str, type] = {
    "vehicle": Vehicle,
    "controller": Controller,
    "kalman": Kalman,
    "sensor": Sensor,
    "scenario": Scenario,
    "faults": Faults,
    "reference": ReferenceModel,
    "cascade": Cascade,
    "lqi": Lqi,
}
