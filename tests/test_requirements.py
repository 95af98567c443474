"""One margin requirements type, one evaluator, and verdicts that behave as verdicts.

The gate, the worst case, the tuner's constraints and its robust rounds all take
:class:`~depth_design.analysis.requirements.MarginRequirements` and judge it with
:func:`~depth_design.analysis.requirements.margin_shortfalls`; these tests hold the
evaluator's rows to the definitions written out independently here (``X − min |GM|``,
``Y − |PM|``), and the pass/fail results to ``bool`` and ``str``.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import fields

import numpy as np
import pytest

import depth_design as dd
from depth_design.analysis import gate as gate_module
from depth_design.analysis import stacked_margins, worst_case
from depth_design.analysis.gate import CriterionResult, GateThresholds, check_margins
from depth_design.analysis.requirements import (
    DEFAULT_MIN_GM_DB,
    DEFAULT_MIN_PM_DEG,
    MarginRequirements,
    criteria,
    margin_shortfalls,
    stacked_criteria,
    worst_shortfalls,
)
from depth_design.analysis.stacked_margins import stacked_design_margins
from depth_design.analysis.summary import design_margins
from depth_design.analysis.uncertainty import UncertainBox
from depth_design.analysis.worst_case import worst_case_margins
from depth_design.cli import main
from depth_design.config.toml import load_config
from depth_design.core.errors import ConfigError
from depth_design.tuning import requirements as tuning_requirements
from depth_design.tuning import search

EXAMPLES = ["paper", "passing_pid", "tuned_pid", "cascade", "lqi", "remus100"]


# ------------------------------------------------------------------ one type, one place


def test_one_requirements_type_under_every_name() -> None:
    assert issubclass(GateThresholds, MarginRequirements)  # the gate's name for its errors
    assert fields(GateThresholds) == fields(MarginRequirements)
    assert tuning_requirements.MarginRequirements is MarginRequirements
    assert dd.tuning.MarginRequirements is MarginRequirements
    req = MarginRequirements()
    assert (req.min_gm_db, req.min_pm_deg) == (DEFAULT_MIN_GM_DB, DEFAULT_MIN_PM_DEG) == (6, 45)
    assert req.max_ms is None and req.min_disk_margin is None


def test_the_defaults_come_from_one_place() -> None:
    """The CLI options, Design.check, the tuners and the schedule take the requirements'
    defaults, and no module but the requirements' writes them as numbers."""
    from depth_design.scheduling import design as scheduling_design

    for function in (dd.Design.check, search.tune, search.tune_pid, search.tune_cascade,
                     search.tune_lqi, scheduling_design.design_schedule):  # fmt: skip
        parameters = inspect.signature(function).parameters
        assert parameters["min_gm_db"].default == DEFAULT_MIN_GM_DB, function
        assert parameters["min_pm_deg"].default == DEFAULT_MIN_PM_DEG, function
    import argparse

    from depth_design.cli import margins as cli_margins
    from depth_design.cli import report as cli_report
    from depth_design.cli import schedule as cli_schedule
    from depth_design.cli import tune as cli_tune

    for module in (cli_margins, cli_tune, cli_schedule, cli_report):
        source = inspect.getsource(module)
        assert "default=6" not in source and "default=45" not in source, module.__name__
        parser = argparse.ArgumentParser()
        module.add_parser(parser.add_subparsers())
        sub = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
        (p,) = sub.values()
        assert p.get_default("min_gm_db") == DEFAULT_MIN_GM_DB, module.__name__
        assert p.get_default("min_pm_deg") == DEFAULT_MIN_PM_DEG, module.__name__


def test_one_search_grid_density() -> None:
    assert search.SEARCH_POINTS_PER_DECADE is stacked_margins.SEARCH_POINTS_PER_DECADE
    assert worst_case.SEARCH_POINTS_PER_DECADE is stacked_margins.SEARCH_POINTS_PER_DECADE
    for module in (search, worst_case):
        assert "SEARCH_POINTS_PER_DECADE = " not in inspect.getsource(module)


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("min_gm_db", -1.0, r"\[0, inf\)"),
        ("min_pm_deg", 180.0, r"\[0, 180\)"),
        ("max_ms", 0.9, r"\[1, inf\)"),
        ("min_disk_margin", -0.1, r"\[0, 2\]"),
        ("min_disk_margin", 2.01, r"\[0, 2\]"),
        ("min_gm_db", math.nan, r"\[0, inf\)"),
    ],
)
def test_bad_requirements_are_one_line_errors(field: str, value: float, allowed: str) -> None:
    with pytest.raises(ConfigError, match=rf"^requirements\.{field} must be .*{allowed}") as e:
        MarginRequirements(**{field: value})
    assert "\n" not in str(e.value) and str(e.value).endswith(f"got {value}")


@pytest.mark.parametrize("alpha", [0.0, 2.0])
def test_both_ends_of_the_disk_margin_range_are_allowed(alpha: float) -> None:
    """α lies in [0, 2] (α = 1/‖S − 1/2‖∞ and S → 1): both ends are thresholds."""
    assert MarginRequirements(min_disk_margin=alpha).min_disk_margin == alpha


# ------------------------------------------------------------------------ the evaluator


@pytest.mark.parametrize("name", EXAMPLES)
def test_gate_rows_are_the_evaluators_and_the_written_definitions(name: str) -> None:
    """The gate's gain criterion misses by X − min |GM| over every phase crossover and its
    phase criterion by Y − |PM| (exactly: the same floating-point operations), the
    verdict is ``stable and shortfall ≤ 0``, and the tuner's rows come from the same
    evaluator (``criteria``)."""
    req = MarginRequirements(min_gm_db=8.0, min_pm_deg=50.0, max_ms=1.5, min_disk_margin=0.6)
    margins = design_margins(load_config(f"examples/{name}.toml"))
    result = check_margins(margins, req)
    for key, m in margins.items():
        rows = {c.criterion: c for c in result.checks if c.loop == key}
        assert list(rows) == [
            "stable", "gain_margin", "phase_margin", "peak_sensitivity", "disk_margin",
        ]  # fmt: skip
        expected = {
            "gain_margin": req.min_gm_db - m.gm_min_abs_db,
            "phase_margin": req.min_pm_deg - abs(m.pm_deg),
            "peak_sensitivity": m.ms - req.max_ms,  # type: ignore[operator]
            "disk_margin": req.min_disk_margin - m.disk_margin,  # type: ignore[operator]
        }
        assert rows["stable"].passed is m.stable
        for criterion, short in expected.items():
            c = rows[criterion]
            assert c.passed is (m.stable and short <= 0), (key, criterion)
            want = 0.0 if c.passed else (short if m.stable else math.inf)
            assert c.shortfall == want, (key, criterion)
        tuner = [v for v, _ in criteria(m, req)]
        written = [
            (m.stability_index - (1.0 if m.dt is not None else 0.0)) + 1e-9,
            req.min_gm_db - m.gm_upper_db,
            m.gm_lower_db + req.min_gm_db,
            req.min_pm_deg - m.pm_deg,
            m.ms - req.max_ms,  # type: ignore[operator]
            req.min_disk_margin - m.disk_margin,  # type: ignore[operator]
        ]
        assert tuner == [float(np.clip(v, -1e6, 1e6)) for v in written]


def test_stacked_rows_equal_the_single_loops() -> None:
    """The tuner's stacked constraints equal each loop's own (the stacked margins match
    loop_margins to rounding: rtol 1e-8 on the rows)."""
    req = MarginRequirements(max_ms=1.6, min_disk_margin=0.5)
    configs = [load_config(f"examples/{n}.toml") for n in ("passing_pid", "tuned_pid")]
    stacks = stacked_design_margins(configs, ms=True, disk=True)
    for i, cfg in enumerate(configs):
        for key, m in design_margins(cfg).items():
            one = np.array([v for v, _ in criteria(m, req)])
            many = stacked_criteria(stacks[key], req)[i]
            np.testing.assert_allclose(many, one, rtol=1e-8, atol=1e-8)


def test_the_evaluator_needs_what_it_bounds() -> None:
    req = MarginRequirements(max_ms=2.0)
    with pytest.raises(ValueError, match="bound Ms"):
        margin_shortfalls(req, stability_excess=-1.0, gm_upper_db=10.0, gm_lower_db=-10.0,
                          pm_deg=60.0)  # fmt: skip


def test_worst_case_gate_and_robust_rounds_share_the_evaluator() -> None:
    """Over a box where the worst plant is stable, the worst-case gate's shortfalls and the
    robust rounds' amounts are the written definitions on the worst values."""
    cfg = load_config("examples/passing_pid.toml")
    box = UncertainBox.parse("b1=±40%", cfg)
    wc = worst_case_margins(cfg, box, n_samples=0, scale=False)
    req = MarginRequirements(min_gm_db=7.0, min_pm_deg=60.0, min_disk_margin=0.8)
    gate = wc.gate(req)
    missed = {
        text.split(" at ")[0]: amount for amount, text, _ in search.robust_shortfalls(wc, req)
    }
    for loop, crits in wc.worst.items():
        up, down, pm, dm = (crits[c] for c in ("gm_db", "gm_lower_db", "pm_deg", "disk_margin"))
        assert all(w.stable for w in (up, down, pm, dm))
        up_v = math.inf if up.value is None else up.value
        down_v = -math.inf if down.value is None else down.value
        gm = min(up_v, -down_v)
        pm_v = math.inf if pm.value is None else abs(pm.value)
        dm_v = math.inf if dm.value is None else dm.value
        rows = {c.criterion: c for c in gate.checks if c.loop == f"worst_case.{loop}"}
        for criterion, short in (("gain_margin", 7.0 - gm), ("phase_margin", 60.0 - pm_v),
                                 ("disk_margin", 0.8 - dm_v)):  # fmt: skip
            assert rows[criterion].passed is (short <= 0)
            assert rows[criterion].shortfall == max(short, 0.0)
        s = worst_shortfalls(crits, req, discrete=loop != "continuous")
        for name, short in (("upper GM", 7.0 - up_v), ("lower GM", 7.0 + down_v),
                            ("PM", 60.0 - pm_v), ("disk margin", 0.8 - dm_v)):  # fmt: skip
            hit = next((v for k, v in missed.items() if k.startswith(f"{loop}: worst {name} ")),
                       None)  # fmt: skip
            assert (hit is not None) is (short > 0), (loop, name)
            if hit is not None:
                assert hit == short
        assert float(s.gain) == 7.0 - gm


# ---------------------------------------------------------------------------- verdicts


def test_a_failing_design_is_falsy_and_prints_its_table() -> None:
    result = dd.Design.paper().check()
    assert not result
    assert not result.passed
    assert str(result) == result.summary()
    assert str(result).splitlines()[0] == "gate: FAILED (9 checks, 9 failed)"
    assert all(not c for c in result.checks)
    assert str(result.checks[0]) == result.checks[0].message


def test_a_passing_design_is_truthy() -> None:
    result = dd.Design.from_toml("examples/passing_pid.toml").check()
    assert result
    assert str(result) == "gate: PASSED (9 checks, 0 failed)"
    assert not dd.Design.from_toml("examples/passing_pid.toml").check(min_pm_deg=80.0)


def test_the_gate_bounds_ms_when_asked() -> None:
    d = dd.Design.from_toml("examples/passing_pid.toml")
    loose, tight = d.check(max_ms=10.0), d.check(max_ms=1.0)
    assert loose and not tight
    ms = [c for c in tight.checks if c.criterion == "peak_sensitivity"]
    assert len(ms) == 3 and not any(ms)
    assert tight.to_dict()["thresholds"]["max_ms"] == 1.0
    assert "max_ms" not in d.check().to_dict()["thresholds"]


@pytest.mark.parametrize(("name", "code"), [("paper", 1), ("passing_pid", 0)])
def test_the_cli_prints_the_results_str(
    name: str, code: int, capsys: pytest.CaptureFixture[str]
) -> None:
    path = f"examples/{name}.toml"
    assert main(["margins", "--config", path, "--check", "--no-simulate"]) == code
    out = capsys.readouterr().out
    expected = str(check_margins(design_margins(load_config(path))))
    assert out.rstrip("\n").endswith("\n\n" + expected)


def test_criterion_result_is_a_verdict() -> None:
    ok = CriterionResult("continuous", "stable", True, -1.0, 0.0, 0.0, "fine")
    bad = CriterionResult("continuous", "stable", False, 1.0, 0.0, 1.0, "not fine")
    assert ok and not bad and str(bad) == "not fine"
    assert gate_module.GateResult((ok,)) and not gate_module.GateResult((ok, bad))


def test_statistical_tests_are_verdicts() -> None:
    from depth_design.identification.statistics import whiteness_test

    rng = np.random.default_rng(0)  # white noise passes, a random walk does not
    white = whiteness_test(rng.standard_normal(1000))
    walk = whiteness_test(np.cumsum(rng.standard_normal(1000)))
    assert white and not walk
    assert str(white).endswith(")") and ": white" in str(white) and "NOT white" in str(walk)


def test_the_gates_errors_keep_the_gates_name() -> None:
    with pytest.raises(ConfigError, match=r"^gate\.min_gm_db must be .*\[0, inf\); got -3\.0$"):
        GateThresholds(min_gm_db=-3.0)
    with pytest.raises(ConfigError, match=r"^gate\.min_disk_margin must be .*\[0, 2\]"):
        GateThresholds(min_disk_margin=2.5)


def test_consistency_tests_are_verdicts() -> None:
    """A NIS ensemble whose average is the dof at every step is inside its χ² interval;
    one at three times the dof is outside it."""
    from depth_design.estimation.consistency import ensemble_test

    runs, dof = 50, 3
    honest = ensemble_test("nis", np.full(200, float(dof * runs)), runs=runs, dof=dof)
    optimistic = ensemble_test("nis", np.full(200, float(3 * dof * runs)), runs=runs, dof=dof)
    assert honest and honest.passed and not optimistic and not optimistic.passed
    assert str(honest).endswith(f"passed ({honest.verdict})")
    assert str(optimistic).endswith(f"failed ({optimistic.verdict})")


def test_a_step_sweep_is_a_verdict() -> None:
    from depth_design.tuning.evaluation import StepSweep

    figures = ((1.0, 20.0), (2.0, 9.0), (0.5, 7.0))
    assert StepSweep(*figures, max_settling_s=10.0, max_overshoot_pct=8.0)
    assert not StepSweep(*figures, max_settling_s=6.0)
    assert StepSweep(*figures)  # no limit set: nothing to miss
