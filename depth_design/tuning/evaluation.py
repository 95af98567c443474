"""The figures a design is judged by: reference steps of every size, the hold run, the scenario.

:func:`step_config` turns a design into its **10 m step** run: the same
vehicle, filter, sensors (noise and seed) and sampling, one 10 m step at
:data:`STEP_TIME_S`, no sine, no disturbance, no sensor faults, for
:data:`STEP_DURATION_S`. :func:`step_report` measures it with
:func:`~depth_design.simulation.metrics.step_figures`: the settling time to the 2 % band
(0.2 m), the overshoot and the rise time, plus the fraction of the samples
after the step at which the rudder command was clipped.

:func:`hold_config` is the **hold** run: the reference at rest and a persistent
vertical velocity of :data:`HOLD_W_M_S` from :data:`STEP_TIME_S` on (a trim or
buoyancy offset; the paper's scenario has only a 2 s pulse). Integral action
exists for such offsets: :func:`hold_report` gives the depth error left at the
end of the run, which is zero only for a loop that integrates.

The **step-size sweep** (:func:`step_sweep`, :func:`sweep_batch`) flies a design's
step at every size of :data:`STEP_SIZES_M` on the noise-free loop
(:func:`noise_free`: no sensor noise, no process noise; the filter, the
saturation and the anti-windup as they are), through the batch engine, and
measures each with the settling time to 2 % of *that* size and the overshoot.
A loop that saturates does not scale: its linear part answers a 0.2 m step, a
30 m step is flown at the shaped reference's pitch limit, and between the two
the pitch command starts to clip, which is where the committed designs
overshoot most (the cascade of ``examples/cascade.toml`` 11.3 % at 5.6 m, 0.2 %
at 10 m). :func:`hold_batch` is the hold run of many designs, noise-free, with
its end error (the largest ``|z_ref − z|`` over the last :data:`HOLD_END_S`).
:func:`run_itae` is the time-weighted error the tuner's cost adds up.

:func:`hold_report` and :func:`scenario_report` (the paper scenario's metrics and
``rmse_z_30_40``) measure one run each, as records with named fields
(:mod:`.reports`: :class:`HoldReport`, :class:`ScenarioReport`).

:func:`step_response` runs a design's step and keeps both the run and its
figures (:class:`StepResponse`, which displays itself in a notebook).

Examples
--------
>>> from depth_design.config import Config, Controller
>>> cfg = step_config(Config())
>>> cfg.scenario.steps, cfg.scenario.sine_amplitude, cfg.scenario.disturbance
(((2.0, 10.0),), 0.0, ())
>>> sweep = step_sweep(Config(controller=Controller(structure="cascade")), (1.0, 10.0, 30.0))
>>> sweep.sizes_m, [round(t, 2) for t in sweep.settling_time_s]
((1.0, 10.0, 30.0), [2.24, 4.74, 11.02])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.html import Mark, html_table
from ..core.records import Record
from ..core.validation import Interval, OptionalInterval
from ..model.faults import Faults
from ..model.scenario import event_index
from ..simulation.batch import simulate_batch
from ..simulation.loop import simulate
from ..simulation.metrics import SETTLING_BAND_FRACTION, step_figures
from ..simulation.result import SimulationResult
from ..simulation.streamed import SATURATED_FRACTION, step_metric
from ..system.models import LoopModels, as_models
from .reports import (
    HOLD_END_S,
    HOLD_TAIL_S,
    HoldReport,
    ScenarioReport,
    hold_report,
    rmse_window,
    scenario_report,
)
from .time_scale import RMSE_WINDOW_S, STEP_DURATION_S, step_duration

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "HOLD_END_S",
    "HOLD_TAIL_S",
    "HOLD_W_M_S",
    "RMSE_WINDOW_S",
    "STEP_DURATION_S",
    "STEP_SIZES_M",
    "STEP_SIZE_M",
    "STEP_TIME_S",
    "HoldBatch",
    "HoldReport",
    "ScenarioReport",
    "StepReport",
    "StepResponse",
    "StepSweep",
    "SweepBatch",
    "event_times",
    "hold_batch",
    "hold_config",
    "hold_report",
    "noise_free",
    "rmse_window",
    "run_itae",
    "scenario_report",
    "step_config",
    "step_report",
    "step_response",
    "step_sweep",
    "sweep_batch",
    "sweep_config",
]

#: Size of the reference step [m].
STEP_SIZE_M = 10.0
#: When the step takes effect [s] (the paper's first step).
STEP_TIME_S = 2.0

#: The persistent vertical velocity of the hold run [m/s].
HOLD_W_M_S = 0.1
#: The commanded sizes of the step-size sweep [m]. 0.2, 0.5 and 1 m lie in the linear
#: regime (no limit reached: every size's response, divided by the size, is the same);
#: 2 to 8 m every metre, the regime where the shaped reference's pitch command starts to
#: clip: the overshoot grows with the size up to the size at which it first clips and
#: falls within about 0.5 m past it, so a coarser grid (5 m, then 10 m) lets a search move
#: that peak between two sizes; 10, 20 and 30 m are flown at the pitch limit, and their
#: settling time grows steadily with the size.
STEP_SIZES_M: tuple[float, ...] = (
    0.2, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 20.0, 30.0
)  # fmt: skip

_SIZE = Interval(0.0, None, "neither")
_LIMIT = OptionalInterval(0.0, None, "neither")


def noise_free(config: Config) -> Config:
    """``config`` with the sensors' noise and the process noise off (the filter, its ``R``
    and ``Q``, the limits and the anti-windup as they are).

    Examples
    --------
    >>> from depth_design.config import Config
    >>> quiet = noise_free(Config())
    >>> quiet.sensor.noise_std, quiet.scenario.process_noise_std
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    """
    sensor = replace(config.sensor, noise_std=(0.0, 0.0, 0.0))
    scenario = replace(config.scenario, process_noise_std=(0.0, 0.0, 0.0, 0.0))
    return replace(config, sensor=sensor, scenario=scenario)


def step_config(
    config: Config, size: float = STEP_SIZE_M, duration: float | None = None
) -> Config:
    """``config`` with its scenario replaced by one ``size`` step at :data:`STEP_TIME_S`,
    ``duration`` long (default :func:`step_duration`)."""
    duration = step_duration(config) if duration is None else duration
    scenario = replace(
        config.scenario, duration=duration, steps=((STEP_TIME_S, size),), sine_amplitude=0.0,
        disturbance=(),
    )  # fmt: skip
    return replace(config, scenario=scenario, faults=Faults())


def sweep_config(
    config: Config, size: float = STEP_SIZE_M, duration: float | None = None
) -> Config:
    """The noise-free ``size`` step run of the sweep: :func:`noise_free` of :func:`step_config`."""
    return noise_free(step_config(config, size, duration))


def hold_config(config: Config, duration: float | None = None) -> Config:
    """``config`` at rest (no step, no sine) with :data:`HOLD_W_M_S` added to ``dz/dt``
    from :data:`STEP_TIME_S` to the end of the run, ``duration`` long (default
    :func:`step_duration`).

    Examples
    --------
    >>> from depth_design.config import Config
    >>> hold_config(Config()).scenario.disturbance
    ((2.0, 40.0, 0.1),)
    """
    duration = step_duration(config) if duration is None else duration
    scenario = replace(
        config.scenario, duration=duration, steps=(), sine_amplitude=0.0,
        disturbance=((STEP_TIME_S, duration, HOLD_W_M_S),),
    )  # fmt: skip
    return replace(config, scenario=scenario, faults=Faults())


def event_times(config: Config) -> np.ndarray:
    """For each sample of ``config``'s run, the time of the most recent reference step or
    disturbance start [s] (0 before the first).

    Examples
    --------
    >>> from depth_design.config import Config
    >>> t_event = event_times(step_config(Config()))  # one step at 2 s
    >>> float(t_event[99]), float(t_event[100]), float(t_event[-1])
    (0.0, 2.0, 2.0)
    """
    sc = config.scenario
    n, ts = config.n_steps, sc.ts
    t = np.arange(n) * ts
    last = np.zeros(n)
    events = sorted([s[0] for s in sc.steps] + [d[0] for d in sc.disturbance])
    for te in events:
        k = min(event_index(te, ts), n)
        last[k:] = te
    return np.minimum(last, t)


def run_itae(config: Config, z: np.ndarray, z_ref: np.ndarray) -> np.ndarray:
    """``ITAE = Σ_k (t_k − t_event,k)·|z_ref,k − z_k|·ts`` [m·s²] of a run of ``config``,
    the time counted from the most recent event (:func:`event_times`).

    ``z`` is the true depth, ``(n,)`` for one run or ``(n, D)`` for D runs of the same
    scenario; ``z_ref`` is ``(n,)``. Returns a 0-d array or ``(D,)``.
    """
    ts = config.scenario.ts
    age = np.arange(config.n_steps) * ts - event_times(config)
    z = np.asarray(z, dtype=float)
    z_ref = np.asarray(z_ref, dtype=float)
    if z.ndim == 2:
        return np.asarray(np.sum(age[:, None] * np.abs(z_ref[:, None] - z), axis=0) * ts)
    return np.asarray(np.sum(age * np.abs(z_ref - z)) * ts)


@dataclass(frozen=True)
class StepReport(Record):
    """Response to the reference step of :func:`step_config`.

    Attributes
    ----------
    size_m : float
        The step [m].
    band_m : float
        Settling band [m]: 2 % of the step.
    settling_time_s : float or None
        From the step until ``|z_ref − z|`` stays within the band; None if it never does.
    overshoot_pct : float
        Largest excursion beyond the new level, in % of the step.
    rise_time_s : float or None
        10 % → 90 % of the step [s].
    saturation_fraction : float
        Fraction of the samples from the step on at which the command was clipped.
    """

    size_m: float
    band_m: float
    settling_time_s: float | None
    overshoot_pct: float
    rise_time_s: float | None
    saturation_fraction: float


def step_report(result: SimulationResult) -> StepReport:
    """Measure the first reference step of ``result`` (a run of :func:`step_config`).

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> cfg = step_config(Config(controller=Controller(kp=0.015, ki=0.001, kd=0.03)))
    >>> rep = step_report(simulate(cfg))
    >>> rep.size_m, rep.band_m, 0.0 <= rep.saturation_fraction <= 1.0
    (10.0, 0.2, True)
    """
    s = result.signals
    (fig, *_) = step_figures(
        s.t, result.x[:, 0], s.z_ref, s.z_base, s.step_indices, SETTLING_BAND_FRACTION
    )
    k0 = s.step_indices[0]
    return StepReport(
        size_m=fig.size,
        band_m=fig.band,
        settling_time_s=fig.settling_time,
        overshoot_pct=fig.overshoot_pct,
        rise_time_s=fig.rise_time,
        saturation_fraction=float(np.mean(result.saturated[k0:])),
    )


@dataclass(frozen=True)
class StepResponse:
    """A design's reference step, flown (:func:`step_response`).

    Attributes
    ----------
    run : SimulationResult
        The step run through the reference loop.
    report : StepReport
        Its figures.
    """

    run: SimulationResult
    report: StepReport

    def to_dict(self) -> dict[str, Any]:
        return self.report.to_dict()

    def _repr_html_(self) -> str:
        r = self.report
        settled = r.settling_time_s is not None
        rows: list[list[Any]] = [
            ["step", f"{r.size_m:g} m at {STEP_TIME_S:g} s"],
            ["settling (±2 %)", Mark("never" if not settled else f"{r.settling_time_s:.3g} s",
                                     settled)],
            ["overshoot", Mark(f"{r.overshoot_pct:.3g} %", r.overshoot_pct <= 10.0)],
            ["rise time 10–90 %", "—" if r.rise_time_s is None else f"{r.rise_time_s:.3g} s"],
            ["command clipped", f"{100 * r.saturation_fraction:.1f} % of the samples"],
        ]  # fmt: skip
        return html_table(
            ["", "value"],
            rows,
            caption="Reference step (no sine, no disturbance, no sensor faults)",
        )

    def plot(self) -> Figure:
        """The depth against the reference and the 2 % band, and the command
        (:func:`~depth_design.tuning.figures.step_response_figure`)."""
        from .figures import step_response_figure

        return step_response_figure(self)


def step_response(
    design: Config | LoopModels, size: float = STEP_SIZE_M, duration: float | None = None
) -> StepResponse:
    """Fly the design's ``size`` step (:func:`step_config`) through the reference loop.

    The design's models are reused for the step's run (only its scenario differs).

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> resp = step_response(Config(controller=Controller(kp=0.015, ki=0.001, kd=0.03)), 5.0)
    >>> resp.report.size_m, float(resp.run.t[-1])
    (5.0, 40.0)
    """
    if (
        not isinstance(size, int | float)
        or isinstance(size, bool)
        or size == 0
        or not (abs(size) < float("inf"))
    ):
        raise ConfigError(f"step_response: size must be a non-zero finite float; got {size!r}")
    m = as_models(design)
    run = simulate(m.with_config(step_config(m.config, float(size), duration)))
    return StepResponse(run=run, report=step_report(run))


# --------------------------------------------------------------------------- the step-size sweep


def _check_sizes(name: str, sizes: Any) -> tuple[float, ...]:
    if isinstance(sizes, str) or not isinstance(sizes, Sequence) or len(sizes) == 0:
        raise ConfigError(f"{name} must be a non-empty list of step sizes [m]; got {sizes!r:.80}")
    out = tuple(_SIZE.check(f"{name}[{i}]", v) for i, v in enumerate(sizes))
    if len(set(out)) != len(out):
        raise ConfigError(f"{name} must not repeat a size; got {list(out)}")
    return out


def _cell(settling: float | None, overshoot: float) -> str:
    return f"{'never' if settling is None else f'{settling:.2f} s'} / {overshoot:.1f} %"


@dataclass(frozen=True)
class StepSweep:
    """A design's noise-free step of every size, measured (:func:`step_sweep`).

    Attributes
    ----------
    sizes_m : tuple of float
        The commanded steps [m], each > 0.
    settling_time_s : tuple of (float or None)
        Per size, from the step until ``|z_ref − z|`` stays within 2 % of *that* size [s];
        None if it never does within the run.
    overshoot_pct : tuple of float
        Per size, the largest excursion beyond the new level, in % of the size.
    max_settling_s : float or None
        The settling limit each size is marked against (None: not marked).
    max_overshoot_pct : float or None
        The overshoot limit each size is marked against (None: not marked).
    checked_sizes : tuple of float or None
        The sizes the limits apply to (None: every size); the others are shown unmarked.

    Examples
    --------
    >>> sweep = StepSweep((1.0, 20.0, 30.0), (2.0, None, 8.0), (0.5, 7.0, 0.1),
    ...                   max_settling_s=6.0, max_overshoot_pct=5.0, checked_sizes=(1.0, 20.0))
    >>> sweep.settles, sweep.overshoot_within, sweep.meets, bool(sweep)
    ((True, False, None), (True, False, None), False, False)
    >>> print(sweep)
    | step m | settling s (±2 %) | overshoot % |
    |---|---|---|
    | 1 | 2.00 | 0.5 |
    | 20 | never (> 6 s) | 7.0 (> 5 %) |
    | 30 | 8.00 | 0.1 |
    """

    sizes_m: tuple[float, ...]
    settling_time_s: tuple[float | None, ...]
    overshoot_pct: tuple[float, ...]
    max_settling_s: float | None = None
    max_overshoot_pct: float | None = None
    checked_sizes: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        sizes = _check_sizes("StepSweep: sizes_m", self.sizes_m)
        if self.checked_sizes is not None:
            checked = _check_sizes("StepSweep: checked_sizes", self.checked_sizes)
            object.__setattr__(self, "checked_sizes", tuple(s for s in sizes if s in checked))
        n = len(sizes)
        for name in ("settling_time_s", "overshoot_pct"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != n:
                raise ConfigError(f"StepSweep: {name} must hold one value per size ({n}); "
                                  f"got {value!r:.80}")  # fmt: skip
        settling = tuple(None if v is None else float(v) for v in self.settling_time_s)
        object.__setattr__(self, "sizes_m", sizes)
        object.__setattr__(self, "settling_time_s", settling)
        object.__setattr__(self, "overshoot_pct", tuple(float(v) for v in self.overshoot_pct))
        for name in ("max_settling_s", "max_overshoot_pct"):
            object.__setattr__(self, name, _LIMIT.check(f"StepSweep: {name}", getattr(self, name)))

    def _checked(self, size: float) -> bool:
        return self.checked_sizes is None or size in self.checked_sizes

    @property
    def settles(self) -> tuple[bool | None, ...]:
        """Per size: settled within :attr:`max_settling_s` (None when it is not set, or the
        size is not checked)."""
        lim = self.max_settling_s
        return tuple(
            None if lim is None or not self._checked(s) else (t is not None and t <= lim)
            for s, t in zip(self.sizes_m, self.settling_time_s, strict=True)
        )

    @property
    def overshoot_within(self) -> tuple[bool | None, ...]:
        """Per size: overshoot within :attr:`max_overshoot_pct` (None when it is not set, or
        the size is not checked)."""
        lim = self.max_overshoot_pct
        return tuple(
            None if lim is None or not self._checked(s) else o <= lim
            for s, o in zip(self.sizes_m, self.overshoot_pct, strict=True)
        )

    @property
    def meets(self) -> bool:
        """Every size within every limit that is set."""
        return all(ok is not False for ok in (*self.settles, *self.overshoot_within))

    def __bool__(self) -> bool:
        """:attr:`meets`: a sweep is true when every size is within every limit set."""
        return self.meets

    def to_dict(self) -> dict[str, Any]:
        return {
            "sizes_m": list(self.sizes_m),
            "settling_time_s": list(self.settling_time_s),
            "overshoot_pct": list(self.overshoot_pct),
            "max_settling_s": self.max_settling_s,
            "max_overshoot_pct": self.max_overshoot_pct,
            "checked_sizes_m": None if self.checked_sizes is None else list(self.checked_sizes),
            "settles": list(self.settles),
            "overshoot_within": list(self.overshoot_within),
            "meets": self.meets,
        }

    def _texts(self) -> list[tuple[str, str, bool | None, str, bool | None]]:
        rows = []
        figures = zip(self.sizes_m, self.settling_time_s, self.overshoot_pct, self.settles,
                      self.overshoot_within, strict=True)  # fmt: skip
        for s, t, o, t_ok, o_ok in figures:
            settle = "never" if t is None else f"{t:.2f}"
            if t_ok is False:
                settle += f" (> {self.max_settling_s:g} s)"
            over = f"{o:.1f}" + (f" (> {self.max_overshoot_pct:g} %)" if o_ok is False else "")
            rows.append((f"{s:g}", settle, t_ok, over, o_ok))
        return rows

    def table(self) -> str:
        """The sweep as a Markdown table, one row per size (a limit missed is named)."""
        lines = ["| step m | settling s (±2 %) | overshoot % |", "|---|---|---|"]
        lines += [f"| {s} | {t} | {o} |" for s, t, _, o, _ in self._texts()]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()

    def _repr_html_(self) -> str:
        rows = [[s, Mark(t, t_ok), Mark(o, o_ok)] for s, t, t_ok, o, o_ok in self._texts()]
        limits = [f"settling ≤ {self.max_settling_s:g} s"] if self.max_settling_s else []
        limits += [f"overshoot ≤ {self.max_overshoot_pct:g} %"] if self.max_overshoot_pct else []
        if limits and self.checked_sizes is not None:
            limits.append(f"checked on {', '.join(f'{s:g}' for s in self.checked_sizes)} m")
        caption = "Noise-free steps of every size" + (f" ({', '.join(limits)})" if limits else "")
        return html_table(["step m", "settling s (±2 %)", "overshoot %"], rows, caption=caption)


@dataclass(frozen=True)
class SweepBatch:
    """The noise-free step sweep of D designs (:func:`sweep_batch`): arrays designs × sizes.

    Attributes
    ----------
    sizes_m : tuple of float
        The S commanded steps [m].
    settling_time_s : ndarray, shape (D, S)
        Settling time to 2 % of each size [s]; NaN where the run never settles.
    overshoot_pct : ndarray, shape (D, S)
        Overshoot in % of each size.
    itae : ndarray, shape (D, S)
        :func:`run_itae` of each run [m·s²] (time from the step).
    saturated_s : ndarray, shape (D, S)
        Time the rudder command spent clipped in each run [s].
    run_after_step_s : float
        How long each run goes on after its step [s]: what a run that never settles
        counts as.
    """

    sizes_m: tuple[float, ...]
    settling_time_s: np.ndarray
    overshoot_pct: np.ndarray
    itae: np.ndarray
    saturated_s: np.ndarray
    run_after_step_s: float = STEP_DURATION_S - STEP_TIME_S

    def __post_init__(self) -> None:
        sizes = _check_sizes("SweepBatch: sizes_m", self.sizes_m)
        object.__setattr__(self, "sizes_m", sizes)
        shape = np.shape(self.settling_time_s)
        for name in ("settling_time_s", "overshoot_pct", "itae", "saturated_s"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape[1] != len(sizes) or arr.shape != shape:
                raise ConfigError(f"SweepBatch: {name} must have shape (D, {len(sizes)}) like "
                                  f"settling_time_s; got shape {arr.shape}")  # fmt: skip
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.settling_time_s.shape[0])

    def column(self, size: float) -> int:
        """The column of ``size`` (a size of :attr:`sizes_m`)."""
        if size not in self.sizes_m:
            raise ConfigError(
                f"size {size!r} m is not one of the sweep's sizes {list(self.sizes_m)}"
            )
        return self.sizes_m.index(size)

    def sweep(
        self, i: int, max_settling_s: float | None = None, max_overshoot_pct: float | None = None,
        checked_sizes: tuple[float, ...] | None = None,
    ) -> StepSweep:  # fmt: skip
        """Design ``i``'s sweep as a :class:`StepSweep`, marked against the limits given."""
        t = self.settling_time_s[i]
        return StepSweep(
            self.sizes_m, tuple(None if math.isnan(v) else float(v) for v in t),
            tuple(float(v) for v in self.overshoot_pct[i]), max_settling_s, max_overshoot_pct,
            checked_sizes,
        )  # fmt: skip


@dataclass(frozen=True)
class HoldBatch:
    """The noise-free hold run of D designs (:func:`hold_batch`), measured.

    Attributes
    ----------
    end_error_m : ndarray, shape (D,)
        Largest ``|z_ref − z|`` over the last :data:`HOLD_END_S` [m].
    final_error_m : ndarray, shape (D,)
        Mean of ``z_ref − z`` over the last :data:`HOLD_TAIL_S` [m].
    max_abs_error_m : ndarray, shape (D,)
        Largest ``|z_ref − z|`` over the run [m].
    itae : ndarray, shape (D,)
        :func:`run_itae` [m·s²] (time from the start of the offset).
    saturated_s : ndarray, shape (D,)
        Time the rudder command spent clipped [s].
    """

    end_error_m: np.ndarray
    final_error_m: np.ndarray
    max_abs_error_m: np.ndarray
    itae: np.ndarray
    saturated_s: np.ndarray

    def __post_init__(self) -> None:
        shape = np.shape(self.end_error_m)
        for name in ("end_error_m", "final_error_m", "max_abs_error_m", "itae", "saturated_s"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 1 or arr.shape != shape:
                raise ConfigError(f"HoldBatch: {name} must have shape (D,) like end_error_m; "
                                  f"got shape {arr.shape}")  # fmt: skip
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.end_error_m.shape[0])


def _batches(runs: Sequence[LoopModels]) -> list[tuple[np.ndarray, Any]]:
    """``runs`` through :func:`~depth_design.simulation.batch.simulate_batch` with the true
    depth kept, one batch per group of runs that can share one (a batch shares one scenario,
    one structure and one feedback): ``(indices into runs, BatchResult)`` per group."""
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, m in enumerate(runs):
        c = m.config
        key = (c.controller.structure, c.controller.feedback, c.scenario)
        groups.setdefault(key, []).append(i)
    return [
        (np.array(idx), simulate_batch([runs[i] for i in idx], sample_every=1))
        for idx in groups.values()
    ]


def _models(designs: Sequence[Config | LoopModels], name: str) -> list[LoopModels]:
    if isinstance(designs, Config | LoopModels | str) or not isinstance(designs, Sequence):
        raise ConfigError(f"{name}: designs must be a list of Config or LoopModels; "
                          f"got {type(designs).__name__}")  # fmt: skip
    if not designs:
        raise ConfigError(f"{name}: designs must hold at least one design; got none")
    out = []
    for i, d in enumerate(designs):
        if not isinstance(d, Config | LoopModels):
            raise ConfigError(f"{name}: designs[{i}] must be a Config or LoopModels; "
                              f"got {type(d).__name__}")  # fmt: skip
        out.append(as_models(d))
    return out


def sweep_batch(
    designs: Sequence[Config | LoopModels], sizes: Sequence[float] = STEP_SIZES_M
) -> SweepBatch:
    """The noise-free step of every size (:func:`sweep_config`) of every design, through the
    batch engine: one batch per size for all the designs of one structure.

    Each run's models reuse its design's (only the scenario and the sensors' noise differ).
    The runs equal :func:`~depth_design.simulation.loop.simulate`'s to 1e-9 (tested).

    Parameters
    ----------
    designs : sequence of Config or LoopModels
        The D designs (e.g. a tuner's population).
    sizes : sequence of float
        The S step sizes [m], each > 0 (default :data:`STEP_SIZES_M`).

    Returns
    -------
    SweepBatch

    Raises
    ------
    ConfigError
        On an empty or invalid list of designs or sizes.

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> pids = [Config(controller=Controller(kp=kp, ki=0.001, kd=0.015)) for kp in (0.01, 0.016)]
    >>> out = sweep_batch(pids, (0.2, 30.0))
    >>> out.overshoot_pct.shape, bool(out.itae[0, 0] < out.itae[0, 1])
    ((2, 2), True)
    """
    models = _models(designs, "sweep_batch")
    sz = _check_sizes("sweep_batch: sizes", sizes)
    D, S = len(models), len(sz)
    settling, overshoot, itae, sat = (np.full((D, S), np.nan) for _ in range(4))
    for j, size in enumerate(sz):
        runs = [m.with_config(sweep_config(m.config, size)) for m in models]
        for idx, b in _batches(runs):
            cfg = runs[int(idx[0])].config
            settling[idx, j] = b.metrics[step_metric(0, "settling_time")]
            overshoot[idx, j] = b.metrics[step_metric(0, "overshoot_pct")]
            itae[idx, j] = run_itae(cfg, b.depth_samples.T, b.signals.z_ref)
            sat[idx, j] = b.metrics[SATURATED_FRACTION] * cfg.n_steps * cfg.scenario.ts
    after = max(step_duration(m.config) for m in models) - STEP_TIME_S
    return SweepBatch(sz, settling, overshoot, itae, sat, after)


def hold_batch(designs: Sequence[Config | LoopModels]) -> HoldBatch:
    """The noise-free hold run (:func:`noise_free` of :func:`hold_config`) of every design,
    through the batch engine, measured as :func:`hold_report` measures one.

    Raises
    ------
    ConfigError
        On an empty or invalid list of designs.

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> pd, pid = (Config(controller=Controller(kp=0.016, ki=ki, kd=0.015)) for ki in (0.0, 0.001))
    >>> out = hold_batch([pd, pid])
    >>> out.end_error_m.round(3).tolist()  # integral action removes the offset
    [0.303, 0.026]
    """
    models = _models(designs, "hold_batch")
    runs = [m.with_config(noise_free(hold_config(m.config))) for m in models]
    D = len(runs)
    end, final, peak, itae, sat = (np.full(D, np.nan) for _ in range(5))
    for idx, b in _batches(runs):
        cfg = runs[int(idx[0])].config
        t = b.signals.t
        e = b.signals.z_ref[None, :] - b.depth_samples
        end[idx] = np.max(np.abs(e[:, t >= t[-1] - HOLD_END_S]), axis=1)
        final[idx] = np.mean(e[:, t >= t[-1] - HOLD_TAIL_S], axis=1)
        peak[idx] = np.max(np.abs(e), axis=1)
        itae[idx] = run_itae(cfg, b.depth_samples.T, b.signals.z_ref)
        sat[idx] = b.metrics[SATURATED_FRACTION] * cfg.n_steps * cfg.scenario.ts
    return HoldBatch(end, final, peak, itae, sat)


def step_sweep(
    design: Config | LoopModels,
    sizes: Sequence[float] = STEP_SIZES_M,
    *,
    max_settling_s: float | None = None,
    max_overshoot_pct: float | None = None,
) -> StepSweep:
    """Fly the design's noise-free step at every size (:func:`sweep_batch` of one design) and
    mark each against the limits given.

    Examples
    --------
    >>> from depth_design.config.toml import load_config
    >>> from pathlib import Path
    >>> path = Path(__file__).resolve().parents[2] / "examples" / "cascade.toml"
    >>> sweep = step_sweep(load_config(path), (1.0, 5.0, 10.0), max_overshoot_pct=2.0)
    >>> [round(o, 1) for o in sweep.overshoot_pct], sweep.overshoot_within
    ([0.8, 3.0, 0.2], (True, False, True))
    """
    if not isinstance(design, Config | LoopModels):
        raise ConfigError(f"step_sweep: design must be a Config or LoopModels; "
                          f"got {type(design).__name__}")  # fmt: skip
    return sweep_batch([design], sizes).sweep(0, max_settling_s, max_overshoot_pct)
