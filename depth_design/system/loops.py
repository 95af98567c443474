"""Loop transfer functions of the depth loop, as named python-control systems.

Every loop ``L`` here is written for **negative** unity feedback: the closed loop
is ``feedback(L, 1)`` and its characteristic equation ``1 + L = 0``.

:func:`continuous_loop`
    For the PID ``L(s) = C(s)·G(s)``, the ideal PID ``C(s) = kp + ki/s + kd·s`` on
    the depth transfer function ``G(s) = z/δ_cmd`` (actuator included); for a
    model-following design the continuous law it samples on the continuous
    plant, broken at the plant input (the structure's law builds it).
:func:`discrete_loop`
    The loop as the simulation runs it when the controller is fed the plant's
    outputs themselves: the plant discretised as the scenario says (or
    ``method``) and the control law exactly as it runs in the time domain; for
    the PID ``L(z) = C(z)·G_d(z)`` with ``C(z) = kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z)``.
:func:`controller_ss`
    The whole linear controller from ``[z_ref, z_meas, theta_meas, q_meas]`` to
    the command ``u`` (before saturation): the steady-state Kalman filter in the
    current form the loop runs (update with ``y_k``, control law on the
    posterior, predict with the command), composed with the control law.
:func:`estimator_loop`
    The loop broken at the plant input with the filter inside it,
    ``L = −K(z)·P(z)``: what actually runs when ``feedback = "estimate"``.

Each function takes the design's :class:`~depth_design.system.models.LoopModels`
(or a :class:`~depth_design.config.config.Config`, whose models it builds once);
:func:`design_loops` builds the three loops of a design on first use and keeps
them with its models.

Examples
--------
>>> import numpy as np
>>> from depth_design.config import Config
>>> L = continuous_loop(Config())
>>> L.name, L.input_labels, L.output_labels
('L_continuous', ['e'], ['z'])
>>> Ld = discrete_loop(Config())
>>> Ld.dt, Ld.nstates
(0.02, 6)
>>> w = 0.5  # rad/s: L(z) is C(z)·G_d(z) at z = exp(jw·ts)
>>> z = np.exp(1j * w * 0.02)
>>> c = 1.2 + 0.4 * 0.02 * z / (z - 1) + 0.35 * (z - 1) / (0.02 * z)
>>> from depth_design.system.models import plant_model
>>> Gd = plant_model(Config()).sys[0, 0]
>>> bool(np.isclose(Ld(z), c * Gd(z)))
True
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from ..config.config import Config
from ..control.base import CONTROL_LAW_INPUTS, STATE_LAW_INPUTS, relabel
from ..core.errors import ConfigError
from ..estimation.kalman import steady_state_kalman_gain
from ..model.vehicle import MEASURED, STATES
from .models import LoopModels, as_models

__all__ = [
    "LOOP_KEYS",
    "MEASUREMENT_INPUTS",
    "STATE_LAW_INPUTS",
    "continuous_loop",
    "controller_ss",
    "design_loop",
    "design_loops",
    "discrete_loop",
    "estimator_loop",
    "open_controller_ss",
    "plant_outputs",
]

#: Inputs of :func:`controller_ss`: the reference and the three measurements.
MEASUREMENT_INPUTS = ["z_ref", "z_meas", "theta_meas", "q_meas"]
#: The loops of a design, in order, by their keys in the analysis and the CI gate.
LOOP_KEYS = ("continuous", "discrete", "estimator_loop")


def continuous_loop(design: Config | LoopModels) -> ct.TransferFunction | ct.StateSpace:
    """The continuous loop: ``L(s) = C(s)·G(s)`` with the ideal PID ``C(s) = kp + ki/s + kd·s``.

    For a model-following structure (``"cascade"``, ``"lqi"``: discrete designs) it
    is the continuous law they sample on the continuous plant, broken at the plant
    input: ``L(s) = −K(s)·P(s)``, a state space with input ``delta_cmd`` and output
    ``u_return``.

    Parameters
    ----------
    design : Config or LoopModels
        The design (its vehicle and its law).

    Returns
    -------
    control.TransferFunction or control.StateSpace
        Named ``L_continuous``; for the PID, input ``e`` (the depth error), output ``z``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> L = continuous_loop(Config())
    >>> L.num[0][0].tolist(), L.den[0][0].tolist()
    ([17.5, 60.0, 20.0], [1.0, 2.8, 2.8, 2.4, 0.0, 0.0])
    """
    m = as_models(design)
    return m.law.continuous_loop(m.plant_ss, m.depth_tf)


def _law(m: LoopModels, law: ct.StateSpace | None) -> ct.StateSpace:
    """The control law (default the design's :meth:`~LoopModels.law_ss`), checked."""
    law = _checked_law(m, law)
    return relabel(law, dt=m.ts, inputs=list(law.input_labels), outputs=["u"], name="law")


def _checked_law(m: LoopModels, law: ct.StateSpace | None = None) -> ct.StateSpace:
    """The control law (default the design's :meth:`~LoopModels.law_ss`), checked to have
    the inputs, the single output and the sampling time a loop needs.

    Raises
    ------
    ConfigError
        On a law of the wrong type, inputs, outputs or sampling time.
    """
    law = m.law_ss() if law is None else law
    ts = m.ts
    if not isinstance(law, ct.StateSpace):
        raise ConfigError(f"law must be a control.StateSpace; got {type(law).__name__}")
    inputs = list(law.input_labels)
    if inputs not in (CONTROL_LAW_INPUTS, STATE_LAW_INPUTS) or law.noutputs != 1:
        raise ConfigError(
            f"law must have inputs {CONTROL_LAW_INPUTS} (or {STATE_LAW_INPUTS}, feeding back "
            f"the actuator angle) and one output; got inputs {inputs} and {law.noutputs} outputs"
        )
    if law.dt is not True and not np.isclose(float(law.dt), ts, rtol=1e-12, atol=0.0):
        raise ConfigError(f"law.dt must equal scenario.ts = {ts!r}; got {law.dt!r}")
    return law


def _uses_actuator(law: ct.StateSpace) -> bool:
    """Whether the law feeds back the actuator angle (inputs :data:`STATE_LAW_INPUTS`)."""
    return list(law.input_labels) == STATE_LAW_INPUTS


def plant_outputs(
    m: LoopModels, method: str | None = None, full_state: bool = False
) -> ct.StateSpace:
    """The discrete plant from ``delta_cmd`` to the measured ``[z, theta, q]``
    (``full_state``: to the whole state, ``delta_act`` included)."""
    sys = m.discrete_plant(method).sys
    if full_state:
        C, D, outputs = np.eye(4), np.zeros((4, 1)), STATES
    else:
        C, D, outputs = sys.C, sys.D[:, :1], MEASURED
    return ct.ss(
        sys.A,
        sys.B[:, :1],
        C,
        D,
        dt=sys.dt,
        inputs=["delta_cmd"],
        outputs=outputs,
        states=STATES,
        name="plant",
    )


def _break_at_input(K_y: ct.StateSpace, P: ct.StateSpace, name: str) -> ct.StateSpace:
    """``L = −K_y·P`` as a named SISO state space (input ``delta_cmd``, output ``u_return``)."""
    L = -(K_y * P)
    return ct.ss(
        L.A, L.B, L.C, L.D, dt=L.dt, inputs=["delta_cmd"], outputs=["u_return"], name=name
    )


def discrete_loop(
    design: Config | LoopModels, method: str | None = None, law: ct.StateSpace | None = None
) -> ct.StateSpace:
    """The discrete depth loop with the law fed the plant's outputs directly (no filter).

    The loop is broken at the plant input, ``L(z) = −K_y(z)·P(z)``, with ``P``
    the discrete plant from ``delta_cmd`` to ``[z, θ, q]`` and ``K_y`` the law's
    transfer from ``[z, θ, q]`` to ``u``. For the PID, which uses the depth only,
    this is the same SISO transfer function as ``C(z)·G_d(z)`` broken at the
    error; as a state space it keeps every state of plant and law, so
    ``feedback(L)`` has the eigenvalues of the loop the simulation runs with
    ``feedback = "truth"`` (``"measurement"`` without noise).

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    method : {"euler", "zoh", "tustin"}, optional
        Discretisation of the plant; default ``scenario.discretization``.
    law : control.StateSpace, optional
        A discrete linear law from ``[z_ref, z, theta, q]`` (and ``delta_act``,
        then fed the true actuator angle) to ``u`` (``dt = ts``); default the
        design's own law.

    Returns
    -------
    control.StateSpace
        Named ``L_discrete``, ``dt = ts``, input ``delta_cmd``, output ``u_return``.

    Raises
    ------
    ConfigError
        On an unknown ``method`` or a law of the wrong shape or sampling time.
    """
    m = as_models(design)
    law_ = _law(m, law)
    full = _uses_actuator(law_)  # the LQI: the true actuator angle is fed back too
    return _break_at_input(law_[:, 1:], plant_outputs(m, method, full), "L_discrete")


def _filter_block(m: LoopModels, with_actuator: bool = False) -> ct.StateSpace:
    """The steady-state filter, current form: inputs ``y``, ``delta_cmd``; output the posterior.

    State ``x̂⁻`` (the prior), ``x̂ = (I − MC) x̂⁻ + M y``, ``x̂⁻⁺ = A x̂ + B δ_cmd``;
    ``with_actuator`` adds the output ``delta_act_hat`` (for a law that feeds it back).
    Built on first use and kept with the models (the loop analysis and both limit-cycle
    predictions of a design use the same one).
    """
    key = f"filter_block:{with_actuator}"
    if key not in m.cache:
        m.cache[key] = _build_filter_block(m, with_actuator)
    return m.cache[key]


def _build_filter_block(m: LoopModels, with_actuator: bool) -> ct.StateSpace:
    model = m.filter_model
    A, B, C = model.A, model.B, model.C
    M, _ = steady_state_kalman_gain(m.config.kalman, model)
    I_MC = np.eye(4) - M @ C
    Af = A @ I_MC
    Bf = np.hstack([A @ M, B])
    n = 4 if with_actuator else 3
    Cf = (I_MC)[:n, :]
    Df = np.hstack([M[:n, :], np.zeros((n, 1))])
    outputs = ["z_hat", "theta_hat", "q_hat", "delta_act_hat"][:n]
    return ct.ss(
        Af,
        Bf,
        Cf,
        Df,
        dt=model.dt,
        inputs=["z_meas", "theta_meas", "q_meas", "delta_cmd"],
        outputs=outputs,
        states=[f"{s}_prior" for s in STATES],
        name="kalman",
    )


def _controller_inputs(m: LoopModels, law: ct.StateSpace) -> list[str]:
    """Inputs of the controller: reference, measurements, and the true actuator angle when
    ``feedback = "truth"`` and the law feeds it back."""
    truth_act = m.config.controller.feedback == "truth" and _uses_actuator(law)
    return [*MEASUREMENT_INPUTS, *(["delta_act"] if truth_act else [])]


def open_controller_ss(
    design: Config | LoopModels, law: ct.StateSpace | None = None
) -> ct.StateSpace:
    """The controller with the filter's command input left open.

    Inputs ``[z_ref, z_meas, theta_meas, q_meas, delta_cmd]`` (the last one the
    command the filter is told was sent), output ``u``. In the loop the filter
    is fed the saturated command; :func:`controller_ss` closes this input with
    ``u`` (the linear loop), the describing-function analysis keeps it open
    (the saturation's output).

    What the law is fed follows ``controller.feedback``: ``"estimate"`` the
    filter's posterior; ``"measurement"`` the measurements (and the filter's
    ``δ̂_act`` if the law uses the actuator angle); ``"truth"`` the plant's
    outputs (and its true ``delta_act``, an extra input before ``delta_cmd``).
    Without a filter in the controller ``delta_cmd`` is not used.

    Parameters
    ----------
    design : Config or LoopModels
        Filter model, Q, R, scenario ``ts`` and ``controller.feedback``.
    law : control.StateSpace, optional
        Linear law from ``[z_ref, z, theta, q]`` (and ``delta_act``) to ``u``;
        default the design's.

    Returns
    -------
    control.StateSpace
        Discrete, ``dt = ts``, named ``controller_open``.
    """
    m = as_models(design)
    law_ = _law(m, law)
    ts = m.ts
    feedback = m.config.controller.feedback
    uses_act = _uses_actuator(law_)
    inputs = [*_controller_inputs(m, law_), "delta_cmd"]
    if feedback == "truth" or (feedback == "measurement" and not uses_act):
        # no filter: the law on the measured (or true) signals, delta_cmd unused
        B = np.hstack([law_.B, np.zeros((law_.nstates, 1))])
        D = np.hstack([law_.D, np.zeros((1, 1))])
        return ct.ss(
            law_.A,
            B,
            law_.C,
            D,
            dt=ts,
            inputs=inputs,
            outputs=["u"],
            states=list(law_.state_labels),
            name="controller_open",
        )
    kf = _filter_block(m, with_actuator=uses_act)
    fed = [*MEASURED, *(["delta_act"] if uses_act else [])]
    if feedback == "estimate":
        connections = [[f"law.{x}", f"kalman.{x}_hat"] for x in fed]
        inplist: list[Any] = [
            "law.z_ref",
            "kalman.z_meas",
            "kalman.theta_meas",
            "kalman.q_meas",
        ]
    else:  # measurement, with the filter's actuator estimate
        connections = [["law.delta_act", "kalman.delta_act_hat"]]
        inplist = ["law.z_ref"] + [[f"law.{x}", f"kalman.{x}_meas"] for x in MEASURED]
    sys = ct.interconnect(
        [kf, law_],
        connections=connections,
        inplist=[*inplist, "kalman.delta_cmd"],
        outlist=["law.u"],
        inputs=inputs,
        outputs=["u"],
        dt=ts,
        check_unused=False,
        name="controller_open",
    )
    return relabel(sys, dt=ts, inputs=inputs, outputs=["u"], name="controller_open")


def controller_ss(design: Config | LoopModels, law: ct.StateSpace | None = None) -> ct.StateSpace:
    """The whole linear controller from the measurements to the command before saturation.

    With ``controller.feedback = "estimate"``: the steady-state Kalman filter
    (:func:`~depth_design.estimation.kalman.steady_state_kalman_gain`) in current
    form, then ``law`` on the posterior ``[ẑ, θ̂, q̂]`` (and ``δ̂_act``), with the
    filter's copy of the command closed inside (``x̂⁻_{k+1} = A x̂_k + B u_k``).
    With ``"measurement"`` or ``"truth"`` the law is fed the measurements directly
    (see :func:`open_controller_ss` for a law that feeds back ``delta_act``).

    Parameters
    ----------
    design : Config or LoopModels
        Filter model, Q, R, scenario ``ts`` and ``controller.feedback``.
    law : control.StateSpace, optional
        Any discrete linear law from ``[z_ref, z, theta, q]`` (or
        :data:`STATE_LAW_INPUTS`) to ``u`` with ``dt = ts``; default the design's.

    Returns
    -------
    control.StateSpace
        Discrete (``dt = ts``), inputs ``[z_ref, z_meas, theta_meas, q_meas]``
        (and ``delta_act``, the true angle, under ``"truth"`` with a law that
        feeds it back), output ``u``, named ``controller``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> K = controller_ss(Config())
    >>> K.input_labels, K.output_labels, K.nstates  # 4 filter + 2 PID states
    (['z_ref', 'z_meas', 'theta_meas', 'q_meas'], ['u'], 6)
    """
    K_open = open_controller_ss(design, law)
    ts = float(K_open.dt)
    n = K_open.ninputs - 1
    # close u -> delta_cmd (the filter's copy of the command); its D from delta_cmd is 0
    A, B, C, D = K_open.A, K_open.B, K_open.C, K_open.D
    b_u, d_u = B[:, n:], D[:, n:]
    if not np.allclose(d_u, 0.0):  # pragma: no cover - the filter's D from delta_cmd is 0
        raise ConfigError("the controller has a direct path from its own command")
    return ct.ss(
        A + b_u @ C,
        B[:, :n] + b_u @ D[:, :n],
        C,
        D[:, :n],
        dt=ts,
        inputs=list(K_open.input_labels[:n]),
        outputs=["u"],
        states=list(K_open.state_labels),
        name="controller",
    )


def estimator_loop(design: Config | LoopModels, law: ct.StateSpace | None = None) -> ct.StateSpace:
    """The loop broken at the plant input with the controller of :func:`controller_ss` in it.

    ``L = −K(z)·P(z)`` with ``P`` the discrete true plant (``vehicle.a2``, the
    scenario's discretisation) from ``delta_cmd`` to ``[z, θ, q]`` (and
    ``delta_act`` when the controller takes the true angle) and ``K`` the
    controller's transfer from those signals to ``u`` (``z_ref = 0``).
    ``feedback(L)`` is the linear part of the loop that runs (plant, filter and
    law states all kept).

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    law : control.StateSpace, optional
        Linear law from ``[z_ref, z, theta, q]`` to ``u``; default the design's.

    Returns
    -------
    control.StateSpace
        SISO, ``dt = ts``, named ``L_estimator``, input ``delta_cmd``, output ``u_return``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> L = estimator_loop(Config())
    >>> L.nstates, L.ninputs, L.noutputs  # plant 4 + filter 4 + PID 2
    (10, 1, 1)
    """
    m = as_models(design)
    K = controller_ss(m, law)
    full = "delta_act" in K.input_labels
    return _break_at_input(K[:, 1:], plant_outputs(m, None, full), "L_estimator")


def design_loops(design: Config | LoopModels) -> dict[str, ct.LTI]:
    """The three loops of :data:`LOOP_KEYS`, each built on first use and kept with the models.

    Examples
    --------
    >>> from depth_design.system.models import build_models
    >>> from depth_design.config import Config
    >>> m = build_models(Config())
    >>> loops = design_loops(m)
    >>> list(loops), design_loops(m)["discrete"] is loops["discrete"]
    (['continuous', 'discrete', 'estimator_loop'], True)
    """
    m = as_models(design)
    return {key: design_loop(m, key) for key in LOOP_KEYS}


_BUILDERS = {
    "continuous": continuous_loop,
    "discrete": discrete_loop,
    "estimator_loop": estimator_loop,
}


def design_loop(design: Config | LoopModels, key: str) -> ct.LTI:
    """One loop of :data:`LOOP_KEYS` of the design, built on first use and kept.

    Raises
    ------
    ConfigError
        On a key that is not a loop.
    """
    if key not in _BUILDERS:
        raise ConfigError(f"loop must be one of {', '.join(map(repr, LOOP_KEYS))}; got {key!r}")
    m = as_models(design)
    name = f"loop:{key}"
    if name not in m.cache:
        m.cache[name] = _BUILDERS[key](m)
    return m.cache[name]
