"""Campaigns: many seeded runs with sampled parameters, locally or on Dask.

* :mod:`.sampling` — what a campaign samples (``--vary``) and the runs' seeds;
* :mod:`.engines` — the engines a campaign can run on;
* :mod:`.chunks` — a chunk of runs as plain data, and the pure function that runs it;
* :mod:`.montecarlo` — :func:`run_montecarlo`: the chunks, merged in order, and their
  statistics;
* :mod:`.results` — :class:`MonteCarloResult`;
* :mod:`.dask` — the chunks on a Dask cluster;
* :mod:`.checkpoint` — the finished chunks kept on disk as a campaign runs, to resume it.
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .checkpoint import Checkpoint, campaign_key, checkpoint_dir
    from .chunks import ChunkResult, ChunkTask, run_chunk
    from .engines import ENGINES
    from .montecarlo import run_local, run_montecarlo
    from .results import MetricSummary, MonteCarloResult
    from .sampling import VARY_FIELDS, VaryItem, parse_vary, run_seeds, sample_parameters

__all__ = [
    "ENGINES",
    "VARY_FIELDS",
    "Checkpoint",
    "ChunkResult",
    "ChunkTask",
    "MetricSummary",
    "MonteCarloResult",
    "VaryItem",
    "campaign_key",
    "checkpoint_dir",
    "parse_vary",
    "run_chunk",
    "run_local",
    "run_montecarlo",
    "run_seeds",
    "sample_parameters",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".checkpoint": ("Checkpoint", "campaign_key", "checkpoint_dir"),
        ".chunks": ("ChunkResult", "ChunkTask", "run_chunk"),
        ".engines": ("ENGINES",),
        ".montecarlo": ("run_local", "run_montecarlo"),
        ".results": ("MetricSummary", "MonteCarloResult"),
        ".sampling": ("VARY_FIELDS", "VaryItem", "parse_vary", "run_seeds", "sample_parameters"),
    },
)
