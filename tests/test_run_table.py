"""A campaign's table of runs: made chunk by chunk, kept on disk, read a column at a time.

A campaign with a checkpoint keeps its runs in the checkpoint's files, and its memory
must not grow with the number of runs: measured here with ``tracemalloc`` (numpy's
arrays are traced) on campaigns of 2,000 and 6,000 runs (both past the fan's
:data:`~depth_design.campaigns.chunks.FAN_RUNS`, which a campaign keeps whatever its
size), against campaigns of 2,000 and 4,000 runs held in memory (which do grow, by the
table's 600 B or so a run: the check can fail).
"""

from __future__ import annotations

import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from depth_design.campaigns.checkpoint import Checkpoint, StoredChunk
from depth_design.campaigns.montecarlo import run_montecarlo
from depth_design.campaigns.plan import CampaignPlan
from depth_design.campaigns.runs import RunTable
from depth_design.campaigns.sampling import parse_vary, run_seeds, sample_parameters
from depth_design.config import Config
from depth_design.config.toml import load_config
from depth_design.core.errors import ConfigError
from depth_design.system import build_models

ROOT = Path(__file__).resolve().parents[1]


def short(duration: float = 2.0) -> Config:
    cfg = Config()
    return replace(
        cfg, scenario=replace(cfg.scenario, duration=duration, steps=((0.5, 5.0),), disturbance=())
    )


def test_a_chunks_seeds_and_samples_are_the_campaigns() -> None:
    # the whole campaign's draw (one spawn of n children, one (n, 9 + k) draw) sliced,
    # against each chunk's own: equal, bit for bit, with a nonlinear truth's own fields
    cfg = load_config(ROOT / "examples" / "remus100.toml")
    items = parse_vary("M_qq=±20%,Z_ww=±10%,kp=±5%", cfg)
    n = 37
    whole = sample_parameters(cfg, n, items)
    seeds = run_seeds(cfg.sensor.seed, n)
    for start, stop in ((0, 10), (10, 20), (30, 37), (5, 6)):
        part = sample_parameters(cfg, n, items, start, stop)
        assert list(part) == list(whole)
        for name, values in part.items():
            np.testing.assert_array_equal(values, whole[name][start:stop])
        chunk_seeds = run_seeds(cfg.sensor.seed, n, start, stop)
        np.testing.assert_array_equal(chunk_seeds, seeds[start:stop])


def test_the_plans_chunks_cover_the_campaign() -> None:
    plan = CampaignPlan(build_models(short()), 10, parse_vary("a2=±20%"), "batch", 4)
    tasks = list(plan.tasks())
    assert [t.start for t in tasks] == [0, 4, 8] and [t.seeds.size for t in tasks] == [4, 4, 2]
    a2 = np.concatenate([t.plant[:, 2] for t in tasks])
    np.testing.assert_array_equal(a2, sample_parameters(short(), 10, plan.items)["a2"])


def test_a_table_kept_on_disk_equals_the_one_in_memory(tmp_path: Path) -> None:
    cfg = short()
    kw = {"vary": "a2=±20%,kd=±10%", "chunk_size": 7, "progress": False}
    mem = run_montecarlo(cfg, 30, **kw)
    cp = Checkpoint(tmp_path / "out")
    disk = run_montecarlo(cfg, 30, checkpoint=cp, **kw)
    assert all(isinstance(p, StoredChunk) for p in disk.runs.parts)
    assert not any(isinstance(p, StoredChunk) for p in mem.runs.parts)
    assert disk.runs_csv() == mem.runs_csv()
    assert disk.to_dict() | {"elapsed_s": 0} == mem.to_dict() | {"elapsed_s": 0}
    for name in ("seeds", "stable", "bounded"):
        np.testing.assert_array_equal(getattr(disk, name), getattr(mem, name))
    assert disk.margins is not None and mem.margins is not None
    np.testing.assert_array_equal(disk.margins.gm, mem.margins.gm)
    names, data = disk.runs_table(3, 12)
    assert names[:4] == ["run", "seed", "a2", "kd"] and data.shape == (9, len(names))
    np.testing.assert_array_equal(data[:, 0], np.arange(3, 12))
    np.testing.assert_array_equal(data[:, 1], mem.seeds[3:12])
    cp.discard()  # the table was the checkpoint's files
    with pytest.raises(ConfigError, match=r"which is gone \(the checkpoint was discarded\)"):
        disk.per_run["tracking.z.rmse"]


def test_chunks_that_do_not_follow_each_other_are_refused(tmp_path: Path) -> None:
    mc = run_montecarlo(short(), 12, chunk_size=4, progress=False)
    parts = mc.runs.parts
    with pytest.raises(ConfigError, match="a chunk starts at run 8, after 4 runs"):
        RunTable([parts[0], parts[2]])
    with pytest.raises(KeyError):
        mc.runs.column("metric:no such metric")


def _peak_bytes(n: int, checkpoint: Checkpoint | None) -> int:
    cfg = short(1.0)
    tracemalloc.start()  # (it makes numpy's allocations eight times slower: small campaigns)
    try:
        mc = run_montecarlo(cfg, n, chunk_size=500, progress=False, checkpoint=checkpoint)
        mc.plot()  # runs.csv is written a chunk at a time (test_campaign_resume: its bytes)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    if checkpoint is not None:
        checkpoint.discard()
    return peak


def test_a_campaign_with_a_checkpoint_holds_one_chunk_whatever_its_runs(tmp_path: Path) -> None:
    run_montecarlo(short(1.0), 250, chunk_size=250, progress=False)  # imports, compiled loop
    small = _peak_bytes(2000, Checkpoint(tmp_path / "a"))
    large = _peak_bytes(6000, Checkpoint(tmp_path / "b"))
    small_mem, large_mem = _peak_bytes(2000, None), _peak_bytes(4000, None)
    per_run_mem = (large_mem - small_mem) / 2000
    per_run_disk = (large - small) / 4000
    # in memory: the table's ~70 columns of 8 B a run; on disk, one column (and its
    # copies in a percentile) at a time, which stays below a chunk's working memory here
    # (measured: -13 to 60 B a run, against 600 to 640 in memory)
    print(f"per run: {per_run_mem:.0f} B in memory, {per_run_disk:.1f} B on disk")
    assert per_run_mem > 400, (small_mem, large_mem)
    assert per_run_disk < per_run_mem / 5, (small, large)
