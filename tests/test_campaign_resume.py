"""An interrupted campaign resumes from its finished chunks, to the same numbers.

A campaign (``depth-design montecarlo --out``) in a subprocess is killed — SIGKILL at
points drawn from several seeds, SIGINT as Ctrl-C sends it — and resumed with
``--resume``: its ``runs.csv`` must equal, byte for byte, that of the same campaign run
without interruption, and its ``montecarlo.json`` every field but the timings (which
say how much was resumed).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from depth_design.campaigns.checkpoint import checkpoint_dir
from depth_design.cli import main

SHORT = "[scenario]\nduration = 10.0\nsteps = [[1.0, 5.0]]\ndisturbance = []\n"
N, CHUNK = 3000, 125  # 24 chunks
CHUNKS = -(-N // CHUNK)


def _command(config: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "depth_design", "montecarlo", "--config", str(config),
        "-n", str(N), "--chunk-size", str(CHUNK), "--vary", "a2=±20%,b1=±10%", "--out",
        str(out), "--no-progress", *extra,
    ]  # fmt: skip


def _outputs(out: Path) -> tuple[bytes, dict[str, Any]]:
    doc = json.loads((out / "montecarlo.json").read_text())
    return (out / "runs.csv").read_bytes(), doc


def _without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k not in ("elapsed_s", "resumed")}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The configuration, and the uninterrupted campaign's outputs."""
    root = tmp_path_factory.mktemp("resume")
    config = root / "short.toml"
    config.write_text(SHORT)
    ref = root / "reference"
    subprocess.run(_command(config, ref), check=True, capture_output=True)
    csv, doc = _outputs(ref)
    assert doc["resumed"] == {"chunks": 0, "runs": 0}
    return {"config": config, "csv": csv, "doc": doc, "root": root}


def _interrupt(campaign: dict[str, Any], out: Path, sig: int, seed: int) -> tuple[int, str, int]:
    """Start the campaign, send ``sig`` once a seeded number of chunks are kept (and a
    seeded fraction of a chunk later); its exit status, stderr and the chunks kept."""
    rng = np.random.default_rng(seed)
    wait_for = int(rng.integers(1, CHUNKS - 4))
    extra = float(rng.uniform(0.0, 0.05))
    cp = checkpoint_dir(out)
    # SIGINT at its default in the child: a shell's background job inherits it ignored, and
    # Python then installs no KeyboardInterrupt handler
    proc = subprocess.Popen(
        _command(campaign["config"], out), stderr=subprocess.PIPE, text=True,
        stdout=subprocess.DEVNULL, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while len(list(cp.glob("chunk-*.npz"))) < wait_for and proc.poll() is None:
        assert time.monotonic() < deadline, "the campaign kept no chunk in 120 s"
        time.sleep(0.005)
    time.sleep(extra)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err, len(list(cp.glob("chunk-*.npz")))


def _resume_and_compare(campaign: dict[str, Any], out: Path, kept: int) -> None:
    done = subprocess.run(_command(campaign["config"], out, "--resume"), capture_output=True,
                          text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    csv, doc = _outputs(out)
    assert csv == campaign["csv"]
    assert _without_timings(doc) == _without_timings(campaign["doc"])
    assert doc["resumed"]["chunks"] == kept and 0 < kept < CHUNKS
    assert doc["resumed"]["runs"] == kept * CHUNK
    assert not checkpoint_dir(out).exists()  # the finished campaign leaves no checkpoint


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sigkill_at_a_random_point_then_resume_gives_the_same_campaign(
    campaign: dict[str, Any], seed: int
) -> None:
    out = campaign["root"] / f"killed-{seed}"
    status, _, kept = _interrupt(campaign, out, signal.SIGKILL, seed)
    assert status == -signal.SIGKILL  # killed mid-campaign, not finished
    assert not out.exists()  # nothing of the outputs written
    _resume_and_compare(campaign, out, kept)


def test_ctrl_c_leaves_a_resumable_campaign_and_says_how_to_resume(
    campaign: dict[str, Any],
) -> None:
    out = campaign["root"] / "interrupted"
    status, err, kept = _interrupt(campaign, out, signal.SIGINT, 7)
    assert status == 130
    line = next(x for x in err.splitlines() if "interrupted" in x)
    assert f"{kept} of {CHUNKS} chunks are kept" in line and "--resume" in line
    _resume_and_compare(campaign, out, kept)


# --------------------------------------------------------------------- what --resume checks


@pytest.fixture
def interrupted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, list[str]]:
    """A campaign interrupted (Ctrl-C) after its second chunk, in this process."""
    from depth_design.campaigns import montecarlo

    config = tmp_path / "short.toml"
    config.write_text(SHORT)
    out = tmp_path / "out"
    args = ["montecarlo", "--config", str(config), "-n", "400", "--chunk-size", "100",
            "--vary", "a2=±20%", "--out", str(out), "--no-progress"]  # fmt: skip
    calls = {"n": 0}
    real = montecarlo.run_chunk

    def flaky(task: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(montecarlo, "run_chunk", flaky)
    assert main(args) == 130
    monkeypatch.setattr(montecarlo, "run_chunk", real)
    return out, args


def test_resume_needs_the_same_campaign(
    interrupted: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out, args = interrupted
    capsys.readouterr()
    other_seed = tmp_path / "seed.toml"
    other_seed.write_text(SHORT + "[sensor]\nseed = 5\n")
    i_config = args.index("--config") + 1
    cases = [
        (["-n", "500"], "has n 400, this one 500"),
        (["--vary", "a2=±10%"], "has vary 'a2=±20%', this one 'a2=±10%'"),
        (["--chunk-size", "50"], "has chunk_size 100, this one 50"),
        (["--config", str(other_seed)], "has config_sha256"),
    ]
    for change, message in cases:
        new = list(args)
        for flag, value in zip(change[::2], change[1::2], strict=True):
            i = new.index(flag) + 1 if flag != "--config" else i_config
            new[i] = value
        assert main([*new, "--resume"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
    # the checkpoint is kept through the refusals, and the same campaign still resumes
    assert len(list(checkpoint_dir(out).glob("chunk-*.npz"))) == 2
    assert main([*args, "--resume"]) == 0
    assert json.loads((out / "montecarlo.json").read_text())["resumed"]["chunks"] == 2


def test_a_kept_campaign_is_not_overwritten_without_resume_or_force(
    interrupted: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    out, args = interrupted
    capsys.readouterr()
    assert main(args) == 2
    assert "pass --resume to continue it, or --force to start again" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0  # starts again: nothing resumed
    assert json.loads((out / "montecarlo.json").read_text())["resumed"]["chunks"] == 0


def test_resume_without_a_checkpoint_or_an_out_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["montecarlo", "-n", "10", "--resume"]) == 2
    assert "--resume needs --out DIR" in capsys.readouterr().err
    assert main(["montecarlo", "-n", "10", "--out", str(tmp_path / "o"), "--resume"]) == 2
    assert "no interrupted campaign" in capsys.readouterr().err


def test_a_damaged_checkpoint_is_a_one_line_error(
    interrupted: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    out, args = interrupted
    capsys.readouterr()
    first = sorted(checkpoint_dir(out).glob("chunk-*.npz"))[0]
    first.write_bytes(first.read_bytes()[:100])  # cut short, as a full disk would leave it
    assert main([*args, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot be read" in err and first.name in err and len(err.splitlines()) == 1
