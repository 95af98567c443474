"""The LQI: state feedback on the filter's whole estimate plus the depth-error integral.

Its parameters are the weights of ``[lqi]`` (:class:`Lqi`) and the shaped
reference of ``[reference]`` (:mod:`.reference`). The gain comes from
:func:`control.dlqr` on the filter's discrete model augmented with the integral
of the depth error::

    x_a = [z, θ, q, δ_act, ξ],   A_a = [[A, 0], [−ts·e_zᵀ, 1]],   B_a = [B; 0]

(:func:`augmented_model`, :func:`lqi_gain`). It is applied to the deviations
from the shaped state reference, a two-degree-of-freedom design::

    u = u_m − K_x·(x̂ − x_m) − K_ξ·ξ,     ξ_{k+1} = ξ_k + ts·(z_m,k − ẑ_k)

where ``x̂ = [ẑ, θ̂, q̂, δ̂_act]`` is the filter's posterior (``δ̂_act`` included: no
sensor measures the rudder, the filter estimates it). The integral takes its
step only while the rudder command is not clipped (conditional integration, as
the paper's PID).

The controller the reference loop runs is a python-control
:class:`~control.InterconnectedSystem` of ``reference``, ``lqi`` and
``saturation`` blocks; :meth:`LqiLaw.law_ss` is its linear part from
``[z_ref, z, theta, q, delta_act]`` to ``u``, and :meth:`LqiLaw.export_step` its step
written once (the exported controller's and, run by run, the compiled batch engine's).

Examples
--------
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> model = discretize(vehicle_ss(Vehicle()), 0.02, "euler")
>>> A, B = augmented_model(model)
>>> A[4].tolist(), B[:, 0].tolist()
([-0.02, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.04, 0.0])
>>> K = lqi_gain(model, Lqi())
>>> K.shape, bool(K[4] < 0)  # ξ grows when the vehicle is above the model: more rudder
((5,), True)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..core.params import param
from ..core.validation import Interval, Optional, Vector, validate_dataclass
from ..model.discretization import DiscreteModel
from .base import STATE_LAW_INPUTS, LawContext, LawSignals, StepWriter
from .reference import (
    REFERENCE_OUTPUTS,
    ModelFollowingLaw,
    ModelFollowingStructure,
    ReferenceModel,
    ShapedReference,
    model_following_parameters,
)

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "LQI",
    "Lqi",
    "LqiLaw",
    "LqiStructure",
    "augmented_model",
    "lqi_block",
    "lqi_gain",
]

_NON_NEGATIVE = Interval(0.0, None, "left")
_FEEDBACK_INPUTS = [*REFERENCE_OUTPUTS, "z", "theta", "q", "delta_act"]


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
    K : tuple of 5 floats or None
        An explicit gain ``[K_z, K_θ, K_q, K_δ, K_ξ]`` used instead of the one ``dlqr``
        computes from the weights (a gain-scheduled LQI frozen at one speed, whose gain is
        interpolated between design points: :mod:`depth_design.scheduling`); ``None``
        (the default): the gain is computed from the weights.

    Examples
    --------
    >>> Lqi().q_diag
    (1.0, 1.0, 1.0, 0.0, 1.0)
    """

    q_diag: tuple[float, ...] = param(
        (1.0, 1.0, 1.0, 0.0, 1.0), Vector(5, _NON_NEGATIVE), "state weights", "1/state²"
    )
    r: float = param(100.0, Interval(0.0, None, "neither"), "command weight", "1/rad²")
    K: tuple[float, ...] | None = param(
        None, Optional(Vector(5)), "explicit gain, used instead of dlqr's (unset: dlqr)", ""
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "lqi")


def augmented_model(model: DiscreteModel) -> tuple[np.ndarray, np.ndarray]:
    """``A_a`` (5×5) and ``B_a`` (5×1): the filter's model with the depth-error integral."""
    ts = model.dt
    A = np.zeros((5, 5))
    A[:4, :4] = model.A
    A[4, 0] = -ts
    A[4, 4] = 1.0
    B = np.vstack([model.B, [[0.0]]])
    return A, B


def lqi_gain(model: DiscreteModel, weights: Lqi) -> np.ndarray:
    """``K = [K_z, K_θ, K_q, K_δ, K_ξ]`` from :func:`control.dlqr` on :func:`augmented_model`
    (or ``weights.K`` itself when it is set: an explicit gain).

    Raises
    ------
    ValueError
        From :func:`control.dlqr` when the Riccati equation has no stabilising
        solution (never for valid weights on this model).
    """
    import control as ct

    if weights.K is not None:
        return np.array(weights.K, dtype=float)
    A, B = augmented_model(model)
    K, _, _ = ct.dlqr(A, B, np.diag(weights.q_diag), np.array([[weights.r]]))
    return np.asarray(K, dtype=float).reshape(5)


def lqi_block(K: np.ndarray, ts: float) -> ct.NonlinearIOSystem:
    """The LQI feedback with its anti-windup, for the gain ``K`` of :func:`lqi_gain`.

    Inputs ``z_m, theta_m, q_m, delta_m, u_m`` (the reference), ``z, theta, q,
    delta_act`` (the estimate) and ``delta_cmd`` (the saturated command); output
    ``u``; state ``xi`` (the integral ``ξ_k``, zero at k = 0).

    Examples
    --------
    >>> import numpy as np
    >>> K = np.array([0.5, 1.0, 0.2, 0.1, -0.05])
    >>> blk = lqi_block(K, 0.02)
    >>> u = [0, 0, 0, 0, 0, -1.0, 0, 0, 0, 0]  # 1 m above the model
    >>> bool(np.isclose(blk.output(0.0, [0.0], u)[0], K[0]))
    True
    """
    import control as ct

    Kx, Kxi = K[:4], K[4]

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


class LqiLaw(ModelFollowingLaw):
    """The LQI of one design: its gain (from ``dlqr``) and its shaped reference, built once.

    Attributes
    ----------
    K : ndarray, shape (5,)
        ``[K_z, K_θ, K_q, K_δ, K_ξ]`` (:func:`lqi_gain`).
    """

    structure = "lqi"
    inputs = STATE_LAW_INPUTS
    feedback_inputs: ClassVar[list[str]] = _FEEDBACK_INPUTS

    def __init__(self, ctx: LawContext, weights: Lqi, reference: ShapedReference) -> None:
        super().__init__(ctx, weights, reference)
        self.weights = weights
        prev = ctx.previous
        if (
            isinstance(prev, LqiLaw)
            and prev.weights == weights
            and prev.ctx.filter_model is ctx.filter_model
        ):
            self.K: np.ndarray = prev.K  # the same weights on the same model: the same gain
        else:
            self.K = lqi_gain(ctx.filter_model, weights)

    def feedback_block(self) -> ct.NonlinearIOSystem:
        """:func:`lqi_block` of the design's gain."""
        return lqi_block(self.K, self.ts)

    def export_step(self, w: StepWriter, signals: LawSignals) -> tuple[Any, Any]:
        """The ``reference`` and ``lqi`` blocks' step (:func:`lqi_block`), in order."""
        xm, u_m = self.reference.export_step(w, signals.z_ref)
        K = w.matrix("LQI_K", self.K, "", "[K_z, K_theta, K_q, K_delta, K_xi] (control.dlqr)")
        ts = w.const("TS", self.ts, "s", "sampling time (scenario.ts)")
        lim = w.const("U_LIMIT", self.u_limit, "rad", "command limit (controller.u_limit_deg)")
        xi = w.state("lqi_xi", "m·s", "depth-error integral xi_k")
        fed = (signals.z, signals.theta, signals.q, signals.delta_act)
        dev = [
            w.let(f"dev_{n}", f - m)
            for n, f, m in zip(("z", "theta", "q", "delta"), fed, xm, strict=True)
        ]
        feedback = w.let("feedback", K[0] * dev[0] + K[1] * dev[1] + K[2] * dev[2] + K[3] * dev[3])
        u = w.let("u", u_m - feedback - K[4] * xi)
        d = w.let("delta_cmd", w.clip(u, lim))
        # conditional integration: the integral is held while the command is clipped
        w.update("lqi_xi", w.select(w.ne(d, u), xi, xi + ts * (xm[0] - signals.z)))
        return u, d

    def feedback_ss(self) -> ct.StateSpace:
        """The feedback block's linear part; state ``xi``."""
        import control as ct

        K, ts = self.K, self.ts
        B = ts * np.array([[1.0, 0, 0, 0, 0, -1.0, 0, 0, 0]])
        C = np.array([[-K[4]]])
        D = np.concatenate([K[:4], [1.0], -K[:4]]).reshape(1, 9)
        return ct.ss([[1.0]], B, C, D, dt=ts, inputs=_FEEDBACK_INPUTS, outputs=["u"],
                     states=["xi"], name="lqi")  # fmt: skip

    def continuous_feedback(self) -> ct.StateSpace:
        """The feedback in continuous time, from the state ``[z, θ, q, δ_act]`` to ``u``.

        ``u = −K_x·x − K_ξ·ξ`` with ``ξ̇ = −z`` (reference at rest): the law the
        discrete LQI samples (its ``ξ_k`` is the time integral ``Σ ts·e``).
        """
        import control as ct

        K = self.K
        return ct.ss([[0.0]], [[-1.0, 0.0, 0.0, 0.0]], [[-K[4]]], -K[:4].reshape(1, 4),
                     inputs=["z", "theta", "q", "delta_act"], outputs=["u"], states=["xi"],
                     name="lqi_continuous")  # fmt: skip

    def parameters(self) -> dict[str, Any]:
        w = self.weights
        return {
            "structure": "lqi", "q_diag": list(w.q_diag), "r": w.r,
            "K": [float(k) for k in self.K],
        } | model_following_parameters(self.ctx, self.reference)  # fmt: skip


class LqiStructure(ModelFollowingStructure):
    """State feedback on the filter's whole estimate and the depth-error integral.

    Its search: the five state weights (log; ``r = 1``: only the ratios matter) and the
    shaped reference's.
    """

    name = "lqi"
    title = "LQI (dlqr on the filter's model with the depth-error integral) on a shaped reference"
    sections: ClassVar[dict[str, type]] = {"reference": ReferenceModel, "lqi": Lqi}
    feeds_back_actuator = True
    section = "lqi"
    law_class = LqiLaw
    gain_search = (
        ("log10:lqi.q_diag[0]", -3.0, 3.0),
        ("log10:lqi.q_diag[1]", -3.0, 3.0),
        ("log10:lqi.q_diag[2]", -3.0, 3.0),
        ("log10:lqi.q_diag[3]", -4.0, 2.0),
        ("log10:lqi.q_diag[4]", -3.0, 3.0),
    )

    def apply_gains(self, config: Any, values: Mapping[str, float]) -> Lqi:
        w = tuple(values[f"lqi.q_diag[{i}]"] for i in range(5))
        return replace(config.lqi, q_diag=w, r=1.0, K=None)  # the gain from the weights


#: The structure the registry lists.
LQI = LqiStructure()
