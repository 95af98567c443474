"""The figures a design is judged by: a 10 m reference step, and the paper scenario.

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

:func:`scenario_report` measures the paper scenario (the design's own
``[scenario]``) with :func:`~depth_design.simulation.metrics.metrics_dict`, and adds
``rmse_z_30_40``: the RMSE of the true depth error ``z_ref − z`` over
``30 s ≤ t < 40 s``, after the first step has settled and the 15–17 s
disturbance has been rejected, and before the step at 40 s (a window ending
*at* 40 s would include that step's first sample, a 5 m error).

:func:`step_response` runs a design's step and keeps both the run and its
figures (:class:`StepResponse`, which displays itself in a notebook).

Examples
--------
>>> from depth_design.config import Config
>>> cfg = step_config(Config())
>>> cfg.scenario.steps, cfg.scenario.sine_amplitude, cfg.scenario.disturbance
(((2.0, 10.0),), 0.0, ())
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.html import Mark, html_table
from ..model.faults import Faults
from ..simulation.loop import simulate
from ..simulation.metrics import SETTLING_BAND_FRACTION, metrics_dict, step_figures
from ..simulation.result import SimulationResult
from ..system.models import LoopModels, as_models

__all__ = [
    "HOLD_W_M_S",
    "RMSE_WINDOW_S",
    "STEP_DURATION_S",
    "STEP_SIZE_M",
    "STEP_TIME_S",
    "StepReport",
    "StepResponse",
    "hold_config",
    "hold_report",
    "rmse_window",
    "scenario_report",
    "step_config",
    "step_report",
    "step_response",
]

#: Size of the reference step [m].
STEP_SIZE_M = 10.0
#: When the step takes effect [s] (the paper's first step).
STEP_TIME_S = 2.0
#: Length of the step run [s].
STEP_DURATION_S = 40.0
#: The window of ``rmse_z_30_40`` [s]: ``t0 ≤ t < t1``.
RMSE_WINDOW_S = (30.0, 40.0)
#: The persistent vertical velocity of the hold run [m/s].
HOLD_W_M_S = 0.1
#: The final stretch of the hold run over which the remaining error is measured [s].
HOLD_TAIL_S = 10.0


def step_config(
    config: Config, size: float = STEP_SIZE_M, duration: float = STEP_DURATION_S
) -> Config:
    """``config`` with its scenario replaced by one ``size`` step at :data:`STEP_TIME_S`."""
    scenario = replace(
        config.scenario, duration=duration, steps=((STEP_TIME_S, size),), sine_amplitude=0.0,
        disturbance=(),
    )  # fmt: skip
    return replace(config, scenario=scenario, faults=Faults())


def hold_config(config: Config, duration: float = STEP_DURATION_S) -> Config:
    """``config`` at rest (no step, no sine) with :data:`HOLD_W_M_S` added to ``dz/dt``
    from :data:`STEP_TIME_S` to the end of the run.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> hold_config(Config()).scenario.disturbance
    ((2.0, 40.0, 0.1),)
    """
    scenario = replace(
        config.scenario, duration=duration, steps=(), sine_amplitude=0.0,
        disturbance=((STEP_TIME_S, duration, HOLD_W_M_S),),
    )  # fmt: skip
    return replace(config, scenario=scenario, faults=Faults())


def hold_report(result: SimulationResult) -> dict[str, float]:
    """The hold run's depth error: its largest magnitude and its mean over the last
    :data:`HOLD_TAIL_S` (the offset a loop without integral action keeps) [m]."""
    e = result.z_ref - result.x[:, 0]
    tail = result.t >= result.t[-1] - HOLD_TAIL_S
    return {"max_abs_error_m": float(np.max(np.abs(e))), "final_error_m": float(np.mean(e[tail]))}


@dataclass(frozen=True)
class StepReport:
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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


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


def rmse_window(
    t: np.ndarray, error: np.ndarray, window: tuple[float, float] = RMSE_WINDOW_S
) -> float:
    """RMS of ``error`` over the samples with ``window[0] ≤ t < window[1]`` (axis 0).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(6) * 10.0  # 0, 10, ..., 50 s
    >>> rmse_window(t, np.array([9.0, 9.0, 9.0, 3.0, 4.0, 9.0]))  # t = 30 s only
    3.0
    """
    t = np.asarray(t, dtype=float)
    tol = 1e-9 * (t[1] - t[0] if t.size > 1 else 1.0)
    mask = (t >= window[0] - tol) & (t < window[1] - tol)
    e = np.asarray(error, dtype=float)[mask]
    return float(np.sqrt(np.mean(e**2, axis=0)))


def scenario_report(result: SimulationResult) -> dict[str, Any]:
    """The metrics of a scenario run (:func:`~depth_design.simulation.metrics.metrics_dict`),
    with ``rmse_z_30_40``.

    ``rmse_z_30_40`` is ``None`` when the run has no sample in the window.
    """
    out = metrics_dict(result)
    t = result.t
    inside = (t >= RMSE_WINDOW_S[0]) & (t < RMSE_WINDOW_S[1])
    out["rmse_z_30_40"] = rmse_window(t, result.z_ref - result.x[:, 0]) if np.any(inside) else None
    return out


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
        """The depth against the reference and the 2 % band, and the command."""
        fig = Figure(figsize=(9, 5.5), layout="constrained")
        ax, ax_u = fig.subplots(2, 1, sharex=True)
        r, rep = self.run, self.report
        ax.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
        ax.plot(r.t, r.x[:, 0], label="z")
        level = r.signals.z_base[-1]
        ax.axhspan(level - rep.band_m, level + rep.band_m, color="C2", alpha=0.2,
                   label=f"±{rep.band_m:g} m")  # fmt: skip
        ax.set(ylabel="depth [m]", title=f"{rep.size_m:g} m step")
        ax.invert_yaxis()
        ax_u.plot(r.t, r.delta_cmd, label="δ_cmd")
        lim = r.config.controller.u_limit
        for s in (-lim, lim):
            ax_u.axhline(s, color="C3", ls=":", lw=1)
        ax_u.set(xlabel="time [s]", ylabel="command [rad]")
        for a in (ax, ax_u):
            a.grid(True, alpha=0.3)
            a.legend(loc="best", fontsize="small")
        return fig


def step_response(
    design: Config | LoopModels, size: float = STEP_SIZE_M, duration: float = STEP_DURATION_S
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
