"""What a batch of runs gives back: per-run metrics, ensemble NEES/NIS, optional trajectories.

:class:`BatchResult` is the result of
:func:`~depth_design.simulation.batch.simulate_batch`; :class:`BatchTrajectories`
holds every sample of every run when they were kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.errors import ConfigError, SimulationDivergedError
from ..model.scenario import ScenarioSignals
from . import tables
from .kernel import Trajectories
from .result import SimulationResult
from .spec import BatchSpec

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["BatchResult", "BatchTrajectories"]


class BatchTrajectories(Trajectories):
    """Every sample of every run, leading axis the run, named as in ``SimulationResult``
    (the arrays the compiled loop writes: :class:`~depth_design.simulation.kernel.Trajectories`,
    an immutable ``NamedTuple``).

    Attributes
    ----------
    x : ndarray, shape (B, n, 4)
        The true state, in the design model's states.
    x_hat, P_diag : ndarray, shape (B, n, nx)
        The filter's posterior and its variances (``nx``: 4, or the states of the
        batch's :class:`~depth_design.estimation.filter_model.FilterModel`).
    y, innovation : ndarray, shape (B, n, 3)
    nis, nees, delta_cmd, u_unsat : ndarray, shape (B, n)
    saturated : ndarray of bool, shape (B, n)
    status : ndarray of int8, shape (B, n)
        The filter's status at each step (:data:`~depth_design.model.faults.UPDATED`,
        ``MISSING`` or ``REJECTED``), as in ``SimulationResult.fault_log.status``.
    """

    __slots__ = ()


@dataclass(frozen=True)
class BatchResult:
    """B closed-loop runs: their metrics, ensemble NEES/NIS per step, and optional trajectories.

    Attributes
    ----------
    spec : BatchSpec
        What was run.
    signals : ScenarioSignals
        The shared time grid, reference and disturbance.
    metrics : dict of str to ndarray, shape (B,)
        Per-run metrics by the dotted names of :func:`metric_names` (NaN where
        ``metrics.json`` has ``null``).
    nees_step_sum, nis_step_sum : ndarray, shape (n,)
        Sum over the runs of each step's NEES ``eᵀP⁻¹e`` (``e = x − x̂``,
        posterior) and NIS ``rᵀS⁻¹r``.
    tail_max_error : ndarray, shape (B,)
        Largest ``|z_ref − z|`` over the last quarter of the run [m].
    depth_samples : ndarray, shape (B, m) or None
        True depth every ``sample_every`` steps (for fans of responses).
    sample_index : ndarray of int, shape (m,)
        The steps of ``depth_samples``.
    filter_settled_step : int
        First step after the filter's start-up transient
        (:meth:`~depth_design.estimation.gains.FilterGains.settled_step`).
    trajectories : BatchTrajectories or None
        With ``keep="trajectories"``.
    diverged : ndarray of bool, shape (B,)
        Runs whose state left the floating-point range (their metrics are NaN or
        inf; the reference loop raises ``SimulationDivergedError`` for them).
    """

    spec: BatchSpec
    signals: ScenarioSignals
    metrics: dict[str, np.ndarray]
    nees_step_sum: np.ndarray
    nis_step_sum: np.ndarray
    tail_max_error: np.ndarray
    depth_samples: np.ndarray | None = None
    sample_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    filter_settled_step: int = 0
    trajectories: BatchTrajectories | None = None
    diverged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return len(self.spec)

    def run(self, i: int = 0) -> SimulationResult:
        """Run ``i`` as a :class:`~depth_design.simulation.result.SimulationResult` (what
        :func:`~depth_design.simulation.loop.simulate` returns, without its fault log).

        Needs ``keep="trajectories"``, and a batch of designs (or of one run): a run of
        a batch of seeds or sampled plants has no configuration of its own.

        Raises
        ------
        ConfigError
            Without trajectories, or for such a run.
        SimulationDivergedError
            When the run diverged (as ``simulate`` raises).
        """
        if self.trajectories is None:
            raise ConfigError("run() needs the trajectories: simulate with keep='trajectories'")
        if not 0 <= i < len(self):
            raise ConfigError(f"i must be an integer in [0, {len(self)}); got {i!r}")
        spec = self.spec
        if spec.designs is None and len(self) > 1:
            raise ConfigError(
                "run() needs a batch of designs (or of one run): a run of a batch of seeds "
                "or sampled plants has no configuration of its own"
            )
        if self.diverged[i]:
            raise SimulationDivergedError(
                f"run {i}: the simulated state is not finite (the closed loop diverged "
                "beyond the floating-point range)"
            )
        models = spec.designs[i] if spec.designs is not None else spec.models
        assert models is not None
        tr = self.trajectories
        return SimulationResult(
            config=models.config, signals=self.signals, x=tr.x[i], y=tr.y[i],
            x_hat=tr.x_hat[i], P_diag=tr.P_diag[i], innovation=tr.innovation[i],
            nis=tr.nis[i], delta_cmd=tr.delta_cmd[i], u_unsat=tr.u_unsat[i],
            saturated=tr.saturated[i], models=models,
        )  # fmt: skip

    def run_metrics(self, i: int) -> dict[str, float]:
        """Run ``i``'s metrics, dotted name → float."""
        return {k: float(v[i]) for k, v in self.metrics.items()}

    def to_dict(self) -> dict[str, Any]:
        """Per-run metrics as lists (NaN as None), with the runs' seeds."""
        return {
            "n_runs": len(self),
            "seeds": [int(s) for s in self.spec.seeds],
            "metrics": {
                k: [None if not math.isfinite(x) else float(x) for x in v]
                for k, v in self.metrics.items()
            },
        }

    def _repr_html_(self) -> str:
        return tables.batch_html(self)

    def plot(self) -> Figure:
        """The depth of every run against the reference (needs trajectories or samples); a
        diverged run's curve stops where its depth is no longer drawable, and the title
        counts the samples not drawn
        (:func:`~depth_design.simulation.figures.batch_depth_figure`)."""
        from .figures import batch_depth_figure

        return batch_depth_figure(self)
