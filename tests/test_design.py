"""``Design``, the object a control engineer holds in a notebook.

References: the values a ``Design`` gives are those of the library functions it
wraps, called here directly on the same configuration (``analyse_design``,
``check_margins``, ``simulate``, ``step_response``), compared exactly (the same
arithmetic on the same models); the paper's continuous loop margins are the
published table of the README (−31.61 dB, −91.25°).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import depth_design as dd
from depth_design.analysis import analyse_design, check_margins
from depth_design.config import load_config
from depth_design.tuning.requirements import StepRequirements

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(autouse=True)
def _quiet() -> object:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dd.system.DepthDesignWarning)
        yield


def _short(d: dd.Design) -> dd.Design:
    return d.with_(scenario={"duration": 8.0, "steps": ((1.0, 5.0),), "disturbance": ()})


def test_constructors() -> None:
    assert dd.Design.paper().config == dd.Config()
    d = dd.Design.from_toml(EXAMPLES / "cascade.toml")
    assert d.config == load_config(EXAMPLES / "cascade.toml") and d.structure == "cascade"
    assert dd.Design(d.models).models is d.models
    with pytest.raises(dd.ConfigError, match=r"^Design: config must be a Config"):
        dd.Design("examples/cascade.toml")  # type: ignore[arg-type]


def test_margins_and_gate_are_the_analysis_layers() -> None:
    d = dd.Design.paper()
    m = d.margins()
    ref = analyse_design(dd.Config(), simulate_run=False, discretization=False)
    assert {k: v.to_dict() for k, v in m.loops.items()} == {
        k: v.to_dict() for k, v in ref.loops.items()
    }
    assert round(m.loops["continuous"].gm_db, 2) == -31.61
    assert round(m.loops["continuous"].pm_deg, 2) == -91.25
    assert d.margins() is m  # computed once per design
    # a design derived with another scenario (the same loop's models, shared) has margins of
    # its own configuration
    longer = d.with_(scenario={"duration": 77.0})
    assert longer.models.plant is d.models.plant
    assert longer.margins().config == longer.config and longer.margins() is not m
    assert longer.margins().loops == m.loops
    gate = d.check(min_gm_db=6.0, min_pm_deg=45.0)
    assert gate == check_margins(ref.loops)
    assert not gate.passed


def test_changing_a_gain_reuses_the_plant_and_filter_models() -> None:
    d = dd.Design.from_toml(EXAMPLES / "passing_pid.toml")
    d2 = d.with_gains(kp=0.02)
    assert d2.config.controller.kp == 0.02 and d.config.controller.kp == 0.016
    assert d2.models.plant is d.models.plant and d2.models.filter_model is d.models.filter_model
    assert d2.models.law is not d.models.law
    d3 = d2.with_(vehicle={"a2": 1.0})
    assert d3.config.vehicle.a2 == 1.0 and d3.models.plant is not d.models.plant
    assert d.with_gains(u_limit_deg=15.0).config.controller.u_limit_deg == 15.0


def test_gains_are_the_structures_own() -> None:
    cas = dd.Design.from_toml(EXAMPLES / "cascade.toml")
    assert cas.with_gains(kz=0.1, kq=2.0).config.cascade.kz == 0.1
    lqi = dd.Design.from_toml(EXAMPLES / "lqi.toml")
    assert lqi.with_gains(r=2.0).config.lqi.r == 2.0
    with pytest.raises(dd.ConfigError, match=r"^with_gains: 'kp' is not a gain of structure"):
        cas.with_gains(kp=1.0)
    with pytest.raises(dd.ConfigError, match="did you mean kd"):
        dd.Design.paper().with_gains(kdd=1.0)
    with pytest.raises(dd.ConfigError, match=r"^unknown key vehicle\.tau_ac; .*tau_act"):
        dd.Design.paper().with_(vehicle={"tau_ac": 0.4})
    with pytest.raises(dd.ConfigError, match=r"vehicle\.u0 must be a float in the range"):
        dd.Design.paper().with_(vehicle={"u0": -1.0})
    s = dd.Design.paper().with_structure("lqi")
    assert s.structure == "lqi" and s.models.law.structure == "lqi"


def test_time_domain_results_are_the_engines() -> None:
    d = _short(dd.Design.from_toml(EXAMPLES / "passing_pid.toml"))
    run = d.simulate()
    ref = dd.simulate(d.config)
    np.testing.assert_array_equal(run.x, ref.x)
    assert run.metrics() == ref.metrics()
    step = d.step(5.0, duration=20.0)
    assert step.report.size_m == 5.0 and step.run.t[-1] == 20.0
    mc = d.montecarlo(4)
    assert mc.n == 4


def test_results_display_themselves_and_plot() -> None:
    d = _short(dd.Design.from_toml(EXAMPLES / "passing_pid.toml"))
    shown = {
        "design": d._repr_html_(),
        "margins": d.margins()._repr_html_(),
        "gate": d.check()._repr_html_(),
        "run": d.simulate()._repr_html_(),
        "step": d.step(5.0, duration=20.0)._repr_html_(),
    }
    for name, html in shown.items():
        assert html.startswith("<table"), name
    assert "PASS" in shown["gate"] and "estimator_loop" in shown["margins"]
    assert re.search(r"RMSE", shown["run"])
    for fig in (d.margins().plot(), d.simulate().plot(), d.step(5.0, 20.0).plot(), d.bode(),
                d.nyquist(), d.root_locus("discrete")):  # fmt: skip
        assert isinstance(fig, Figure) and fig.axes
    unstable = dd.Design.paper().margins()._repr_html_()
    assert "undefined" in unstable  # an unstable loop's Ms is not shown as a number
    analysis = _short(dd.Design.paper()).analyse()
    assert analysis.limit_cycle is not None and analysis.discretization is not None
    assert "a limit cycle predicted" in analysis.limit_cycle._repr_html_()
    assert "largest stable Euler ts: none" in analysis.discretization._repr_html_()
    with pytest.raises(dd.ConfigError, match=r"^root_locus: loop must be one of"):
        d.root_locus("nyquist")


def test_files(tmp_path: Path) -> None:
    d = _short(dd.Design.from_toml(EXAMPLES / "lqi.toml"))
    path = d.to_toml(tmp_path / "d.toml")
    assert dd.Design.from_toml(path) == d
    report = d.report(tmp_path / "report")
    assert (tmp_path / "report" / "report.html").is_file()
    assert load_config(tmp_path / "report" / "config.toml") == d.config
    assert report.sections[0].title == "Summary"
    with pytest.raises(dd.OutputExistsError):
        d.report(tmp_path / "report")


def test_tune_and_sliders() -> None:
    d = _short(dd.Design.from_toml(EXAMPLES / "passing_pid.toml"))
    res = d.tune(maxiter=1, popsize=3, time_domain=StepRequirements())
    assert res.structure == "pid" and res._repr_html_().startswith("<table")
    tuner = d.sliders(step_size=5.0, step_duration=20.0)
    assert list(tuner.sliders) == ["kp", "ki", "kd"]
    first = tuner.current
    assert first.design.config.controller.kp == pytest.approx(0.016)
    view = tuner.set(kp=0.03)  # fires the observer, as a drag does
    assert view is tuner.current and len(tuner.history) == 2
    assert view.design.config.controller.kp == pytest.approx(0.03)
    assert view.gate == view.design.check()
    assert view._repr_html_().count("<table") >= 2
    lqi = dd.Design.from_toml(EXAMPLES / "lqi.toml").sliders(step_size=5.0, step_duration=20.0)
    assert list(lqi.sliders) == [f"q_diag[{i}]" for i in range(5)]
    moved = lqi.set(**{"q_diag[0]": 1.0})
    assert moved.design.config.lqi.q_diag[0] == pytest.approx(1.0)
    with pytest.raises(dd.ConfigError, match=r"^set: 'kz' is not a slider"):
        tuner.set(kz=1.0)
