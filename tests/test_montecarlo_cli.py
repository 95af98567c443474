"""``depth-design montecarlo``: its JSON, its output folder and its one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depth_design.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

SHORT = """
[scenario]
duration = 3.0
steps = [[0.5, 10.0], [2.0, 5.0]]
disturbance = []
"""


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def test_json_has_the_documented_keys(
    config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["montecarlo", "--config", str(config_file), "-n", "8", "--vary",
                 "u0=±10%,a2=±20%", "--json", "--no-progress"])  # fmt: skip
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n"] == 8 and d["elapsed_s"] > 0 and d["engine"] == "batch"
    assert d["vary"] == ["u0=±10%", "a2=±20%"]
    assert {"tracking.z.rmse", "estimation.z.rmse", "control.saturated_fraction"} <= set(
        d["metrics"]
    )
    assert set(d["metrics"]["tracking.z.rmse"]["percentiles"]) == {"p5", "p50", "p95"}
    assert 0.0 <= d["stable_fraction"] <= 1.0
    for stat in ("nees", "nis"):
        assert {"mean", "lower", "upper", "passed"} <= set(d["consistency"][stat])
    assert {"gm_db", "pm_deg"} <= set(d["margins"])


def test_out_folder_and_refusal_to_overwrite(
    config_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mc"
    args = ["montecarlo", "--config", str(config_file), "-n", "4", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "4 runs (noise seeds only)" in text and "NEES" in text and f"wrote {out}" in text
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([
        "config.toml", "consistency_nees.png", "consistency_nis.png", "fan.png",
        "histograms.png", "margins.png", "montecarlo.json", "runs.csv",
    ])  # fmt: skip
    assert json.loads((out / "montecarlo.json").read_text())["n"] == 4
    assert len((out / "runs.csv").read_text().splitlines()) == 5
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not empty; pass --force" in err
    assert main([*args, "--force"]) == 0


def test_reference_engine(config_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["montecarlo", "--config", str(config_file), "-n", "2", "--engine",
                 "reference", "--json"])  # fmt: skip
    assert code == 0
    assert json.loads(capsys.readouterr().out)["engine"] == "reference"


def test_summary_of_a_campaign_with_sensor_faults(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "faulty.toml"
    path.write_text(SHORT + "[faults]\ndropout_windows = [[1.0, 1.5]]\nnis_gate = 16.27\n")
    assert main(["montecarlo", "--config", str(path), "-n", "3"]) == 0
    out = capsys.readouterr().out
    assert "filter    diverging (windowed NIS test) in 0.0 % of the runs" in out
    # the 1.0-1.5 s dropout window: 25 steps of prediction only, 0.50 s, in every run
    assert "faults    prediction only for up to 0.50 s (median over the runs" in out
    assert "no NIS ensemble test" in out and "NIS  mean" not in out and "NEES mean" in out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["-n", "4", "--vary", "a2=20%"], "--vary item 'a2=20%' must look like"),
        (["-n", "4", "--vary", "zz=±1%"], "names an unknown parameter 'zz'"),
        (["-n", "1"], "n must be an integer ≥ 2; got 1"),
        (["-n", "4", "--tail-bound", "0"], "tail_bound_m must be a float in the range"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    extra: list[str], message: str, config_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["montecarlo", "--config", str(config_file), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("depth-design montecarlo: error: ") and message in err
    assert err.count("\n") == 1


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["montecarlo", "-n", "0"])
    assert info.value.code == 2
    assert "must be ≥ 1" in capsys.readouterr().err
