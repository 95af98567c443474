"""The design checked on the vehicle: ``check_on_vehicle`` against independent runs.

One LQI design on the REMUS 100 design model at 1.5 m/s (its reference shaped at
1 rad/s), over a 60 s scenario at ts = 0.1 s: every number of the check is
recomputed here from the engines themselves (``simulate``, ``sweep_batch``,
``run_montecarlo``, ``design_margins``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from depth_design import ConfigError, load_config
from depth_design.analysis import design_margins
from depth_design.campaigns.sampling import parse_vary, truth_fields
from depth_design.config import Config
from depth_design.model.design_reduction import reduce_to_design
from depth_design.model.remus100 import Remus100, linearize
from depth_design.reporting import (
    DEFAULT_COEFFICIENT_ERRORS,
    Report,
    VehicleCheck,
    check_on_vehicle,
    design_report,
)
from depth_design.reporting.report import FigureBlock, TableBlock
from depth_design.reporting.vehicle_check import SECTION_TITLE, ProfileRun
from depth_design.simulation.loop import simulate
from depth_design.simulation.result import SimulationResult
from depth_design.system.models import build_models
from depth_design.system.warnings import DepthDesignWarning
from depth_design.tuning.evaluation import sweep_batch

ROOT = Path(__file__).resolve().parents[1]
SIZES = (0.5, 2.0, 30.0)
RUNS = 20
CURRENT = 0.1


@pytest.fixture(scope="module")
def remus_cfg() -> Config:
    """``examples/remus100.toml`` with the fitted design model and a stabilising LQI."""
    model = reduce_to_design(linearize(Remus100(), 1.5)).to_vehicle()
    return load_config(ROOT / "examples" / "remus100.toml").with_(
        vehicle=model,
        controller={"structure": "lqi"},
        reference={"bandwidth_rad_s": 1.0},
        scenario={"ts": 0.1, "duration": 60.0, "steps": ((5.0, 2.0), (30.0, 5.0))},
    )


@pytest.fixture(scope="module")
def check(remus_cfg: Config) -> VehicleCheck:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        return check_on_vehicle(remus_cfg, sizes=SIZES, current_w=CURRENT, mc_runs=RUNS)


def _quiet_simulate(cfg: Config) -> SimulationResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        return simulate(cfg)


def _measured(r: SimulationResult) -> tuple[float, float, float, float]:
    e = r.z_ref - r.x[:, 0]
    return (
        float(np.sqrt(np.mean(e**2))),
        float(np.max(np.abs(e))),
        float(np.max(np.abs(np.degrees(r.x[:, 1])))),
        float(np.count_nonzero(r.saturated)) * r.config.scenario.ts,
    )


# ------------------------------------------------------------------ the profile


@pytest.mark.parametrize(
    ("key", "plant"),
    [
        ("vehicle", {"current_w": 0.0}),
        ("current", {"current_w": CURRENT}),
        ("design_model", {"model": "linear"}),
    ],
)
def test_profile_equals_simulate_of_each_truth(
    check: VehicleCheck, remus_cfg: Config, key: str, plant: dict[str, Any]
) -> None:
    own = _quiet_simulate(remus_cfg.with_(plant=plant))
    p = check.profile[key]
    assert not p.diverged
    got = (p.rmse_m, p.max_abs_m, p.max_pitch_deg, p.saturated_s)
    np.testing.assert_allclose(got, _measured(own), rtol=1e-12, atol=1e-12)
    assert p.result is not None
    np.testing.assert_array_equal(p.result.x, own.x)


def test_the_current_changes_the_flight(check: VehicleCheck) -> None:
    still, current = check.profile["vehicle"], check.profile["current"]
    assert (still.current_w, current.current_w, check.current_w) == (0.0, CURRENT, CURRENT)
    assert current.rmse_m != still.rmse_m
    assert still.result is not None and current.result is not None
    assert not np.allclose(current.result.x, still.result.x)


def test_the_design_model_is_not_the_vehicle(check: VehicleCheck) -> None:
    assert check.profile["design_model"].rmse_m != check.profile["vehicle"].rmse_m
    assert check.config.plant.model == "remus100"


# ------------------------------------------------------------------ margins and steps


def test_margins_are_the_design_models(check: VehicleCheck, remus_cfg: Config) -> None:
    own = design_margins(remus_cfg.with_(plant={"model": "linear"}))
    assert list(check.margins) == list(own) == ["continuous", "discrete", "estimator_loop"]
    for key, m in own.items():
        c = check.margins[key]
        assert c.stable == m.stable
        for name in ("gm_upper_db", "gm_lower_db", "pm_deg", "disk_margin"):
            assert getattr(c, name) == pytest.approx(getattr(m, name), rel=1e-12)
    assert check.stable == all(m.stable for m in own.values())
    d = check.to_dict()["margins"]
    assert d["continuous"]["pm_deg"] == pytest.approx(own["continuous"].pm_deg)


def test_step_sweeps_equal_sweep_batch(check: VehicleCheck, remus_cfg: Config) -> None:
    vehicle = sweep_batch([remus_cfg], SIZES)
    model = sweep_batch([remus_cfg.with_(plant={"model": "linear"})], SIZES)
    for got, own in ((check.sweep_vehicle, vehicle), (check.sweep_design, model)):
        assert got.sizes_m == SIZES
        np.testing.assert_array_equal(got.settling_time_s, own.settling_time_s)
        np.testing.assert_array_equal(got.overshoot_pct, own.overshoot_pct)
    steps = check.to_dict()["steps"]
    assert steps["sizes_m"] == list(SIZES)
    assert steps["run_after_step_s"] == pytest.approx(vehicle.run_after_step_s)
    for key, own in (("vehicle", vehicle), ("design_model", model)):
        t = own.settling_time_s[0]
        assert steps[key]["settled"] == [bool(math.isfinite(v)) for v in t]
        assert steps[key]["settling_time_s"] == [None if math.isnan(v) else v for v in t]


def test_a_size_never_settled_is_shown_as_never(check: VehicleCheck) -> None:
    header, rows, _ = check.tables()[1]
    assert header[0] == "step" and len(rows) == len(SIZES)
    for j, row in enumerate(rows):
        for col, sweep in ((1, check.sweep_vehicle), (3, check.sweep_design)):
            settled = math.isfinite(sweep.settling_time_s[0, j])
            assert (row[col].text == "never") == (not settled)
            assert row[col].passed is settled


# ------------------------------------------------------------------ Monte Carlo


def test_default_coefficient_errors_parse(remus_cfg: Config) -> None:
    items = parse_vary(DEFAULT_COEFFICIENT_ERRORS, remus_cfg)
    assert len(items) == 12
    assert {i.name for i in items} <= set(truth_fields("remus100"))
    assert all(i.relative and i.half_width == 0.2 for i in items)


def test_montecarlo_counts_agree_with_its_runs(check: VehicleCheck, remus_cfg: Config) -> None:
    mc = check.montecarlo
    rmse = mc.per_run["tracking.z.rmse"]
    assert mc.n == RUNS == rmse.size == mc.bounded.size
    assert check.bounded_fraction == pytest.approx(np.count_nonzero(mc.bounded) / RUNS)
    d = check.to_dict()["montecarlo"]["vehicle"]
    assert d["runs"] == RUNS
    assert d["bounded_fraction"] == pytest.approx(np.mean(mc.bounded))
    assert d["rmse_m"]["mean"] == pytest.approx(np.mean(rmse))
    assert d["rmse_m"]["p95"] == pytest.approx(np.percentile(rmse, 95))
    assert d["rmse_m"]["max"] == pytest.approx(np.max(rmse))
    # each run's coefficients within ±20 % of the nominal, and varied
    assert set(d["coefficient_errors"]) == {i.name for i in mc.vary}
    for name, values in mc.samples.items():
        nominal = getattr(remus_cfg.remus100, name)
        assert np.all(np.abs(values - nominal) <= 0.2 * abs(nominal) + 1e-12)
        assert np.ptp(values) > 0
    # the design model's campaign: the same seeds, nothing varied
    md = check.montecarlo_design
    assert md.n == RUNS and md.vary == () and np.array_equal(md.seeds, mc.seeds)
    assert check.passed == (check.stable and bool(np.all(mc.bounded)))


# ------------------------------------------------------------------ errors and output


def test_the_check_is_a_verdict_and_prints_its_tables(check: VehicleCheck) -> None:
    """``bool`` is :attr:`passed`, also when it fails (the same check with one loop
    unstable); ``str`` is the verdict and every table of :meth:`tables`."""
    assert bool(check) is check.passed
    unstable = {**check.margins}
    key = next(iter(unstable))
    unstable[key] = dataclasses.replace(unstable[key], stable=False)
    failed = dataclasses.replace(check, margins=unstable)
    assert not failed and not failed.passed
    text = str(check)
    assert text.splitlines()[0] == f"vehicle check: {'PASSED' if check.passed else 'FAILED'}"
    assert str(failed).splitlines()[0] == "vehicle check: FAILED"
    for header, rows, caption in check.tables():
        assert caption in text and all(h in text for h in header)
        assert len(rows) > 0


def test_a_linear_truth_is_refused_in_one_line() -> None:
    with pytest.raises(ConfigError, match=r"plant.model = 'linear'") as info:
        check_on_vehicle(Config())
    assert "\n" not in str(info.value)


def test_bad_arguments_are_refused(remus_cfg: Config) -> None:
    with pytest.raises(ConfigError, match="design model"):
        check_on_vehicle(remus_cfg, mc_vary="u0=±10%")  # a [vehicle] key: the design model
    with pytest.raises(ConfigError, match="mc_runs"):
        check_on_vehicle(remus_cfg, mc_runs=1)
    with pytest.raises(ConfigError, match="current_w"):
        check_on_vehicle(remus_cfg, current_w=math.nan)


def _numbers_only(x: Any, where: str = "") -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            assert isinstance(k, str)
            _numbers_only(v, f"{where}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _numbers_only(v, f"{where}[{i}]")
    else:
        assert x is None or isinstance(x, bool | int | float), f"{where}: {x!r}"
        assert not isinstance(x, float) or math.isfinite(x), where


def test_to_dict_is_json_of_numbers(check: VehicleCheck) -> None:
    d = check.to_dict()
    _numbers_only(d)
    json.dumps(d, allow_nan=False)
    assert set(d["profile"]) == {"vehicle", "current", "design_model"}
    assert d["profile"]["vehicle"]["rmse_m"] == check.profile["vehicle"].rmse_m


def test_a_diverged_run_is_reported_as_such() -> None:
    p = ProfileRun("design_model", 0.0, math.inf, math.inf, math.inf, math.inf, None)
    assert p.diverged
    assert p.to_dict()["rmse_m"] is None and p.to_dict()["diverged"] is True


def test_display_figures_and_report_section(check: VehicleCheck) -> None:
    text = repr(check)
    assert text.startswith("VehicleCheck(lqi on remus100 at 1.5 m/s")
    assert f"Monte Carlo {RUNS} runs" in text
    html = check._repr_html_()
    assert html.count("<table") == 4
    figs = check.figures()
    assert sorted(figs) == ["montecarlo", "profile", "steps"]
    assert len(figs["profile"].axes) >= 3
    report = Report("r")
    check.add_to_report(report)
    section = report.section(SECTION_TITLE)
    assert section.status == ("pass" if check.passed else "fail")
    assert sum(isinstance(b, TableBlock) for b in section.blocks) == 4
    assert sum(isinstance(b, FigureBlock) for b in section.blocks) == 3


def test_loop_models_are_accepted(check: VehicleCheck, remus_cfg: Config) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        again = check_on_vehicle(build_models(remus_cfg), sizes=(2.0,), mc_runs=2)
    assert again.profile["vehicle"].rmse_m == check.profile["vehicle"].rmse_m


# ------------------------------------------------------------------ the design report


def test_design_report_of_a_remus_design_has_the_section(remus_cfg: Config) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        report = design_report(remus_cfg, consistency_runs=4, vehicle_runs=6)
    titles = [s.title for s in report.sections]
    assert titles[-1] == SECTION_TITLE
    section = report.section(SECTION_TITLE)
    assert len(section.figures) == 3
    assert any("6 runs each" in getattr(b, "text", "") for b in section.blocks)
    assert SECTION_TITLE in report.to_html()
