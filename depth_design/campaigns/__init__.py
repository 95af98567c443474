"""Campaigns: many seeded runs with sampled parameters, locally or on Dask.

* :mod:`.sampling` — what a campaign samples (``--vary``) and the runs' seeds;
* :mod:`.engines` — the engines a campaign can run on;
* :mod:`.chunks` — a chunk of runs as plain data, and the pure function that runs it;
* :mod:`.plan` — a campaign's runs, chunk by chunk: each chunk's inputs made when it starts;
* :mod:`.runs` — the table of runs, in memory or on disk, read a column or a chunk at a time;
* :mod:`.montecarlo` — :func:`run_montecarlo`: the chunks, merged in order, and their
  statistics;
* :mod:`.results` — :class:`MonteCarloResult`;
* :mod:`.dask` — the chunks on a Dask cluster;
* :mod:`.checkpoint` — the finished chunks kept on disk as a campaign runs, to resume it.
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .checkpoint import Checkpoint, StoredChunk, campaign_key, checkpoint_dir
    from .chunks import ChunkResult, ChunkTask, run_chunk
    from .engines import ENGINES
    from .montecarlo import run_local, run_montecarlo
    from .plan import CampaignPlan
    from .results import MetricSummary, MonteCarloResult
    from .runs import RunTable
    from .sampling import VARY_FIELDS, VaryItem, parse_vary, run_seeds, sample_parameters

__all__ = [
    "ENGINES",
    "VARY_FIELDS",
    "CampaignPlan",
    "Checkpoint",
    "ChunkResult",
    "ChunkTask",
    "MetricSummary",
    "MonteCarloResult",
    "RunTable",
    "StoredChunk",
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
        ".checkpoint": ("Checkpoint", "StoredChunk", "campaign_key", "checkpoint_dir"),
        ".chunks": ("ChunkResult", "ChunkTask", "run_chunk"),
        ".engines": ("ENGINES",),
        ".montecarlo": ("run_local", "run_montecarlo"),
        ".plan": ("CampaignPlan",),
        ".results": ("MetricSummary", "MonteCarloResult"),
        ".runs": ("RunTable",),
        ".sampling": ("VARY_FIELDS", "VaryItem", "parse_vary", "run_seeds", "sample_parameters"),
    },
)
