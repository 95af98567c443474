"""``depth-design simulate``: outputs, refusal to overwrite, reproducibility, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depth_design.cli import main

from .conftest import run_command

SHORT = """
[scenario]
duration = 3.0
steps = [[0.5, 10.0]]
disturbance = [[1.0, 1.5, 1.2]]
"""

EXPECTED_FILES = {
    "trajectories.csv", "metrics.json", "config.toml",
    "fig1_depth.png", "fig2_pitch.png", "fig3_pitch_rate.png", "fig4_command.png",
    "fig5_normalized_errors.png", "fig6_error_indices.png", "fig7_estimation_errors.png",
}  # fmt: skip


@pytest.fixture
def short_toml(tmp_path: Path) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def test_simulate_writes_every_output(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(short_toml), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == EXPECTED_FILES
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["tracking"]) == {"z", "theta", "q"}
    assert set(metrics["tracking"]["z"]) == {"mae", "rmse", "bias", "std", "max_abs"}
    assert "saturated_fraction" in metrics["control"]
    assert metrics["steps"][0]["size"] == 10.0
    assert "tracking" in capsys.readouterr().out
    # the resolved config reproduces the run
    out2 = tmp_path / "again"
    assert main(["simulate", "--config", str(out / "config.toml"), "--out", str(out2)]) == 0
    assert (out2 / "trajectories.csv").read_bytes() == (out / "trajectories.csv").read_bytes()


def test_same_config_same_files(tmp_path: Path, short_toml: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    main(["simulate", "--config", str(short_toml), "--out", str(a)])
    main(["simulate", "--config", str(short_toml), "--out", str(b)])
    for name in EXPECTED_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_refuses_non_empty_out_without_force(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["simulate", "--config", str(short_toml), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass --force" in err
    assert (out / "keep.txt").read_text() == "mine"
    assert main(["simulate", "--config", str(short_toml), "--out", str(out), "--force"]) == 0
    assert {p.name for p in out.iterdir()} == EXPECTED_FILES
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.")]


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ("[scenario]\nts = -1\n", "scenario.ts must be a float in the range (0, inf); got -1"),
        ("[controller]\nfeedback = 'x'\n", "controller.feedback must be one of"),
        ("[vehicel]\n", "did you mean [vehicle]?"),
        ("[kalman]\nr_diag = [1, 2]\n", "kalman.r_diag must be a list of 3 floats"),
    ],
)
def test_bad_config_exits_2_with_one_line(tmp_path: Path, toml: str, message: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    proc = run_command("simulate", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


def test_missing_config_file_and_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["simulate", "--config", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
        == 2
    )
    assert "cannot read config file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["simulate"])
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
