"""The cascade: outer depth PI commanding pitch, inner pitch loop on ``θ̂``, ``q̂`` rate feedback.

Its parameters are ``[cascade]`` (:class:`Cascade`) and the shaped reference of
``[reference]`` (:mod:`.reference`). The controller the reference loop runs is
a python-control :class:`~control.InterconnectedSystem` (``dt = ts``) of three
blocks:

``reference``
    the shaped state reference (``x_m``, ``u_m`` from ``z_ref``), the design's
    second degree of freedom;
``cascade``
    the feedback::

        e     = z_m − ẑ
        θ_c   = clip(θ_m + kz·e + kiz·(I + e·ts), ±theta_limit)     (pitch-command limit)
        u     = u_m + ktheta·(θ_c − θ̂) + kq·(q_m − q̂)

    with the depth-error integral ``I`` (state ``I_{k−1}``) taking ``e·ts`` only
    while neither ``θ_c`` nor the rudder command is clipped (conditional
    integration, the paper's anti-windup);
``saturation``
    ``delta_cmd = clip(u, ±u_limit)``, fed back to ``cascade`` for its anti-windup.

:meth:`CascadeLaw.law_ss` is its linear part (no limit active) from
``[z_ref, z, theta, q]`` to ``u``, the law the analysis closes with the filter;
:meth:`CascadeLaw.export_step` its step written once (the exported controller's and,
run by run, the compiled batch engine's).

Examples
--------
>>> import numpy as np
>>> from depth_design.control.settings import Controller
>>> from depth_design.control.base import LawContext
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> from depth_design.control.reference import ReferenceModel
>>> ctx = LawContext(0.02, np.radians(20.0), Vehicle(), discretize(vehicle_ss(Vehicle()), 0.02,
...                  "euler"), {"controller": Controller(), "cascade": Cascade(),
...                  "reference": ReferenceModel()})
>>> law = CASCADE.build(ctx)
>>> law.controller().input_labels, law.controller().output_labels
(['z_ref', 'z', 'theta', 'q'], ['delta_cmd', 'u'])
>>> law.law_ss().nstates  # the reference model's 5 states and the integral
6
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..core.params import param
from ..core.validation import Interval, validate_dataclass
from .base import CONTROL_LAW_INPUTS, LawContext, LawSignals, StepWriter
from .reference import (
    ModelFollowingLaw,
    ModelFollowingStructure,
    ReferenceModel,
    ShapedReference,
    model_following_parameters,
)

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "CASCADE",
    "CASCADE_THETA_HEADROOM_DEG",
    "Cascade",
    "CascadeLaw",
    "CascadeStructure",
    "cascade_block",
]

_NON_NEGATIVE = Interval(0.0, None, "left")
_FEEDBACK_INPUTS = ["z_m", "theta_m", "q_m", "u_m", "z", "theta", "q"]

#: The cascade's pitch-command limit is the reference model's plus this [deg] in the tuner.
CASCADE_THETA_HEADROOM_DEG = 5.0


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

    Examples
    --------
    >>> Cascade(kz=-1.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: cascade.kz must be a float in the range [0, inf); ...
    """

    kz: float = param(0.05, _NON_NEGATIVE, "outer proportional gain", "rad/m")
    kiz: float = param(0.005, _NON_NEGATIVE, "outer integral gain", "rad/(m·s)")
    ktheta: float = param(1.0, _NON_NEGATIVE, "inner pitch gain", "rad/rad")
    kq: float = param(1.0, _NON_NEGATIVE, "inner pitch-rate gain", "rad·s/rad")
    theta_limit_deg: float = param(
        25.0, Interval(0.0, 90.0, "neither"), "pitch-command limit", "deg"
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "cascade")


def cascade_block(gains: Cascade, ts: float) -> ct.NonlinearIOSystem:
    """The cascade's feedback with its pitch-command limit and anti-windup.

    Inputs ``z_m, theta_m, q_m, u_m`` (the reference), ``z, theta, q`` (fed back)
    and ``delta_cmd`` (the saturated command, for the anti-windup); output ``u``;
    state ``I`` (the depth-error integral ``I_{k−1}``).

    Examples
    --------
    >>> blk = cascade_block(Cascade(kz=0.1, kiz=0.0, ktheta=2.0, kq=1.0), 0.02)
    >>> # 1 m below the model: θ_c = 0.1 rad, u = 2·0.1
    >>> round(float(blk.output(0.0, [0.0], [1.0, 0, 0, 0, 0, 0, 0, 0])[0]), 12)
    0.2
    """
    import control as ct

    g = gains
    theta_lim = math.radians(g.theta_limit_deg)

    def command(x: Any, u: Any) -> tuple[float, float, float]:
        z_m, theta_m, q_m, u_m, z, theta, q = u[:7]
        e = z_m - z
        raw = theta_m + g.kz * e + g.kiz * (x[0] + e * ts)
        theta_c = min(max(raw, -theta_lim), theta_lim)
        cmd = u_m + g.ktheta * (theta_c - theta) + g.kq * (q_m - q)
        return float(cmd), float(e), float(raw - theta_c)

    def update(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        cmd, e, theta_clip = command(x, u)
        clipped = theta_clip != 0.0 or u[7] != cmd
        return np.array([x[0] if clipped else x[0] + e * ts])

    def output(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        return np.array([command(x, u)[0]])

    return ct.nlsys(
        update, output, inputs=[*_FEEDBACK_INPUTS, "delta_cmd"], outputs=["u"], states=["I"],
        dt=ts, name="cascade",
    )  # fmt: skip


class CascadeLaw(ModelFollowingLaw):
    """The cascade of one design: its gains and its shaped reference, built once."""

    structure = "cascade"
    inputs = CONTROL_LAW_INPUTS
    feedback_inputs: ClassVar[list[str]] = _FEEDBACK_INPUTS

    def __init__(self, ctx: LawContext, gains: Cascade, reference: ShapedReference) -> None:
        super().__init__(ctx, gains, reference)
        self.gains = gains

    def feedback_block(self) -> ct.NonlinearIOSystem:
        """:func:`cascade_block` of the design's gains."""
        return cascade_block(self.gains, self.ts)

    def export_step(self, w: StepWriter, signals: LawSignals) -> tuple[Any, Any]:
        """The ``reference`` and ``cascade`` blocks' step (:func:`cascade_block`), in order."""
        g = self.gains
        xm, u_m = self.reference.export_step(w, signals.z_ref)
        kz = w.const("KZ", g.kz, "rad/m", "outer proportional gain (cascade.kz)")
        kiz = w.const("KIZ", g.kiz, "rad/(m·s)", "outer integral gain (cascade.kiz)")
        ktheta = w.const("KTHETA", g.ktheta, "rad/rad", "inner pitch gain (cascade.ktheta)")
        kq = w.const("KQ", g.kq, "rad·s/rad", "inner pitch-rate gain (cascade.kq)")
        ts = w.const("TS", self.ts, "s", "sampling time (scenario.ts)")
        theta_lim = w.const("THETA_LIMIT", math.radians(g.theta_limit_deg), "rad",
                            "pitch-command limit (cascade.theta_limit_deg)")  # fmt: skip
        lim = w.const("U_LIMIT", self.u_limit, "rad", "command limit (controller.u_limit_deg)")
        integral = w.state("cascade_I", "m·s", "depth-error integral I_{k-1}")
        e = w.let("e", xm[0] - signals.z)
        raw = w.let("theta_raw", xm[1] + kz * e + kiz * (integral + e * ts))
        theta_c = w.let("theta_c", w.clip(raw, theta_lim))
        u = w.let("u", u_m + ktheta * (theta_c - signals.theta) + kq * (xm[2] - signals.q))
        d = w.let("delta_cmd", w.clip(u, lim))
        # conditional integration: held while the pitch command or the rudder is clipped
        clipped = w.or_(w.ne(raw - theta_c, 0.0), w.ne(d, u))
        w.update("cascade_I", w.select(clipped, integral, integral + e * ts))
        return u, d

    def feedback_ss(self) -> ct.StateSpace:
        """The feedback block's linear part (no limit active); state ``I``.

        With the reference model's states it makes :meth:`law_ss`, whose poles are the
        model's Bessel poles, ``z_ref_prev``'s 0 and the integral's 1.
        """
        import control as ct

        g, ts = self.gains, self.ts
        gain = g.ktheta * (g.kz + g.kiz * ts)
        B = ts * np.array([[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0]])
        C = np.array([[g.ktheta * g.kiz]])
        D = np.array([[gain, g.ktheta, g.kq, 1.0, -gain, -g.ktheta, -g.kq]])
        return ct.ss([[1.0]], B, C, D, dt=ts, inputs=_FEEDBACK_INPUTS, outputs=["u"],
                     states=["I"], name="cascade")  # fmt: skip

    def continuous_feedback(self) -> ct.StateSpace:
        """The feedback in continuous time, from the fed-back ``[z, theta, q]`` to ``u``.

        ``u = −ktheta·(kz + kiz/s)·z − ktheta·θ − kq·q`` (reference at rest, no limit
        active): the law the discrete cascade samples. State ``I`` (``İ = −z``).
        """
        import control as ct

        g = self.gains
        return ct.ss([[0.0]], [[-1.0, 0.0, 0.0]], [[g.ktheta * g.kiz]],
                     [[-g.ktheta * g.kz, -g.ktheta, -g.kq]], inputs=["z", "theta", "q"],
                     outputs=["u"], states=["I"], name="cascade_continuous")  # fmt: skip

    def parameters(self) -> dict[str, Any]:
        g, ref = self.gains, self.reference
        return {
            "structure": "cascade", "kz": g.kz, "kiz": g.kiz, "ktheta": g.ktheta, "kq": g.kq,
            "theta_limit_deg": g.theta_limit_deg,
        } | model_following_parameters(self.ctx, ref)  # fmt: skip


class CascadeStructure(ModelFollowingStructure):
    """Outer depth PI → limited pitch command → inner pitch PD, on a shaped reference.

    Its search: ``kz``, ``kiz``, ``ktheta``, ``kq`` (log) and the shaped reference's; the
    pitch-command limit is :data:`CASCADE_THETA_HEADROOM_DEG` above the reference's.
    """

    name = "cascade"
    title = "cascade (depth PI → pitch command → pitch PD) on a shaped reference"
    sections: ClassVar[dict[str, type]] = {"reference": ReferenceModel, "cascade": Cascade}
    section = "cascade"
    law_class = CascadeLaw
    gain_search = (
        ("log10:cascade.kz", -3.0, 0.0),
        ("log10:cascade.kiz", -5.0, -1.0),
        ("log10:cascade.ktheta", -1.3, 1.3),
        ("log10:cascade.kq", -1.3, 1.3),
    )

    def apply_gains(self, config: Any, values: Mapping[str, float]) -> Cascade:
        return replace(
            config.cascade, kz=values["cascade.kz"], kiz=values["cascade.kiz"],
            ktheta=values["cascade.ktheta"], kq=values["cascade.kq"],
            theta_limit_deg=min(
                config.reference.theta_limit_deg + CASCADE_THETA_HEADROOM_DEG, 89.0
            ),
        )  # fmt: skip


#: The structure the registry lists.
CASCADE = CascadeStructure()
