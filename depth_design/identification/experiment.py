"""The identification experiment: the truth plant flown with a designed input.

:func:`run_experiment` flies ``build_models(config).plant`` — the linear design model,
or any other :class:`~depth_design.model.plant.Plant` the configuration selects —
either open loop (below) or, for a plant unstable open loop, closed loop by the
configuration's own controller with the excitation in the depth reference
(:mod:`.closed_loop`). ``closed_loop=None`` (the default) chooses closed loop exactly
when :func:`~.closed_loop.open_loop_unstable` says the truth plant is unstable: the
REMUS 100's linearisation at its trim, or the linear plant's design model ``[vehicle]``,
has a pole of positive real part.

**Open loop**, the plant starts from its trim
(:meth:`~depth_design.model.plant.Plant.trim_point`): it starts at the trim state (the
state whose design-model state ``trim_point`` gives) and is commanded the trim fin angle
plus an excitation, sampled at ``[scenario] ts``. The sensors read ``C·x`` plus the
configured noise ``[sensor] noise_std``; the measurements are written in the marine
convention (:func:`~depth_design.model.conventions.to_marine`), as a trial's log would
be. No vertical-velocity disturbance acts; ``[scenario] process_noise_std``, when set,
is added to the state each step as in a simulation.

The excitation:

``"prbs"``
    a maximum-length pseudo-random binary sequence (:func:`scipy.signal.max_len_seq`,
    register all ones) of ±amplitude, one value per clock period. Its power spectrum
    is flat to within 3 dB up to about ``0.44/T_c`` Hz (``2.8/T_c`` rad/s) and its
    lowest frequency is that of one period, ``2π/(N·T_c)``. The default clock period
    is ``1.2/ω_n`` with ``ω_n = √a2`` the pitch mode of ``[vehicle]`` (the prior
    model; 1 rad/s when ``a2 ≤ 0``), a whole number of samples and at least two:
    flat to ≈ 2.3·ω_n, past the pitch resonance and the depth loop's crossover below
    it. The paper's vehicle (``a2 = 1.2 s⁻²``) gets 1.1 s. The register has the fewest
    bits whose period covers the run (at least 5).
``"doublet"``
    ``+A`` for ``T_d``, ``−A`` for ``T_d``, then ``2·T_d`` at the trim, repeated. The
    default ``T_d = 2.3/ω_n`` (a doublet's spectrum peaks near ``2.3/T_d`` rad/s, at the
    pitch mode): 2.1 s for the paper's vehicle.

The defaults are 3° of amplitude and 60 s. The depth of an open-loop vehicle
integrates its pitch, so it drifts: on the paper's vehicle (``u0 = 10 m/s``) the
default PRBS takes it some metres from where it started (:attr:`ExperimentLog.depth_drift`
says how far); a longer run drifts further (about as its square root for a PRBS).

**Closed loop**, the defaults are a PRBS of ±0.5 m of depth reference about the
initial depth with the clock :func:`~.closed_loop.default_reference_clock` (3/ω_b of
the closed loop's bandwidth), 60 s; ``[scenario]``'s steps, sine and disturbance are
replaced, its ``x0`` and process noise kept, as are the sensor faults of ``[faults]``. A run
whose command is clipped on more than :data:`MAX_SATURATED_FRACTION` of its samples flew
saturated, not in the range a linear model describes: a
:class:`~depth_design.system.warnings.DepthDesignWarning` says so.

**The log's frame.** A nonlinear plant's signals are deviations from its operating
point (the REMUS 100's trim feedforward: the fin is commanded ``δ_cmd + δ_ff``); the
log holds what the fin was commanded and the sensors read, so the operating point is
added back (``Remus100Plant.operating_point``: ``δ_ff = −9.13°`` and a pitch of
−2.60° at 1.5 m/s), and the fit finds it as ``delta0`` and ``theta_trim``.

The run is seeded: ``numpy.random.default_rng(seed)`` (default ``[sensor] seed``)
draws the measurement noise, then the process noise, as a simulation does
(:mod:`depth_design.model.sensors`); the excitation does not depend on the seed.
The same configuration and seed give the same log, to the byte.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design.config import Config
>>> cfg = Config()
>>> run = run_experiment(cfg, seed=3)
>>> run.n, run.clock_period, round(run.amplitude_deg, 1)
(3001, 1.1, 3.0)
>>> bool((run.to_log().delta_cmd == run.delta_cmd).all())
True
>>> d = run_experiment(cfg, signal="doublet", duration=30.0, seed=3)
>>> sorted(set(round(float(v), 4) for v in d.excitation))
[-0.0524, 0.0, 0.0524]
>>> unstable = cfg.with_(vehicle={"u0": 1.5, "a1": -0.5, "a2": 0.3, "b1": 1.3},
...                      controller={"structure": "lqi"}, reference={"bandwidth_rad_s": 0.7},
...                      scenario={"ts": 0.05, "discretization": "zoh"})
>>> c = run_experiment(unstable, seed=3)  # unstable open loop: flown closed loop
>>> c.closed_loop, c.clock_period, sorted(set(c.excitation.tolist()))
(True, 5.35, [-0.5, 0.5])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError, SimulationDivergedError
from ..core.validation import InstanceOf, Interval, IntInterval, OneOf, Optional, checked
from ..model.conventions import to_marine
from ..model.plant import Plant
from ..model.sensors import draw_measurement_noise
from ..model.vehicle import Vehicle
from .closed_loop import DEFAULT_REFERENCE_AMPLITUDE, fly_closed_loop, open_loop_unstable
from .log import MIN_SAMPLES, TrialLog, write_log
from .signals import doublet_signal, prbs_signal, samples

__all__ = [
    "DEFAULT_AMPLITUDE_DEG",
    "DEFAULT_DURATION",
    "DEFAULT_REFERENCE_AMPLITUDE",
    "MAX_SATURATED_FRACTION",
    "SIGNALS",
    "ExperimentLog",
    "default_clock_period",
    "default_doublet_width",
    "doublet_signal",
    "prbs_signal",
    "run_experiment",
]

#: The excitation signals.
SIGNALS = ("prbs", "doublet")
#: Default amplitude of the excitation [deg].
DEFAULT_AMPLITUDE_DEG = 3.0
#: Default length of the run [s].
DEFAULT_DURATION = 60.0
#: A closed-loop run whose command is clipped on more of its samples is warned about.
MAX_SATURATED_FRACTION = 0.2


def _pitch_frequency(vehicle: Vehicle) -> float:
    return math.sqrt(vehicle.a2) if vehicle.a2 > 0 else 1.0


@checked(vehicle=InstanceOf(Vehicle, "a Vehicle"), ts=Interval(0.0, None, "neither"))
def default_clock_period(vehicle: Vehicle, ts: float) -> float:
    """``1.2/ω_n`` (``ω_n = √a2``, 1 rad/s if ``a2 ≤ 0``) in whole samples, at least two [s].

    Examples
    --------
    >>> default_clock_period(Vehicle(), 0.02), default_clock_period(Vehicle(a2=0.6), 0.05)
    (1.1, 1.55)
    """
    return round(samples(1.2 / _pitch_frequency(vehicle), ts) * ts, 12)


@checked(vehicle=InstanceOf(Vehicle, "a Vehicle"), ts=Interval(0.0, None, "neither"))
def default_doublet_width(vehicle: Vehicle, ts: float) -> float:
    """``2.3/ω_n`` in whole samples, at least two [s]: the length of each half of a doublet."""
    return round(samples(2.3 / _pitch_frequency(vehicle), ts) * ts, 12)


@dataclass(frozen=True, eq=False)
class ExperimentLog:
    """An identification experiment's samples: what a trial's log holds, and the truth.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times ``k·ts`` [s].
    delta_cmd : ndarray, shape (n,)
        The command sent to the fin [rad]: open loop the trim fin angle plus the
        excitation, closed loop the autopilot's (saturated) command.
    y : ndarray, shape (n, 3)
        The measured ``z, theta, q``, marine convention (pitch positive nose up).
    x : ndarray, shape (n, 4)
        The plant's true design-model state (design convention, deviations from its
        operating point), noise-free.
    excitation : ndarray, shape (n,)
        The excitation alone: open loop the fin's [rad], closed loop the depth
        reference's deviation from its mean [m].
    trim_command : float
        The trim fin angle [rad].
    signal : str
        ``"prbs"`` or ``"doublet"``.
    amplitude_deg : float or None
        The fin excitation's amplitude [deg]; None closed loop.
    clock_period : float
        PRBS: the clock period; doublet: the width of each half [s].
    seed : int
        The noise's seed.
    config : Config
        The configuration flown.
    closed_loop : bool
        Whether the vehicle was flown by its controller.
    reference : ndarray or None
        Closed loop: the depth reference flown [m].
    reference_amplitude : float or None
        Closed loop: the reference PRBS's amplitude [m].
    saturated_fraction : float
        Closed loop: the fraction of the samples whose command was clipped.
    """

    t: np.ndarray
    delta_cmd: np.ndarray
    y: np.ndarray
    x: np.ndarray
    excitation: np.ndarray
    trim_command: float
    signal: str
    amplitude_deg: float | None
    clock_period: float
    seed: int
    config: Config = field(repr=False)
    closed_loop: bool = False
    reference: np.ndarray | None = field(default=None, repr=False)
    reference_amplitude: float | None = None
    saturated_fraction: float = 0.0

    def __post_init__(self) -> None:
        # a log records what was flown: its samples are read-only
        for a in (self.t, self.delta_cmd, self.y, self.x, self.excitation, self.reference):
            if a is not None:
                a.setflags(write=False)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def ts(self) -> float:
        """Sampling time [s]."""
        return float(self.config.scenario.ts)

    @property
    def depth_drift(self) -> float:
        """Largest distance of the true depth from its start [m]."""
        return float(np.max(np.abs(self.x[:, 0] - self.x[0, 0])))

    @property
    def max_pitch_deg(self) -> float:
        """Largest true pitch deviation from the operating point [deg]."""
        return math.degrees(float(np.max(np.abs(self.x[:, 1]))))

    def to_log(self) -> TrialLog:
        """The measurements as a checked :class:`~.log.TrialLog`."""
        return TrialLog.from_arrays(self.t, self.delta_cmd, self.y)

    def write(self, path: str | Path) -> None:
        """Write the log (:func:`~.log.write_log`), whole."""
        write_log(path, self.t, self.delta_cmd, self.y)

    def summary(self) -> str:
        """One line a person reads."""
        tail = f"{self.n} samples at {self.ts:g} s ({self.t[-1]:g} s), seed {self.seed}"
        if self.closed_loop:
            structure = self.config.controller.structure
            cmd = np.degrees(self.delta_cmd)
            return (
                f"closed loop ({structure} of the configuration): prbs ±"
                f"{self.reference_amplitude:g} m of depth reference (clock "
                f"{self.clock_period:g} s), {tail}; pitch within ±{self.max_pitch_deg:.3g}°,"
                f" command {cmd.min():.3g}° … {cmd.max():.3g}° (clipped "
                f"{100 * self.saturated_fraction:.1f} % of the samples); closed-loop "
                "estimates can be biased (the command depends on the noise through the "
                "feedback)"
            )
        what = "clock" if self.signal == "prbs" else "half-width"
        trim = math.degrees(self.trim_command)
        return (
            f"open loop: {self.signal} ±{self.amplitude_deg:g}° about the trim {trim:.3g}°"
            f" ({what} {self.clock_period:g} s), {tail}; depth drifted up to "
            f"{self.depth_drift:.3g} m"
        )


def _at_trim(plant: Plant, x_trim: np.ndarray) -> Any:
    """The plant's own state at its trim: ``initial_state`` reads the design-model state
    about the plant's trim, so its zero is the trim, whose design state must be
    ``x_trim`` (:meth:`~depth_design.model.plant.Plant.trim_point`)."""
    x = plant.initial_state(np.zeros(4))
    if not np.allclose(plant.design_state(x), x_trim, rtol=1e-9, atol=1e-12):
        raise ConfigError(
            f"run_experiment: the plant {plant!r} does not start at its trim "
            f"{x_trim.tolist()} from initial_state"
        )
    return x


@checked(
    config=InstanceOf(Config, "a Config"),
    signal=OneOf(SIGNALS),
    amplitude_deg=Optional(Interval(0.0, 90.0, "neither")),
    duration=Interval(0.0, None, "neither"),
    seed=Optional(IntInterval(0, 2**63 - 1)),
    clock_period=Optional(Interval(0.0, None, "neither")),
    prbs_order=Optional(IntInterval(2, 32)),
    closed_loop=Optional(InstanceOf(bool, "True or False")),
    reference_amplitude=Optional(Interval(0.0, None, "neither")),
)
def run_experiment(
    config: Config,
    *,
    signal: str = "prbs",
    amplitude_deg: float | None = None,
    duration: float = DEFAULT_DURATION,
    seed: int | None = None,
    clock_period: float | None = None,
    prbs_order: int | None = None,
    closed_loop: bool | None = None,
    reference_amplitude: float | None = None,
) -> ExperimentLog:
    """Fly the truth plant with a PRBS or doublets, open or closed loop (see the module).

    Parameters
    ----------
    config : Config
        The vehicle (its truth plant, ``build_models(config).plant``), the sampling
        ``[scenario] ts``, the sensors' noise and, closed loop, the controller.
    signal : {"prbs", "doublet"}
        The excitation (closed loop: ``"prbs"`` only).
    amplitude_deg : float, optional
        Open loop: the fin excitation's amplitude [deg] (default 3); with the trim it
        must stay inside ``[controller] u_limit_deg``.
    duration : float
        Length of the run [s] (default 60); samples ``k = 0 … round(duration/ts)``, at
        least :data:`~.log.MIN_SAMPLES`.
    seed : int, optional
        Seed of the noise (default ``[sensor] seed``).
    clock_period : float, optional
        PRBS: the clock period; doublet: the width of each half [s], rounded to whole
        samples (default :func:`default_clock_period`, :func:`default_doublet_width`;
        closed loop :func:`~.closed_loop.default_reference_clock`).
    prbs_order : int, optional
        Bits of the PRBS register (default: the fewest, at least 5, covering the run).
    closed_loop : bool, optional
        Fly the vehicle by its controller (default: when the truth plant is unstable
        open loop, :func:`~.closed_loop.open_loop_unstable`).
    reference_amplitude : float, optional
        Closed loop: the depth reference's levels are the initial depth ± this [m]
        (default 0.5).

    Returns
    -------
    ExperimentLog

    Raises
    ------
    ConfigError
        On too short a run, an excitation outside the rudder's limit, an option of the
        other kind of experiment, or, closed loop, a controller that does not
        stabilise the design model.
    SimulationDivergedError
        When the plant's state leaves the floating-point range.
    """
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    ts = config.scenario.ts
    n = round(duration / ts) + 1
    if n < MIN_SAMPLES:
        raise ConfigError(
            f"run_experiment: duration {duration:g} s at ts = {ts:g} s gives {n} samples; a "
            f"log needs at least {MIN_SAMPLES}"
        )
    if closed_loop is None:
        closed_loop = open_loop_unstable(config)
    if closed_loop and (amplitude_deg is not None or signal != "prbs"):
        raise ConfigError(
            "run_experiment: closed loop the excitation is the depth reference's PRBS: give "
            "reference_amplitude [m], not amplitude_deg or signal = 'doublet'"
        )
    if not closed_loop and reference_amplitude is not None:
        raise ConfigError(
            "run_experiment: open loop the excitation is the fin's: give amplitude_deg, "
            "not reference_amplitude"
        )
    seed = config.sensor.seed if seed is None else seed
    # one BLAS thread: a run steps a small plant sample by sample (see identify)
    with threadpool_limits(limits=1, user_api="blas"):
        if closed_loop:
            return _closed(config, reference_amplitude, duration, seed, clock_period,
                           prbs_order)  # fmt: skip
        amplitude = DEFAULT_AMPLITUDE_DEG if amplitude_deg is None else amplitude_deg
        return _run(config, signal, amplitude, n, seed, clock_period, prbs_order)


def _closed(
    config: Config, amplitude: float | None, duration: float, seed: int,
    clock_period: float | None, prbs_order: int | None,
) -> ExperimentLog:  # fmt: skip
    from ..system.models import build_models

    plant = build_models(config).plant
    x_op, u_op = plant.operating_point()
    _, u_trim = plant.trim_point()
    amplitude = DEFAULT_REFERENCE_AMPLITUDE if amplitude is None else amplitude
    run = fly_closed_loop(config, amplitude=amplitude, duration=duration, seed=seed,
                          clock_period=clock_period, prbs_order=prbs_order,
                          operating_point=(x_op, u_op))  # fmt: skip
    if run.saturated_fraction > MAX_SATURATED_FRACTION:
        import warnings

        from ..system.warnings import DepthDesignWarning

        pitch = math.degrees(float(np.max(np.abs(run.x[:, 1]))))
        warnings.warn(
            f"closed-loop experiment: the {config.controller.structure}'s command was clipped "
            f"on {100 * run.saturated_fraction:.0f} % of the samples (pitch up to "
            f"±{pitch:.3g}°): the loop flew saturated, not in the range a linear model "
            "describes; give a smaller reference_amplitude or a longer clock_period",
            DepthDesignWarning,
            stacklevel=3,
        )
    excitation = run.reference - float(config.scenario.x0[0])
    return ExperimentLog(
        t=run.t,
        delta_cmd=run.delta_cmd,
        y=run.y,
        x=run.x,
        excitation=excitation,
        trim_command=float(u_trim) + u_op,
        signal="prbs",
        amplitude_deg=None,
        clock_period=run.clock_period,
        seed=int(seed),
        config=config,
        closed_loop=True,
        reference=run.reference,
        reference_amplitude=float(amplitude),
        saturated_fraction=run.saturated_fraction,
    )


def _run(
    config: Config, signal: str, amplitude_deg: float, n: int, seed: int,
    clock_period: float | None, prbs_order: int | None,
) -> ExperimentLog:  # fmt: skip
    from ..system.models import build_models

    ts = config.scenario.ts
    plant = build_models(config).plant
    x_trim, u_trim = plant.trim_point()
    x_op, u_op = plant.operating_point()
    start = _at_trim(plant, np.asarray(x_trim, dtype=float))
    limit = config.controller.u_limit_deg
    trim_deg = math.degrees(u_trim + u_op)
    if amplitude_deg + abs(trim_deg) > limit:
        raise ConfigError(
            f"run_experiment: amplitude_deg {amplitude_deg:g}° about the trim "
            f"{trim_deg:.3g}° leaves the rudder's limit ±{limit:g}° (controller.u_limit_deg)"
        )
    if signal == "prbs":
        period = clock_period or default_clock_period(config.vehicle, ts)
        shape = prbs_signal(n, samples(period, ts), prbs_order)
    else:
        period = clock_period or default_doublet_width(config.vehicle, ts)
        shape = doublet_signal(n, samples(period, ts))
    period = round(samples(period, ts) * ts, 12)
    excitation = math.radians(amplitude_deg) * shape
    rng = np.random.default_rng(seed)
    v = draw_measurement_noise(config.sensor, n, rng)
    w = rng.standard_normal((n, 4)) * np.asarray(config.scenario.process_noise_std)
    perturbed = bool(np.any(w))
    t = np.round(np.arange(n) * ts, 12)
    command = u_trim + excitation
    xs = np.empty((n, 4))
    ys = np.empty((n, 3))
    x: Any = start
    for k in range(n):
        xs[k] = plant.design_state(x)
        ys[k] = plant.measure(x) + v[k]
        if not math.isfinite(float(xs[k].sum())):
            raise SimulationDivergedError(
                f"run_experiment: the plant's state left the floating-point range at "
                f"t = {t[k]:g} s"
            )
        x = plant.step(float(t[k]), x, float(command[k]), 0.0)
        if perturbed:
            x = plant.perturb(x, w[k])
    y = to_marine(ys + x_op[:3])
    command = command + u_op
    return ExperimentLog(
        t=t,
        delta_cmd=command,
        y=y,
        x=xs,
        excitation=excitation,
        trim_command=float(u_trim) + u_op,
        signal=signal,
        amplitude_deg=float(amplitude_deg),
        clock_period=period,
        seed=int(seed),
        config=config,
    )
