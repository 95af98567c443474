"""The truth plant the engines step: an interface, and the linear model implementing it.

The design model (:mod:`.vehicle`, four states ``[z, theta, q, delta_act]``) is
what the controller and the filter are designed on. The **truth plant** is what
the simulation flies: by default the same linear model, discretised as the
scenario says (:class:`LinearPlant`), but any plant that can

* start from the scenario's initial state (given in the design model's states),
* take one sample's step from the command ``δ_cmd`` and the vertical velocity ``w_z``,
* and report its state in the design model's convention (depth positive down,
  pitch, pitch rate, actuator angle), which the sensors measure and the metrics use,

can be flown by both engines, :func:`~depth_design.simulation.loop.simulate`
(one run, :class:`Plant`) and :func:`~depth_design.simulation.batch.simulate_batch`
(B runs side by side, :class:`BatchPlant`), without changing them. The process
noise ``w_k`` of ``[scenario]`` is added to the design-model state of the
plant (:meth:`Plant.perturb`).

Examples
--------
>>> import numpy as np
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> plant = LinearPlant(discretize(vehicle_ss(Vehicle()), 0.02, "euler"))
>>> x = plant.initial_state(np.zeros(4))
>>> x1 = plant.step(0.0, x, 0.1, 0.0)  # 0.1 rad of rudder command for one sample
>>> plant.design_state(x1).round(6).tolist()
[0.0, 0.0, 0.0, 0.004]
>>> batch = LinearBatchPlant(np.array([[10.0, 0.8, 1.2, 2.5, 0.5]] * 3), 0.02, "euler")
>>> xa = np.zeros((6, 3)); xa[4] = 0.1  # rows [x; δ_cmd; w_z], runs last
>>> out = np.empty((4, 3)); batch.step(xa, out); out[3].round(6).tolist()
[0.004, 0.004, 0.004]
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..core.errors import ConfigError
from .discretization import DiscreteModel
from .stacked import VEHICLE_FIELDS, discretize_stack, vehicle_matrices
from .vehicle import STATES, measurement_matrix

__all__ = ["BatchPlant", "LinearBatchPlant", "LinearPlant", "Plant"]


class Plant(ABC):
    """A truth plant of one run, stepped sample by sample by the reference loop.

    Attributes
    ----------
    states : tuple of str
        The names of the plant's own states.
    """

    states: tuple[str, ...]

    @abstractmethod
    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The plant's state at k = 0 from the scenario's ``x0`` (design-model states)."""

    @abstractmethod
    def step(self, t: float, x: np.ndarray, delta_cmd: float, w_z: float) -> np.ndarray:
        """The state at step k + 1 from the state, command [rad] and disturbance [m/s] at k."""

    @abstractmethod
    def design_state(self, x: np.ndarray) -> np.ndarray:
        """``[z, theta, q, delta_act]`` of the plant's state, in the design model's convention."""

    def perturb(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The state with the process noise ``w`` (design-model states, 4) added to it."""
        return x + w

    def measure(self, x: np.ndarray) -> np.ndarray:
        """What healthy, noise-free sensors read: ``C·[z, theta, q, delta_act]``."""
        return measurement_matrix() @ self.design_state(x)


class LinearPlant(Plant):
    """The linear 4-state vehicle, discretised: ``x_{k+1} = A_d x_k + B_d δ_cmd + G_d w_z``.

    Parameters
    ----------
    model : DiscreteModel
        The discretised vehicle (:func:`~depth_design.model.discretization.discretize`).
    """

    states = tuple(STATES)

    def __init__(self, model: DiscreteModel) -> None:
        if not isinstance(model, DiscreteModel):
            raise ConfigError(
                f"LinearPlant: model must be a DiscreteModel; got {type(model).__name__}"
            )
        self.model = model
        self._C = model.C

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        return np.array(x0, dtype=float)

    def step(self, t: float, x: np.ndarray, delta_cmd: float, w_z: float) -> np.ndarray:
        # python-control's own update of the discrete system: A x + B [δ_cmd, w_z]
        return np.asarray(self.model.sys.dynamics(t, x, [delta_cmd, w_z]))

    def design_state(self, x: np.ndarray) -> np.ndarray:
        return x

    def measure(self, x: np.ndarray) -> np.ndarray:
        return self._C @ x

    def __repr__(self) -> str:
        return f"LinearPlant({self.model.method}, ts = {self.model.dt:g} s)"


class BatchPlant(ABC):
    """The truth plants of B runs, stepped side by side by the batch engine (runs last).

    Attributes
    ----------
    n_states : int
        Rows of the plants' state.
    """

    n_states: int

    @abstractmethod
    def step(self, xa: np.ndarray, out: np.ndarray) -> None:
        """Write the states at k + 1 into ``out`` ``(n_states, B)`` from ``xa``
        ``(n_states + 2, B)``, the rows ``[x_k; δ_cmd,k; w_z,k]``."""

    def design_state(self, x: np.ndarray) -> np.ndarray:
        """``[z, theta, q, delta_act]`` rows of the states ``x`` (``(..., n_states, B)``)."""
        return x


class LinearBatchPlant(BatchPlant):
    """B linear vehicles, each ``[A_d B_d G_d]`` applied as one matrix product per step.

    The matrices are built once per distinct parameter row with
    :func:`~depth_design.model.stacked.vehicle_matrices` and
    :func:`~depth_design.model.stacked.discretize_stack` (what ``control.c2d``
    applies, over the stack); runs with the same row share them.

    Parameters
    ----------
    params : ndarray, shape (B, 5)
        Each run's ``[u0, a1, a2, b1, tau_act]``.
    ts : float
        Sampling time [s].
    method : {"euler", "zoh"}
        The discretisation.
    """

    n_states = 4

    def __init__(self, params: np.ndarray, ts: float, method: str) -> None:
        params = np.asarray(params, dtype=float)
        if params.ndim != 2 or params.shape[1] != len(VEHICLE_FIELDS):
            raise ConfigError(
                f"LinearBatchPlant: params must have shape (B, 5); got shape {params.shape}"
            )
        rows, index = np.unique(params, axis=0, return_inverse=True)
        A, B = vehicle_matrices(rows)
        Ad, Bd = discretize_stack(A, B, ts, method)
        ABG = np.concatenate([Ad, Bd], axis=2)  # (P, 4, 6)
        #: ``[A_d B_d G_d]`` of each distinct plant, ``(P, 4, 6)``, and each run's row of it
        self.matrices = np.ascontiguousarray(ABG)
        self.index = np.ascontiguousarray(index.reshape(-1), dtype=np.int64)
        self.shared = rows.shape[0] == 1
        #: ``[A_d B_d G_d]``: (4, 6) shared by every run, or (4, 6, B) per run
        self.ABG = (
            ABG[0]
            if self.shared
            else np.ascontiguousarray(np.moveaxis(ABG[index.reshape(-1)], 0, -1))
        )

    def step(self, xa: np.ndarray, out: np.ndarray) -> None:
        if self.shared:
            np.matmul(self.ABG, xa, out=out)
        else:
            np.einsum("ijb,jb->ib", self.ABG, xa, out=out)
