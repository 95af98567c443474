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
from ..core.drawable import off_scale_note, plot_drawable, with_note
from ..core.html import Mark, html_table
from ..model.faults import FaultLog
from ..model.scenario import ScenarioSignals
from ..system.models import LoopModels
from .metrics import metrics_dict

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

    def metrics(self) -> dict[str, Any]:
        """Every metric of ``metrics.json`` (:func:`~.metrics.metrics_dict`)."""
        return metrics_dict(self)

    def _repr_html_(self) -> str:
        m = self.metrics()
        tr, es, co = m["tracking"], m["estimation"], m["control"]
        units = {"z": "m", "theta": "rad", "q": "rad/s"}
        rows: list[list[Any]] = [
            [f"tracking {k} [{units[k]}]", s["mae"], s["rmse"], s["max_abs"]]
            for k, s in tr.items()
        ]
        rows += [
            [f"estimation {k} [{units[k]}]", s["mae"], s["rmse"], s["max_abs"]]
            for k, s in es.items()
        ]
        table = html_table(["error", "MAE", "RMSE", "max |e|"], rows, caption=self._caption())
        steps = [
            [f"{s['t_step']:g} s", s["size"], s["rise_time"], s["settling_time"],
             s["overshoot_pct"]]
            for s in m["steps"]
        ]  # fmt: skip
        step_table = html_table(
            ["step at", "size [m]", "rise 10–90 % [s]", "settling [s]", "overshoot [%]"], steps
        )
        sat = Mark(
            f"command saturated {100 * co['saturated_fraction']:.1f} % of the run (longest "
            f"{co['longest_saturation_s']:.2f} s)",
            co["saturated_fraction"] < 0.05,
        )
        return table + (step_table if steps else "") + html_table(["control"], [[sat]])

    def _caption(self) -> str:
        sc = self.config.scenario
        law = self.models.law.summary() if self.models is not None else ""
        return (
            f"Closed-loop run: {self.config.controller.structure} ({law}), {sc.duration:g} s at "
            f"ts = {sc.ts:g} s ({sc.discretization}), seed {self.config.sensor.seed}"
        )

    def plot(self) -> Figure:
        """Depth against its reference, the command against its limit, and the pitch (the
        title counts the samples not drawn: beyond
        :data:`~depth_design.core.drawable.DRAW_LIMIT`)."""

        from matplotlib.figure import Figure

        fig = Figure(figsize=(9, 7.5), layout="constrained")
        ax_z, ax_u, ax_th = fig.subplots(3, 1, sharex=True)
        t = self.t
        ax_z.plot(t, self.z_ref, "k--", lw=1, label="z_ref")
        off = [
            plot_drawable(ax_z, t, self.x[:, 0], label="z"),
            plot_drawable(ax_z, t, self.x_hat[:, 0], lw=0.8, label="ẑ"),
        ]
        lim = self.config.controller.u_limit
        off.append(plot_drawable(ax_u, t, self.delta_cmd, label="δ_cmd"))
        for s in (-lim, lim):
            ax_u.axhline(s, color="C3", ls=":", lw=1)
        ax_u.set(ylabel="command [rad]")
        off.append(plot_drawable(ax_th, t, self.x[:, 1], label="θ"))
        off.append(plot_drawable(ax_th, t, self.x_hat[:, 1], lw=0.8, label="θ̂"))
        ax_th.set(xlabel="time [s]", ylabel="pitch [rad]")
        note = off_scale_note(np.concatenate(off), "samples")
        ax_z.set(ylabel="depth [m]", title=with_note(self._caption(), note))
        ax_z.invert_yaxis()
        for ax in (ax_z, ax_u, ax_th):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="small")
        return fig
