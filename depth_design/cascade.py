"""The cascade: outer depth PI commanding pitch, inner pitch loop on ``θ̂``, ``q̂`` rate feedback.

A python-control :class:`~control.InterconnectedSystem` (``dt = ts``) of three blocks:

``reference``
    the shaped state reference :func:`~depth_design.reference.reference_block`
    (``x_m``, ``u_m`` from ``z_ref``), the design's second degree of freedom;
``cascade``
    the feedback of :class:`~depth_design.structures.Cascade`::

        e     = z_m − ẑ
        θ_c   = clip(θ_m + kz·e + kiz·(I + e·ts), ±theta_limit)     (pitch-command limit)
        u     = u_m + ktheta·(θ_c − θ̂) + kq·(q_m − q̂)

    with the depth-error integral ``I`` (state ``I_{k−1}``) taking ``e·ts`` only
    while neither ``θ_c`` nor the rudder command is clipped (conditional
    integration, the paper's anti-windup);
``saturation``
    ``delta_cmd = clip(u, ±u_limit)`` (:func:`~depth_design.controller.saturation_block`),
    fed back to ``cascade`` for its anti-windup.

:func:`cascade_law_ss` is its linear part (no limit active) from
``[z_ref, z, theta, q]`` to ``u``, the law the analysis closes with the filter.

Examples
--------
>>> from depth_design import Config
>>> ctrl = cascade_controller(Config())
>>> ctrl.input_labels, ctrl.output_labels
(['z_ref', 'z', 'theta', 'q'], ['delta_cmd', 'u'])
>>> law = cascade_law_ss(Config())
>>> law.input_labels, law.nstates
(['z_ref', 'z', 'theta', 'q'], 6)
"""

from __future__ import annotations

import math
from typing import Any

import control as ct
import numpy as np

from .config import Config
from .controller import CONTROL_LAW_INPUTS, saturation_block
from .reference import REFERENCE_OUTPUTS, reference_block, reference_ss

__all__ = ["cascade_block", "cascade_continuous_feedback", "cascade_controller", "cascade_law_ss"]

_FEEDBACK_INPUTS = ["z_m", "theta_m", "q_m", "u_m", "z", "theta", "q"]


def cascade_block(config: Config) -> ct.NonlinearIOSystem:
    """The cascade's feedback with its pitch-command limit and anti-windup.

    Inputs ``z_m, theta_m, q_m, u_m`` (the reference), ``z, theta, q`` (fed back)
    and ``delta_cmd`` (the saturated command, for the anti-windup); output ``u``;
    state ``I`` (the depth-error integral ``I_{k−1}``).

    Examples
    --------
    >>> from depth_design import Config
    >>> from depth_design.structures import Cascade
    >>> blk = cascade_block(Config(cascade=Cascade(kz=0.1, kiz=0.0, ktheta=2.0, kq=1.0)))
    >>> # 1 m below the model: θ_c = 0.1 rad, u = 2·0.1
    >>> round(float(blk.output(0.0, [0.0], [1.0, 0, 0, 0, 0, 0, 0, 0])[0]), 12)
    0.2
    """
    g = config.cascade
    ts = config.scenario.ts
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


def cascade_controller(config: Config) -> ct.InterconnectedSystem:
    """The saturated cascade with its shaped state reference, as the loop runs it.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``z_ref, z, theta, q``; outputs ``delta_cmd`` (saturated) and ``u``
        (before saturation); all states zero at k = 0.
    """
    ts = config.scenario.ts
    blocks = [reference_block(config), cascade_block(config),
              saturation_block(config.controller.u_limit, ts)]  # fmt: skip
    return ct.interconnect(
        blocks, inplist=CONTROL_LAW_INPUTS, outlist=["delta_cmd", "u"],
        inputs=CONTROL_LAW_INPUTS, outputs=["delta_cmd", "u"], dt=ts, name="depth_cascade",
        ignore_outputs=["delta_m"],
    )  # fmt: skip


def _feedback_ss(config: Config) -> ct.StateSpace:
    """The feedback block's linear part (no limit active); state ``I``."""
    g = config.cascade
    ts = config.scenario.ts
    gain = g.ktheta * (g.kz + g.kiz * ts)
    B = ts * np.array([[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0]])
    C = np.array([[g.ktheta * g.kiz]])
    D = np.array([[gain, g.ktheta, g.kq, 1.0, -gain, -g.ktheta, -g.kq]])
    return ct.ss([[1.0]], B, C, D, dt=ts, inputs=_FEEDBACK_INPUTS, outputs=["u"],
                 states=["I"], name="cascade")  # fmt: skip


def cascade_law_ss(config: Config) -> ct.StateSpace:
    """The cascade's linear part (reference model and feedback, no limits) as a state space.

    Inputs ``z_ref, z, theta, q``; output ``u``; states
    ``z_m, theta_m, q_m, delta_m, z_ref_prev`` (the reference model) and ``I``.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> law = cascade_law_ss(Config())
    >>> from depth_design.reference import reference_poles
    >>> poles = np.linalg.eigvals(law.A)  # the model's Bessel poles, z_ref_prev and I
    >>> expected = np.concatenate([reference_poles(Config()), [0.0, 1.0]])
    >>> bool(np.allclose(np.sort_complex(poles), np.sort_complex(expected)))
    True
    """
    ts = config.scenario.ts
    ref = reference_ss(config)
    fb = _feedback_ss(config)
    sys = ct.interconnect(
        [ref, fb], inplist=CONTROL_LAW_INPUTS, outlist=["u"], inputs=CONTROL_LAW_INPUTS,
        outputs=["u"], dt=ts, name="cascade_law",
        ignore_outputs=[o for o in REFERENCE_OUTPUTS if o not in _FEEDBACK_INPUTS],
    )  # fmt: skip
    states = [*ref.state_labels, "I"]
    return ct.ss(sys.A, sys.B, sys.C, sys.D, dt=ts, inputs=CONTROL_LAW_INPUTS, outputs=["u"],
                 states=states, name="cascade_law")  # fmt: skip


def cascade_continuous_feedback(config: Config) -> ct.StateSpace:
    """The cascade's feedback in continuous time, from the fed-back ``[z, theta, q]`` to ``u``.

    ``u = −ktheta·(kz + kiz/s)·z − ktheta·θ − kq·q`` (reference at rest, no limit
    active): the law the discrete cascade samples, for the continuous loop
    ``L(s) = −K(s)·P(s)`` broken at the plant input. State ``I`` (``İ = −z``).

    Examples
    --------
    >>> from depth_design import Config
    >>> from depth_design.structures import Cascade
    >>> K = cascade_continuous_feedback(Config(cascade=Cascade(kz=0.1, kiz=0.0, ktheta=2.0)))
    >>> K.D.tolist()
    [[-0.2, -2.0, -1.0]]
    """
    g = config.cascade
    return ct.ss([[0.0]], [[-1.0, 0.0, 0.0]], [[g.ktheta * g.kiz]],
                 [[-g.ktheta * g.kz, -g.ktheta, -g.kq]], inputs=["z", "theta", "q"],
                 outputs=["u"], states=["I"], name="cascade_continuous")  # fmt: skip
