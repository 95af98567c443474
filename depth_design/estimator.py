"""The Kalman filter of eqs. (13)–(20), built on filterpy.

:func:`kalman_filter` returns a :class:`filterpy.kalman.KalmanFilter` set up
from the discretised filter model (``F = A_d,est``, ``B = B_d,est`` for
``delta_cmd``, ``H = C``, ``Q``, ``R``, prior ``x0``, ``P0``). filterpy's
``update`` uses the Joseph form ``P = (I−KH) P (I−KH)ᵀ + K R Kᵀ``, which keeps
``P`` symmetric positive definite under round-off where eq. (20)'s
``(I−KH) P`` does not.

Examples
--------
>>> import numpy as np
>>> from depth_design import Config
>>> kf = kalman_filter(Config())
>>> kf.F.shape, kf.H.shape, kf.B.shape
((4, 4), (3, 4), (4, 1))
>>> kf.update(np.array([0.1, 0.0, 0.0]))
>>> round(float(kf.x[0, 0]), 6)  # depth estimate after one measurement of 0.1 m
0.099960
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from .config import Config
from .discretization import DiscreteModel, filter_model
from .validation import InstanceOf, Optional, checked

__all__ = ["kalman_filter"]


@checked(
    config=InstanceOf(Config, "a Config"),
    model=Optional(InstanceOf(DiscreteModel, "a DiscreteModel")),
)
def kalman_filter(config: Config, model: DiscreteModel | None = None) -> KalmanFilter:
    """A filterpy ``KalmanFilter`` for the depth loop, holding the prior at k = 0.

    Parameters
    ----------
    config : Config
        Uses ``kalman`` (Q, R, P0, x0) and the filter model (``a2_est``).
    model : DiscreteModel, optional
        The filter's discrete model; default :func:`~depth_design.discretization.filter_model`.

    Returns
    -------
    filterpy.kalman.KalmanFilter
        With ``dim_x = 4``, ``dim_z = 3``, ``dim_u = 1``; call ``update(y)`` then
        ``predict(u=delta_cmd)`` each step.
    """
    model = model or filter_model(config)
    kal = config.kalman
    kf = KalmanFilter(dim_x=4, dim_z=3, dim_u=1)
    kf.F = model.A.copy()
    kf.B = model.B.copy()
    kf.H = model.C.copy()
    kf.Q = np.diag(kal.q_diag)
    kf.R = np.diag(kal.r_diag)
    kf.P = np.diag(kal.p0_diag)
    kf.x = np.array(kal.x0, dtype=float).reshape(4, 1)
    return kf
