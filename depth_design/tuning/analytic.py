"""The analytic PID: a crossover and a phase margin placed in closed form.

The pidtune-like alternative to the search of :mod:`.search`: from the
plant's frequency response at the crossover, the PID that places the phase
margin there.

Examples
--------
>>> from depth_design.config import Config
>>> res = pid_from_crossover(Config(), crossover_rad_s=0.2, target_pm_deg=50.0)
>>> round(res.margins["continuous"].pm_deg, 6), round(res.margins["continuous"].wgc_rad_s, 6)
(50.0, 0.2)
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..config.config import Config
from ..core.validation import InstanceOf, Interval, OptionalInterval, checked
from ..model.vehicle import depth_tf
from .requirements import InfeasibleTuningError, MarginRequirements
from .result import TuningResult, finish
from .settings import AnalyticSettings

__all__ = ["INTEGRAL_ZERO_RATIO", "pid_from_crossover"]

#: Ratio of the crossover to the PID's integral zero (ki = kp·W/10).
INTEGRAL_ZERO_RATIO = 10.0

_CONFIG = InstanceOf(Config, "a Config")


@checked(
    config=_CONFIG,
    crossover_rad_s=Interval(0.0, None, "neither"),
    target_pm_deg=Interval(0.0, 180.0, "neither"),
    min_gm_db=Interval(0.0, None, "left"),
    max_ms=OptionalInterval(1.0, None, "left"),
    min_disk_margin=OptionalInterval(0.0, 2.0, "right"),
)
def pid_from_crossover(
    config: Config,
    crossover_rad_s: float,
    target_pm_deg: float,
    min_gm_db: float = 0.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
) -> TuningResult:
    """A PID whose continuous loop crosses 0 dB at ``W`` with phase margin ``P`` (closed form).

    From the plant's frequency response ``G(jW) = |G|·e^{jφ}`` the PID must
    supply ``C(jW) = e^{jψ}/|G|`` with ``ψ = −180° + P − φ``, and
    ``C(jW) = kp + j(kd·W − ki/W)``:

    * ``kp = cos ψ/|G|`` (so ``|ψ| < 90°`` is needed);
    * ``ψ ≥ 0`` (lead): the derivative supplies it and the integral zero sits a
      decade below the crossover, ``ki = kp·W/10``, ``kd = (sin ψ/|G| + ki/W)/W``;
    * ``ψ < 0`` (lag): a PI, ``kd = 0``, ``ki = −W·sin ψ/|G|``.

    The result is then analysed like any design (every loop, the 10 m step, the
    scenario); ``min_gm_db``, ``max_ms`` and ``min_disk_margin`` (default: none)
    and closed-loop stability are checked on every loop.

    Raises
    ------
    InfeasibleTuningError
        When ``|ψ| ≥ 90°`` (no PID with ``kp > 0`` gives that phase), or the
        design misses a requirement (an unstable loop, a gain margin short of
        ``min_gm_db``, …).
    """
    t0 = time.perf_counter()
    G = complex(np.asarray(depth_tf(config.vehicle)(1j * crossover_rad_s)).reshape(()))
    mag, phi = abs(G), math.degrees(math.atan2(G.imag, G.real))
    psi = -180.0 + target_pm_deg - phi
    psi = (psi + 180.0) % 360.0 - 180.0
    if abs(psi) >= 90.0:
        raise InfeasibleTuningError(
            f"no PID with kp > 0 gives PM {target_pm_deg:g}° at {crossover_rad_s:g} rad/s: the "
            f"plant's phase there is {phi:.1f}°, so the PID would need {psi:.1f}° (|ψ| < 90°)"
        )
    M = 1.0 / mag
    kp = M * math.cos(math.radians(psi))
    if psi >= 0:
        ki = kp * crossover_rad_s / INTEGRAL_ZERO_RATIO
        kd = (M * math.sin(math.radians(psi)) + ki / crossover_rad_s) / crossover_rad_s
    else:
        ki = -crossover_rad_s * M * math.sin(math.radians(psi))
        kd = 0.0
    c = replace(config.controller, structure="pid", kp=kp, ki=ki, kd=kd)
    design = replace(config, controller=c)
    req = MarginRequirements(min_gm_db, 0.0, max_ms, min_disk_margin)
    settings = AnalyticSettings(crossover_rad_s, target_pm_deg, phi, psi)
    result = finish(design, req, "analytic", None, 1, 0, 0, None, t0, settings)
    shortfalls = req.shortfalls(result.margins)
    if shortfalls:
        raise InfeasibleTuningError(
            f"the PID placing PM {target_pm_deg:g}° at {crossover_rad_s:g} rad/s (kp {kp:.4g}, "
            f"ki {ki:.4g}, kd {kd:.4g}) misses the requirements: {shortfalls[0][1]}"
        )
    return result
