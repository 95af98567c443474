"""The depth PID of eq. (11) as a python-control interconnection with saturation.

The controller is an :class:`control.InterconnectedSystem` (``dt = ts``) of
three blocks:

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

Examples
--------
>>> from depth_design import Config
>>> pid = pid_controller(Config().controller, ts=0.02)
>>> pid.input_labels, pid.output_labels, pid.state_labels
(['z_ref', 'z'], ['delta_cmd', 'u'], ['pid_I', 'pid_e_prev', 'pid_primed'])
>>> x = initial_state(pid)
>>> float(pid.output(0.0, x, [1.0, 0.0])[1])  # kp·1 + ki·0.02
1.208
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from .config import Config, Controller
from .validation import InstanceOf, Interval, checked

__all__ = [
    "CONTROL_LAW_INPUTS",
    "STATE_LAW_INPUTS",
    "build_controller",
    "control_law_ss",
    "initial_state",
    "pid_controller",
    "pid_law_ss",
    "saturation_block",
]

_CONFIG = InstanceOf(Config, "a Config")
_GAINS = InstanceOf(Controller, "a Controller")
_POSITIVE = Interval(0.0, None, "neither")

#: Inputs of every control law's linear part: the reference and the fed-back signals.
CONTROL_LAW_INPUTS = ["z_ref", "z", "theta", "q"]
#: Inputs of a law that also feeds back the actuator angle (the LQI): the filter's estimate.
STATE_LAW_INPUTS = [*CONTROL_LAW_INPUTS, "delta_act"]


@checked(u_limit=_POSITIVE, ts=_POSITIVE, name=InstanceOf(str, "a str"))
def saturation_block(u_limit: float, ts: float, name: str = "saturation") -> ct.NonlinearIOSystem:
    """Static saturation ``clip(u, −u_limit, u_limit)`` as a discrete nonlinear I/O system.

    Examples
    --------
    >>> sat = saturation_block(0.3, 0.1)
    >>> float(sat.output(0.0, [], [1.0])[0]), float(sat.output(0.0, [], [-0.1])[0])
    (0.3, -0.1)
    """

    def out(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        return np.clip(u, -u_limit, u_limit)

    return ct.nlsys(None, out, inputs=["u"], outputs=["delta_cmd"], dt=ts, name=name)


def _pid_block(gains: Controller, ts: float) -> ct.NonlinearIOSystem:
    kp, ki, kd = gains.kp, gains.ki, gains.kd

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
def pid_controller(gains: Controller, ts: float) -> ct.InterconnectedSystem:
    """Build the saturated PID with anti-windup as a discrete interconnection.

    Parameters
    ----------
    gains : Controller
        Gains, command limit (``u_limit_deg``) and feedback choice.
    ts : float
        Sampling time [s].

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``z_ref, z``; outputs ``delta_cmd`` (saturated) and ``u``
        (before saturation); states ``pid_I, pid_e_prev, pid_primed``, all
        zero at the start (:func:`initial_state`).
    """
    error = ct.summing_junction(inputs=["z_ref", "-z"], output="e", dt=ts, name="error")
    pid = _pid_block(gains, ts)
    sat = saturation_block(gains.u_limit, ts)
    return ct.interconnect(
        [error, pid, sat],
        inplist=["z_ref", "z"],
        outlist=["delta_cmd", "u"],
        inputs=["z_ref", "z"],
        outputs=["delta_cmd", "u"],
        dt=ts,
        name="depth_pid",
    )


@checked(controller=InstanceOf(ct.InputOutputSystem, "a control.InputOutputSystem"))
def initial_state(controller: ct.InputOutputSystem) -> np.ndarray:
    """A controller's state at k = 0: all zero (for the PID: ``I_{−1} = 0``, not yet primed)."""
    return np.zeros(controller.nstates)


@checked(gains=_GAINS, ts=_POSITIVE)
def pid_law_ss(gains: Controller, ts: float) -> ct.StateSpace:
    """The PID's linear part (no saturation, primed) as a discrete state space.

    Inputs ``z_ref, z, theta, q`` (the last two unused), output ``u``, states
    ``I`` and ``e_prev``; its transfer function from ``e = z_ref − z`` is
    ``kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z)``.

    Examples
    --------
    >>> import numpy as np
    >>> law = pid_law_ss(Controller(kp=1.0, ki=0.5, kd=0.2), ts=0.1)
    >>> z = np.exp(0.3j)
    >>> closed = 1.0 + 0.5 * 0.1 * z / (z - 1) + 0.2 * (z - 1) / (0.1 * z)
    >>> bool(np.isclose(law(z)[0, 0], closed))
    True
    """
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


@checked(config=_CONFIG)
def build_controller(config: Config) -> ct.InputOutputSystem:
    """The controller the loop runs for ``config``: inputs among ``z_ref, z, theta, q``
    (and ``delta_act`` for the LQI), outputs ``delta_cmd`` (saturated) and ``u`` (before
    saturation); ``controller.structure`` chooses the PID, the cascade
    (:func:`~depth_design.cascade.cascade_controller`) or the LQI
    (:func:`~depth_design.lqi.lqi_controller`)."""
    structure = config.controller.structure
    if structure == "cascade":
        from .cascade import cascade_controller

        return cascade_controller(config)
    if structure == "lqi":
        from .lqi import lqi_controller

        return lqi_controller(config)
    return pid_controller(config.controller, config.scenario.ts)


@checked(config=_CONFIG)
def control_law_ss(config: Config) -> ct.StateSpace:
    """The linear part of :func:`build_controller` (no saturation) as a discrete state space
    from ``z_ref, z, theta, q`` (the fed-back signals; :data:`STATE_LAW_INPUTS`, with
    ``delta_act``, for the LQI) to ``u``."""
    structure = config.controller.structure
    if structure == "cascade":
        from .cascade import cascade_law_ss

        return cascade_law_ss(config)
    if structure == "lqi":
        from .lqi import lqi_law_ss

        return lqi_law_ss(config)
    return pid_law_ss(config.controller, config.scenario.ts)
