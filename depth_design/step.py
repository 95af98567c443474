"""The figures a design is judged by: a 10 m reference step, and the paper scenario.

:func:`step_config` turns a design into its **10 m step** run: the same
vehicle, filter, sensors (noise and seed) and sampling, one 10 m step at
:data:`STEP_TIME_S`, no sine, no disturbance, no sensor faults, for
:data:`STEP_DURATION_S`. :func:`step_report` measures it with
:func:`~depth_design.metrics.step_figures`: the settling time to the 2 % band
(0.2 m), the overshoot and the rise time, plus the fraction of the samples
after the step at which the rudder command was clipped.

:func:`hold_config` is the **hold** run: the reference at rest and a persistent
vertical velocity of :data:`HOLD_W_M_S` from :data:`STEP_TIME_S` on (a trim or
buoyancy offset; the paper's scenario has only a 2 s pulse). Integral action
exists for such offsets: :func:`hold_report` gives the depth error left at the
end of the run, which is zero only for a loop that integrates.

:func:`scenario_report` measures the paper scenario (the design's own
``[scenario]``) with :func:`~depth_design.metrics.metrics_dict`, and adds
``rmse_z_30_40``: the RMSE of the true depth error ``z_ref − z`` over
``30 s ≤ t < 40 s``, after the first step has settled and the 15–17 s
disturbance has been rejected, and before the step at 40 s (a window ending
*at* 40 s would include that step's first sample, a 5 m error).

Examples
--------
>>> from depth_design import Config
>>> cfg = step_config(Config())
>>> cfg.scenario.steps, cfg.scenario.sine_amplitude, cfg.scenario.disturbance
(((2.0, 10.0),), 0.0, ())
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from .config import Config
from .faults import Faults
from .loop import SimulationResult
from .metrics import SETTLING_BAND_FRACTION, metrics_dict, step_figures

__all__ = [
    "HOLD_W_M_S",
    "RMSE_WINDOW_S",
    "STEP_DURATION_S",
    "STEP_SIZE_M",
    "STEP_TIME_S",
    "StepReport",
    "hold_config",
    "hold_report",
    "rmse_window",
    "scenario_report",
    "step_config",
    "step_report",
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
    >>> from depth_design import Config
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
    >>> from depth_design import Config, Controller, simulate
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
    """:func:`~depth_design.metrics.metrics_dict` of a scenario run, with ``rmse_z_30_40``.

    ``rmse_z_30_40`` is ``None`` when the run has no sample in the window.
    """
    out = metrics_dict(result)
    t = result.t
    inside = (t >= RMSE_WINDOW_S[0]) & (t < RMSE_WINDOW_S[1])
    out["rmse_z_30_40"] = rmse_window(t, result.z_ref - result.x[:, 0]) if np.any(inside) else None
    return out
