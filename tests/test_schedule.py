"""Gain scheduling over forward speed: the section, the interpolation, the designs over
speed, the frozen-speed check, the ramp and the ``schedule`` command.

The known answers: a design point of the schedule is the design made there (the same
gains, the same margins to 1e-9: both are computed from the same floats, the schedule's
through its TOML file); between points every parameter is the straight line between its
neighbours; the linear plant's speed scaling is the stated power law (b1 ∝ U², a1 ∝ U,
a2 and tau_act kept), checked against the numbers written out by hand.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from depth_design.analysis.summary import design_margins
from depth_design.cli import main
from depth_design.config import Config, config_from_toml, config_to_toml, load_config
from depth_design.config.schedule import Schedule, schedule_columns
from depth_design.core.errors import ConfigError
from depth_design.model.vehicle import Vehicle
from depth_design.scheduling.check import check_schedule
from depth_design.scheduling.design import design_schedule
from depth_design.scheduling.frozen import (
    fixed_schedule,
    frozen_config,
    schedule_speeds,
    scheduled_values,
)
from depth_design.scheduling.speed import at_speed, parse_speeds, scale_vehicle
from depth_design.system.models import build_models

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

SPEEDS = [8.0, 10.0, 12.0]


@pytest.fixture(scope="module")
def lqi_schedule() -> tuple[Config, object]:
    """The LQI's gain recomputed by dlqr at 8, 10 and 12 m/s on the paper's model, scaled."""
    cfg = Config().with_(controller={"structure": "lqi"})
    res = design_schedule(cfg, SPEEDS, design="lqr")
    return cfg, res


def _margin_numbers(models: object) -> np.ndarray:
    m = design_margins(models)  # type: ignore[arg-type]
    return np.array(
        [[v.gm_db, v.gm_upper_db, v.gm_lower_db, v.pm_deg, v.stability_index] for v in m.values()]
    )


def test_scaling_rule_by_hand() -> None:
    # the paper's model (u0 = 10, a1 = 0.8, a2 = 1.2, b1 = 2.5, tau = 0.5) at 15 m/s: s = 1.5
    v = scale_vehicle(Vehicle(), 15.0)
    assert (v.u0, v.a2, v.tau_act) == (15.0, 1.2, 0.5)
    assert v.a1 == pytest.approx(0.8 * 1.5, rel=1e-15)
    assert v.b1 == pytest.approx(2.5 * 2.25, rel=1e-15)
    # the rule composes: 10 → 15 → 8 is 10 → 8
    w = scale_vehicle(v, 8.0)
    assert np.allclose([w.a1, w.b1], [0.8 * 0.8, 2.5 * 0.64], rtol=1e-14)


def test_schedule_at_a_design_point_is_the_design_made_there(lqi_schedule) -> None:
    cfg, res = lqi_schedule
    sched = config_from_toml(config_to_toml(res.config))  # through the file, as written
    assert sched == res.config
    for u in SPEEDS:
        made = build_models(at_speed(replace(cfg, schedule=Schedule()), u))  # dlqr there
        frozen = build_models(frozen_config(sched, u))  # the interpolated K, explicit
        assert frozen.config.lqi.K is not None
        np.testing.assert_allclose(frozen.law.K, made.law.K, rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            _margin_numbers(frozen), _margin_numbers(made), rtol=1e-9, atol=1e-9
        )
    # the written sections are the design frozen at the configuration's speed (u0 = 10)
    assert frozen_config(sched) == sched


def test_interpolation_is_exact_at_nodes_and_linear_between(lqi_schedule) -> None:
    _, res = lqi_schedule
    sched = res.config.schedule
    table = sched.table()
    for i, u in enumerate(SPEEDS):
        assert list(sched.values("lqi", u).values()) == table[i].tolist()
    mid = sched.values("lqi", 9.0)
    quarter = sched.values("lqi", 10.5)
    for j, c in enumerate(schedule_columns("lqi")):
        assert mid[c] == pytest.approx(0.5 * (table[0, j] + table[1, j]), rel=1e-12, abs=1e-15)
        assert quarter[c] == pytest.approx(
            0.75 * table[1, j] + 0.25 * table[2, j], rel=1e-12, abs=1e-15
        )
    # outside the table the end rows are held; "nearest" takes the nearest row
    assert list(sched.values("lqi", 20.0).values()) == table[-1].tolist()
    near = replace(sched, interpolation="nearest")
    assert list(near.values("lqi", 9.2).values()) == table[1].tolist()
    # the K a frozen config flies is the interpolated one
    f = frozen_config(res.config, 9.0)
    assert f.lqi.K == tuple(mid[f"lqi.K[{i}]"] for i in range(5))


def test_config_round_trips_and_empty_schedule_is_not_written(tmp_path: Path) -> None:
    cfg = Config().with_(
        schedule={
            "points": ((8.0, 1.0, 0.3, 0.3), (12.0, 2.0, 0.5, 0.3)),
            "interpolation": "nearest",
        }
    )
    text = config_to_toml(cfg)
    assert "[schedule]" in text and "schedule.points columns: speed [m/s], controller.kp" in text
    assert config_from_toml(text) == cfg
    assert "[schedule]" not in config_to_toml(Config())  # unchanged files without one
    assert Config().schedule.active is False


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        ("points = [[1.0, 2.0], [0.5, 1.0]]", r"^schedule\.points must be .*increasing; got "),
        ("points = [[0.0, 2.0]]", r"^schedule\.points must be .*speeds > 0.*; got "),
        ("points = [[1.0, 2.0], [2.0]]", r"^schedule\.points must be .*one width.*; got "),
        (
            "points = [[1.0, 2.0]]",
            r"^schedule\.points must have 4 columns for controller\.structure = 'pid' "
            r"\(speed, controller\.kp, controller\.ki, controller\.kd\); got rows of 2$",
        ),
        ('interpolation = "cubic"', r"^schedule\.interpolation must be one of 'linear'"),
        ('design = "guess"', r"^schedule\.design must be one of 'tune', 'lqr'; got 'guess'$"),
    ],
)
def test_bad_schedule_is_a_one_line_error(body: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern) as info:
        frozen_config(config_from_toml(f"[schedule]\n{body}\n"))  # the width: where used
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "text", ["1:2", "2:1:0.5", "1:2:0", "1:2:0.3", "a:b:c", "1,1", "0,1", "-1:1:1", "", "1:inf:1"]
)
def test_bad_speeds_are_one_line_errors(text: str) -> None:
    with pytest.raises(ConfigError, match=r"^--speeds") as info:
        parse_speeds(text)
    assert "\n" not in str(info.value)


def test_speed_grids() -> None:
    assert parse_speeds("0.5:2.5:0.25").tolist() == [0.5 + 0.25 * i for i in range(9)]
    cfg = Config().with_(schedule={"points": ((8.0, 1.0, 0.3, 0.3), (12.0, 2.0, 0.5, 0.3))})
    speeds, fine = schedule_speeds(cfg)
    assert speeds.tolist() == [8.0, 12.0] and fine.size == 11
    np.testing.assert_allclose(fine, np.linspace(8.0, 12.0, 11), atol=1e-12)
    with pytest.raises(ConfigError, match="no \\[schedule\\]"):
        schedule_speeds(Config())
    assert fixed_schedule(cfg, 11.0).points == ((12.0, 2.0, 0.5, 0.3),)


def test_lqr_design_needs_the_lqi() -> None:
    with pytest.raises(ConfigError, match=r"design 'lqr' .* needs structure 'lqi'; got 'pid'"):
        design_schedule(Config(), [8.0, 10.0], design="lqr")


def test_tuned_pid_schedule_point_equals_its_tuning() -> None:
    from depth_design.tuning.requirements import StepRequirements
    from depth_design.tuning.search import tune

    cfg = Config()
    cfg = replace(
        cfg, scenario=replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),), disturbance=())
    )
    kw = {"maxiter": 1, "popsize": 3, "time_domain": StepRequirements()}
    res = design_schedule(cfg, [9.0, 11.0], structure="pid", **kw)  # type: ignore[arg-type]
    assert [p.status for p in res.points] == ["designed", "designed"]
    alone = tune(at_speed(cfg, 11.0), structure="pid", progress=False, **kw)  # type: ignore[arg-type]
    frozen = frozen_config(res.config, 11.0)
    assert scheduled_values(frozen) == scheduled_values(alone.config)
    np.testing.assert_allclose(
        _margin_numbers(build_models(frozen)),
        _margin_numbers(build_models(alone.config)),
        rtol=1e-9,
    )


def test_check_compares_scheduled_and_fixed(lqi_schedule) -> None:
    _, res = lqi_schedule
    chk = check_schedule(res.config, refine=4)
    assert chk.fine.size == 9 and chk.fixed_speed == 10.0
    s, f = chk.margins["scheduled"], chk.margins["fixed"]
    i10 = int(np.argmin(np.abs(chk.fine - 10.0)))
    for key in s:  # at the fixed design's own speed both are the same design
        assert s[key].pm_deg[i10] == pytest.approx(f[key].pm_deg[i10], abs=1e-9)
    at8 = design_margins(build_models(frozen_config(res.config, 8.0)))
    assert s["estimator_loop"].pm_deg[0] == pytest.approx(at8["estimator_loop"].pm_deg, abs=1e-6)
    d = json.loads(json.dumps(chk.to_dict()))
    assert d["worst"]["scheduled"]["estimator_loop"]["pm_deg"]["value"] is not None
    assert "<table" in chk._repr_html_()


def test_cli_end_to_end_and_scheduled_config_is_accepted(tmp_path: Path, capsys) -> None:
    cfg = Config().with_(controller={"structure": "lqi"})
    cfg = replace(
        cfg, scenario=replace(cfg.scenario, duration=20.0, steps=((2.0, 5.0),), disturbance=())
    )
    src = tmp_path / "lqi.toml"
    src.write_text(config_to_toml(cfg))
    out = tmp_path / "sched"
    argv = [
        "schedule",
        "--config",
        str(src),
        "--speeds",
        "8:12:2",
        "--design",
        "lqr",
        "--refine",
        "2",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "gains.png",
        "margins.png",
        "ramp.png",
        "schedule.json",
        "schedule.toml",
    ]
    numbers = json.loads((out / "schedule.json").read_text())
    assert numbers["check"]["fine_speeds_m_s"] == [8.0, 9.0, 10.0, 11.0, 12.0]
    assert set(numbers["ramp"]["figures"]) == {"scheduled", "fixed"}
    sched = load_config(out / "schedule.toml")
    assert sched.schedule.speeds.tolist() == [8.0, 10.0, 12.0]
    # an existing folder is refused without --force, nothing changed
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    # simulate and montecarlo accept it (frozen at vehicle.u0 = 10 m/s)
    assert (
        main(["simulate", "--config", str(out / "schedule.toml"), "--out", str(tmp_path / "sim")])
        == 0
    )
    assert (
        main(
            [
                "montecarlo",
                "--config",
                str(out / "schedule.toml"),
                "--runs",
                "2",
                "--engine",
                "reference",
            ]
        )
        == 0
    )
    capsys.readouterr()
    # margins: the frozen design, and the schedule at every design point and between them
    code = main(["margins", "--config", str(out / "schedule.toml"), "--json", "--check",
                 "--no-simulate"])  # fmt: skip
    data = json.loads(capsys.readouterr().out)
    check = data["schedule"]
    # ten times finer than the design points 8, 10, 12 m/s
    assert check["fine_speeds_m_s"] == pytest.approx(np.linspace(8.0, 12.0, 21).tolist())
    names = {(c["loop"], c["criterion"]) for c in data["gate"]["checks"]}
    assert ("schedule.estimator_loop", "phase_margin") in names
    failed = [c for c in data["gate"]["checks"] if not c["passed"]]
    assert (code == 1) == bool(failed)
    # the report gets the section
    assert main(["report", "--config", str(out / "schedule.toml"), "--out",
                 str(tmp_path / "report")]) == 0  # fmt: skip
    html = (tmp_path / "report" / "report.html").read_text()
    assert "Over the speed range" in html and "schedule.discrete: phase_margin" in html


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--speeds", "8:12"], "--speeds must be"),
        (["--speeds", "8:12:2", "--structure", "pdi"], "structure must be one of"),
        (["--speeds", "8:12:2", "--design", "lqr"], "design 'lqr'"),
        (["--speeds", "8:12:2", "--ramp", "3"], "--ramp must be"),
    ],
)
def test_cli_bad_input_writes_nothing(tmp_path: Path, capsys, extra, message) -> None:
    out = tmp_path / "o"
    assert main(["schedule", *extra, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_remus_trim_impossible_is_an_error_and_a_short_ramp() -> None:
    remus = load_config(Path(__file__).parents[1] / "examples" / "remus100_lqi.toml")
    with pytest.raises(ConfigError, match=r"^trim: no level flight at 1 m/s"):
        design_schedule(remus, [1.0, 1.5], design="lqr")
    from depth_design.scheduling.ramp import fly_ramp

    res = design_schedule(remus, [1.5, 2.0], design="lqr")
    ramp = fly_ramp(res.config, refine=1, duration=60.0)
    s = ramp.runs["scheduled"]
    assert s.speed[0] == 1.5 and s.speed[-1] == 2.0 and np.all(np.isfinite(s.z))
    assert math.isfinite(s.metrics.rmse_m)


def test_best_fixed_gain_design_keeps_the_best_worst_case(lqi_schedule) -> None:
    from depth_design.scheduling.check import best_fixed_speed

    _, res = lqi_schedule
    sched = res.config
    best = best_fixed_speed(sched, refine=2)
    ranks = {}
    for u in SPEEDS:  # each design point held at every speed, through check_schedule
        fixed = check_schedule(sched, refine=2, fixed_speed=u).margins["fixed"]
        ranks[u] = (
            all(bool(np.all(m.stable)) for m in fixed.values()),
            min(float(np.min(np.abs(m.pm_deg))) for m in fixed.values()),
        )
    assert ranks[best] == max(ranks.values())
