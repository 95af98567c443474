"""An interrupted search resumes from its last finished generation, to the same design.

:func:`~depth_design.tuning.resumable.evolve` drives scipy's differential-evolution
solver a generation at a time: without a state it must give
:func:`scipy.optimize.differential_evolution`'s result bit for bit (so the tuner's
designs are those it gave before), and resumed from any generation's state, the
uninterrupted result. Then the tuner itself, stopped in-process after a generation
(Ctrl-C as the progress callback sees it), and the command, killed with SIGKILL and
interrupted with SIGINT in a subprocess: the resumed search writes the same
``--write-config`` file, byte for byte.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import NonlinearConstraint, differential_evolution, rosen

from depth_design.cli import main
from depth_design.config import Config
from depth_design.config.toml import config_to_toml
from depth_design.core.errors import ConfigError
from depth_design.tuning.checkpoint import SearchCheckpoint
from depth_design.tuning.requirements import StepRequirements
from depth_design.tuning.resumable import SearchState, evolve
from depth_design.tuning.search import tune
from depth_design.tuning.settings import SearchSettings

BOUNDS = [(0.0, 2.0)] * 3


def _vectorised_rosen(x: np.ndarray) -> np.ndarray:
    return np.asarray(rosen(x))


@pytest.mark.parametrize(
    "options",
    [
        {"updating": "immediate"},
        {"updating": "deferred", "constraints": NonlinearConstraint(np.sum, -np.inf, 1.9)},
        {"updating": "deferred", "vectorized": True, "init": "latinhypercube"},
        {"updating": "deferred", "mutation": 0.7, "strategy": "rand1bin", "maxiter": 3},
    ],
    ids=["immediate", "constrained", "vectorised", "converges-or-stops"],
)
def test_evolve_is_differential_evolution_and_resumes_from_every_generation(
    options: dict[str, Any],
) -> None:
    kw: dict[str, Any] = {"maxiter": 25, "popsize": 5, "tol": 0.01, **options}
    func = _vectorised_rosen if kw.get("vectorized") else rosen
    ref = differential_evolution(func, BOUNDS, rng=3, polish=False, **kw)
    maxiter = kw.pop("maxiter")
    kept: list[SearchState] = []
    res = evolve(func, BOUNDS, rng=3, maxiter=maxiter, options=kw,
                 on_generation=lambda s, _: kept.append(s) or False)  # fmt: skip
    assert np.array_equal(res.x, ref.x) and res.fun == ref.fun
    assert (res.nit, res.nfev, res.message, res.success) == (
        ref.nit, ref.nfev, ref.message, ref.success,
    )  # fmt: skip
    assert [s.generation for s in kept] == list(range(1, ref.nit + 1))
    for state in kept:
        again = evolve(func, BOUNDS, rng=3, maxiter=maxiter, options=kw, state=state)
        assert np.array_equal(again.x, ref.x) and again.fun == ref.fun
        assert (again.nit, again.nfev, again.message) == (ref.nit, ref.nfev, ref.message)


def short() -> Config:
    cfg = Config()
    sc = replace(cfg.scenario, duration=20.0, steps=((2.0, 10.0),), disturbance=())
    return replace(cfg, scenario=sc)


NO_TD = StepRequirements()


class _Stop(KeyboardInterrupt):
    pass


def _stopping_after(calls: int) -> Any:
    seen = [0]

    def progress(_line: str) -> None:
        seen[0] += 1
        if seen[0] == calls:
            raise _Stop

    return progress


@pytest.mark.parametrize(
    ("options", "stop_after"),
    [
        ({"structure": "pid", "maxiter": 6, "popsize": 4}, 3),
        ({"structure": "lqi", "maxiter": 3, "popsize": 3, "uncertain": "a2=±15%"}, 2),
    ],
    ids=["pid", "robust-lqi"],
)
def test_a_search_stopped_after_a_generation_resumes_to_the_same_design(
    tmp_path: Path, options: dict[str, Any], stop_after: int
) -> None:
    cfg = short()
    ref = tune(cfg, seed=2, progress=False, time_domain=NO_TD, **options)
    cp = SearchCheckpoint(tmp_path / "tuned.toml")
    with pytest.raises(_Stop):
        tune(cfg, seed=2, progress=_stopping_after(stop_after), time_domain=NO_TD,
             checkpoint=cp, **options)  # fmt: skip
    assert cp.exists()
    res = tune(cfg, seed=2, progress=False, time_domain=NO_TD, checkpoint=cp, resume=True,
               **options)  # fmt: skip
    assert isinstance(res.settings, SearchSettings) and isinstance(ref.settings, SearchSettings)
    assert res.settings.resumed_generations == stop_after
    assert ref.settings.resumed_generations == 0
    assert replace(res.settings, resumed_generations=0) == ref.settings
    assert config_to_toml(res.config) == config_to_toml(ref.config)
    assert (res.cost, res.cost_fast, res.n_candidates, res.n_simulated, res.n_generations) == (
        ref.cost, ref.cost_fast, ref.n_candidates, ref.n_simulated, ref.n_generations,
    )  # fmt: skip


def test_resume_needs_the_same_search(tmp_path: Path) -> None:
    cfg = short()
    cp = SearchCheckpoint(tmp_path / "tuned.toml")
    with pytest.raises(_Stop):
        tune(cfg, seed=2, maxiter=3, popsize=3, progress=_stopping_after(1), time_domain=NO_TD,
             checkpoint=cp)  # fmt: skip
    with pytest.raises(ConfigError, match=r"has seed 2, this one 3 \(allowed: the same seed"):
        tune(cfg, seed=3, maxiter=3, popsize=3, time_domain=NO_TD, checkpoint=cp, resume=True)
    with pytest.raises(ConfigError, match="has maxiter 3, this one 4"):
        tune(cfg, seed=2, maxiter=4, popsize=3, time_domain=NO_TD, checkpoint=cp, resume=True)
    with pytest.raises(ConfigError, match="wall-time budget"):
        tune(cfg, seed=2, maxiter=3, popsize=3, budget_s=5.0, time_domain=NO_TD, checkpoint=cp)
    cp.path.write_bytes(cp.path.read_bytes()[:50])
    with pytest.raises(ConfigError, match="cannot be read"):
        tune(cfg, seed=2, maxiter=3, popsize=3, time_domain=NO_TD, checkpoint=cp, resume=True)
    cp.discard()
    with pytest.raises(ConfigError, match="no interrupted search"):
        tune(cfg, seed=2, maxiter=3, popsize=3, time_domain=NO_TD, checkpoint=cp, resume=True)


# the command in a subprocess: killed, interrupted, resumed


def _command(config: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "depth_design", "tune", "--config", str(config), "--seed", "5",
        "--maxiter", "8", "--popsize", "4", "--no-time-domain", "--quiet",
        "--write-config", str(out), *extra,
    ]  # fmt: skip


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    root = tmp_path_factory.mktemp("tune-resume")
    config = root / "short.toml"
    config.write_text(config_to_toml(short()))
    out = root / "reference.toml"
    subprocess.run(_command(config, out), check=True, capture_output=True)
    assert not SearchCheckpoint(out).exists()  # a finished search leaves no state
    return config, out.read_bytes()


def _generation(cp: SearchCheckpoint) -> int:
    try:
        return cp.load({}).generations
    except ConfigError:  # not there yet, or being replaced
        return 0


def _interrupt(config: Path, out: Path, sig: int, generations: int) -> subprocess.CompletedProcess:
    cp = SearchCheckpoint(out)
    proc = subprocess.Popen(
        _command(config, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while proc.poll() is None and _generation(cp) < generations and time.monotonic() < deadline:
        time.sleep(0.02)
    if proc.poll() is None:
        os.kill(proc.pid, sig)
    stdout, stderr = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.parametrize(("sig", "generations"), [(signal.SIGKILL, 3), (signal.SIGINT, 5)],
                         ids=["sigkill", "sigint"])  # fmt: skip
def test_the_command_killed_or_interrupted_resumes_to_the_same_file(
    uninterrupted: tuple[Path, bytes], tmp_path: Path, sig: int, generations: int
) -> None:
    config, reference = uninterrupted
    out = tmp_path / "tuned.toml"
    cut = _interrupt(config, out, sig, generations)
    assert cut.returncode == (-signal.SIGKILL if sig == signal.SIGKILL else 130), cut.stderr
    assert not out.exists() and SearchCheckpoint(out).exists()
    if sig == signal.SIGINT:
        assert "run the same command with --resume" in cut.stderr
    again = subprocess.run(_command(config, out), capture_output=True, text=True)
    assert again.returncode == 2 and "pass --resume to continue it" in again.stderr
    done = subprocess.run(_command(config, out, "--resume"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == reference
    assert not SearchCheckpoint(out).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tuned.toml"]


def test_resume_is_refused_where_there_is_no_search(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", "--resume"]) == 2
    assert "--resume needs the search of --write-config" in capsys.readouterr().err
    out = str(tmp_path / "t.toml")
    assert main(["tune", "--write-config", out, "--resume", "--budget", "5"]) == 2
    assert main(["tune", "--write-config", out, "--resume"]) == 2
    assert "no interrupted search" in capsys.readouterr().err
