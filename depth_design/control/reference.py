"""The shaped state reference of the two-degree-of-freedom designs (``[reference]``).

The cascade and the LQI do not feed the raw reference step into their feedback:
a 10 m error fed straight into a state feedback saturates the rudder and
limit-cycles like the paper's loop. Instead the reference drives a copy of the
vehicle model (the filter's discrete model ``A_m, B_m``) flown by a saturated
state feedback, and the real loop tracks that model's state ``x_m`` and command
``u_m``. Nominally, with no disturbance and no noise, the real vehicle then
flies exactly the model's trajectory; the feedback only corrects the
differences, so its gains are chosen for margins and disturbance rejection,
and the model decides how a step is flown.

The model's feedback, per sample ``k``::

    θ_c = clip(Δz_ref,k/(ts·u0) + kz_m·(z_ref,k − z_m,k), ±theta_limit)
    u_m = clip(K1·(θ_c − θ_m) − K2·q_m − K3·δ_m, ±u_fraction·u_limit)
    x_m,k+1 = A_m x_m,k + B_m u_m

with ``K = [K0, K1, K2, K3]`` from :func:`control.place` putting the poles of
``A_m − B_m K`` at the Bessel pattern of :func:`reference_poles`, and
``kz_m = K0/K1``: unsaturated, ``u_m = −K (x_m − [z_ref, 0, 0, 0]) + K1·θ_ff``.
Written this way the feedback has a pitch command to limit: a large step is
flown at the pitch limit and brought in along the linear model's well-damped
approach. ``θ_ff = Δz_ref/(ts·u0)`` is the pitch a reference moving at
``Δz_ref/ts`` needs (``dz/dt = u0·θ``), so a slow reference such as the paper's
sine is followed with little lag; on a step it is one sample at the pitch
limit. ``Δz_ref,0 = 0``.

:class:`ReferenceModel` holds the parameters; :class:`ShapedReference` is the
model built once for a design (its gain, its python-control block and state
space, and its step written once, :meth:`ShapedReference.export_step`, the part of
the law's step the exported controller and the compiled batch engine run). What the
two model-following designs share besides — the constants the batch engine gives
each run (:meth:`ModelFollowingStructure.run_constants`) and the part of the tuner's
search that shapes the reference (:data:`REFERENCE_SEARCH`) — is here too.

Examples
--------
>>> import numpy as np
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> model = discretize(vehicle_ss(Vehicle()), 0.02, "euler")
>>> ref = ShapedReference(ReferenceModel(), model, u0=10.0, u_limit=np.radians(20))
>>> bool(ref.K[1] > 0), ref.K.shape
(True, (4,))
>>> law = ref.ss()
>>> law.input_labels, law.output_labels[-1], law.nstates
(['z_ref'], 'u_m', 5)
>>> bool(np.isclose(law.dcgain()[0, 0], 1.0))  # z_m follows a constant z_ref
True
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..core.errors import ConfigError
from ..core.params import param
from ..core.validation import Interval, validate_dataclass
from ..model.discretization import DiscreteModel
from .base import (
    STATE_LAW_INPUTS,
    ControlLaw,
    ControlStructure,
    LawContext,
    SearchSpace,
    StepWriter,
    laws_of,
    relabel,
    saturation_block,
)

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "REFERENCE_OUTPUTS",
    "REFERENCE_SEARCH",
    "ModelFollowingLaw",
    "ModelFollowingStructure",
    "ReferenceModel",
    "ShapedReference",
    "apply_reference_search",
    "model_following_parameters",
    "reference_poles",
    "shaped_reference",
]

#: Outputs of the reference model: its state and its command.
REFERENCE_OUTPUTS = ["z_m", "theta_m", "q_m", "delta_m", "u_m"]
_STATES = ["z_m", "theta_m", "q_m", "delta_m", "z_ref_prev"]


@dataclass(frozen=True)
class ReferenceModel:
    """Shaped state reference of the cascade and the LQI (``[reference]``).

    A copy of the filter's discrete vehicle model, flown by a state feedback
    whose closed-loop poles are a 4th-order Bessel pattern
    (:func:`scipy.signal.besselap`, ``norm="phase"``) scaled to
    ``bandwidth_rad_s`` and mapped by ``z = exp(s·ts)``; the feedback is written
    as a cascade so that its pitch command can be limited, and its command is
    limited to a fraction of the rudder limit so that the real loop keeps
    authority for its own corrections.

    Attributes
    ----------
    bandwidth_rad_s : float
        Scale ``ω_m`` of the model's Bessel poles [rad/s].
    theta_limit_deg : float
        Limit on the model's pitch command [deg], in (0, 90).
    u_fraction : float
        Fraction of ``controller.u_limit_deg`` the model's command may use, in (0, 1].
    """

    bandwidth_rad_s: float = param(3.0, Interval(0.05, 20.0), "Bessel-pole scale", "rad/s")
    theta_limit_deg: float = param(
        20.0, Interval(0.0, 90.0, "neither"), "limit on the model's pitch command", "deg"
    )
    u_fraction: float = param(
        0.6, Interval(0.0, 1.0, "right"), "share of the rudder limit the model uses"
    )

    def __post_init__(self) -> None:
        validate_dataclass(self, "reference")


def reference_poles(bandwidth_rad_s: float, ts: float) -> np.ndarray:
    """The model's discrete closed-loop poles: ``exp(ω_m·p·ts)`` of the 4th-order Bessel poles.

    ``p`` are :func:`scipy.signal.besselap` poles (``norm="phase"``), ``ω_m`` the bandwidth.

    Examples
    --------
    >>> import numpy as np
    >>> p = reference_poles(1.0, 0.02)
    >>> bool(np.all(np.abs(p) < 1)), len(p)
    (True, 4)
    """
    import scipy.signal

    _, p, _ = scipy.signal.besselap(4, norm="phase")
    return np.exp(np.asarray(p) * bandwidth_rad_s * ts)


class ShapedReference:
    """The shaped reference of one design, built once: its gain, block and state space.

    Parameters
    ----------
    params : ReferenceModel
        The ``[reference]`` section.
    model : DiscreteModel
        The filter's discrete model, which the reference flies a copy of.
    u0 : float
        The vehicle's speed [m/s] (the feed-forward pitch ``Δz_ref/(ts·u0)``).
    u_limit : float
        The rudder limit [rad]; the model may use ``u_fraction`` of it.

    Attributes
    ----------
    K : ndarray, shape (4,)
        ``[K0, K1, K2, K3]`` placing the model's poles (:func:`control.place`).
    poles : ndarray, shape (4,)
        Those poles (:func:`reference_poles`).
    """

    def __init__(
        self, params: ReferenceModel, model: DiscreteModel, u0: float, u_limit: float
    ) -> None:
        import control as ct

        self.params = params
        self.model = model
        self.ts = model.dt
        self.u0 = float(u0)
        self.poles = reference_poles(params.bandwidth_rad_s, self.ts)
        self.K = np.asarray(ct.place(model.A, model.B, self.poles)).reshape(4)
        self.theta_limit = math.radians(params.theta_limit_deg)
        self.u_fraction = params.u_fraction
        self.u_limit = params.u_fraction * u_limit

    @property
    def kz(self) -> float:
        """``kz_m = K0/K1``, the gain of the model's limited pitch-command form.

        Raises
        ------
        ConfigError
            When ``K1 ≤ 0``: the feedback cannot then be written with a pitch
            command (it happens for bandwidths well below the vehicle's pitch mode,
            or for a coarse ``ts``).
        """
        K = self.K
        if not K[1] > 0:
            raise ConfigError(
                "reference.bandwidth_rad_s must give the model a positive pitch gain K1; "
                f"got {self.params.bandwidth_rad_s!r} (K1 = {K[1]:.3g} at ts = "
                f"{self.ts:g} s)"
            )
        return float(K[0] / K[1])

    def block(self) -> ct.NonlinearIOSystem:
        """The reference model with its two limits as a discrete python-control system.

        Input ``z_ref``; outputs :data:`REFERENCE_OUTPUTS` (``x_m`` and ``u_m`` at step k);
        states ``z_m, theta_m, q_m, delta_m, z_ref_prev, primed`` (all zero at k = 0;
        ``primed`` makes ``Δz_ref,0 = 0``).
        """
        import control as ct

        A, B = self.model.A, self.model.B[:, 0]
        ts, u0 = self.ts, self.u0
        K, kz = self.K, self.kz
        theta_lim, u_lim = self.theta_limit, self.u_limit

        def command(x: Any, z_ref: float) -> float:
            theta_ff = x[5] * (z_ref - x[4]) / (ts * u0)
            theta_c = min(max(theta_ff + kz * (z_ref - x[0]), -theta_lim), theta_lim)
            u = K[1] * (theta_c - x[1]) - K[2] * x[2] - K[3] * x[3]
            return float(min(max(u, -u_lim), u_lim))

        def update(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
            xm = A @ x[:4] + B * command(x, u[0])
            return np.concatenate([xm, [u[0], 1.0]])

        def output(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
            return np.array([x[0], x[1], x[2], x[3], command(x, u[0])])

        return ct.nlsys(
            update, output, inputs=["z_ref"], outputs=REFERENCE_OUTPUTS,
            states=[*_STATES, "primed"], dt=ts, name="reference",
        )  # fmt: skip

    def export_step(self, w: StepWriter, z_ref: Any) -> tuple[list[Any], Any]:
        """The ``reference`` block's step (:meth:`block`) for the exported controller.

        Returns the model's state ``x_m,k`` (four expressions) and its command ``u_m,k``;
        the model's update ``x_m,k+1 = A_m x_m,k + B_m u_m,k`` is given to ``w``.
        """
        A = w.matrix("REF_A", self.model.A, "", "the model's state matrix (the filter's A_d)")
        B = w.matrix(
            "REF_B", self.model.B[:, 0], "", "the model's input matrix (the filter's B_d)"
        )
        K = w.matrix("REF_K", self.K, "", "the model's feedback [K0, K1, K2, K3] (control.place)")
        kz = w.const("REF_KZ", self.kz, "rad/m", "the model's pitch-command gain K0/K1")
        ts_u0 = w.const("REF_TS_U0", self.ts * self.u0, "m", "ts·u0, of the feed-forward pitch")
        theta_lim = w.const("REF_THETA_LIMIT", self.theta_limit, "rad",
                            "the model's pitch-command limit (reference.theta_limit_deg)",
                            )  # fmt: skip
        u_lim = w.const("REF_U_LIMIT", self.u_limit, "rad",
                        "the model's command limit (reference.u_fraction · u_limit)")  # fmt: skip
        names = ("ref_z_m", "ref_theta_m", "ref_q_m", "ref_delta_m")
        units = ("m", "rad", "rad/s", "rad")
        xm = [
            w.state(n, u, "the shaped reference's state")
            for n, u in zip(names, units, strict=True)
        ]
        prev = w.state("ref_z_ref_prev", "m", "the previous reference z_ref,k-1")
        primed = w.state("ref_primed", "1", "0 before the first step, then 1 (Δz_ref,0 = 0)")
        theta_ff = w.let("ref_theta_ff", primed * (z_ref - prev) / ts_u0)
        theta_c = w.let("ref_theta_c", w.clip(theta_ff + kz * (z_ref - xm[0]), theta_lim))
        u_m = w.let("u_m", w.clip(K[1] * (theta_c - xm[1]) - K[2] * xm[2] - K[3] * xm[3], u_lim))
        for i, name in enumerate(names):
            w.update(name, A[i][0] * xm[0] + A[i][1] * xm[1] + A[i][2] * xm[2] + A[i][3] * xm[3]
                     + B[i] * u_m)  # fmt: skip
        w.update("ref_z_ref_prev", z_ref)
        w.update("ref_primed", 1.0)
        return xm, u_m

    def ss(self) -> ct.StateSpace:
        """The reference model without its limits (and primed) as a discrete state space.

        Input ``z_ref``; outputs :data:`REFERENCE_OUTPUTS`; states
        ``z_m, theta_m, q_m, delta_m, z_ref_prev``.
        """
        import control as ct

        A, B = self.model.A, self.model.B
        ts, u0 = self.ts, self.u0
        K = self.K
        # u_m = -K x_m - c·z_ref_prev + (K0 + c)·z_ref, c = K1/(ts·u0)
        c = K[1] / (ts * u0)
        Cu = np.concatenate([-K, [-c]]).reshape(1, 5)
        Du = np.array([[K[0] + c]])
        Aref = np.zeros((5, 5))
        Aref[:4, :] = np.hstack([A, np.zeros((4, 1))]) + B @ Cu
        Bref = np.zeros((5, 1))
        Bref[:4] = B @ Du
        Bref[4, 0] = 1.0
        Cref = np.vstack([np.eye(4, 5), Cu])
        Dref = np.vstack([np.zeros((4, 1)), Du])
        return ct.ss(
            Aref, Bref, Cref, Dref, dt=ts, inputs=["z_ref"], outputs=REFERENCE_OUTPUTS,
            states=_STATES, name="reference",
        )  # fmt: skip


# --------------------------------------------------------------------------- shared by the
# model-following designs (the cascade, the LQI)


class ModelFollowingLaw(ControlLaw):
    """What the laws of the model-following designs share: their shaped reference, the
    check that it can run, how the design is named, and how the law is put together from
    the reference and the structure's feedback.

    A structure writes its feedback three ways: :meth:`feedback_block` as the loop runs
    it, :meth:`feedback_ss` its linear part and :meth:`continuous_feedback` the law it
    samples; the saturated controller, its linear part and its continuous loop are
    assembled from them here, in the same way for every model-following design.

    Attributes
    ----------
    reference : ShapedReference
        The design's shaped reference.
    feedback_inputs : list of str
        Inputs of the feedback: the reference outputs it uses (among
        :data:`REFERENCE_OUTPUTS`), then the fed-back signals.
    """

    reference: ShapedReference
    feedback_inputs: ClassVar[list[str]]

    def __init__(self, ctx: LawContext, params: Any, reference: ShapedReference) -> None:
        self.ctx = ctx
        self.params = params
        self.reference = reference
        self.ts = ctx.ts
        self.u_limit = ctx.u_limit

    def validate(self) -> None:
        """The shaped reference must have its pitch-command form (``K1 > 0``)."""
        self.reference.kz  # noqa: B018 - raises ConfigError when K1 ≤ 0

    def summary(self) -> str:
        return f"structure {self.structure} ([{self.structure}], [reference])"

    def sentence(self) -> str:
        return f"structure {self.structure!r} ([{self.structure}])"

    def heading(self) -> str:
        return f"{self.structure} design"

    @abstractmethod
    def feedback_block(self) -> ct.NonlinearIOSystem:
        """The feedback with its limits and anti-windup, as the loop runs it: inputs
        :attr:`feedback_inputs` and ``delta_cmd`` (the saturated command), output ``u``."""

    @abstractmethod
    def feedback_ss(self) -> ct.StateSpace:
        """The feedback's linear part (no limit active): inputs :attr:`feedback_inputs`,
        output ``u``."""

    @abstractmethod
    def continuous_feedback(self) -> ct.StateSpace:
        """The feedback in continuous time (reference at rest, no limit active), from the
        fed-back signals to ``u``: the law the discrete feedback samples."""

    def controller(self) -> ct.InterconnectedSystem:
        """The saturated law with its shaped state reference, as the loop runs it: the
        reference's block, :meth:`feedback_block` and the saturation.

        Inputs :attr:`inputs`; outputs ``delta_cmd`` (saturated) and ``u`` (before
        saturation); all states zero at k = 0.
        """
        import control as ct

        ts = self.ts
        blocks = [self.reference.block(), self.feedback_block(),
                  saturation_block(self.u_limit, ts)]  # fmt: skip
        return ct.interconnect(
            blocks, inplist=self.inputs, outlist=["delta_cmd", "u"], inputs=self.inputs,
            outputs=["delta_cmd", "u"], dt=ts, name=f"depth_{self.structure}",
            ignore_outputs=self._unused_reference_outputs(),
        )  # fmt: skip

    def law_ss(self) -> ct.StateSpace:
        """The law's linear part: the reference model and :meth:`feedback_ss`, no limits.

        Inputs :attr:`inputs`; output ``u``; states ``z_m, theta_m, q_m, delta_m,
        z_ref_prev`` (the reference model), then the feedback's.
        """
        import control as ct

        ts, name = self.ts, f"{self.structure}_law"
        ref, feedback = self.reference.ss(), self.feedback_ss()
        sys = ct.interconnect(
            [ref, feedback], inplist=self.inputs, outlist=["u"], inputs=self.inputs,
            outputs=["u"], dt=ts, name=name, ignore_outputs=self._unused_reference_outputs(),
        )  # fmt: skip
        states = [*ref.state_labels, *feedback.state_labels]
        return relabel(sys, dt=ts, inputs=self.inputs, outputs=["u"], states=states, name=name)

    def continuous_loop(self, plant: ct.StateSpace, depth: ct.TransferFunction) -> ct.LTI:
        """``L(s) = −K(s)·P(s)``, ``K`` the :meth:`continuous_feedback`, broken at the plant
        input (input ``delta_cmd``, output ``u_return``); ``P`` is the continuous plant from
        ``delta_cmd`` to what the law feeds back: ``[z, θ, q]``, or the whole state for a
        law on :data:`~.base.STATE_LAW_INPUTS`."""
        import control as ct

        K = self.continuous_feedback()
        if self.inputs == STATE_LAW_INPUTS:
            n = plant.nstates
            P = ct.ss(plant.A, plant.B[:, :1], np.eye(n), np.zeros((n, 1)))
        else:
            P = ct.ss(plant.A, plant.B[:, :1], plant.C, plant.D[:, :1])
        L = -(K * P)
        return ct.ss(L.A, L.B, L.C, L.D, inputs=["delta_cmd"], outputs=["u_return"],
                     name="L_continuous")  # fmt: skip

    def _unused_reference_outputs(self) -> list[str]:
        """The reference's outputs the feedback does not take (left unconnected)."""
        return [o for o in REFERENCE_OUTPUTS if o not in self.feedback_inputs]


#: The reference model's parameters and the filter's actuator noise, searched by the tuner
#: for every model-following design (log10 of ``kalman.q_diag[3]``). The pitch limit goes
#: up to 40°: within 30° no shaped reference settles a 20 m step in the 6 s the tuner asks
#: (it reaches 6.00 s only at the corner bandwidth ≈ 2.69 rad/s, ``u_fraction`` 0.9), while
#: 35–40° leave a region (e.g. 2.5 rad/s: 5.3–5.6 s, 1.9 % overshoot over 0.2–20 m).
REFERENCE_SEARCH = (
    ("reference.bandwidth_rad_s", 1.0, 5.0),
    ("reference.theta_limit_deg", 5.0, 40.0),
    ("reference.u_fraction", 0.3, 0.9),
    ("log10:kalman.q_diag[3]", -6.0, -1.0),
)


def apply_reference_search(config: Any, structure: str, values: Mapping[str, float]) -> Any:
    """``config`` with ``structure`` selected and the values of :data:`REFERENCE_SEARCH`
    written into ``[reference]`` and ``kalman.q_diag[3]``.

    Raising ``q_diag[3]`` is loop transfer recovery at the plant input
    (``Q + q²·B Bᵀ``; with Euler, ``B_d`` has only the ``δ_act`` entry), which
    trades smoothness of the estimates for margins.
    """
    c = replace(config.controller, structure=structure)
    if not values:
        return replace(config, controller=c)
    ref = replace(
        config.reference,
        bandwidth_rad_s=values["reference.bandwidth_rad_s"],
        theta_limit_deg=values["reference.theta_limit_deg"],
        u_fraction=values["reference.u_fraction"],
    )
    q = list(config.kalman.q_diag)
    q[3] = values["kalman.q_diag[3]"]
    kal = replace(config.kalman, q_diag=tuple(q))
    return replace(config, controller=c, reference=ref, kalman=kal)


def shaped_reference(ctx: LawContext) -> ShapedReference:
    """The design's shaped reference: the previous law's when it was built from the same
    parameters, filter model, speed and limit (:attr:`LawContext.previous`), else a new one."""
    prev = getattr(ctx.previous, "reference", None)
    params = ctx.sections["reference"]
    if (
        isinstance(prev, ShapedReference)
        and prev.params == params
        and prev.model is ctx.filter_model
        and prev.u0 == float(ctx.vehicle.u0)
        and prev.u_limit == params.u_fraction * ctx.u_limit
    ):
        return prev
    return ShapedReference(params, ctx.filter_model, ctx.vehicle.u0, ctx.u_limit)


class ModelFollowingStructure(ControlStructure):
    """What the model-following structures share: the shaped reference (``[reference]``)
    and its part of the search; each declares its own section, law and gains.

    Attributes
    ----------
    section : str
        The structure's own section (its gains or weights).
    law_class : type
        Its :class:`ModelFollowingLaw`, built as ``law_class(ctx, gains, reference)``.
    gain_search : tuple of (name, lower, upper)
        The search over its own section, before :data:`REFERENCE_SEARCH`.
    """

    section: ClassVar[str]
    law_class: ClassVar[type[ModelFollowingLaw]]
    gain_search: ClassVar[tuple[tuple[str, float, float], ...]]

    def build(self, ctx: LawContext) -> ModelFollowingLaw:
        return self.law_class(ctx, ctx.sections[self.section], shaped_reference(ctx))

    def run_constants(
        self, laws: Sequence[ControlLaw], gains: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The command limits of ``gains`` (the rudder's, and the model's ``u_fraction``
        of it) and each run's filter model ``A``, ``B``, which its reference flies."""
        laws_ = laws_of(laws, self.law_class)
        u_limit = np.asarray(gains, dtype=float)[:, 3]
        fractions = np.array([law.reference.u_fraction for law in laws_])
        return {
            "REF_A": np.asarray(A, dtype=float), "REF_B": np.asarray(B, dtype=float),
            "REF_U_LIMIT": fractions * u_limit, "U_LIMIT": u_limit,
        }  # fmt: skip

    def search_space(self) -> SearchSpace:
        """Its own gains' search, then the shaped reference's (:data:`REFERENCE_SEARCH`)."""
        return SearchSpace.of(self.name, (*self.gain_search, *REFERENCE_SEARCH))

    def apply(self, config: Any, values: Mapping[str, float]) -> Any:
        out = apply_reference_search(config, self.name, values)
        if not values:
            return out
        return replace(out, **{self.section: self.apply_gains(out, values)})

    @abstractmethod
    def apply_gains(self, config: Any, values: Mapping[str, float]) -> Any:
        """The structure's own section of ``config`` with the searched ``values`` written in
        (``config`` has the reference's values already)."""


def model_following_parameters(ctx: LawContext, ref: ShapedReference) -> dict[str, Any]:
    """What a model-following design's parameters add to its law's own gains: the shaped
    reference (with its placed gain ``K``), the filter's ``q_diag`` and the command limit."""
    p = ref.params
    return {
        "reference": {
            "bandwidth_rad_s": p.bandwidth_rad_s, "theta_limit_deg": p.theta_limit_deg,
            "u_fraction": p.u_fraction, "K": [float(k) for k in ref.K],
        },
        "kalman_q_diag": list(ctx.sections["kalman"].q_diag),
        "u_limit_deg": ctx.sections["controller"].u_limit_deg,
    }  # fmt: skip
