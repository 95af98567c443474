"""The same campaign on a Dask LocalCluster, bit for bit, and the local path without Dask.

A small campaign (12 runs of 3 s in chunks of 5) keeps the cluster test fast;
the cluster runs in-process threads (``processes=False``) so that it starts in
about a second.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from depth_design.campaigns import run_montecarlo

from .conftest import short_config

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

VARY = "u0=±10%,a2=±20%,b1=±20%,tau_act=±30%"


def test_local_cluster_gives_the_local_numbers_bit_for_bit() -> None:
    pytest.importorskip("dask.distributed")
    cfg = short_config(3.0, steps=((0.5, 10.0), (2.0, 5.0)))
    local = run_montecarlo(cfg, 12, vary=VARY, chunk_size=5, progress=False)
    dask = run_montecarlo(
        cfg,
        12,
        vary=VARY,
        chunk_size=5,
        progress=False,
        scheduler="local",
        cluster_options={"processes": False, "n_workers": 1, "threads_per_worker": 2},
    )
    assert dask.scheduler == "local"
    np.testing.assert_array_equal(dask.seeds, local.seeds)
    assert set(dask.per_run) == set(local.per_run)
    for k in local.per_run:
        np.testing.assert_array_equal(dask.per_run[k], local.per_run[k], err_msg=k)
    for stat in ("nees", "nis"):
        np.testing.assert_array_equal(
            dask.consistency[stat].ensemble_mean, local.consistency[stat].ensemble_mean
        )
    np.testing.assert_array_equal(dask.depth_samples, local.depth_samples)
    a, b = dask.to_dict(), local.to_dict()
    for d in (a, b):
        d.pop("elapsed_s"), d.pop("scheduler")
    assert a == b


def test_a_running_scheduler_by_its_address() -> None:
    dd = pytest.importorskip("dask.distributed")
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    local = run_montecarlo(cfg, 6, chunk_size=3, progress=False)
    with dd.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        remote = run_montecarlo(
            cfg, 6, chunk_size=3, progress=False, scheduler=cluster.scheduler_address
        )
    assert remote.scheduler == cluster.scheduler_address
    for k in local.per_run:
        np.testing.assert_array_equal(remote.per_run[k], local.per_run[k], err_msg=k)


def _run_hidden(code: str) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter in which ``import dask`` fails."""
    prelude = textwrap.dedent(
        """
        import sys, warnings
        warnings.simplefilter("ignore")
        for name in ("dask", "dask.distributed", "distributed"):
            sys.modules[name] = None  # makes `import dask` raise ImportError
        """
    )
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parents[1],
    )


def test_the_local_path_needs_no_dask() -> None:
    out = _run_hidden(
        """
        from depth_design import cli
        from tests.conftest import short_config
        from depth_design.campaigns import run_montecarlo
        mc = run_montecarlo(short_config(2.0, steps=((0.5, 5.0),)), 4, progress=False)
        assert mc.n == 4 and "dask" not in [m for m in sys.modules if sys.modules[m]]
        try:
            run_montecarlo(short_config(2.0, steps=((0.5, 5.0),)), 4, scheduler="local")
        except Exception as exc:
            print(type(exc).__name__, exc)
        """
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == (
        "ConfigError --scheduler needs dask.distributed, which is not installed; "
        "install it with pip install 'depth-design[dask]'"
    )
