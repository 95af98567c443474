"""The loops of :mod:`.loops` as plain arrays: :class:`LoopMatrices` and :func:`loop_matrices`.

A tuner analyses every candidate of every generation (thousands of designs), and
all it needs of a loop is its state-space matrices. Building the discrete and the
estimator loop with python-control (``interconnect``, the series ``K·P``, a named
``StateSpace`` per block) costs about as much as analysing them; the same matrices
are therefore composed here with numpy, from the same pieces and with the same
formulas as :mod:`.loops`:

* the law's linear part, :meth:`~depth_design.system.models.LoopModels.law_ss`
  (inputs ``z_ref`` and the fed-back signals; ``z_ref`` is left out of every loop);
* the discrete plant from ``delta_cmd`` to ``[z, θ, q]`` (to its whole state for a
  law that feeds back the actuator angle), :func:`~.loops.plant_outputs`;
* the steady-state filter in current form, :func:`~.loops._filter_block`:
  ``x̂ = (I − MC) x̂⁻ + M y``, ``x̂⁻⁺ = A x̂ + B δ_cmd``, fed to the law as
  ``controller.feedback`` says and closed with its own command, as
  :func:`~.loops.controller_ss` closes it;
* every loop broken at the plant input, ``L = −K_y·P``.

The continuous loop is the structure's own (its law's ``continuous_loop``): it is
built once per design with python-control and only read here. The tests check that
every loop's frequency response and closed-loop poles are those of
:func:`~.loops.design_loops`.

Examples
--------
>>> import numpy as np
>>> from depth_design.config import Config
>>> from depth_design.system.loops import design_loops
>>> mats = loop_matrices(Config())
>>> [(k, m.A.shape, m.dt) for k, m in mats.items()]
[('continuous', (5, 5), None), ('discrete', (6, 6), 0.02), ('estimator_loop', (10, 10), 0.02)]
>>> L = design_loops(Config())["estimator_loop"]
>>> z = np.exp(0.3j * 0.02)
>>> bool(np.isclose(mats["estimator_loop"].response(z), L(z), rtol=1e-12))
True
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from ..config.config import Config
from ..control.base import STATE_LAW_INPUTS
from ..estimation.kalman import steady_state_kalman_gain
from ..model.discretization import DiscreteModel
from .loops import LOOP_KEYS, _checked_law, design_loop
from .models import LoopModels, as_models

__all__ = ["LoopMatrices", "broken_at_input", "loop_matrices"]


@dataclass(frozen=True, eq=False)
class LoopMatrices:
    """One SISO loop ``L`` (negative unity feedback) as its state-space matrices.

    Attributes
    ----------
    A, B, C, D : ndarray
        ``(n, n)``, ``(n, 1)``, ``(1, n)``, ``(1, 1)``.
    dt : float or None
        Sampling time [s] of a discrete loop; ``None`` for a continuous one.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None

    def response(self, x: complex | np.ndarray) -> np.ndarray:
        """``C (xI − A)⁻¹ B + D`` at the complex points ``x`` (``s`` or ``z``)."""
        xs = np.atleast_1d(np.asarray(x, dtype=complex))
        n = self.A.shape[0]
        M = xs[:, None, None] * np.eye(n) - self.A
        X = np.linalg.solve(M, np.broadcast_to(self.B, (xs.size, n, 1)))
        return ((self.C @ X)[:, 0, 0] + self.D[0, 0]).reshape(np.shape(x))

    def poles(self) -> np.ndarray:
        """The poles of the closed loop ``feedback(L, 1)``: eigenvalues of
        ``A − B C / (1 + D)``."""
        return np.linalg.eigvals(self.A - self.B @ self.C / (1.0 + self.D[0, 0]))

    def ss(self, name: str | None = None) -> ct.StateSpace:
        """The loop as a python-control state space."""
        dt = 0 if self.dt is None else self.dt
        return ct.ss(self.A, self.B, self.C, self.D, dt=dt, name=name)


def loop_matrices(design: Config | LoopModels) -> dict[str, LoopMatrices]:
    """The matrices of the design's three loops (:data:`~.loops.LOOP_KEYS`).

    Parameters
    ----------
    design : Config or LoopModels
        The design (its models are built once when a configuration is given).

    Returns
    -------
    dict of str to LoopMatrices
        ``continuous``, ``discrete``, ``estimator_loop``: the loops of
        :func:`~.loops.design_loops`, whose transfer functions and closed-loop poles
        these matrices have (the states may be ordered otherwise).

    Raises
    ------
    ConfigError
        When the law has the wrong inputs, outputs or sampling time (as the loops do).
    """
    m = as_models(design)
    law = _checked_law(m)
    uses_act = list(law.input_labels) == STATE_LAW_INPUTS
    ts = m.ts
    Ak, Bk, Ck, Dk = (np.asarray(v, dtype=float) for v in (law.A, law.B, law.C, law.D))
    Bkv, Dkv = Bk[:, 1:], Dk[:, 1:]  # the law's fed-back inputs (z_ref at rest)
    # the discrete loop: the law on the plant's own outputs
    discrete = _break_at_input(Ak, Bkv, Ck, Dkv, _plant(m.discrete_plant(None), uses_act), ts)
    feedback = m.config.controller.feedback
    if feedback == "truth" or (feedback == "measurement" and not uses_act):
        estimator = discrete  # no filter in the controller: the same loop
    else:
        AK, BK, CK, DK = _filtered_controller(m, Ak, Bkv, Ck, Dkv, uses_act, feedback)
        estimator = _break_at_input(AK, BK, CK, DK, _plant(m.discrete_plant(None), False), ts)
    out = {"continuous": _continuous(m), "discrete": discrete, "estimator_loop": estimator}
    return {key: out[key] for key in LOOP_KEYS}


def _continuous(m: LoopModels) -> LoopMatrices:
    L = design_loop(m, "continuous")
    if isinstance(L, ct.TransferFunction):
        A, B, C, D = _realisation(np.asarray(L.num[0][0], float), np.asarray(L.den[0][0], float))
    else:
        A, B, C, D = (np.asarray(v, dtype=float) for v in (L.A, L.B, L.C, L.D))
    return LoopMatrices(A, B, C, D, None)


def _realisation(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    """The controllable canonical form of the proper transfer function ``num/den``
    (:func:`scipy.signal.tf2ss`'s)."""
    den = np.trim_zeros(den, "f")
    n = den.size - 1
    a = den / den[0]
    b = np.concatenate([np.zeros(n + 1 - num.size), num]) / den[0]
    A = np.zeros((n, n))
    A[0] = -a[1:]
    A[np.arange(1, n), np.arange(n - 1)] = 1.0
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (b[1:] - b[0] * a[1:]).reshape(1, n)
    return A, B, C, np.array([[b[0]]])


def _plant(model: DiscreteModel, full_state: bool) -> tuple[np.ndarray, ...]:
    """``A, B, C, D`` of :func:`~.loops.plant_outputs`: from ``delta_cmd`` to ``[z, θ, q]``
    or, ``full_state``, to the whole state."""
    sys = model.sys
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)[:, :1]
    if full_state:
        return A, B, np.eye(4), np.zeros((4, 1))
    return A, B, np.asarray(sys.C, dtype=float), np.asarray(sys.D, dtype=float)[:, :1]


def _break_at_input(
    Ak: np.ndarray,
    Bk: np.ndarray,
    Ck: np.ndarray,
    Dk: np.ndarray,
    plant: tuple[np.ndarray, ...],
    ts: float,
) -> LoopMatrices:
    """``L = −K·P``: the series of the plant ``P`` and the controller ``K`` (its inputs the
    plant's outputs), negated, as python-control's ``-(K * P)`` forms it."""
    return LoopMatrices(*broken_at_input(Ak, Bk, Ck, Dk, *plant), ts)


def broken_at_input(
    Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray, Dk: np.ndarray,
    Ap: np.ndarray, Bp: np.ndarray, Cp: np.ndarray, Dp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``A, B, C, D`` of ``L = −K·P`` (states: the plant's, then the controller's), for one
    loop or a stack of them: the arrays' leading axes broadcast (one controller on a stack
    of plants, :mod:`depth_design.analysis.uncertainty`)."""
    arrays = (Ak, Bk, Ck, Dk, Ap, Bp, Cp, Dp)
    lead = np.broadcast_shapes(*(v.shape[:-2] for v in arrays))
    Ak, Bk, Ck, Dk, Ap, Bp, Cp, Dp = (np.broadcast_to(v, lead + v.shape[-2:]) for v in arrays)
    nk, n_p = Ak.shape[-1], Ap.shape[-1]
    A = np.zeros((*lead, n_p + nk, n_p + nk))
    A[..., :n_p, :n_p] = Ap
    A[..., n_p:, :n_p] = Bk @ Cp
    A[..., n_p:, n_p:] = Ak
    B = np.concatenate([Bp, Bk @ Dp], axis=-2)
    C = -np.concatenate([Dk @ Cp, Ck], axis=-1)
    D = -(Dk @ Dp)
    return A, B, C, D


def _filtered_controller(
    m: LoopModels,
    Ak: np.ndarray,
    Bkv: np.ndarray,
    Ckk: np.ndarray,
    Dkv: np.ndarray,
    uses_act: bool,
    feedback: str,
    filter_model: DiscreteModel | None = None,
    gain: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The controller of :func:`~.loops.controller_ss` with its filter, from the
    measurements ``[z, θ, q]`` to ``u`` (``z_ref`` at rest), its command closed.

    ``filter_model`` and its update ``gain`` replace the design's filter when given
    (a filter whose model is off, :mod:`depth_design.analysis.uncertainty`)."""
    model = m.filter_model if filter_model is None else filter_model
    A, B, C = model.A, model.B, model.C
    M = _kalman_gain(m) if gain is None else gain
    n_out = 4 if uses_act else 3
    I_MC = np.eye(4) - M @ C
    # the filter block: state x̂⁻, inputs y and δ_cmd, output x̂ (its D from δ_cmd is 0)
    Af, Bfy, Bfu = A @ I_MC, A @ M, B
    Cf, Dfy = I_MC[:n_out], M[:n_out]
    # what the law is fed: v = Sx·x̂ + Sy·y
    if feedback == "estimate":
        Sx, Sy = np.eye(n_out), np.zeros((n_out, 3))
    else:  # measurement, with the filter's actuator estimate
        Sx = np.zeros((4, 4))
        Sx[3, 3] = 1.0
        Sy = np.vstack([np.eye(3), np.zeros((1, 3))])
    Gx, Gy = Sx @ Cf, Sx @ Dfy + Sy
    nk = Ak.shape[0]
    A_open = np.zeros((4 + nk, 4 + nk))
    A_open[:4, :4] = Af
    A_open[4:, :4] = Bkv @ Gx
    A_open[4:, 4:] = Ak
    B_y = np.vstack([Bfy, Bkv @ Gy])
    B_u = np.vstack([Bfu, np.zeros((nk, 1))])
    C_K = np.hstack([Dkv @ Gx, Ckk])
    D_y = Dkv @ Gy
    # close δ_cmd = u (the filter's copy of the command), as controller_ss does
    return A_open + B_u @ C_K, B_y + B_u @ D_y, C_K, D_y


#: Steady-state filter gains by (filter model, [kalman]): the candidates of a PID search
#: share both, and the gain is a Riccati equation's solution.
_GAINS: OrderedDict[tuple[int, Any], tuple[DiscreteModel, np.ndarray]] = OrderedDict()
_GAINS_KEPT = 16


def _kalman_gain(m: LoopModels) -> np.ndarray:
    """The filter's update gain ``M``, once per filter model and ``[kalman]``
    (:func:`~depth_design.estimation.kalman.steady_state_kalman_gain`)."""
    model, kalman = m.filter_model, m.config.kalman
    key = (id(model), kalman)
    hit = _GAINS.get(key)
    if hit is not None and hit[0] is model:  # the model itself is kept: its id is not reused
        _GAINS.move_to_end(key)
        return hit[1]
    M, _ = steady_state_kalman_gain(kalman, model)
    _GAINS[key] = (model, M)
    while len(_GAINS) > _GAINS_KEPT:
        _GAINS.popitem(last=False)
    return M
