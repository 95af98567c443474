"""The LQI: state feedback on the filter's whole estimate plus the depth-error integral.

The gain comes from :func:`control.dlqr` on the filter's discrete model
augmented with the integral of the depth error::

    x_a = [z, θ, q, δ_act, ξ],   A_a = [[A, 0], [−ts·e_zᵀ, 1]],   B_a = [B; 0]

with the weights of :class:`~depth_design.structures.Lqi` (:func:`lqi_gain`).
It is applied to the deviations from the shaped state reference
(:mod:`depth_design.reference`), a two-degree-of-freedom design::

    u = u_m − K_x·(x̂ − x_m) − K_ξ·ξ,     ξ_{k+1} = ξ_k + ts·(z_m,k − ẑ_k)

where ``x̂ = [ẑ, θ̂, q̂, δ̂_act]`` is the filter's posterior (``δ̂_act`` included: no
sensor measures the rudder, the filter estimates it). The integral takes its
step only while the rudder command is not clipped (conditional integration, as
the paper's PID).

The controller is a python-control :class:`~control.InterconnectedSystem` of
``reference``, ``lqi`` and ``saturation`` blocks; :func:`lqi_law_ss` is its
linear part from ``[z_ref, z, theta, q, delta_act]`` to ``u``.

Examples
--------
>>> from depth_design import Config
>>> K = lqi_gain(Config())
>>> K.shape, bool(K[4] < 0)  # ξ grows when the vehicle is above the model: more rudder
((5,), True)
>>> lqi_controller(Config()).input_labels
['z_ref', 'z', 'theta', 'q', 'delta_act']
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from .config import Config
from .controller import STATE_LAW_INPUTS, saturation_block
from .discretization import filter_model
from .reference import REFERENCE_OUTPUTS, reference_block, reference_ss

__all__ = [
    "augmented_model",
    "lqi_block",
    "lqi_continuous_feedback",
    "lqi_controller",
    "lqi_gain",
    "lqi_law_ss",
]

_FEEDBACK_INPUTS = [*REFERENCE_OUTPUTS, "z", "theta", "q", "delta_act"]


def augmented_model(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """``A_a`` (5×5) and ``B_a`` (5×1): the filter's model with the depth-error integral.

    Examples
    --------
    >>> from depth_design import Config
    >>> A, B = augmented_model(Config())
    >>> A[4].tolist(), B[:, 0].tolist()
    ([-0.02, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.04, 0.0])
    """
    model = filter_model(config)
    ts = config.scenario.ts
    A = np.zeros((5, 5))
    A[:4, :4] = model.A
    A[4, 0] = -ts
    A[4, 4] = 1.0
    B = np.vstack([model.B, [[0.0]]])
    return A, B


def lqi_gain(config: Config) -> np.ndarray:
    """``K = [K_z, K_θ, K_q, K_δ, K_ξ]`` from :func:`control.dlqr` on :func:`augmented_model`.

    Raises
    ------
    ConfigError
        Never for valid weights; :func:`control.dlqr` raises if the Riccati
        equation has no stabilising solution.
    """
    A, B = augmented_model(config)
    w = config.lqi
    K, _, _ = ct.dlqr(A, B, np.diag(w.q_diag), np.array([[w.r]]))
    return np.asarray(K, dtype=float).reshape(5)


def lqi_block(config: Config) -> ct.NonlinearIOSystem:
    """The LQI feedback with its anti-windup.

    Inputs ``z_m, theta_m, q_m, delta_m, u_m`` (the reference), ``z, theta, q,
    delta_act`` (the estimate) and ``delta_cmd`` (the saturated command); output
    ``u``; state ``xi`` (the integral ``ξ_k``, zero at k = 0).

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> blk = lqi_block(Config())
    >>> K = lqi_gain(Config())
    >>> u = [0, 0, 0, 0, 0, -1.0, 0, 0, 0, 0]  # 1 m above the model
    >>> bool(np.isclose(blk.output(0.0, [0.0], u)[0], K[0]))
    True
    """
    K = lqi_gain(config)
    Kx, Kxi = K[:4], K[4]
    ts = config.scenario.ts

    def command(x: Any, u: Any) -> float:
        return float(u[4] - Kx @ (np.asarray(u[5:9]) - np.asarray(u[0:4])) - Kxi * x[0])

    def update(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        clipped = u[9] != command(x, u)
        return np.array([x[0] if clipped else x[0] + ts * (u[0] - u[5])])

    def output(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        return np.array([command(x, u)])

    return ct.nlsys(
        update, output, inputs=[*_FEEDBACK_INPUTS, "delta_cmd"], outputs=["u"], states=["xi"],
        dt=ts, name="lqi",
    )  # fmt: skip


def lqi_controller(config: Config) -> ct.InterconnectedSystem:
    """The saturated LQI with its shaped state reference, as the loop runs it.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``z_ref, z, theta, q, delta_act``; outputs ``delta_cmd`` (saturated)
        and ``u`` (before saturation); all states zero at k = 0.
    """
    ts = config.scenario.ts
    blocks = [reference_block(config), lqi_block(config),
              saturation_block(config.controller.u_limit, ts)]  # fmt: skip
    return ct.interconnect(
        blocks, inplist=STATE_LAW_INPUTS, outlist=["delta_cmd", "u"],
        inputs=STATE_LAW_INPUTS, outputs=["delta_cmd", "u"], dt=ts, name="depth_lqi",
    )  # fmt: skip


def _feedback_ss(config: Config) -> ct.StateSpace:
    """The feedback block's linear part; state ``xi``."""
    K = lqi_gain(config)
    ts = config.scenario.ts
    B = ts * np.array([[1.0, 0, 0, 0, 0, -1.0, 0, 0, 0]])
    C = np.array([[-K[4]]])
    D = np.concatenate([K[:4], [1.0], -K[:4]]).reshape(1, 9)
    return ct.ss([[1.0]], B, C, D, dt=ts, inputs=_FEEDBACK_INPUTS, outputs=["u"],
                 states=["xi"], name="lqi")  # fmt: skip


def lqi_law_ss(config: Config) -> ct.StateSpace:
    """The LQI's linear part (reference model and feedback, no limits) as a state space.

    Inputs ``z_ref, z, theta, q, delta_act``; output ``u``; states
    ``z_m, theta_m, q_m, delta_m, z_ref_prev`` and ``xi``.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> law = lqi_law_ss(Config())
    >>> law.input_labels[-1], law.nstates
    ('delta_act', 6)
    """
    ts = config.scenario.ts
    ref = reference_ss(config)
    sys = ct.interconnect(
        [ref, _feedback_ss(config)], inplist=STATE_LAW_INPUTS, outlist=["u"],
        inputs=STATE_LAW_INPUTS, outputs=["u"], dt=ts, name="lqi_law",
    )  # fmt: skip
    return ct.ss(sys.A, sys.B, sys.C, sys.D, dt=ts, inputs=STATE_LAW_INPUTS, outputs=["u"],
                 states=[*ref.state_labels, "xi"], name="lqi_law")  # fmt: skip


def lqi_continuous_feedback(config: Config) -> ct.StateSpace:
    """The LQI's feedback in continuous time, from the state ``[z, θ, q, δ_act]`` to ``u``.

    ``u = −K_x·x − K_ξ·ξ`` with ``ξ̇ = −z`` (reference at rest): the law the
    discrete LQI samples (its ``ξ_k`` is the time integral ``Σ ts·e``), for the
    continuous loop broken at the plant input.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> K = lqi_continuous_feedback(Config())
    >>> bool(np.allclose(K.D, -lqi_gain(Config())[:4]))
    True
    """
    K = lqi_gain(config)
    return ct.ss([[0.0]], [[-1.0, 0.0, 0.0, 0.0]], [[-K[4]]], -K[:4].reshape(1, 4),
                 inputs=["z", "theta", "q", "delta_act"], outputs=["u"], states=["xi"],
                 name="lqi_continuous")  # fmt: skip
