"""The Monte Carlo chunks on a Dask cluster (``dask.distributed``, an optional extra).

:func:`run_dask` sends each :class:`~depth_design.campaigns.chunks.ChunkTask` to a
worker as one task running :func:`~depth_design.campaigns.chunks.run_chunk`, the
same function the local path runs, and hands each result on as it arrives;
:func:`~depth_design.campaigns.montecarlo.run_montecarlo` merges them in chunk order as
it merges local ones, so a campaign gives the same numbers, bit for bit, on a cluster
as in one process (a test).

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

import logging
import os
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import CancelledError
from typing import Any

from ..core.errors import ConfigError
from .chunks import ChunkResult, ChunkTask, run_chunk

__all__ = ["SCHEDULER_TIMEOUT_S", "SchedulerLostError", "default_cluster_options", "run_dask"]


class SchedulerLostError(ConfigError):
    """The Dask scheduler went away during a campaign and did not come back in time."""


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


#: Seconds the campaign waits for a lost scheduler to come back before it gives up.
SCHEDULER_TIMEOUT_S = 30.0
_PLUGIN = "depth-design-chunks"


def _chunk_counter() -> Any:
    """A scheduler plugin counting how often each chunk's task is set to run (a chunk
    counted twice was recomputed: its worker was lost while it ran or held its result)."""
    from distributed.diagnostics.plugin import SchedulerPlugin

    class ChunkCounter(SchedulerPlugin):
        name = _PLUGIN

        def __init__(self) -> None:
            self.runs: dict[str, int] = {}

        def transition(self, key: Any, start: str, finish: str, *args: Any, **kw: Any) -> None:
            if finish == "processing" and str(key).startswith("depth-chunk-"):
                self.runs[str(key)] = self.runs.get(str(key), 0) + 1

    return ChunkCounter()


def _runs_of(dask_scheduler: Any, prefix: str) -> int:
    plugin = dask_scheduler.plugins.get(_PLUGIN)
    if plugin is None:
        return 0
    return sum(n for k, n in plugin.runs.items() if k.startswith(prefix))


def _wait_for_scheduler(
    client: Any, scheduler: str, timeout: float, unfinished: int, total: int
) -> None:
    """Wait up to ``timeout`` [s] for ``client`` to be connected to its scheduler again."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.status == "running":
            try:
                client.scheduler_info()  # the scheduler answers
                return
            except (OSError, TimeoutError):
                pass
        time.sleep(0.2)
    raise SchedulerLostError(
        f"lost the Dask scheduler {scheduler!r} (no answer for {timeout:g} s) with "
        f"{unfinished} of {total} chunks unfinished"
    )


def run_dask(
    tasks: Sequence[ChunkTask],
    scheduler: str,
    on_done: Callable[[ChunkResult], None],
    cluster_options: dict[str, Any] | None = None,
    scheduler_timeout: float = SCHEDULER_TIMEOUT_S,
) -> tuple[float, int | None]:
    """Run the chunks on Dask, handing each result to ``on_done`` as it arrives; returns
    the wall time [s] and how many chunks were recomputed.

    Each chunk is one pure task keyed by the campaign and the chunk's first run, so
    that Dask recomputes the chunk of a lost worker (its retries) and nothing else; a
    result is taken, and handed to ``on_done`` (which keeps it in the checkpoint), as
    soon as it is done.

    Parameters
    ----------
    tasks : sequence of ChunkTask
    scheduler : str
        ``"local"`` or the address of a Dask scheduler.
    on_done : callable
        Called with each chunk's result as it arrives (the table of runs, the checkpoint,
        the progress bar); the results are not kept here.
    cluster_options : dict, optional
        Keyword arguments of ``LocalCluster`` (``scheduler="local"`` only),
        over :func:`default_cluster_options`.
    scheduler_timeout : float
        How long [s] a lost scheduler may stay away before the campaign stops.

    Returns
    -------
    elapsed_s : float
        From the first submission to the last result (the cluster's start-up
        is not included).
    recomputed : int or None
        Chunks run more than once (a lost worker's); None when the scheduler does not
        take the counting plugin (it cannot import depth_design).

    Raises
    ------
    ConfigError
        When Dask is not installed, the scheduler cannot be reached, or it goes away
        for longer than ``scheduler_timeout`` (the chunks already handed to
        ``on_done`` are kept).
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
        gave_up = False
        try:
            counted = True
            try:
                client.register_plugin(_chunk_counter(), name=_PLUGIN)
            except Exception:  # a scheduler that cannot import depth_design: no counts
                counted = False
            prefix = f"depth-chunk-{uuid.uuid4().hex}-"
            keys = [f"{prefix}{t.start}" for t in tasks]
            t0 = time.perf_counter()
            todo = {key: task for key, task in zip(keys, tasks, strict=True)}
            pending = set(client.map(run_chunk, list(todo.values()), key=list(todo), pure=True))
            while pending:
                try:
                    done, pending = dd.wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
                    lost = client.status != "running"
                except TimeoutError:
                    done, lost = set(), client.status != "running"
                except CancelledError:  # the futures of a lost scheduler connection
                    done, lost = set(), True
                for fut in done:
                    if fut.cancelled():  # its scheduler connection was lost
                        lost = True
                        continue
                    res = fut.result()
                    todo.pop(fut.key)
                    fut.release()
                    on_done(res)
                if lost:
                    # wait for the scheduler, then send the unfinished chunks again
                    _wait_for_scheduler(client, scheduler, scheduler_timeout, len(todo), len(keys))
                    pending = set(client.map(run_chunk, list(todo.values()), key=list(todo),
                                             pure=True))  # fmt: skip
            elapsed = time.perf_counter() - t0
            recomputed = None
            if counted:
                runs = client.run_on_scheduler(_runs_of, prefix=prefix)
                recomputed = max(0, int(runs) - len(keys))
        except SchedulerLostError:
            gave_up = True
            raise
        finally:
            # the client's reconnection, cut short by close(), logs its traceback: the
            # campaign's one-line error says what happened
            log = logging.getLogger("distributed.client")
            level = log.level
            if gave_up:
                log.setLevel(logging.CRITICAL)
            try:
                client.close()
            finally:
                log.setLevel(level)
    finally:
        if cluster is not None:
            cluster.close()
    return elapsed, recomputed
