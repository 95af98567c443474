"""The compiled loop of the batch engine: one compile per structure, a cache keyed on every
source it compiles, the same numbers on one thread as on several."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from depth_design import Config, Faults
from depth_design.config import load_config
from depth_design.control.base import LAW_STEPS
from depth_design.core.compiled import COMPILED_HELPERS
from depth_design.simulation import BatchSpec, kernel, simulate_batch

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _short(cfg: Config) -> Config:
    sc = replace(cfg.scenario, duration=3.0, steps=((0.5, 5.0),), disturbance=((1.0, 1.5, 0.5),))
    return replace(cfg, scenario=sc)


def _signatures_of(params: str) -> list[object]:
    """The compiled loop's signatures whose law parameters are of the class ``params``."""
    return [sig for sig in kernel.compiled().signatures if str(sig[2]).startswith(params + "(")]


@pytest.mark.parametrize(
    ("path", "params"),
    [("passing_pid.toml", "PidKernelParams"), ("cascade.toml", "CascadeKernelParams"),
     ("lqi.toml", "LqiKernelParams")],
)  # fmt: skip
def test_one_compile_serves_every_option_of_a_structure(path: str, params: str) -> None:
    cfg = _short(load_config(EXAMPLES / path))
    variants = [
        cfg,
        replace(cfg, faults=Faults(dropout_probability=0.2, nis_gate=9.0)),
        replace(cfg, scenario=replace(cfg.scenario, process_noise_std=(0.0, 0.0, 1e-4, 0.0))),
        replace(cfg, scenario=replace(cfg.scenario, discretization="zoh")),
    ]
    for v in variants:
        simulate_batch(BatchSpec.from_config(v, seeds=[0, 1, 2]))
        simulate_batch([v, replace(v, sensor=replace(v.sensor, seed=9))], keep="trajectories")
    n = cfg.n_steps
    simulate_batch([cfg], noise=np.zeros((1, n, 3)), process_noise=np.zeros((1, n, 4)))
    # faults, trajectories, process noise, given noise, per-run designs: one signature
    assert len(_signatures_of(params)) == 1


def test_the_cache_key_covers_every_compiled_source() -> None:
    files = set(kernel._sources())
    for fn in [kernel.run_block, *COMPILED_HELPERS, *LAW_STEPS.values()]:
        assert Path(fn.__code__.co_filename).resolve() in {f.resolve() for f in files}
    # the laws, the reference, the fault filter, the streamed metrics and the loop itself
    names = {f.name for f in files}
    assert {"kernel.py", "pid.py", "cascade.py", "lqi.py", "reference.py", "fault_filter.py",
            "streamed.py", "runaxis.py", "compiled.py"} <= names  # fmt: skip


def test_editing_a_compiled_source_changes_the_cache_folder(tmp_path: Path) -> None:
    # a copy of the package whose PID step differs by a comment: a new key, a new folder
    import depth_design

    src = Path(depth_design.__file__).resolve().parent
    copy = tmp_path / "depth_design"
    subprocess.run(["cp", "-r", str(src), str(copy)], check=True)
    pid = copy / "control" / "pid.py"
    code = textwrap.dedent(
        """
        import sys
        sys.path.insert(0, sys.argv[1])
        import depth_design.control.registry  # noqa: F401 - registers the structures
        from depth_design.simulation import kernel
        print(kernel.cache_key())
        """
    )

    def key() -> str:
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=True,
                             capture_output=True, text=True)  # fmt: skip
        return out.stdout.strip()

    before = key()
    pid.write_text(pid.read_text() + "\n# an edit\n")
    after = key()
    assert len(before) == len(after) == 16 and before != after


def test_one_thread_gives_the_numbers_of_many() -> None:
    cfg = _short(load_config(EXAMPLES / "cascade.toml"))
    spec = BatchSpec.from_config(replace(cfg, faults=Faults(dropout_probability=0.1)),
                                 seeds=np.arange(40))  # fmt: skip
    many = simulate_batch(spec, keep="trajectories")
    code = textwrap.dedent(
        f"""
        import json, sys
        import numpy as np
        from dataclasses import replace
        from depth_design import Faults
        from depth_design.config import load_config
        from depth_design.simulation import BatchSpec, simulate_batch
        cfg = load_config({str(EXAMPLES / "cascade.toml")!r})
        sc = replace(cfg.scenario, duration=3.0, steps=((0.5, 5.0),),
                     disturbance=((1.0, 1.5, 0.5),))
        cfg = replace(cfg, scenario=sc, faults=Faults(dropout_probability=0.1))
        b = simulate_batch(BatchSpec.from_config(cfg, seeds=np.arange(40)), keep="trajectories")
        np.save(sys.argv[1], b.trajectories.x)
        print(json.dumps({{k: v.tolist() for k, v in b.metrics.items()}}))
        """
    )
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "x.npy")
        env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
        out = subprocess.run([sys.executable, "-c", code, path], check=True, text=True,
                             capture_output=True, env=env)  # fmt: skip
        one = json.loads(out.stdout)
        x_one = np.load(path)
    assert many.trajectories is not None
    np.testing.assert_array_equal(many.trajectories.x, x_one)
    for k, v in many.metrics.items():
        np.testing.assert_array_equal(v, np.array(one[k], dtype=float), err_msg=k)


def test_the_loops_trajectories_are_the_results_but_the_status() -> None:
    from dataclasses import fields

    from depth_design.simulation.batch_result import BatchTrajectories

    names = tuple(f.name for f in fields(BatchTrajectories))
    assert kernel.Trajectories._fields == tuple(n for n in names if n != "status")
