"""Nothing lost: outputs are whole or absent, old results survive, loading runs no code.

An interruption (``KeyboardInterrupt``, what Ctrl-C raises) is injected at the
worst moments: after some figures of a run are written, and inside a file's
write after its bytes went out but before the rename. In every case the old
output folder must be byte-for-byte as it was and no temporary file or staging
folder may be left beside it.
"""

from __future__ import annotations

import builtins
import os
import pickle
import warnings
from pathlib import Path
from typing import Any

import pytest

from depth_design import ConfigError, save_config
from depth_design.cli import main
from depth_design.config.toml import config_from_toml, load_config
from depth_design.core.files import write_text_atomic
from depth_design.reporting import outputs as outputs_mod
from depth_design.simulation.loop import simulate

from .conftest import short_config

SHORT = "[scenario]\nduration = 2.0\nsteps = [[0.5, 1.0]]\ndisturbance = []\n"


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def leftovers(parent: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name not in keep)


@pytest.fixture
def old_run(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text('{"old": true}\n')
    (out / "notes.txt").write_text("my notes\n")
    return out


@pytest.fixture(scope="module")
def result() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(short_config(2.0, steps=((0.5, 1.0),), disturbance=()))


def interrupt_after(n_calls: int, real: Any) -> Any:
    calls = {"n": 0}

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        if calls["n"] > n_calls:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    return wrapped


def test_interrupt_between_figures_keeps_the_old_folder(
    old_run: Path, result: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = snapshot(old_run)
    monkeypatch.setattr(outputs_mod, "figure_png", interrupt_after(3, outputs_mod.figure_png))
    with pytest.raises(KeyboardInterrupt):
        outputs_mod.write_simulation(result, old_run, force=True)
    assert snapshot(old_run) == before
    assert leftovers(old_run.parent, {"run"}) == []


def test_interrupt_inside_a_file_write_leaves_no_temporary_file(
    old_run: Path, result: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = snapshot(old_run)
    # the bytes of the first file are written, then fsync is "interrupted" before the rename
    monkeypatch.setattr(os, "fsync", interrupt_after(0, os.fsync))
    with pytest.raises(KeyboardInterrupt):
        outputs_mod.write_simulation(result, old_run, force=True)
    assert snapshot(old_run) == before
    assert leftovers(old_run.parent, {"run"}) == []


def test_single_file_is_replaced_whole_or_not_at_all(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "config.toml"
    target.write_text("old = 1\n")
    monkeypatch.setattr(os, "replace", interrupt_after(0, os.replace))
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(target, "new = 2\n" * 10_000)
    assert target.read_text() == "old = 1\n"
    assert leftovers(tmp_path, {"config.toml"}) == []
    monkeypatch.undo()
    save_config(short_config(2.0, steps=(), disturbance=()), target)
    assert load_config(target).scenario.duration == 2.0


def test_ctrl_c_in_the_cli_writes_nothing(
    tmp_path: Path, old_run: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    before = snapshot(old_run)
    monkeypatch.setattr(outputs_mod, "figure_png", interrupt_after(5, outputs_mod.figure_png))
    status = main(["simulate", "--config", str(cfg), "--out", str(old_run), "--force"])
    assert status == 130
    assert "interrupted; nothing was written" in capsys.readouterr().err
    assert snapshot(old_run) == before
    fresh = tmp_path / "fresh"
    assert main(["simulate", "--config", str(cfg), "--out", str(fresh)]) == 130
    assert not fresh.exists()
    assert leftovers(tmp_path, {"short.toml", "run"}) == []


def test_existing_output_needs_force(tmp_path: Path, old_run: Path, capsys: Any) -> None:
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    before = snapshot(old_run)
    assert main(["simulate", "--config", str(cfg), "--out", str(old_run)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass --force to replace it" in err
    assert snapshot(old_run) == before
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    assert main(["simulate", "--config", str(cfg), "--out", str(a_file), "--force"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert a_file.read_text() == "x"
    assert main(["simulate", "--config", str(cfg), "--out", str(old_run), "--force"]) == 0
    assert "notes.txt" not in snapshot(old_run)


PAYLOADS = [
    "[controller]\nkp = \"__import__('os').system('touch {marker}')\"\n",
    "[controller]\n\"__import__('os').system('touch {marker}')\" = 1\n",
    "[\"__import__('os').system('touch {marker}')\"]\nx = 1\n",
    '[scenario]\nsteps = [["eval(\'open(\\"{marker}\\", \\"w\\")\')", 1.0]]\n',
    "[controller]\nfeedback = \"!!python/object/apply:os.system ['touch {marker}']\"\n",
    '[kalman]\nq_diag = {{ __reduce__ = "os.system", args = ["touch {marker}"] }}\n',
    "[vehicle]\nu0 = 1979-05-27T07:32:00Z\n",
]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_loading_a_config_never_executes_code(
    payload: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    marker = tmp_path / "pwned"
    text = payload.format(marker=marker)

    def forbidden(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("config loading tried to execute code")

    for name in ("eval", "exec"):
        monkeypatch.setattr(builtins, name, forbidden)
    monkeypatch.setattr(pickle, "loads", forbidden)
    monkeypatch.setattr(os, "system", forbidden)
    path = tmp_path / "evil.toml"
    path.write_text(text)
    with pytest.raises(ConfigError):
        load_config(path)
    with pytest.raises(ConfigError):
        config_from_toml(text)
    assert not marker.exists()
