"""``depth-design margins``: the table, the JSON, the CI gate's exit codes and JUnit XML.

The passing design is ``examples/passing_pid.toml``; the failing one is the paper's
(``examples/paper.toml``, the defaults).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from depth_design import Config, config_from_toml
from depth_design.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PASSING = str(EXAMPLES / "passing_pid.toml")
PAPER = str(EXAMPLES / "paper.toml")
LOOP_KEYS = {
    "gm_db",
    "pm_deg",
    "wpc_rad_s",
    "wgc_rad_s",
    "delay_margin_s",
    "disk_margin",
    "ms",
    "stable",
    "poles",
}


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["margins", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def junit_cases(path: Path) -> list[tuple[str, str, str | None]]:
    root = ET.parse(path).getroot()
    cases = []
    for case in root.iter("testcase"):
        fail = case.find("failure")
        error = case.find("error")
        outcome = "failure" if fail is not None else "error" if error is not None else None
        cases.append((case.get("classname", ""), case.get("name", ""), outcome))
    return cases


def test_examples_are_full_configs() -> None:
    assert config_from_toml((EXAMPLES / "paper.toml").read_text()) == Config()
    cfg = config_from_toml((EXAMPLES / "passing_pid.toml").read_text())
    assert (cfg.controller.kp, cfg.controller.ki, cfg.controller.kd) == (0.016, 0.001, 0.015)


def test_passing_design_passes_the_gate(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    junit = tmp_path / "reports" / "margins.xml"
    code, out, err = run(
        capsys, "--config", PASSING, "--check", "--junit", str(junit), "--no-simulate"
    )
    assert code == 0, out + err
    assert "gate: PASSED (9 checks, 0 failed)" in out
    cases = junit_cases(junit)
    assert len(cases) == 9 and all(outcome is None for *_, outcome in cases)
    assert {c for c, _, _ in cases} == {
        "margins.continuous",
        "margins.discrete",
        "margins.estimator_loop",
    }
    assert {n for _, n, _ in cases} == {"stable", "gain_margin", "phase_margin"}


def test_paper_design_fails_the_gate(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    junit = tmp_path / "margins.xml"
    code, out, _err = run(
        capsys, "--config", PAPER, "--check", "--junit", str(junit), "--no-simulate"
    )
    assert code == 1
    assert "gate: FAILED (9 checks, 9 failed)" in out
    assert "continuous: stable FAILED: closed loop unstable (largest Re(p) = 1.273" in out
    cases = junit_cases(junit)
    assert len(cases) == 9 and all(outcome == "failure" for *_, outcome in cases)
    root = ET.parse(junit).getroot()
    assert root.find("testsuite").get("failures") == "9"  # type: ignore[union-attr]


def test_thresholds_say_which_criterion_and_by_how_much(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    junit = tmp_path / "m.xml"
    code, out, err = run(
        capsys,
        "--config",
        PASSING,
        "--check",
        "--json",
        "--min-pm-deg",
        "80",
        "--min-disk-margin",
        "0.7",
        "--junit",
        str(junit),
        "--no-simulate",
    )
    assert code == 1
    data = json.loads(out)  # stdout is the JSON alone
    assert data["gate"]["passed"] is False
    # each failure on stderr, with its value and by how much it misses
    pm, wgc = data["continuous"]["pm_deg"], data["continuous"]["wgc_rad_s"]
    assert 70 < pm < 80
    assert (
        f"continuous: phase_margin FAILED: PM = {pm:.4g}° at {wgc:.4g} rad/s, needs |PM| ≥ 80°, "
        f"short by {80 - pm:.3g}°"
    ) in err
    alpha = data["discrete"]["disk_margin"]
    assert alpha < 0.7
    assert (
        f"discrete: disk_margin FAILED: α = {alpha:.4g}, needs ≥ 0.7, short by "
        f"{0.7 - alpha:.3g}" in err
    )
    shortfalls = {(c["loop"], c["criterion"]): c["shortfall"] for c in data["gate"]["checks"]}
    assert shortfalls[("continuous", "phase_margin")] == pytest.approx(80 - pm)
    assert shortfalls[("continuous", "gain_margin")] == 0.0
    failed = {(c, n) for c, n, o in junit_cases(junit) if o == "failure"}
    assert ("margins.estimator_loop", "phase_margin") in failed
    assert ("margins.continuous", "gain_margin") not in failed
    assert len(junit_cases(junit)) == 12  # 3 loops × 4 criteria


def test_bad_config_exits_2_with_one_line_and_a_junit_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nkp = 'fast'\n")
    junit = tmp_path / "m.xml"
    code, out, err = run(capsys, "--config", str(bad), "--check", "--junit", str(junit))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "controller.kp" in err and "'fast'" in err
    assert junit_cases(junit) == [("margins.config", "configuration", "error")]


def test_bad_threshold_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _out, err = run(capsys, "--min-gm-db", "-3", "--check")
    assert code == 2 and "gate.min_gm_db" in err and "-3.0" in err
    with pytest.raises(SystemExit) as exc:
        main(["margins", "--min-gm-db", "six"])
    assert exc.value.code == 2 and "invalid float value" in capsys.readouterr().err


def test_json_has_the_issue_keys(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The paper's gains, simulated over one 10 m step (40 s, to keep the test short): every
    loop's keys, limit_cycle's, nulls with notes."""
    cfg = tmp_path / "short.toml"
    cfg.write_text(
        "[scenario]\nduration = 40.0\nsteps = [[0.5, 10.0]]\ndisturbance = []\n"
        "sine_amplitude = 0.0\n"
    )
    code, out, err = run(capsys, "--json", "--config", str(cfg))
    assert code == 0, err
    data = json.loads(out)
    for key in ("continuous", "discrete", "estimator_loop"):
        assert LOOP_KEYS <= set(data[key]), key
        assert data[key]["stable"] is False
    assert data["continuous"]["gm_upper_db"] is None
    assert "gm_upper_db" in data["continuous"]["notes"]
    lc = data["limit_cycle"]
    assert {"predicted", "amplitude", "frequency_rad_s"} <= set(lc)
    assert lc["predicted"] is True
    assert lc["frequency_rad_s"] == pytest.approx(1.0174, abs=1e-3)
    assert lc["measured"]["limit_cycle"] is True
    assert abs(lc["relative_difference"]["frequency"]) < 0.03
    assert "gate" not in data


def test_table_and_plots(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "plots"
    code, out, err = run(capsys, "--plots", str(out_dir), "--no-simulate")
    assert code == 0, err
    for word in (
        "continuous",
        "discrete",
        "estimator_loop",
        "limit cycle",
        "discretisation",
        "largest stable Euler ts",
    ):
        assert word in out
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted(
        [
            "bode.png",
            "nyquist.png",
            "root_locus.png",
            "root_locus_discrete.png",
            "gang_of_four.png",
            "describing_function.png",
            "discretization.png",
            "margins.json",
            "config.toml",
        ]
    )
    assert config_from_toml((out_dir / "config.toml").read_text()) == Config()
    code, out, err = run(capsys, "--plots", str(out_dir), "--no-simulate")
    assert code == 2 and "--force" in err
