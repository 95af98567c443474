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
        d.pop("elapsed_s"), d.pop("scheduler"), d.pop("recomputed_chunks")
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


# ------------------------------------------------------------------ a worker, a scheduler lost


def test_a_worker_killed_while_it_holds_chunks_changes_nothing() -> None:
    """A worker process of a LocalCluster is killed (SIGKILL) while it runs a chunk: Dask
    runs that chunk again on another worker (the chunk tasks are pure and keyed by chunk),
    the campaign's numbers are the local run's, and it says how many chunks it recomputed."""
    import os
    import signal
    import threading
    import time

    dd = pytest.importorskip("dask.distributed")
    cfg = short_config(3.0, steps=((0.5, 10.0), (2.0, 5.0)))
    # the reference engine: a chunk of 8 runs takes about half a second, long enough to be
    # caught running
    opts = {"vary": VARY, "chunk_size": 8, "progress": False, "engine": "reference"}
    local = run_montecarlo(cfg, 48, **opts)
    with dd.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, dd.Client(cluster) as client:  # fmt: skip
        pids = client.run(os.getpid)
        killed: list[str] = []

        def kill_a_busy_worker() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                for addr, keys in client.processing().items():
                    if any(str(k).startswith("depth-chunk-") for k in keys) and addr in pids:
                        time.sleep(0.1)  # inside the chunk
                        os.kill(pids[addr], signal.SIGKILL)
                        killed.append(addr)
                        return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        remote = run_montecarlo(cfg, 48, scheduler=cluster.scheduler_address, **opts)
        killer.join(timeout=10)
    assert killed, "no worker was caught running a chunk"
    assert remote.recomputed_chunks is not None and remote.recomputed_chunks >= 1
    print(f"lost worker: {remote.recomputed_chunks} of 6 chunks recomputed")  # (pytest -s)
    for k in local.per_run:
        np.testing.assert_array_equal(remote.per_run[k], local.per_run[k], err_msg=k)
    a, b = remote.to_dict(), local.to_dict()
    for d in (a, b):
        d.pop("elapsed_s"), d.pop("scheduler"), d.pop("recomputed_chunks")
    assert a == b


def test_a_scheduler_that_goes_away_is_a_clear_error_and_the_checkpoint_resumes(
    tmp_path: Path,
) -> None:
    """The scheduler process of a running campaign is killed: the command stops after the
    bounded wait (``--scheduler-timeout``) with one line naming the scheduler and how to
    resume, its finished chunks kept; resumed here without Dask, it gives the campaign an
    uninterrupted local run gives, byte for byte."""
    import json
    import os
    import signal
    import time

    pytest.importorskip("dask.distributed")
    config = tmp_path / "short.toml"
    config.write_text("[scenario]\nduration = 3.0\nsteps = [[0.5, 10.0]]\ndisturbance = []\n")
    sched_file = tmp_path / "scheduler.json"
    logs = open(tmp_path / "dask.log", "w")
    dask_cli = [sys.executable, "-m"]
    scheduler_cmd = [*dask_cli, "distributed.cli.dask_scheduler", "--scheduler-file",
                     str(sched_file), "--port", "0", "--no-dashboard"]  # fmt: skip
    worker_cmd = [*dask_cli, "distributed.cli.dask_worker", "--scheduler-file",
                  str(sched_file), "--nthreads", "1", "--no-dashboard"]  # fmt: skip
    procs = [subprocess.Popen(scheduler_cmd, stdout=logs, stderr=logs)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        procs.append(subprocess.Popen(worker_cmd, stdout=logs, stderr=logs))
        address = json.loads(sched_file.read_text())["address"]
        out = tmp_path / "out"
        base = [sys.executable, "-m", "depth_design", "montecarlo", "--config", str(config),
                "-n", "48", "--chunk-size", "8", "--engine", "reference", "--out", str(out),
                "--no-progress"]  # fmt: skip
        campaign = subprocess.Popen(
            [*base, "--scheduler", address, "--scheduler-timeout", "3"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        kept = tmp_path / ".out.checkpoint"
        while len(list(kept.glob("chunk-*.npz"))) < 1:
            assert campaign.poll() is None, campaign.stderr.read()  # type: ignore[union-attr]
            assert time.monotonic() < deadline + 60, "no chunk finished on the cluster"
            time.sleep(0.02)
        os.kill(procs[0].pid, signal.SIGKILL)
        t_kill = time.monotonic()
        _, err = campaign.communicate(timeout=120)
        waited = time.monotonic() - t_kill
    finally:
        for p in procs:
            p.kill()
            p.wait()
        logs.close()
    assert campaign.returncode == 2
    lines = [x for x in err.splitlines() if "warning:" not in x]
    assert len(lines) == 1 and "lost the Dask scheduler" in lines[0], err
    assert "--resume" in lines[0] and address in lines[0]
    assert waited < 30  # the bounded wait (3 s) and the client's own reconnection attempts
    n_kept = len(list(kept.glob("chunk-*.npz")))
    assert 1 <= n_kept < 6
    resumed = subprocess.run([*base, "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    ref_cmd = [*base[:-3], "--out", str(tmp_path / "ref"), "--no-progress"]
    reference = subprocess.run(ref_cmd, capture_output=True, text=True)
    assert reference.returncode == 0, reference.stderr
    assert (out / "runs.csv").read_bytes() == (tmp_path / "ref" / "runs.csv").read_bytes()
    doc = json.loads((out / "montecarlo.json").read_text())
    assert doc["resumed"]["chunks"] == n_kept
