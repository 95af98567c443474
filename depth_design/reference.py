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

Examples
--------
>>> from depth_design import Config
>>> cfg = Config()
>>> K = reference_gain(cfg)
>>> bool(K[1] > 0), K.shape
(True, (4,))
>>> law = reference_ss(cfg)
>>> law.input_labels, law.output_labels[-1], law.nstates
(['z_ref'], 'u_m', 5)
"""

from __future__ import annotations

import math
from typing import Any

import control as ct
import numpy as np
import scipy.signal

from .config import Config
from .discretization import filter_model
from .errors import ConfigError

__all__ = [
    "REFERENCE_OUTPUTS",
    "pitch_form_gain",
    "reference_block",
    "reference_gain",
    "reference_poles",
    "reference_ss",
]

#: Outputs of the reference model: its state and its command.
REFERENCE_OUTPUTS = ["z_m", "theta_m", "q_m", "delta_m", "u_m"]
_STATES = ["z_m", "theta_m", "q_m", "delta_m", "z_ref_prev"]


def reference_poles(config: Config, bandwidth_rad_s: float | None = None) -> np.ndarray:
    """The model's discrete closed-loop poles: ``exp(ω_m·p·ts)`` of the 4th-order Bessel poles.

    ``p`` are :func:`scipy.signal.besselap` poles (``norm="phase"``), ``ω_m`` the
    ``reference.bandwidth_rad_s`` (or ``bandwidth_rad_s``).

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> p = reference_poles(Config(), 1.0)
    >>> bool(np.all(np.abs(p) < 1)), len(p)
    (True, 4)
    """
    wm = config.reference.bandwidth_rad_s if bandwidth_rad_s is None else bandwidth_rad_s
    _, p, _ = scipy.signal.besselap(4, norm="phase")
    return np.exp(np.asarray(p) * wm * config.scenario.ts)


def reference_gain(config: Config, bandwidth_rad_s: float | None = None) -> np.ndarray:
    """``K = [K0, K1, K2, K3]`` placing the model's poles (:func:`control.place`)."""
    model = filter_model(config)
    K = np.asarray(ct.place(model.A, model.B, reference_poles(config, bandwidth_rad_s)))
    return K.reshape(4)


def pitch_form_gain(config: Config) -> tuple[np.ndarray, float]:
    """:func:`reference_gain` and ``kz_m = K0/K1``, the gains of the model's limited feedback.

    Raises
    ------
    ConfigError
        When ``K1 ≤ 0``: the feedback cannot then be written with a pitch
        command (it happens for bandwidths well below the vehicle's pitch mode,
        or for a coarse ``ts``).
    """
    K = reference_gain(config)
    if not K[1] > 0:
        raise ConfigError(
            "reference.bandwidth_rad_s must give the model a positive pitch gain K1; "
            f"got {config.reference.bandwidth_rad_s!r} (K1 = {K[1]:.3g} at ts = "
            f"{config.scenario.ts:g} s)"
        )
    return K, float(K[0] / K[1])


def _limits(config: Config) -> tuple[float, float]:
    theta_lim = math.radians(config.reference.theta_limit_deg)
    u_lim = config.reference.u_fraction * config.controller.u_limit
    return theta_lim, u_lim


def reference_block(config: Config) -> ct.NonlinearIOSystem:
    """The reference model with its two limits as a discrete python-control system.

    Input ``z_ref``; outputs :data:`REFERENCE_OUTPUTS` (``x_m`` and ``u_m`` at step k);
    states ``z_m, theta_m, q_m, delta_m, z_ref_prev, primed`` (all zero at k = 0;
    ``primed`` makes ``Δz_ref,0 = 0``).

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> ref = reference_block(Config())
    >>> x = np.zeros(ref.nstates)
    >>> bool(ref.output(0.0, x, [10.0])[4] == 0.6 * np.radians(20))  # clipped u_m
    True
    """
    model = filter_model(config)
    A, B = model.A, model.B[:, 0]
    ts, u0 = config.scenario.ts, config.vehicle.u0
    K, kz = pitch_form_gain(config)
    theta_lim, u_lim = _limits(config)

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


def reference_ss(config: Config) -> ct.StateSpace:
    """The reference model without its limits (and primed) as a discrete state space.

    Input ``z_ref``; outputs :data:`REFERENCE_OUTPUTS`; states
    ``z_m, theta_m, q_m, delta_m, z_ref_prev``.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design import Config
    >>> ref = reference_ss(Config())
    >>> bool(np.isclose(ref.dcgain()[0, 0], 1.0))  # z_m follows a constant z_ref
    True
    """
    model = filter_model(config)
    A, B = model.A, model.B
    ts, u0 = config.scenario.ts, config.vehicle.u0
    K = reference_gain(config)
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
