"""Discretisation of the vehicle model with :func:`control.c2d`.

Forward Euler is the paper's eq. (8) (``A_d = I + ts·A``, ``B_d = ts·B``);
zero-order hold is exact for piecewise-constant inputs; Tustin (bilinear) is
offered for analysis. All three go through :func:`control.c2d`, which calls
:func:`scipy.signal.cont2discrete`.

Examples
--------
>>> import numpy as np
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> sys = vehicle_ss(Vehicle())
>>> m = discretize(sys, 0.02, "euler")
>>> bool(np.allclose(m.A, np.eye(4) + 0.02 * sys.A, rtol=0, atol=1e-15))
True
>>> m.dt
0.02
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..core.errors import ConfigError
from ..core.validation import InstanceOf, Interval, OneOf, checked

if TYPE_CHECKING:
    import control as ct

__all__ = ["METHODS", "DiscreteModel", "discretize"]

#: Discretisation methods, by their names in the configuration.
METHODS = {"euler": "euler", "zoh": "zoh", "tustin": "bilinear"}

_POSITIVE = Interval(0.0, None, "neither")
_METHOD = OneOf(tuple(METHODS))


@dataclass(frozen=True)
class DiscreteModel:
    """A discretised vehicle: ``x_{k+1} = A x_k + B δ_cmd,k + G w_z,k``, ``y_k = C x_k``.

    Attributes
    ----------
    sys : control.StateSpace
        The discrete python-control system (``dt = ts``), inputs ``delta_cmd, w_z``.
    method : str
        ``"euler"``, ``"zoh"`` or ``"tustin"``.
    """

    sys: ct.StateSpace
    method: str

    @property
    def A(self) -> np.ndarray:
        return np.asarray(self.sys.A)

    @property
    def B(self) -> np.ndarray:
        """Input matrix of ``delta_cmd`` (4×1)."""
        return np.asarray(self.sys.B[:, :1])

    @property
    def G(self) -> np.ndarray:
        """Input matrix of the vertical-velocity disturbance ``w_z`` (4×1)."""
        return np.asarray(self.sys.B[:, 1:2])

    @property
    def C(self) -> np.ndarray:
        return np.asarray(self.sys.C)

    @property
    def dt(self) -> float:
        return float(self.sys.dt)


@checked(
    sys=InstanceOf("control.StateSpace", "a control.StateSpace"), ts=_POSITIVE, method=_METHOD
)
def discretize(sys: ct.StateSpace, ts: float, method: str) -> DiscreteModel:
    """Discretise a continuous vehicle model with :func:`control.c2d`.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous model from :func:`~depth_design.model.vehicle.vehicle_ss`.
    ts : float
        Sampling time [s], > 0.
    method : {"euler", "zoh", "tustin"}
        Discretisation method.

    Raises
    ------
    ConfigError
        On an unknown method, a non-positive ``ts`` or a system that is not continuous.
    """
    import control as ct

    if not ct.isctime(sys, strict=True):
        raise ConfigError(f"discretize: sys must be a continuous-time system; got dt = {sys.dt!r}")
    name = f"{sys.name}_{method}"
    sysd = ct.c2d(sys, ts, method=METHODS[method], name=name)
    return DiscreteModel(sys=sysd, method=method)
