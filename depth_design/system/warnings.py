"""Warnings a control engineer needs about a design, before it runs.

:func:`design_warnings` looks at a design and states, as :class:`DesignWarning`
records, what is legal but probably not meant:

``euler_sampling``
    under forward Euler (the paper's eq. 8) a mode ``λ`` of the vehicle model
    becomes ``1 + ts·λ`` per step; a stable mode with ``|1 + ts·λ| ≥ 1`` is made
    unstable by the discretisation, and ``ts·|λ| >`` :data:`EULER_MAX_TS_LAMBDA`
    makes the per-step error ``≈ (ts·|λ|)²/2`` large (over 0.5 %);
``unstable_loop``
    the linear closed loop (continuous, ideal PID; and discrete, as it runs)
    has a pole in the right half-plane / outside the unit circle. The paper's
    published gains give one: the warning is correct for the default;
``filter_model_mismatch``
    the filter's model differs from the plant (``kalman.a2_est ≠ vehicle.a2``);
``measurement_noise_mismatch``
    the filter's ``R`` is not the sensors' noise variance (``kalman.r_diag ≠
    sensor.noise_std²``).

:func:`warn_design` issues them as Python warnings of category
:class:`DepthDesignWarning` (the simulation does so before it runs); the
command line prints each on one line of stderr.

Examples
--------
>>> from depth_design.config import Config
>>> [w.code for w in design_warnings(Config())]
['unstable_loop']
"""

from __future__ import annotations

import os
import sys
import warnings
from dataclasses import dataclass

import numpy as np

from ..config.config import Config
from ..core.records import Record
from ..core.validation import InstanceOf, checked
from .models import LoopModels, as_models

__all__ = [
    "EULER_MAX_TS_LAMBDA",
    "DepthDesignWarning",
    "DesignWarning",
    "closed_loop_poles",
    "design_warnings",
    "warn_design",
]

#: Largest ``ts·|λ|`` accepted without warning under forward Euler.
EULER_MAX_TS_LAMBDA = 0.1
#: Relative difference of ``r_diag`` and ``noise_std²`` taken as a mismatch.
_NOISE_RTOL = 1e-6

_DESIGN = InstanceOf((Config, LoopModels), "a Config or LoopModels")


class DepthDesignWarning(UserWarning):
    """A configuration that is allowed but probably not what was meant."""


@dataclass(frozen=True)
class DesignWarning(Record):
    """One stated warning about a configuration.

    Attributes
    ----------
    code : str
        ``euler_sampling``, ``unstable_loop``, ``filter_model_mismatch`` or
        ``measurement_noise_mismatch``.
    message : str
        One line naming the values concerned.
    """

    code: str
    message: str


@checked(design=_DESIGN)
def closed_loop_poles(design: Config | LoopModels) -> dict[str, np.ndarray]:
    """Poles of the linear depth loop (no saturation), continuous and discrete.

    ``"continuous"``: ``1 + C(s)G(s) = 0`` with the ideal PID
    ``C(s) = kp + ki/s + kd·s``; ``"discrete"``: the loop as the simulation runs
    it with the plant's depth fed back (the PID of eq. 11 and the scenario's
    discretisation). For a structure whose law does not act on the depth error
    alone (``"cascade"``, ``"lqi"``: discrete designs) ``"continuous"`` is empty and
    ``"discrete"`` is the structure's
    :func:`~depth_design.system.loops.discrete_loop`.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> p = closed_loop_poles(Config())
    >>> bool(max(p["continuous"].real) > 0), bool(max(abs(p["discrete"])) > 1)
    (True, True)
    """
    import control as ct

    from .loops import design_loop

    m = as_models(design)
    discrete = np.asarray(ct.feedback(design_loop(m, "discrete"), 1).poles())
    if not m.structure.error_feedback:  # cascade, LQI: discrete designs only
        return {"continuous": np.zeros(0, dtype=complex), "discrete": discrete}
    return {
        "continuous": np.asarray(ct.feedback(design_loop(m, "continuous"), 1).poles()),
        "discrete": discrete,
    }


def _euler_warnings(m: LoopModels) -> list[DesignWarning]:
    ts = m.ts
    out: list[DesignWarning] = []
    models = {"plant": m.plant_ss, "filter model": m.filter_ss}
    for name, model_ss in models.items():
        lam = np.linalg.eigvals(np.asarray(model_ss.A))
        lam = lam[np.abs(lam) > 1e-12]  # the depth integrator (λ = 0) is exact under Euler
        if lam.size == 0:
            continue
        growth = np.abs(1.0 + ts * lam)
        made_unstable = (lam.real < 0) & (growth >= 1.0)
        if np.any(made_unstable):
            i = int(np.argmax(np.where(made_unstable, np.abs(lam), -1.0)))
            out.append(
                DesignWarning(
                    "euler_sampling",
                    f"scenario.ts = {ts:g} s is too coarse for forward Euler: the {name}'s "
                    f"stable mode λ = {lam[i]:.4g} becomes |1 + ts·λ| = {growth[i]:.4g} ≥ 1 "
                    "per step (unstable); use a smaller ts or discretization = 'zoh'",
                )
            )
            continue
        i = int(np.argmax(np.abs(lam)))
        if ts * abs(lam[i]) > EULER_MAX_TS_LAMBDA:
            out.append(
                DesignWarning(
                    "euler_sampling",
                    f"scenario.ts = {ts:g} s is coarse for forward Euler: the {name}'s fastest "
                    f"mode λ = {lam[i]:.4g} has ts·|λ| = {ts * abs(lam[i]):.3g} > "
                    f"{EULER_MAX_TS_LAMBDA:g}; use a smaller ts or discretization = 'zoh'",
                )
            )
    return out


def _fmt_poles(p: np.ndarray) -> str:
    return ", ".join(f"{complex(z):.3g}".strip("()") for z in p)


@checked(design=_DESIGN)
def design_warnings(design: Config | LoopModels) -> list[DesignWarning]:
    """The stated warnings about a design (empty when there is nothing to say).

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> design_warnings(Config(controller=Controller(kp=0.02, ki=0.001, kd=0.05)))
    []
    """
    m = as_models(design)
    config = m.config
    out: list[DesignWarning] = []
    if config.scenario.discretization == "euler":
        out += _euler_warnings(m)
    poles = closed_loop_poles(m)
    cont, disc = poles["continuous"], poles["discrete"]
    unstable_c = cont[cont.real >= 0]
    unstable_d = disc[np.abs(disc) >= 1.0]
    if unstable_c.size or unstable_d.size:
        c = config.controller
        where = []
        if unstable_c.size:
            where.append(f"continuous poles {_fmt_poles(unstable_c)} with Re ≥ 0")
        if unstable_d.size:
            where.append(
                f"discrete poles with |p| up to {float(np.max(np.abs(unstable_d))):.4g} ≥ 1"
            )
        gains = m.law.sentence()
        out.append(
            DesignWarning(
                "unstable_loop",
                f"the linear closed loop with {gains} is "
                f"unstable ({'; '.join(where)}); the run will be held only by the ±"
                f"{c.u_limit_deg:g}° command limit",
            )
        )
    if config.a2_est != config.vehicle.a2:
        out.append(
            DesignWarning(
                "filter_model_mismatch",
                f"the filter's model differs from the plant: kalman.a2_est = "
                f"{config.a2_est:g} but vehicle.a2 = {config.vehicle.a2:g}",
            )
        )
    r = np.asarray(config.kalman.r_diag)
    var = np.asarray(config.sensor.noise_std) ** 2
    if not np.allclose(r, var, rtol=_NOISE_RTOL, atol=0.0):
        out.append(
            DesignWarning(
                "measurement_noise_mismatch",
                "the filter's R differs from the sensors' noise: kalman.r_diag = "
                f"[{', '.join(f'{v:.3g}' for v in r)}] but sensor.noise_std² = "
                f"[{', '.join(f'{v:.3g}' for v in var)}]",
            )
        )
    return out


@checked(design=_DESIGN)
def warn_design(design: Config | LoopModels) -> list[DesignWarning]:
    """Issue :func:`design_warnings` as :class:`DepthDesignWarning` warnings; return them."""
    found = design_warnings(design)
    level = _outside_package_stacklevel()
    for w in found:
        warnings.warn(f"{w.code}: {w.message}", DepthDesignWarning, stacklevel=level)
    return found


def _outside_package_stacklevel() -> int:
    """The ``stacklevel`` that points a warning at the first caller outside depth_design."""
    # the package's root folder (this module lives in depth_design/system/)
    package_dir = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    frame = sys._getframe(1)
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(
        package_dir + os.sep
    ):
        frame = frame.f_back  # type: ignore[assignment]
        level += 1
    return level
