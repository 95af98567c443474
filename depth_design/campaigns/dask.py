"""The Monte Carlo chunks on a Dask cluster (``dask.distributed``, an optional extra).

:func:`run_dask` sends each :class:`~depth_design.campaigns.chunks.ChunkTask` to a
worker as one task running :func:`~depth_design.campaigns.chunks.run_chunk`, the
same function the local path runs, and hands the results back in chunk order;
:func:`~depth_design.campaigns.montecarlo.run_montecarlo` merges them as it merges local
ones, so a campaign gives the same numbers, bit for bit, on a cluster as in
one process (a test).

``scheduler="local"`` starts a ``LocalCluster`` for the call (worker processes
as :func:`default_cluster_options` says; pass ``cluster_options`` to change
that) and closes it afterwards; any other value is the address of a running
scheduler (``"tcp://10.0.0.5:8786"``), whose workers must have depth_design
installed. Worker processes are started with ``spawn``: a script that calls
:func:`run_dask` (or ``run_montecarlo(..., scheduler="local")``) must do so under
``if __name__ == "__main__":``.

Dask is imported here only, when a scheduler is asked for: the rest of the
toolkit runs without it. Install it with ``pip install 'depth-design[dask]'``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..core.errors import ConfigError
from .chunks import ChunkResult, ChunkTask, run_chunk

__all__ = ["default_cluster_options", "run_dask"]


def default_cluster_options() -> dict[str, Any]:
    """``LocalCluster`` options of ``scheduler="local"``: one worker process per two cores,
    one task at a time each, no dashboard.

    A chunk keeps two threads busy (the steps, and the noise and metrics beside
    them), so one worker per two cores fills the machine; on this project's
    2-core machine a second worker made a 4,000-run campaign slower (13.8 s
    against 9.0 s), not faster.
    """
    return {
        "n_workers": max(1, (os.cpu_count() or 1) // 2),
        "threads_per_worker": 1,
        "processes": True,
        "dashboard_address": None,
    }


def _import_distributed() -> Any:
    try:
        import dask.distributed as dd
    except ImportError:
        raise ConfigError(
            "--scheduler needs dask.distributed, which is not installed; "
            "install it with pip install 'depth-design[dask]'"
        ) from None
    return dd


def run_dask(
    tasks: Sequence[ChunkTask],
    scheduler: str,
    on_done: Callable[[ChunkResult], None] | None = None,
    cluster_options: dict[str, Any] | None = None,
) -> tuple[list[ChunkResult], float]:
    """Run the chunks on Dask; returns their results in chunk order and the wall time [s].

    Parameters
    ----------
    tasks : sequence of ChunkTask
    scheduler : str
        ``"local"`` or the address of a Dask scheduler.
    on_done : callable, optional
        Called with each chunk's result as it arrives (the progress bar).
    cluster_options : dict, optional
        Keyword arguments of ``LocalCluster`` (``scheduler="local"`` only),
        over :func:`default_cluster_options`.

    Returns
    -------
    results : list of ChunkResult
    elapsed_s : float
        From the first submission to the last result (the cluster's start-up
        is not included).

    Raises
    ------
    ConfigError
        When Dask is not installed, or the scheduler cannot be reached.
    """
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ConfigError(f"scheduler must be 'local' or a scheduler address; got {scheduler!r}")
    dd = _import_distributed()
    cluster = None
    try:
        if scheduler == "local":
            options = {**default_cluster_options(), **(cluster_options or {})}
            cluster = dd.LocalCluster(**options)
            client = dd.Client(cluster)
        else:
            if cluster_options:
                raise ConfigError("cluster_options apply to scheduler='local' only")
            try:
                client = dd.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"cannot reach the Dask scheduler {scheduler!r}: {exc}"
                ) from None
        try:
            t0 = time.perf_counter()
            futures = client.map(run_chunk, list(tasks), pure=False)
            order = {f.key: i for i, f in enumerate(futures)}
            results: list[Any] = [None] * len(futures)
            for fut in dd.as_completed(futures):
                res = fut.result()
                results[order[fut.key]] = res
                if on_done is not None:
                    on_done(res)
            elapsed = time.perf_counter() - t0
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    return results, elapsed
