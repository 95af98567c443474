"""The closed loop in time: the reference loop, the batch engine, and what a run measures.

* :mod:`.loop` — :func:`simulate`, the reference loop on python-control and filterpy;
* :mod:`.result` — :class:`SimulationResult`, one run sample by sample;
* :mod:`.metrics` — the indices of a run, :class:`RunMetrics` (``metrics.json``);
* :mod:`.figures` — the paper's seven figures of a run;
* :mod:`.batch` — :func:`simulate_batch`, B runs side by side (numpy over the runs),
  equal to the reference, with its parts: :mod:`.spec` (what a batch is),
  :mod:`.noise`, :mod:`.streamed` (metrics accumulated as the runs stream) and
  :mod:`.batch_result`.
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .batch import KEEP, simulate_batch
    from .batch_result import BatchResult, BatchTrajectories
    from .loop import simulate
    from .metrics import RunMetrics, metrics_dict, run_metrics
    from .result import TRAJECTORY_COLUMNS, SimulationResult
    from .spec import BatchSpec
    from .streamed import flatten_metrics, metric_names

__all__ = [
    "KEEP",
    "TRAJECTORY_COLUMNS",
    "BatchResult",
    "BatchSpec",
    "BatchTrajectories",
    "RunMetrics",
    "SimulationResult",
    "flatten_metrics",
    "metric_names",
    "metrics_dict",
    "run_metrics",
    "simulate",
    "simulate_batch",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".batch": ("KEEP", "simulate_batch"),
        ".batch_result": ("BatchResult", "BatchTrajectories"),
        ".loop": ("simulate",),
        ".metrics": ("RunMetrics", "metrics_dict", "run_metrics"),
        ".result": ("TRAJECTORY_COLUMNS", "SimulationResult"),
        ".spec": ("BatchSpec",),
        ".streamed": ("flatten_metrics", "metric_names"),
    },
)
