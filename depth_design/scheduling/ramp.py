"""A speed ramp flown with the scheduled and with the fixed-gain design: :func:`fly_ramp`.

The vehicle starts trimmed at the ramp's first speed; its surge speed through the water
is held there for the first tenth of the run, then rises linearly to the last speed at
nine tenths, and is held. Meanwhile the depth reference holds and changes: 10 m from 2 %
of the run, 15 m from 40 %, 5 m from 70 %. Speeds between the fine grid's
(:func:`~.frozen.schedule_speeds`) are read linearly between its two neighbours.

The truth plant flies the speed of each sample:

* the nonlinear vehicle (``[plant] model = "remus100"``): its RK4 step
  (:func:`~depth_design.model.remus100.remus_rk4`) with ``U`` and ``U²`` of the sample,
  and the trim feedforward (the still-water trim at the sample's speed, read between the
  trims of the fine grid) added to the command; the design-model signals are deviations
  from that trim;
* the linear plant: the design model at the sample's speed (:func:`~.speed.scale_vehicle`),
  discretised (Euler or ZOH) sample by sample.

Each controller runs in the toolkit's order, sample by sample (as
:func:`depth_design.simulation.loop.simulate`): measure (the sensors' noise of
``[sensor]``, seeded; no faults), the filter's update (filterpy, :func:`update_filter`),
the law and its saturation (the structure's own step, as the batch engine runs it:
:func:`~depth_design.simulation.kernel.law_kernel`, fed the filter's estimate), the
plant's step, the filter's prediction. The filter's model, its process noise and the
law's parameters (the gains, and the shaped reference's model) are those of the design
frozen at the sample's speed, read linearly between the frozen designs of the fine grid:
the scheduled design's, or the fixed-gain design's (whose gains stay those of its one
design point; its filter and reference follow the speed like the scheduled one's, so the
two differ in their gains alone). The sampling time is the scenario's, one for the ramp.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.scheduling.design import design_schedule
>>> cfg = Config().with_(controller={"structure": "lqi"})
>>> sched = design_schedule(cfg, [8.0, 12.0], design="lqr").config
>>> ramp = fly_ramp(sched, refine=2, duration=20.0)
>>> sorted(ramp.runs), ramp.runs["scheduled"].speed[[0, -1]].tolist()
(['fixed', 'scheduled'], [8.0, 12.0])
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError, SimulationDivergedError
from ..core.records import Record
from ..core.validation import InstanceOf, Interval, IntInterval, Optional, checked
from ..estimation.kalman import kalman_filter, update_filter
from ..system.models import LoopModels
from . import tables
from .check import DESIGNS, frozen_grid
from .frozen import fixed_schedule, schedule_speeds
from .speed import scale_vehicle

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["RampComparison", "RampFigures", "RampRun", "RampStep", "fly_ramp", "ramp_profile"]

#: The depth reference: (fraction of the run, depth [m]).
DEPTH_STEPS = ((0.02, 10.0), (0.40, 15.0), (0.70, 5.0))
#: The speed ramp: held, then linear from this fraction of the run to that one.
RAMP_FRACTIONS = (0.1, 0.9)


def ramp_profile(
    t: np.ndarray, speeds: tuple[float, float], duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """The speed [m/s] and the depth reference [m] at times ``t`` [s] (see the module).

    Examples
    --------
    >>> u, z = ramp_profile(np.array([0.0, 50.0, 100.0]), (1.0, 2.0), 100.0)
    >>> u.tolist(), z.tolist()
    ([1.0, 1.5, 2.0], [0.0, 15.0, 5.0])
    """
    a, b = (f * duration for f in RAMP_FRACTIONS)
    u = speeds[0] + (speeds[1] - speeds[0]) * np.clip((t - a) / (b - a), 0.0, 1.0)
    z = np.zeros_like(t, dtype=float)
    for frac, depth in DEPTH_STEPS:
        z = np.where(t >= frac * duration, depth, z)
    return u, z


@dataclass(frozen=True, eq=False)
class RampRun:
    """One controller flown through the ramp.

    Attributes
    ----------
    label : str
        ``"scheduled"`` or ``"fixed"``.
    t, speed, z_ref, z : ndarray
        Time [s], surge speed [m/s], depth reference and depth [m].
    fin_deg : ndarray
        The fin's commanded angle [deg], absolute (the trim feedforward included).
    saturated : ndarray of bool
        Whether the command was clipped.
    metrics : RampFigures
        The depth error, the depth changes' overshoot and the fin's use.
    """

    label: str
    t: np.ndarray
    speed: np.ndarray
    z_ref: np.ndarray
    z: np.ndarray
    fin_deg: np.ndarray
    saturated: np.ndarray
    metrics: RampFigures


@dataclass(frozen=True)
class RampStep:
    """One depth change of the ramp's profile.

    Attributes
    ----------
    t_s : float
        When it is commanded [s].
    from_m, to_m : float
        The depths it goes from and to [m].
    overshoot_pct : float
        The largest excursion past the new depth before the next change, in % of the change.
    """

    t_s: float
    from_m: float
    to_m: float
    overshoot_pct: float


@dataclass(frozen=True)
class RampFigures(Record):
    """A ramp run's figures (:attr:`RampRun.metrics`).

    Attributes
    ----------
    rmse_m : float
        RMS of the depth error over the run [m].
    hold_rmse_m : float or None
        The same while holding a depth (from a quarter of each leg on); None when never.
    max_abs_error_m : float
        Largest ``|z − z_ref|`` [m].
    steps : tuple of RampStep
        Each depth change.
    max_overshoot_pct : float
        The largest of their overshoots [%].
    fin_rms_deg, fin_max_abs_deg, fin_travel_deg : float
        The fin's RMS about its mean, largest magnitude and total travel [deg].
    saturated_fraction : float
        Fraction of the samples at which the command was clipped.
    """

    rmse_m: float
    hold_rmse_m: float | None
    max_abs_error_m: float
    steps: tuple[RampStep, ...]
    max_overshoot_pct: float
    fin_rms_deg: float
    fin_max_abs_deg: float
    fin_travel_deg: float
    saturated_fraction: float


def _figures(
    t: np.ndarray,
    z_ref: np.ndarray,
    z: np.ndarray,
    fin: np.ndarray,
    sat: np.ndarray,
    duration: float,
) -> RampFigures:
    """Depth error RMSE (the whole run, and while holding: from a quarter of each leg on),
    overshoot of each depth change [%], and the fin's use."""
    e = z - z_ref
    changes = [(frac * duration, depth) for frac, depth in DEPTH_STEPS]
    starts = [c[0] for c in changes] + [duration + 1.0]
    hold = np.zeros_like(t, dtype=bool)
    steps: list[RampStep] = []
    prev = 0.0
    for i, (t0, depth) in enumerate(changes):
        leg = (t >= t0) & (t < starts[i + 1])
        hold |= leg & (t >= t0 + 0.25 * (starts[i + 1] - t0))
        size = depth - prev
        over = np.max((z[leg] - depth) * math.copysign(1.0, size)) if leg.any() else 0.0
        steps.append(RampStep(t0, prev, depth, float(max(over, 0.0) / abs(size) * 100.0)))
        prev = depth
    dfin = np.diff(fin)
    return RampFigures(
        rmse_m=float(np.sqrt(np.mean(e**2))),
        hold_rmse_m=float(np.sqrt(np.mean(e[hold] ** 2))) if hold.any() else None,
        max_abs_error_m=float(np.max(np.abs(e))),
        steps=tuple(steps),
        max_overshoot_pct=max(s.overshoot_pct for s in steps),
        fin_rms_deg=float(np.sqrt(np.mean((fin - np.mean(fin)) ** 2))),
        fin_max_abs_deg=float(np.max(np.abs(fin))),
        fin_travel_deg=float(np.sum(np.abs(dfin))),
        saturated_fraction=float(np.mean(sat)),
    )


@dataclass(frozen=True, eq=False)
class RampComparison:
    """The ramp flown by both designs (:func:`fly_ramp`).

    Attributes
    ----------
    runs : dict of str to RampRun
        ``"scheduled"`` and ``"fixed"``.
    speeds : tuple of float
        The ramp's first and last speed [m/s].
    duration : float
        [s].
    fixed_speed : float
        The fixed-gain design's speed [m/s].
    plant : str
        The truth plant flown.
    wall_time_s : float
    """

    runs: dict[str, RampRun]
    speeds: tuple[float, float]
    duration: float
    fixed_speed: float
    plant: str
    wall_time_s: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the profile and each design's figures."""
        return {
            "speeds_m_s": list(self.speeds),
            "duration_s": self.duration,
            "depth_steps": [{"fraction": f, "depth_m": d} for f, d in DEPTH_STEPS],
            "ramp_fractions": list(RAMP_FRACTIONS),
            "fixed_speed_m_s": self.fixed_speed,
            "plant": self.plant,
            "figures": {k: r.metrics.to_dict() for k, r in self.runs.items()},
            "wall_time_s": self.wall_time_s,
        }

    def _repr_html_(self) -> str:
        return tables.ramp_html(self)

    def plot(self) -> Figure:
        """Speed, depth and fin angle against time, both designs
        (:func:`~.figures.ramp_figure`)."""
        from .figures import ramp_figure

        return ramp_figure(self)


def _interpolator(grid: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each speed of ``u``, the index of its left neighbour on ``grid`` and its weight."""
    if grid.size == 1:
        return np.zeros(u.size, dtype=int), np.zeros(u.size)
    uc = np.clip(u, grid[0], grid[-1])
    j = np.clip(np.searchsorted(grid, uc, side="right") - 1, 0, grid.size - 2)
    return j, (uc - grid[j]) / (grid[j + 1] - grid[j])


def _along(values: np.ndarray, j: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``values`` (…, n_grid) read at each sample: (…, n_samples)."""
    if values.shape[-1] == 1:
        return np.repeat(values, j.size, axis=-1)
    return values[..., j] * (1.0 - f) + values[..., j + 1] * f


class _Controller:
    """One design's filter and law over the samples of the ramp."""

    def __init__(self, grid: list[LoopModels], j: np.ndarray, f: np.ndarray) -> None:
        m0 = grid[0]
        if m0.config.controller.feedback != "estimate":
            raise ConfigError(
                "the speed ramp feeds the law the filter's estimate: "
                "controller.feedback must be 'estimate'"
            )
        F = np.stack([m.filter_model.A for m in grid], axis=-1)
        Bf = np.stack([m.filter_model.B[:, 0] for m in grid], axis=-1)
        gains = np.array(
            [
                [
                    m.config.controller.kp,
                    m.config.controller.ki,
                    m.config.controller.kd,
                    m.config.controller.u_limit,
                ]
                for m in grid
            ]
        )
        from ..simulation.kernel import law_kernel  # numba, only when a ramp is flown

        law = m0.structure.batch_law([m.law for m in grid], gains, F, Bf)
        along = {name: np.ascontiguousarray(_along(v, j, f)) for name, v in law.constants.items()}
        if "TS" in along:  # the sampling time is the scenario's, one for the ramp: not read
            along["TS"] = np.full(j.size, float(m0.law.ts))  # between the designs
        self.params, self.step_fn = law_kernel(replace(law, constants=along))
        self.state = np.zeros((law.state.shape[0], j.size))
        self.F, self.Bf = _along(F, j, f), _along(Bf, j, f)
        self.Q = _along(np.stack([np.diag(m.config.kalman.q_diag) for m in grid], -1), j, f)
        self.kf = kalman_filter(m0.config.kalman, m0.filter_model)

    def command(self, k: int, z_ref: float, y: np.ndarray) -> tuple[float, bool]:
        """Filter update with ``y``, then the law: the saturated command and whether it
        clipped."""
        update_filter(self.kf, y, None)
        x = self.kf.x[:, 0]
        if k:
            self.state[:, k] = self.state[:, k - 1]
        _, d, sat = self.step_fn(self.params, self.state, k, z_ref, x[0], x[1], x[2], x[3])
        return float(d), bool(sat)

    def predict(self, k: int, d: float) -> None:
        """The filter's prediction with the model at sample ``k``'s speed."""
        kf = self.kf
        kf.F, kf.B, kf.Q = self.F[:, :, k], self.Bf[:, k : k + 1], self.Q[:, :, k]
        kf.predict(u=np.array([[d]]))


@checked(
    config=InstanceOf(Config, "a Config"),
    refine=IntInterval(1, 1000),
    fixed_speed=Optional(Interval(0.0, None, "neither")),
    duration=Optional(Interval(0.0, None, "neither")),
)
def fly_ramp(
    config: Config,
    *,
    speeds: Sequence[float] | None = None,
    duration: float | None = None,
    refine: int = 10,
    fixed_speed: float | None = None,
    grids: dict[str, list[LoopModels]] | None = None,
) -> RampComparison:
    """Fly the speed ramp with the scheduled and the fixed-gain design (see the module).

    Parameters
    ----------
    config : Config
        A configuration with a ``[schedule]``; its scenario gives the sampling time and,
        unless ``duration`` is given, the run's length.
    speeds : (float, float), optional
        The ramp's first and last speed [m/s] (default the first and last design point;
        the designs outside the table hold its end rows).
    duration : float, optional
        The run's length [s].
    refine : int
        The fine grid's refinement (as :func:`~.check.check_schedule`).
    fixed_speed : float, optional
        The fixed-gain design's speed (the nearest design point; default the
        configuration's speed).
    grids : dict, optional
        ``{"scheduled": models, "fixed": models}`` on the fine grid, already built.

    Returns
    -------
    RampComparison

    Raises
    ------
    ConfigError
        Without a schedule, or on a vehicle that cannot trim at a speed of the ramp.
    SimulationDivergedError
        When a run leaves the floating-point range.
    """
    t0 = time.perf_counter()
    design_speeds, fine = schedule_speeds(config, refine)
    lo, hi = (design_speeds[0], design_speeds[-1]) if speeds is None else speeds
    if not (0.0 < lo <= hi and math.isfinite(hi)):
        raise ConfigError(
            f"fly_ramp: speeds must be (first, last), 0 < first ≤ last; got {(lo, hi)}"
        )
    grid_u = np.union1d(fine, [lo, hi])
    grid_u = grid_u[(grid_u >= lo) & (grid_u <= hi)]
    fixed = fixed_schedule(config, fixed_speed)
    if grids is None or not np.array_equal(grid_u, fine):
        grids = {
            "scheduled": frozen_grid(config, grid_u),
            "fixed": frozen_grid(config, grid_u, fixed),
        }
    sc = config.scenario
    T = sc.duration if duration is None else float(duration)
    ts = sc.ts
    n = round(T / ts) + 1
    t = ts * np.arange(n)
    u, z_ref = ramp_profile(t, (float(lo), float(hi)), T)
    j, f = _interpolator(grid_u, u)
    rng = np.random.default_rng(config.sensor.seed)
    v = rng.standard_normal((n, 3)) * np.asarray(config.sensor.noise_std)
    runs = {}
    for d in DESIGNS:
        ctrl = _Controller(grids[d], j, f)
        z, fin, sat = _fly(config, ctrl, grid_u, u, j, f, z_ref, v, ts)
        runs[d] = RampRun(d, t, u, z_ref, z, fin, sat, _figures(t, z_ref, z, fin, sat, T))
    u_fixed = float((fixed.points or ((lo,),))[0][0])
    return RampComparison(
        runs, (float(lo), float(hi)), T, u_fixed, config.plant.model, time.perf_counter() - t0
    )


def _fly(
    config: Config,
    ctrl: _Controller,
    grid_u: np.ndarray,
    u: np.ndarray,
    j: np.ndarray,
    f: np.ndarray,
    z_ref: np.ndarray,
    v: np.ndarray,
    ts: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One run: depth [m], absolute fin command [deg], clipped."""
    n = u.size
    Z, FIN, SAT = np.empty(n), np.empty(n), np.zeros(n, dtype=bool)
    if config.plant.linear:
        from ..model.stacked import discretize_stack, vehicle_matrices, vehicle_params

        method = config.scenario.discretization  # "euler" or "zoh": the scenario's methods
        rows = np.stack([vehicle_params(scale_vehicle(config.vehicle, float(s))) for s in u])
        A, B = vehicle_matrices(rows)
        Ad, Bd = discretize_stack(A, B[:, :, :1], ts, method)
        x = np.asarray(config.scenario.x0, dtype=float)
        for k in range(n):
            Z[k] = x[0]
            d, SAT[k] = ctrl.command(k, z_ref[k], x[:3] + v[k])
            FIN[k] = math.degrees(d)
            x = Ad[k] @ x + Bd[k][:, 0] * d
            ctrl.predict(k, d)
            if not np.all(np.isfinite(x)):
                raise SimulationDivergedError(f"the ramp diverged at t = {k * ts:g} s")
        return Z, FIN, SAT
    from ..model.remus100 import (
        RP_DFF,
        RP_THFF,
        RP_U,
        RP_U2,
        design_of,
        remus_rk4,
        remus_vector,
        trim,
    )

    remus, cw = config.remus100, config.plant.current_w
    trims = [trim(remus, float(s), 0.0) for s in grid_u]  # the feedforward: still water
    th_ff = _along(np.array([tr.theta for tr in trims])[None, :], j, f)[0]
    d_ff = _along(np.array([tr.delta for tr in trims])[None, :], j, f)[0]
    rp = remus_vector(remus, float(u[0]), cw, feedforward=(trims[0].theta, trims[0].delta))
    x = trim(remus, float(u[0]), cw).marine_state(0.0)
    for k in range(n):
        rp[RP_U], rp[RP_U2], rp[RP_THFF], rp[RP_DFF] = u[k], u[k] ** 2, th_ff[k], d_ff[k]
        xd = design_of(x, th_ff[k], d_ff[k])
        Z[k] = xd[0]
        d, SAT[k] = ctrl.command(k, z_ref[k], xd[:3] + v[k])
        FIN[k] = math.degrees(d + d_ff[k])
        x = np.array(
            [float(s) for s in remus_rk4(rp, x[0], x[1], x[2], x[3], x[4], d + d_ff[k], 0.0, ts)]
        )
        ctrl.predict(k, d)
        if not np.all(np.isfinite(x)):
            raise SimulationDivergedError(f"the ramp diverged at t = {k * ts:g} s")
    return Z, FIN, SAT
