"""The record of one closed-loop run: :class:`SimulationResult`.

Every sample of the run's true state, measurements, estimate, covariance,
innovation and command, with the configuration and models that produced it;
its metrics (:meth:`SimulationResult.metrics`), its CSV form, a table in a
notebook and a figure (:meth:`SimulationResult.plot`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..model.faults import FaultLog
from ..model.scenario import ScenarioSignals
from ..system.models import LoopModels
from . import tables
from .metrics import RunMetrics, run_metrics

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["TRAJECTORY_COLUMNS", "SimulationResult"]

#: The columns of ``trajectories.csv``, in order.
TRAJECTORY_COLUMNS = (
    "t", "z_ref", "z", "theta", "q", "delta_act", "z_meas", "theta_meas", "q_meas",
    "z_hat", "theta_hat", "q_hat", "delta_act_hat", "delta_cmd", "w_z",
)  # fmt: skip


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run, sample by sample (index k = 0 … n−1).

    Attributes
    ----------
    config : Config
        The configuration that produced it.
    signals : ScenarioSignals
        Time grid, reference and disturbance.
    x : ndarray, shape (n, 4)
        True state ``[z, theta, q, delta_act]`` at ``t_k``.
    y : ndarray, shape (n, 3)
        Measurements ``[z, theta, q]`` as delivered (NaN where missing).
    x_hat : ndarray, shape (n, 4)
        Posterior estimate at step k (after the update with ``y_k``).
    P_diag : ndarray, shape (n, 4)
        Diagonal of the posterior covariance.
    innovation : ndarray, shape (n, 3)
        ``y_k − C x̂⁻_k`` (NaN where the measurement is missing).
    nis : ndarray, shape (n,)
        Normalised innovation squared ``rᵀ S⁻¹ r`` (NaN where missing; computed
        also for a measurement the NIS gate rejected).
    delta_cmd : ndarray, shape (n,)
        Saturated command sent to the actuator [rad].
    u_unsat : ndarray, shape (n,)
        Command before saturation [rad].
    saturated : ndarray of bool, shape (n,)
        Whether the command was clipped at step k.
    fault_log : FaultLog or None
        The sensor faults applied and the filter's status at each step
        (:mod:`~depth_design.model.faults`); None from an engine that records none.
    models : LoopModels or None
        The models the run was made with (:mod:`depth_design.system.models`).
    """

    config: Config
    signals: ScenarioSignals
    x: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    P_diag: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    delta_cmd: np.ndarray
    u_unsat: np.ndarray
    saturated: np.ndarray
    fault_log: FaultLog | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    models: LoopModels | None = field(default=None, compare=False, repr=False)

    @property
    def t(self) -> np.ndarray:
        return self.signals.t

    @property
    def z_ref(self) -> np.ndarray:
        return self.signals.z_ref

    def columns(self) -> dict[str, np.ndarray]:
        """The trajectory columns of ``trajectories.csv``, by name."""
        x, y, xh = self.x, self.y, self.x_hat
        return {
            "t": self.t, "z_ref": self.z_ref,
            "z": x[:, 0], "theta": x[:, 1], "q": x[:, 2], "delta_act": x[:, 3],
            "z_meas": y[:, 0], "theta_meas": y[:, 1], "q_meas": y[:, 2],
            "z_hat": xh[:, 0], "theta_hat": xh[:, 1], "q_hat": xh[:, 2], "delta_act_hat": xh[:, 3],
            "delta_cmd": self.delta_cmd, "w_z": self.signals.w_z,
        }  # fmt: skip

    def to_csv(self) -> str:
        """The trajectories as CSV text with the columns of :data:`TRAJECTORY_COLUMNS`."""
        cols = self.columns()
        data = np.column_stack([cols[c] for c in TRAJECTORY_COLUMNS])
        lines = [",".join(TRAJECTORY_COLUMNS)]
        lines += [",".join(repr(float(v)) for v in row) for row in data]
        return "\n".join(lines) + "\n"

    def metrics(self) -> RunMetrics:
        """Every metric of ``metrics.json``, as named fields (:func:`~.metrics.run_metrics`;
        its ``to_dict()`` is the file)."""
        return run_metrics(self)

    def _repr_html_(self) -> str:
        return tables.run_html(self)

    def plot(self) -> Figure:
        """Depth against its reference, the command against its limit, and the pitch (the
        title counts the samples not drawn: beyond
        :data:`~depth_design.core.drawable.DRAW_LIMIT`;
        :func:`~depth_design.simulation.figures.run_figure`)."""
        from .figures import run_figure

        return run_figure(self)
