"""``depth-design tune`` and ``depth-design compare`` from the command line.

The margins of a tuned design are recomputed from the configuration it wrote,
by the analysis layer (``depth-design margins --json``), and compared with
what the tuner reported and with the requirements: not taken from the tuner.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from depth_design.cli import main
from depth_design.config.toml import load_config
from depth_design.tuning.evaluation import STEP_SIZES_M, sweep_batch

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
LOOPS = ("continuous", "discrete", "estimator_loop")

SHORT = """
[scenario]
duration = 12.0
steps = [[1.0, 10.0]]
disturbance = [[6.0, 7.0, 1.2]]
"""


@pytest.fixture
def short_toml(tmp_path: Path) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def margins_json(config: Path, capsys: pytest.CaptureFixture[str]) -> dict:  # type: ignore[type-arg]
    capsys.readouterr()
    assert main(["margins", "--config", str(config), "--json", "--no-simulate"]) == 0
    return json.loads(capsys.readouterr().out)


def assert_meets(loops: dict, min_gm_db: float = 6.0, min_pm_deg: float = 45.0) -> None:  # type: ignore[type-arg]
    for key in LOOPS:
        m = loops[key]
        assert m["stable"], key
        upper = m["gm_upper_db"]  # None: no phase crossover above 0 dB (unbounded)
        lower = m["gm_lower_db"]  # None: no lower gain margin
        assert upper is None or upper >= min_gm_db, (key, upper)
        assert lower is None or lower <= -min_gm_db, (key, lower)
        assert m["pm_deg"] is None or m["pm_deg"] >= min_pm_deg, (key, m["pm_deg"])


def test_tune_writes_a_config_whose_margins_the_analysis_confirms(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "tuned.toml"
    argv = ["tune", "--structure", "pid", "--config", str(short_toml), "--json", "--seed", "5",
            "--maxiter", "2", "--popsize", "3", "--write-config", str(out), "--quiet",
            "--no-time-domain"]  # fmt: skip
    assert main(argv) == 0
    tuned = json.loads(capsys.readouterr().out)
    assert set(tuned["margins"]) == set(LOOPS)
    assert {"settling_time_s", "overshoot_pct", "saturation_fraction", "band_m"} <= set(
        tuned["step"]
    )
    assert tuned["step"]["band_m"] == 0.2
    assert "rmse_z_30_40" in tuned["scenario"]  # None here: the 12 s run ends before 30 s
    ss = tuned["controller_ss"]
    n = len(ss["A"])
    assert len(ss["B"]) == n and len(ss["B"][0]) == 4 and len(ss["C"][0]) == n
    assert len(ss["D"][0]) == 4 and ss["dt"] == 0.02
    assert tuned["candidates_evaluated"] >= 9
    # the written config: complete, loads, and the analysis layer recomputes the same margins
    cfg = load_config(out)
    assert cfg.controller.kp == tuned["gains"]["kp"]
    loops = margins_json(out, capsys)
    assert_meets(loops)
    for key in LOOPS:
        for field in ("gm_upper_db", "gm_lower_db", "pm_deg", "disk_margin"):
            a, b = loops[key][field], tuned["margins"][key][field]
            assert (a is None and b is None) or a == pytest.approx(b, rel=1e-9, abs=1e-9)
    # simulate accepts it
    assert main(["simulate", "--config", str(out), "--out", str(tmp_path / "run")]) == 0


@pytest.mark.parametrize("name", ["tuned_pid.toml", "cascade.toml", "lqi.toml"])
def test_committed_designs_meet_the_margins_by_the_analysis_layer(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    loops = margins_json(EXAMPLES / name, capsys)
    assert_meets(loops)


def test_infeasible_request_exits_1_with_one_line_and_writes_nothing(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never.toml"
    argv = ["tune", "--config", str(short_toml), "--max-ms", "1.0", "--maxiter", "1",
            "--popsize", "3", "--write-config", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("depth-design tune: infeasible: no pid design within the search")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--crossover", "0.2"], "--crossover and --target-pm go together"),
        (["--structure", "lqi", "--crossover", "0.2", "--target-pm", "50"],
         "place a PID's crossover"),
        (["--min-pm-deg", "200"], "min_pm_deg must be a float in the range [0, 180)"),
    ],
)  # fmt: skip
def test_bad_arguments_exit_2(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", *args, "--maxiter", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_write_config_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.toml"
    out.write_text("keep")
    assert (
        main(["tune", "--crossover", "0.2", "--target-pm", "50", "--write-config", str(out)]) == 2
    )
    assert "pass --force" in capsys.readouterr().err and out.read_text() == "keep"


def test_analytic_mode_from_the_command_line(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "a.toml"
    argv = ["tune", "--config", str(short_toml), "--crossover", "0.2", "--target-pm", "50",
            "--json", "--write-config", str(out)]  # fmt: skip
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "analytic"
    assert d["margins"]["continuous"]["pm_deg"] == pytest.approx(50.0, abs=1e-6)
    assert d["margins"]["continuous"]["wgc_rad_s"] == pytest.approx(0.2, rel=1e-7)
    assert load_config(out).controller.kp == d["gains"]["kp"]


def test_compare_writes_table_figure_and_configs(
    tmp_path: Path, short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--design", f"paper={short_toml}", "--design",
            f"lqi={EXAMPLES / 'lqi.toml'}", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "| paper | estimator_loop | NO |" in text  # the paper's gains: unstable
    assert "| lqi | estimator_loop | yes |" in text
    assert {p.name for p in out.iterdir()} == {
        "comparison.json", "comparison.md", "depth_responses.png", "paper.toml", "lqi.toml"
    }  # fmt: skip
    data = json.loads((out / "comparison.json").read_text())
    assert data["designs"]["lqi"]["meets_requirements"] is True
    assert data["designs"]["paper"]["meets_requirements"] is False
    # the step sweep (reference loop) and the hold run, printed and written: the sweep
    # against the batch engine's for the same design (1e-9)
    assert "| step | paper | lqi |" in text and "| hold run: error at its end |" in text
    sweep = data["designs"]["lqi"]["sweep"]
    assert sweep["sizes_m"] == list(STEP_SIZES_M)
    fast = sweep_batch([load_config(EXAMPLES / "lqi.toml")])
    assert sweep["overshoot_pct"] == pytest.approx(fast.overshoot_pct[0].tolist(), abs=1e-9)
    assert sweep["settling_time_s"] == pytest.approx(fast.settling_time_s[0].tolist(), abs=1e-9)
    row = next(line for line in text.splitlines() if line.startswith("| 10 m |"))
    j = STEP_SIZES_M.index(10.0)
    t, o = sweep["settling_time_s"][j], sweep["overshoot_pct"][j]
    assert row.endswith(f"| {t:.2f} s / {o:.1f} % |")  # the table prints the data
    assert data["designs"]["lqi"]["hold"]["end_error_m"] > 0


def test_compare_markdown_prints_the_readme_tables(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--design", f"lqi={EXAMPLES / 'lqi.toml'}", "--markdown"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| design | GM dB | PM ° | disk α | 10 m step")
    assert lines[2].startswith("| lqi | ")
    assert lines[4] == "| step | lqi |"
    assert [line.split(" |")[0] for line in lines[6 : 6 + len(STEP_SIZES_M)]] == [
        f"| {s:g} m" for s in STEP_SIZES_M
    ]
    assert lines[6 + len(STEP_SIZES_M)].startswith("| hold run: error at its end | ")


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_bad_budget_exits_2_with_one_line(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--budget", value, "--maxiter", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "budget_s must be unset or a float in the range (0, inf); got" in err


def test_budget_that_is_not_a_number_exits_2_with_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["tune", "--budget", "ten"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --budget: invalid float value: 'ten'" in err


def test_budget_stops_the_search_and_the_json_says_so(
    short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "--config", str(short_toml), "--json", "--seed", "3", "--maxiter", "50",
            "--popsize", "3", "--budget", "0.001", "--progress", "--no-time-domain"]  # fmt: skip
    assert main(argv) == 0
    out, err = capsys.readouterr()
    tuned = json.loads(out)  # the bar is on stderr: stdout is the JSON object alone
    assert tuned["settings"]["stopped_by_budget"] is True
    assert tuned["settings"]["budget_s"] == 0.001 and tuned["generations"] == 1
    assert "tune pid" in err and "candidates" in err


def test_tune_applies_the_structures_time_domain_requirements(
    short_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the PID's hold run must end within 0.03 m: a short search misses it, exit 1, and says so
    argv = ["tune", "--config", str(short_toml), "--seed", "3", "--maxiter", "1",
            "--popsize", "3", "--quiet"]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "hold-run error ≤ 0.03 m" in err and "the hold run ends" in err
