"""The Kalman filter of eqs. (13)–(20) (``[kalman]``), built on filterpy.

:class:`Kalman` holds the filter's settings. :func:`kalman_filter` returns a
:class:`filterpy.kalman.KalmanFilter` set up from the filter's discrete model
(``F = A_d,est``, ``B = B_d,est`` for ``delta_cmd``, ``H = C``, ``Q``, ``R``, prior
``x0``, ``P0``). filterpy's ``update`` uses the Joseph form
``P = (I−KH) P (I−KH)ᵀ + K R Kᵀ``, which keeps ``P`` symmetric positive definite
under round-off where eq. (20)'s ``(I−KH) P`` does not. :func:`update_filter`
is one step's update under the sensor faults of :mod:`depth_design.model.faults`
(a missing measurement, the NIS gate), and :func:`steady_state_kalman_gain` the
converged gain the loop analysis uses.

Examples
--------
>>> import numpy as np
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> model = discretize(vehicle_ss(Vehicle()), 0.02, "euler")
>>> kf = kalman_filter(Kalman(), model)
>>> kf.F.shape, kf.H.shape, kf.B.shape
((4, 4), (3, 4), (4, 1))
>>> kf.update(np.array([0.1, 0.0, 0.0]))
>>> round(float(kf.x[0, 0]), 6)  # depth estimate after one measurement of 0.1 m
0.099960
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..core.params import param
from ..core.validation import (
    Array,
    Flag,
    InstanceOf,
    Interval,
    OptionalInterval,
    Vector,
    checked,
    validate_dataclass,
)
from ..model.discretization import DiscreteModel
from ..model.faults import MISSING, REJECTED, UPDATED

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter

__all__ = ["Kalman", "kalman_filter", "steady_state_kalman_gain", "update_filter"]

_POSITIVE = Interval(0.0, None, "neither")


@dataclass(frozen=True)
class Kalman:
    """Discrete Kalman filter of eqs. (13)–(20).

    Attributes
    ----------
    q_diag : tuple of 4 floats
        Diagonal of the process-noise covariance ``Q`` (z, θ, q, δ_act) [m², rad², rad²/s², rad²].
    r_diag : tuple of 3 floats
        Diagonal of the measurement-noise covariance ``R`` (z, θ, q) [m², rad², rad²/s²].
    p0_diag : tuple of 4 floats
        Diagonal of the initial covariance ``P0`` (not given by the paper, NOTES 9).
    x0 : tuple of 4 floats
        Initial estimate (the prior at k = 0) [m, rad, rad/s, rad].
    a2_est : float or None
        Restoring coefficient of the filter's model [1/s²]; ``None`` uses the
        vehicle's ``a2`` (NOTES 3).
    """

    q_diag: tuple[float, ...] = param(
        (1e-4, 1e-5, 1e-5, 1e-6), Vector(4, _POSITIVE), "diagonal of Q", "state units²"
    )
    r_diag: tuple[float, ...] = param(
        (0.02**2, math.radians(0.5) ** 2, 0.01**2),
        Vector(3, _POSITIVE),
        "diagonal of R",
        "m², rad², rad²/s²",
    )
    p0_diag: tuple[float, ...] = param(
        (1.0, 0.01, 0.01, 0.01), Vector(4, _POSITIVE), "diagonal of P0", "state units²"
    )
    x0: tuple[float, ...] = param((0.0, 0.0, 0.0, 0.0), Vector(4, Interval()), "initial estimate")
    a2_est: float | None = param(None, OptionalInterval(), "a2 of the filter's model", "1/s²")

    def __post_init__(self) -> None:
        validate_dataclass(self, "kalman")


_KALMAN = InstanceOf(Kalman, "a Kalman section")
_MODEL = InstanceOf(DiscreteModel, "a DiscreteModel")


@checked(kalman=_KALMAN, model=_MODEL)
def kalman_filter(kalman: Kalman, model: DiscreteModel) -> KalmanFilter:
    """A filterpy ``KalmanFilter`` for the depth loop, holding the prior at k = 0.

    Parameters
    ----------
    kalman : Kalman
        Q, R, P0 and the prior mean x0.
    model : DiscreteModel
        The filter's discrete model (the vehicle with ``a2 = a2_est``).

    Returns
    -------
    filterpy.kalman.KalmanFilter
        With ``dim_x = 4``, ``dim_z = 3``, ``dim_u = 1``; call ``update(y)`` then
        ``predict(u=delta_cmd)`` each step.
    """
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=4, dim_z=3, dim_u=1)
    kf.F = model.A.copy()
    kf.B = model.B.copy()
    kf.H = model.C.copy()
    kf.Q = np.diag(kalman.q_diag)
    kf.R = np.diag(kalman.r_diag)
    kf.P = np.diag(kalman.p0_diag)
    kf.x = np.array(kalman.x0, dtype=float).reshape(4, 1)
    return kf


@checked(
    kf=InstanceOf("filterpy.kalman.KalmanFilter", "a filterpy KalmanFilter"),
    y=Array((3,), finite=False),
    nis_gate=OptionalInterval(0.0, None, "neither"),
    force=Flag(),
)
def update_filter(
    kf: KalmanFilter, y: np.ndarray, nis_gate: float | None, force: bool = False
) -> tuple[int, np.ndarray, float]:
    """Update filterpy's ``kf`` with ``y`` when it is finite and passes the gate.

    ``force``: take a finite ``y`` whatever its NIS (the gate's re-acquisition).

    Returns
    -------
    status : int
        :data:`UPDATED`, :data:`MISSING` or :data:`REJECTED`.
    innovation : ndarray, shape (3,)
        ``y − H x̂⁻`` (NaN when missing).
    nis : float
        ``rᵀ S⁻¹ r`` (NaN when missing).
    """
    if not np.all(np.isfinite(y)):
        return MISSING, np.full(3, np.nan), math.nan
    if nis_gate is not None and not force:
        # The gate needs the innovation before the update; filterpy computes it
        # only inside update(), so form r and S here (eqs. 15-16).
        r = y - (kf.H @ kf.x)[:, 0]
        S = kf.H @ kf.P @ kf.H.T + kf.R
        nis = float(r @ np.linalg.solve(S, r))
        if not nis <= nis_gate:
            return REJECTED, r, nis
    kf.update(y.reshape(3, 1))
    innovation = kf.y[:, 0]
    return UPDATED, innovation.copy(), float(innovation @ kf.SI @ innovation)


@checked(kalman=_KALMAN, model=_MODEL)
def steady_state_kalman_gain(
    kalman: Kalman, model: DiscreteModel
) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state gain of the filter's update, and its prior covariance.

    From :func:`control.dlqe` on the filter's discrete model ``model`` (``A_d,est``,
    ``G = I``, ``C``) with ``Q = diag(kalman.q_diag)``, ``R = diag(kalman.r_diag)``:
    ``dlqe`` solves the DARE for the a-priori covariance ``P⁻`` and returns the predictor gain;
    the loop's filter updates with ``y_k`` first, so its gain is the
    current-form ``M = P⁻ Cᵀ (C P⁻ Cᵀ + R)⁻¹`` (``x̂_k = x̂⁻_k + M(y_k − C x̂⁻_k)``).

    Returns
    -------
    M : ndarray, shape (4, 3)
        The update gain.
    P_prior : ndarray, shape (4, 4)
        The steady-state a-priori covariance.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.model.discretization import discretize
    >>> from depth_design.model.vehicle import Vehicle, vehicle_ss
    >>> M, P = steady_state_kalman_gain(Kalman(), discretize(vehicle_ss(Vehicle()), 0.02, "euler"))
    >>> M.shape, bool(np.allclose(P, P.T))
    ((4, 3), True)
    """
    import control as ct

    A, C = model.A, model.C
    Q = np.diag(kalman.q_diag)
    R = np.diag(kalman.r_diag)
    _, P_prior, _ = ct.dlqe(A, np.eye(4), C, Q, R)
    P_prior = np.asarray(P_prior)
    S = C @ P_prior @ C.T + R
    M = np.linalg.solve(S.T, (P_prior @ C.T).T).T
    return M, P_prior
