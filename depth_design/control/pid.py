"""The paper's depth PID, eq. (11), with saturation and conditional-integration anti-windup.

Its parameters are the gains of ``[controller]`` (``kp``, ``ki``, ``kd``), the
section every structure shares for its command limit and feedback choice.

The controller the reference loop runs is an :class:`control.InterconnectedSystem`
(``dt = ts``) of three blocks:

``error``
    summing junction, ``e = z_ref − z``;
``pid``
    discrete PID with states ``I`` (the integral ``I_{k−1}``), ``e_prev``
    (``e_{k−1}``) and ``primed`` (0 at the first sample, then 1, so that
    ``D_0 = 0``, i.e. ``e_{−1} = e_0``); output ``u = kp·e + ki·(I + e·ts) + kd·D``;
``saturation``
    static nonlinearity ``delta_cmd = clip(u, −u_limit, u_limit)``.

The saturated command is fed back into the ``pid`` block, whose state update
implements the paper's anti-windup (NOTES 8): when ``delta_cmd ≠ u`` the step's
``e·ts`` is not added to the integral (conditional integration).
:func:`pid_law_ss` is its linear part, :meth:`PidLaw.export_step` its step written once
(the exported controller's and, run by run, the compiled batch engine's), and
:class:`Pid` the structure the registry lists.

Examples
--------
>>> from depth_design.control.settings import Controller
>>> pid = pid_controller(Controller(), ts=0.02)
>>> pid.input_labels, pid.output_labels, pid.state_labels
(['z_ref', 'z'], ['delta_cmd', 'u'], ['pid_I', 'pid_e_prev', 'pid_primed'])
>>> x = initial_state(pid)
>>> float(pid.output(0.0, x, [1.0, 0.0])[1])  # kp·1 + ki·0.02
1.208
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..core.validation import HasAttributes, Interval, checked
from .base import (
    CONTROL_LAW_INPUTS,
    ControlLaw,
    ControlStructure,
    LawContext,
    LawSignals,
    SearchSpace,
    StepWriter,
    initial_state,
    saturation_block,
)

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "PID",
    "Pid",
    "PidLaw",
    "initial_state",
    "pid_controller",
    "pid_law_ss",
]

_GAINS = HasAttributes(("kp", "ki", "kd", "u_limit_deg"), "a Controller")
_POSITIVE = Interval(0.0, None, "neither")


def _pid_block(kp: float, ki: float, kd: float, ts: float) -> ct.NonlinearIOSystem:
    import control as ct

    def command(x: Any, e: float) -> float:
        integral, e_prev, primed = x[0], x[1], x[2]
        derivative = primed * (e - e_prev) / ts
        return float(kp * e + ki * (integral + e * ts) + kd * derivative)

    def update(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        e, delta_cmd = u[0], u[1]
        clipped = delta_cmd != command(x, e)
        integral = x[0] if clipped else x[0] + e * ts
        return np.array([integral, e, 1.0])

    def output(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        return np.array([command(x, u[0])])

    return ct.nlsys(
        update,
        output,
        inputs=["e", "delta_cmd"],
        outputs=["u"],
        states=["I", "e_prev", "primed"],
        dt=ts,
        name="pid",
    )


@checked(gains=_GAINS, ts=_POSITIVE)
def pid_controller(gains: Any, ts: float) -> ct.InterconnectedSystem:
    """Build the saturated PID with anti-windup as a discrete interconnection.

    Parameters
    ----------
    gains : Controller
        Gains and command limit (``u_limit_deg``).
    ts : float
        Sampling time [s].

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``z_ref, z``; outputs ``delta_cmd`` (saturated) and ``u`` (before
        saturation); states ``pid_I, pid_e_prev, pid_primed``, all zero at the
        start (:func:`~depth_design.control.base.initial_state`).
    """
    import control as ct

    error = ct.summing_junction(inputs=["z_ref", "-z"], output="e", dt=ts, name="error")
    pid = _pid_block(gains.kp, gains.ki, gains.kd, ts)
    sat = saturation_block(math.radians(gains.u_limit_deg), ts)
    return ct.interconnect(
        [error, pid, sat],
        inplist=["z_ref", "z"],
        outlist=["delta_cmd", "u"],
        inputs=["z_ref", "z"],
        outputs=["delta_cmd", "u"],
        dt=ts,
        name="depth_pid",
    )


@checked(gains=_GAINS, ts=_POSITIVE)
def pid_law_ss(gains: Any, ts: float) -> ct.StateSpace:
    """The PID's linear part (no saturation, primed) as a discrete state space.

    Inputs ``z_ref, z, theta, q`` (the last two unused), output ``u``, states
    ``I`` and ``e_prev``; its transfer function from ``e = z_ref − z`` is
    ``kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z)``.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.control.settings import Controller
    >>> law = pid_law_ss(Controller(kp=1.0, ki=0.5, kd=0.2), ts=0.1)
    >>> z = np.exp(0.3j)
    >>> closed = 1.0 + 0.5 * 0.1 * z / (z - 1) + 0.2 * (z - 1) / (0.1 * z)
    >>> bool(np.isclose(law(z)[0, 0], closed))
    True
    """
    import control as ct

    kp, ki, kd = gains.kp, gains.ki, gains.kd
    A = np.array([[1.0, 0.0], [0.0, 0.0]])
    B = np.array([[ts, -ts, 0.0, 0.0], [1.0, -1.0, 0.0, 0.0]])
    C = np.array([[ki, -kd / ts]])
    d = kp + ki * ts + kd / ts
    D = np.array([[d, -d, 0.0, 0.0]])
    return ct.ss(
        A, B, C, D, dt=ts, inputs=CONTROL_LAW_INPUTS, outputs=["u"], states=["I", "e_prev"],
        name="pid_law",
    )  # fmt: skip


class PidLaw(ControlLaw):
    """The PID of one design (``[controller] kp, ki, kd``)."""

    structure = "pid"
    inputs = CONTROL_LAW_INPUTS

    def __init__(self, gains: Any, ts: float) -> None:
        self.gains = gains
        self.kp, self.ki, self.kd = gains.kp, gains.ki, gains.kd
        self.ts = ts
        self.u_limit = math.radians(gains.u_limit_deg)

    def controller(self) -> ct.InterconnectedSystem:
        return pid_controller(self.gains, self.ts)

    def law_ss(self) -> ct.StateSpace:
        return pid_law_ss(self.gains, self.ts)

    def continuous_loop(self, plant: ct.StateSpace, depth: ct.TransferFunction) -> ct.LTI:
        """``L(s) = C(s)·G(s)``, the ideal PID ``C(s) = kp + ki/s + kd·s`` on ``G = depth``:
        a transfer function named ``L_continuous``, input ``e`` (the depth error), output ``z``."""
        import control as ct

        pid = ct.tf([self.kd, self.kp, self.ki], [1.0, 0.0])
        L = pid * depth
        return ct.tf(L.num, L.den, name="L_continuous", inputs="e", outputs="z")

    def error_law(self) -> tuple[ct.TransferFunction, ct.StateSpace]:
        """``C(s) = kp + ki/s + kd·s`` and ``C(z) = kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z)``."""
        import control as ct

        return ct.tf([self.kd, self.kp, self.ki], [1.0, 0.0]), self.law_ss()[0, 0]

    def held_integral_ss(self) -> ct.StateSpace:
        """The PID with ``ki = 0``: conditional integration holds the integral while the
        command is clipped, nearly all of a large limit cycle."""
        return pid_law_ss(replace(self.gains, ki=0.0), self.ts)

    def export_step(self, w: StepWriter, signals: LawSignals) -> tuple[Any, Any]:
        """The ``pid`` block's step (:func:`pid_controller`), the same operations in order.

        Examples
        --------
        >>> from depth_design.control.base import written_step
        >>> from depth_design.control.program import KERNEL
        >>> from depth_design.control.settings import Controller
        >>> program, u, d = written_step(PidLaw(Controller(), ts=0.02))
        >>> for name, value in program.lets[:2]:
        ...     print(name, "=", KERNEL.render(value))
        e = (z_ref - fb_z)
        derivative = ((s_pid_primed * (v_e - s_pid_e_prev)) / P.TS[b])
        """
        kp = w.const("KP", self.kp, "rad/m", "proportional gain (controller.kp)")
        ki = w.const("KI", self.ki, "rad/(m·s)", "integral gain (controller.ki)")
        kd = w.const("KD", self.kd, "rad·s/m", "derivative gain (controller.kd)")
        ts = w.const("TS", self.ts, "s", "sampling time (scenario.ts)")
        lim = w.const("U_LIMIT", self.u_limit, "rad", "command limit (controller.u_limit_deg)")
        integral = w.state("pid_I", "m·s", "depth-error integral I_{k-1}")
        e_prev = w.state("pid_e_prev", "m", "previous depth error e_{k-1}")
        primed = w.state("pid_primed", "1", "0 before the first step, then 1 (D_0 = 0)")
        e = w.let("e", signals.z_ref - signals.z)
        derivative = w.let("derivative", primed * (e - e_prev) / ts)
        u = w.let("u", kp * e + ki * (integral + e * ts) + kd * derivative)
        d = w.let("delta_cmd", w.clip(u, lim))
        # conditional integration: the step's e·ts is kept only while the command is not clipped
        w.update("pid_I", w.select(w.ne(d, u), integral, integral + e * ts))
        w.update("pid_e_prev", e)
        w.update("pid_primed", 1.0)
        return u, d

    def summary(self) -> str:
        return f"kp {self.kp:g}, ki {self.ki:g}, kd {self.kd:g}"

    def sentence(self) -> str:
        return f"kp = {self.kp:g}, ki = {self.ki:g}, kd = {self.kd:g}"

    def heading(self) -> str:
        return f"PID kp = {self.kp:g} rad/m, ki = {self.ki:g} rad/(m·s), kd = {self.kd:g} rad·s/m"

    def parameters(self) -> dict[str, Any]:
        return {
            "structure": "pid", "kp": self.kp, "ki": self.ki, "kd": self.kd,
            "u_limit_deg": self.gains.u_limit_deg,
        }  # fmt: skip


_SPACE = (
    ("log10:controller.kp", -3.0, 0.0),
    ("log10:controller.ki", -5.0, -1.0),
    ("log10:controller.kd", -4.0, 0.3),
)


class Pid(ControlStructure):
    """The paper's depth PID on the fed-back depth (gains in ``[controller]``)."""

    name = "pid"
    title = "the paper's depth PID"
    sections: ClassVar[dict[str, type]] = {}
    error_feedback = True
    pid_gains = True

    def build(self, ctx: LawContext) -> PidLaw:
        return PidLaw(ctx.sections["controller"], ctx.ts)

    def run_constants(
        self, laws: Sequence[ControlLaw], gains: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Each run's ``[kp, ki, kd, u_limit]`` row of ``gains`` (a campaign may vary them)."""
        g = np.asarray(gains, dtype=float)
        return {name: g[:, i] for i, name in enumerate(("KP", "KI", "KD", "U_LIMIT"))}

    def search_space(self) -> SearchSpace:
        """``kp``, ``ki``, ``kd`` on log scales."""
        return SearchSpace.of(self.name, _SPACE, popsize=10)

    def apply(self, config: Any, values: Mapping[str, float]) -> Any:
        c = replace(config.controller, structure=self.name)
        if values:
            c = replace(
                c, kp=values["controller.kp"], ki=values["controller.ki"],
                kd=values["controller.kd"],
            )  # fmt: skip
        return replace(config, controller=c)


#: The structure the registry lists.
PID = Pid()
