"""Parameters of the structures beside the paper's PID: ``[reference]``, ``[cascade]``, ``[lqi]``.

``[controller] structure`` selects the structure the loop runs:

``"pid"``
    the paper's depth PID (``[controller] kp, ki, kd``), eq. (11);
``"cascade"``
    an outer depth loop commanding pitch (with a pitch-command limit) around an
    inner pitch loop on the filter's ``θ̂`` with ``q̂`` as rate feedback
    (:mod:`depth_design.cascade`, gains in ``[cascade]``);
``"lqi"``
    state feedback on the filter's whole estimate ``[ẑ, θ̂, q̂, δ̂_act]`` plus
    the depth-error integral, the gain from :func:`control.dlqr` on the weights
    of ``[lqi]`` (:mod:`depth_design.lqi`).

The cascade and the LQI are two-degree-of-freedom designs: the reference enters
through the **shaped state reference** of ``[reference]``
(:mod:`depth_design.reference`), a copy of the vehicle model flown by a
saturated state feedback, whose state ``x_m`` and command ``u_m`` the feedback
loop then tracks. The feedback decides the margins and the disturbance
rejection; the reference model decides how a step is flown.

Each field declares its constraint in its metadata, like every section of
:mod:`depth_design.config`.

Examples
--------
>>> Lqi().q_diag
(1.0, 1.0, 1.0, 0.0, 1.0)
>>> Cascade(kz=-1.0)
Traceback (most recent call last):
...
depth_design.errors.ConfigError: cascade.kz must be a float in the range [0, inf); got -1.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .validation import Interval, Vector, validate_dataclass

__all__ = ["STRUCTURES", "Cascade", "Lqi", "ReferenceModel"]

#: The control structures ``[controller] structure`` selects.
STRUCTURES = ("pid", "cascade", "lqi")

_POSITIVE = Interval(0.0, None, "neither")
_NON_NEGATIVE = Interval(0.0, None, "left")


def _f(default: Any, constraint: Any, doc: str, unit: str = "") -> Any:
    """A dataclass field with its constraint, unit and one-line doc in metadata."""
    meta = {"constraint": constraint, "doc": doc, "unit": unit}
    if isinstance(default, tuple | list):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ReferenceModel:
    """Shaped state reference of the cascade and the LQI (``[reference]``).

    A copy of the filter's discrete vehicle model, flown by a state feedback
    whose closed-loop poles are a 4th-order Bessel pattern
    (:func:`scipy.signal.besselap`, ``norm="phase"``) scaled to
    ``bandwidth_rad_s`` and mapped by ``z = exp(s·ts)``; the feedback is written
    as a cascade so that its pitch command can be limited, and its command is
    limited to a fraction of the rudder limit so that the real loop keeps
    authority for its own corrections. See :mod:`depth_design.reference`.

    Attributes
    ----------
    bandwidth_rad_s : float
        Scale ``ω_m`` of the model's Bessel poles [rad/s].
    theta_limit_deg : float
        Limit on the model's pitch command [deg], in (0, 90).
    u_fraction : float
        Fraction of ``controller.u_limit_deg`` the model's command may use, in (0, 1].
    """

    bandwidth_rad_s: float = _f(3.0, Interval(0.05, 20.0), "Bessel-pole scale", "rad/s")
    theta_limit_deg: float = _f(
        20.0, Interval(0.0, 90.0, "neither"), "limit on the model's pitch command", "deg"
    )
    u_fraction: float = _f(
        0.6, Interval(0.0, 1.0, "right"), "share of the rudder limit the model uses"
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "reference")


@dataclass(frozen=True)
class Cascade:
    """Gains of the cascade (``[cascade]``): outer depth PI → pitch command → inner pitch PD.

    With ``x_m``, ``u_m`` the shaped state reference and ``x̂`` the fed-back estimate::

        e       = z_m − ẑ
        θ_c     = clip(θ_m + kz·e + kiz·(I + e·ts), ±theta_limit_deg)
        u       = u_m + ktheta·(θ_c − θ̂) + kq·(q_m − q̂)
        δ_cmd   = clip(u, ±u_limit)

    and the integral ``I`` takes ``e·ts`` only while neither limit is active
    (conditional integration, as the paper's PID).

    Attributes
    ----------
    kz : float
        Outer proportional gain [rad/m].
    kiz : float
        Outer integral gain [rad/(m·s)].
    ktheta : float
        Inner pitch gain [rad/rad].
    kq : float
        Inner pitch-rate gain [rad·s/rad].
    theta_limit_deg : float
        Pitch-command limit [deg], in (0, 90).
    """

    kz: float = _f(0.05, _NON_NEGATIVE, "outer proportional gain", "rad/m")
    kiz: float = _f(0.005, _NON_NEGATIVE, "outer integral gain", "rad/(m·s)")
    ktheta: float = _f(1.0, _NON_NEGATIVE, "inner pitch gain", "rad/rad")
    kq: float = _f(1.0, _NON_NEGATIVE, "inner pitch-rate gain", "rad·s/rad")
    theta_limit_deg: float = _f(25.0, Interval(0.0, 90.0, "neither"), "pitch-command limit", "deg")

    def __post_init__(self) -> None:
        validate_dataclass(self, "cascade")


@dataclass(frozen=True)
class Lqi:
    """Weights of the LQI (``[lqi]``); the gain is recomputed from them by :func:`control.dlqr`.

    The design model is the filter's discrete model augmented with the
    depth-error integral ``ξ_{k+1} = ξ_k + ts·(z_m,k − z_k)``; ``dlqr`` minimises
    ``Σ x_aᵀ diag(q_diag) x_a + r·u²`` over ``x_a = [z, θ, q, δ_act, ξ]`` (deviations
    from the shaped state reference) and the law is
    ``u = u_m − K_x·(x̂ − x_m) − K_ξ·ξ``. The weights, not the gain, are stored:
    the same weights give the same gain, and they say what the design asked for.

    Attributes
    ----------
    q_diag : tuple of 5 floats
        State weights on ``z`` [1/m²], ``θ`` [1/rad²], ``q`` [s²/rad²],
        ``δ_act`` [1/rad²] and ``ξ`` [1/(m·s)²].
    r : float
        Command weight [1/rad²].
    """

    q_diag: tuple[float, ...] = _f(
        (1.0, 1.0, 1.0, 0.0, 1.0), Vector(5, _NON_NEGATIVE), "state weights", "1/state²"
    )
    r: float = _f(100.0, _POSITIVE, "command weight", "1/rad²")

    def __post_init__(self) -> None:
        validate_dataclass(self, "lqi")
