"""Executing the repository's jupytext notebooks on a fresh kernel.

The notebooks of ``notebooks/`` are ``py:percent`` files (the source of
truth). :func:`execute_notebook` reads one with jupytext, runs it top to
bottom with :class:`nbclient.NotebookClient` on a new ``python3`` kernel of
this interpreter (``sys.executable``, registered in a temporary kernelspec
folder with ipykernel, so the kernel sees the same environment as the caller)
and returns the executed ``nbformat`` notebook with its run time.

Results are kept for the life of the process, so the test suite executes each
notebook once even when both the notebook tests and the documentation build
need it. This module needs the ``test`` extra (jupytext, nbclient, ipykernel).
"""

from __future__ import annotations

import atexit
import functools
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["ExecutedNotebook", "execute_notebook", "notebook_sources"]

#: Longest time one cell may take before the run is failed [s].
CELL_TIMEOUT_S = 300

_CACHE: dict[Path, ExecutedNotebook] = {}


@dataclass(frozen=True)
class ExecutedNotebook:
    """A notebook run to the end.

    Attributes
    ----------
    source : Path
        The ``py:percent`` file.
    notebook : nbformat.NotebookNode
        The executed notebook, outputs included.
    seconds : float
        Wall time of the execution (kernel start to last cell) [s].
    cpu_seconds : float
        CPU time (user + system) of the kernel process [s]: the notebook's own cost,
        whatever else the machine is running.
    """

    source: Path
    notebook: Any
    seconds: float
    cpu_seconds: float = math.nan

    def write_ipynb(self, path: Path) -> Path:
        """Write the executed notebook as ``.ipynb``."""
        import nbformat

        path.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(self.notebook, str(path))
        return path


def notebook_sources(root: Path) -> list[Path]:
    """Every ``notebooks/*.py`` under the repository ``root``, sorted by name."""
    return sorted((Path(root) / "notebooks").glob("*.py"))


def _process_cpu(pid: int) -> float:
    """CPU time (user + system) a live process has used so far [s]."""
    import psutil  # type: ignore[import-untyped]  # an ipykernel dependency

    times = psutil.Process(pid).cpu_times()
    return float(times.user + times.system)


@functools.cache
def _kernel_dirs() -> str:
    """A temporary kernelspec folder with ``python3`` running this interpreter (one a process)."""
    from ipykernel.kernelspec import write_kernel_spec

    root = Path(tempfile.mkdtemp(prefix="depth-design-kernels-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    # the kernel's start-up warnings (plain TCP on localhost) are not the notebook's output
    write_kernel_spec(root / "python3", extra_arguments=["--IPKernelApp.log_level=ERROR"])
    return str(root)


def execute_notebook(source: Path, *, timeout: int = CELL_TIMEOUT_S) -> ExecutedNotebook:
    """Execute a jupytext notebook on a fresh kernel (once per process; later calls reuse it).

    The kernel runs in the notebook's folder with matplotlib's inline backend.

    Raises
    ------
    nbclient.exceptions.CellExecutionError
        When a cell raises; the message holds the cell and the traceback.
    """
    source = Path(source).resolve()
    if source in _CACHE:
        return _CACHE[source]
    import jupytext
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    nb = jupytext.read(source)
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    ksm = KernelSpecManager(kernel_dirs=[_kernel_dirs()])
    km = KernelManager(kernel_name="python3", kernel_spec_manager=ksm)
    env = dict(os.environ, PYDEVD_DISABLE_FILE_VALIDATION="1")
    env.pop("MPLBACKEND", None)  # the kernel's inline backend renders figures as PNG outputs
    client = NotebookClient(
        nb,
        km=km,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(source.parent)}},
    )
    cpu = [math.nan]

    def after_cell(**_: Any) -> None:
        # the kernel's CPU time after each cell, while it is alive; the last one is the total
        process = getattr(km.provisioner, "process", None)  # LocalProvisioner's Popen
        if process is not None:
            cpu[0] = _process_cpu(process.pid)

    client.on_cell_executed = after_cell
    start = time.perf_counter()
    client.execute(env=env, cwd=str(source.parent))
    result = ExecutedNotebook(
        source=source, notebook=nb, seconds=time.perf_counter() - start, cpu_seconds=cpu[0]
    )
    _CACHE[source] = result
    return result
