"""The compiled loop of the batch engine: one compile per structure, a cache keyed on every
source it compiles, the same numbers on one thread as on several."""

from __future__ import annotations

import hashlib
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
    for fn in [kernel.run_block, *COMPILED_HELPERS]:
        assert Path(fn.__code__.co_filename).resolve() in {f.resolve() for f in files}
    # what the laws' steps are rendered from (the structures, the reference, the program),
    # the fault filter, the streamed metrics and the loop itself
    names = {f.name for f in files}
    assert {"kernel.py", "pid.py", "cascade.py", "lqi.py", "reference.py", "program.py",
            "base.py", "fault_filter.py", "streamed.py", "runaxis.py",
            "compiled.py"} <= names  # fmt: skip
    # the rendered steps: files of the cache folder, each named after its source's hash
    simulate_batch([_short(load_config(EXAMPLES / "lqi.toml"))])
    assert LAW_STEPS
    for fn in LAW_STEPS.values():
        path = Path(fn.__code__.co_filename)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
        assert path.parent == kernel.cache_dir() and path.stem == f"depth_design_step_{digest}"


def test_each_law_is_stepped_as_its_program_writes_it() -> None:
    # the batch engine's step, called from Python, against the python-control block the
    # reference loop runs, over a reference and fed-back signals that clip the rudder and
    # (cascade) the pitch command: equal to 1e-12 (the same operations in the same order;
    # the block's NumPy matrix product may round its last bit apart)
    from depth_design.system import build_models

    rng = np.random.default_rng(3)
    for name in ("passing_pid.toml", "cascade.toml", "lqi.toml"):
        models = build_models(load_config(EXAMPLES / name))
        c = models.config.controller
        gains = np.array([[c.kp, c.ki, c.kd, c.u_limit]])
        F, Bf = models.filter_model.A[..., None], models.filter_model.B[:, :1]
        law = models.structure.batch_law([models.law], gains, F, Bf)
        params, step = kernel.law_kernel(law)
        ctl = models.law.controller()
        x = np.zeros(ctl.nstates)
        S = law.state.copy()
        for k in range(300):
            z_ref = 10.0 * (k >= 20) + 0.5 * np.sin(0.05 * k)
            fed = rng.normal(0.0, [2.0, 0.2, 0.1, 0.1])
            u_in = np.array([z_ref, *fed][: len(ctl.input_labels)])
            delta, u_ref = ctl.output(k * models.ts, x, u_in)
            x = ctl.dynamics(k * models.ts, x, u_in)
            u, d, sat = step(params, S, 0, z_ref, *fed)
            assert abs(u - u_ref) <= 1e-12 * max(1.0, abs(u_ref)), (name, k)
            assert abs(d - delta) <= 1e-12 and sat == (d != u)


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


def test_the_loops_trajectories_are_the_results() -> None:
    from depth_design.simulation.batch_result import BatchTrajectories

    assert issubclass(BatchTrajectories, kernel.Trajectories)
    assert BatchTrajectories._fields == kernel.Trajectories._fields
