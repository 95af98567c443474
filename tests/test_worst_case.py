"""Worst-case margins over a parameter box, the robust stability scale, the robust gate.

Reference values and their sources:

* the loops of a fixed design on a perturbed plant equal those python-control builds
  (:func:`~depth_design.system.loops.design_loops`, ``discrete_loop`` with the nominal
  law, ``law.continuous_loop`` on the perturbed plant), to 1e-9 relative;
* ``b1`` scales the whole loop gain (``z/δ ∝ u0·b1``): over ``b1 = ±20 %`` the worst upper
  gain margin is the nominal one less ``20·log10(1.2)`` dB, at ``b1 = 3`` (closed form);
  the box's robust stability scale is 5 (``b1 → 0`` leaves the double integrator
  marginal; the gain margin, 7.75 dB, would allow ×2.44 upward only);
* on a box of two parameters the worst phase margin is compared with an exhaustive
  41 × 41 grid (within 0.05°, the grid's own resolution);
* the robust stability scale is checked by the closed-loop poles (python-control) just
  inside it (a grid of the box scaled by 0.99: all stable) and just outside it (the
  destabilising plant: unstable).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
import pytest

from depth_design.analysis.summary import design_margins
from depth_design.analysis.uncertainty import UncertainBox, box_loops, box_margins
from depth_design.analysis.worst_case import robust_stability_scale, worst_case_margins
from depth_design.cli import main
from depth_design.config import Config
from depth_design.config.toml import load_config
from depth_design.core.errors import ConfigError
from depth_design.system.loops import design_loops, discrete_loop
from depth_design.system.models import build_models

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PASSING = EXAMPLES / "passing_pid.toml"
BOX = "a2=±20%,b1=±20%,tau_act=±30%,u0=±10%"


def _response(stack, i: int, x: complex) -> complex:
    n = stack.A.shape[1]
    v = np.linalg.solve(x * np.eye(n) - stack.A[i], stack.B[i])
    return complex((stack.C[i] @ v)[0, 0] + stack.D[i, 0, 0])


def _perturbed(config: Config, values: dict[str, float]) -> Config:
    """The configuration with the true plant's parameters replaced, the filter's ``a2``
    pinned to the nominal one (the box keeps the filter as built)."""
    kalman = replace(config.kalman, a2_est=config.a2_est)
    return replace(config, vehicle=replace(config.vehicle, **values), kalman=kalman)


@pytest.mark.parametrize("name", ["passing_pid.toml", "cascade.toml", "lqi.toml"])
def test_box_loops_equal_python_control(name: str) -> None:
    config = load_config(EXAMPLES / name)
    models = build_models(config)
    box = UncertainBox.parse(BOX, config)
    u = np.array([[0.0, 0.0, 0.0, 0.0], [0.7, -0.4, 1.0, -1.0]])
    stacks = box_loops(models, box, u)
    points = [0.02, 0.4, 3.0]
    # the nominal point: the design's own loops
    for key, L in design_loops(models).items():
        dt = stacks[key].dt
        for w in points:
            x = 1j * w if dt is None else np.exp(1j * w * dt)
            assert _response(stacks[key], 0, x) == pytest.approx(complex(L(x)), rel=1e-9)
    # a perturbed plant, the law held: python-control's loops of the same pieces
    other = build_models(_perturbed(config, box.parameters(u[1])))
    Lc = models.law.continuous_loop(other.plant_ss, other.depth_tf)
    Ld = discrete_loop(other, law=models.law_ss())
    for w in points:
        assert _response(stacks["continuous"], 1, 1j * w) == pytest.approx(
            complex(Lc(1j * w)), rel=1e-9
        )
        z = np.exp(1j * w * config.scenario.ts)
        assert _response(stacks["discrete"], 1, z) == pytest.approx(complex(Ld(z)), rel=1e-9)
    # the closed-loop poles too
    p_box = np.sort_complex(stacks["discrete"].poles()[1])
    p_ct = np.sort_complex(ct.feedback(Ld, 1).poles())
    np.testing.assert_allclose(p_box, p_ct, rtol=1e-7, atol=1e-9)


def test_box_estimator_loop_holds_the_filter() -> None:
    """With a2 off, the estimator loop is the nominal filter and law on the perturbed
    plant: python-control's estimator loop of a design whose filter model is pinned."""
    config = load_config(PASSING)
    box = UncertainBox.parse("a2=±20%", config)
    stacks = box_loops(config, box, np.array([[0.8]]))
    L = design_loops(_perturbed(config, {"a2": 1.2 * 1.16}))["estimator_loop"]
    z = np.exp(0.3j * config.scenario.ts)
    assert _response(stacks["estimator_loop"], 0, z) == pytest.approx(complex(L(z)), rel=1e-9)
    # a2_est in the box moves the filter, not the plant
    filt = UncertainBox.parse("a2_est=±20%", config)
    moved = box_loops(config, filt, np.array([[1.0]]))["estimator_loop"]
    L_est = design_loops(replace(config, kalman=replace(config.kalman, a2_est=1.44)))
    assert _response(moved, 0, z) == pytest.approx(complex(L_est["estimator_loop"](z)), rel=1e-9)


def test_worst_gain_margin_over_b1_is_closed_form() -> None:
    config = load_config(PASSING)
    wc = worst_case_margins(config, "b1=±20%", n_samples=100, scale=False)
    nominal = design_margins(config)
    for loop in ("continuous", "discrete", "estimator_loop"):
        w = wc.worst[loop]["gm_db"]
        expected = nominal[loop].gm_upper_db - 20 * math.log10(1.2)
        assert w.value == pytest.approx(expected, abs=1e-6)
        assert w.parameters == {"b1": pytest.approx(3.0)}
    assert not wc.beaten_by_sample


def test_robust_stability_scale_of_b1_is_closed_form() -> None:
    r = robust_stability_scale(load_config(PASSING), "b1=±20%")
    assert r.value == pytest.approx(5.0, rel=2e-3)
    assert r.parameters["b1"] == pytest.approx(0.0, abs=0.01)


def test_worst_phase_margin_matches_an_exhaustive_grid() -> None:
    # the passing PID on a faster, stronger-finned vehicle, where the worst PM over
    # (a2, tau_act) lies inside the box in tau_act
    base = load_config(PASSING)
    config = replace(base, vehicle=replace(base.vehicle, u0=11.0, b1=3.0))
    box = UncertainBox.parse("a2=±20%,tau_act=±30%", config)
    wc = worst_case_margins(config, box, n_samples=0, scale=False, loops=["continuous"])
    g = np.linspace(-1.0, 1.0, 41)
    U = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    grid = box_margins(config, box, U, loops=["continuous"])["continuous"]
    assert np.all(grid.stable)
    found = wc.worst["continuous"]["pm_deg"].value
    assert found <= np.abs(grid.pm_deg).min() + 1e-9  # never better than any plant tried
    assert found == pytest.approx(np.abs(grid.pm_deg).min(), abs=0.05)
    # the worst PM lies inside the box in tau_act: not a vertex
    assert 0.36 < wc.worst["continuous"]["pm_deg"].parameters["tau_act"] < 0.64


def test_robust_stability_scale_by_the_poles() -> None:
    config = load_config(PASSING)
    box = UncertainBox.parse("a2=±20%,tau_act=±30%", config)
    r = robust_stability_scale(config, box, loop="continuous")
    assert 1.0 < r.value < box.limit_scale

    def pole(values: dict[str, float]) -> float:
        L = design_loops(_perturbed(config, values))["continuous"]
        return float(ct.feedback(L, 1).poles().real.max())

    assert pole(r.parameters) > 0  # just outside: the destabilising plant
    g = np.linspace(-1.0, 1.0, 9)
    inside = [box.parameters(np.array([a, b]), 0.99 * r.value) for a in g for b in g]
    assert max(pole(v) for v in inside) < 0  # just inside: every plant of a grid stable


def test_worst_case_never_better_than_the_sample() -> None:
    config = load_config(EXAMPLES / "lqi.toml")
    wc = worst_case_margins(config, BOX, n_samples=400, scale=False)
    assert wc.sampled_worst is not None
    # the search alone found every worst case (the sample never did better) ...
    assert not wc.beaten_by_sample
    # ... and what it reports is never better than the worst sampled plant
    for loop, crits in wc.worst.items():
        for c in crits:
            gap = wc.gap(loop, c)
            if gap is not None:
                assert gap >= -1e-9, (loop, c)
    data = json.loads(json.dumps(wc.to_dict(), allow_nan=False))
    w = data["worst_case"]["discrete"]["gm_db"]
    assert set(w) >= {"value", "parameters"} and set(w["parameters"]) == {
        "a2", "b1", "tau_act", "u0"
    }  # fmt: skip


def test_bad_boxes_are_one_line_errors() -> None:
    config = Config()
    with pytest.raises(ConfigError, match="names an unknown parameter 'kp'; allowed: u0, a1"):
        UncertainBox.parse("kp=±10%", config)
    with pytest.raises(
        ConfigError, match=r"reaches tau_act = -0.1, outside a float in the range \(0, inf\)"
    ):
        UncertainBox.parse("tau_act=±120%", config)
    with pytest.raises(ConfigError, match="must look like"):
        UncertainBox.parse("a2=20%", config)
    with pytest.raises(ConfigError, match="at least one parameter"):
        UncertainBox.parse("", config)


def test_margins_cli_robust_gate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junit = tmp_path / "gate.xml"
    code = main(["margins", "--config", str(PASSING), "--uncertain", BOX, "--samples", "300",
                 "--check", "--json", "--no-simulate", "--junit", str(junit)])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 1  # GM 7.75 dB nominal, under 6 dB at the worst plant
    data = json.loads(out)
    for loop in ("continuous", "discrete", "estimator_loop"):
        for c in ("gm_db", "gm_lower_db", "pm_deg", "disk_margin"):
            assert set(data["worst_case"][loop][c]) >= {"value", "parameters"}
            assert set(data["sampled_worst"][loop][c]) >= {"value", "parameters"}
    worst = data["worst_case"]["continuous"]["gm_db"]
    assert worst["value"] < 6 and worst["parameters"]["b1"] == pytest.approx(3.0)
    scale = data["robust_stability_scale"]
    assert scale["value"] > 1 and set(scale["parameters"]) == {"a2", "b1", "tau_act", "u0"}
    assert "worst_case.continuous: gain_margin FAILED" in err
    cases = ET.parse(junit).getroot().iter("testcase")
    names = {(c.get("classname"), c.get("name")) for c in cases}
    assert ("margins.worst_case.estimator_loop", "phase_margin") in names
    assert ("margins.continuous", "gain_margin") in names
    # bad input: one line, exit 2
    assert main(["margins", "--uncertain", "kp=±10%", "--no-simulate"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown parameter 'kp'" in err


def test_tuner_designs_against_the_worst_case() -> None:
    from depth_design.tuning.requirements import StepRequirements
    from depth_design.tuning.search import tune

    cfg = Config()
    short = replace(cfg, scenario=replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),),
                                          disturbance=()))  # fmt: skip
    box = "b1=±30%,u0=±10%"
    res = tune(short, structure="pid", maxiter=4, popsize=5, time_domain=StepRequirements(),
               uncertain=box, progress=False)  # fmt: skip
    robust = res.settings.robust
    assert robust is not None and robust.uncertain == box and robust.rounds
    # an independent worst case over the box (with its own sample) meets the requirements
    wc = worst_case_margins(res.config, box, n_samples=300, scale=False, seed=1)
    assert wc.gate().passed, wc.gate().summary()  # GM ≥ 6 dB, PM ≥ 45° on every loop
    # the nominal tuning, on the same search, does not hold over that box
    nominal = tune(short, structure="pid", maxiter=4, popsize=5, time_domain=StepRequirements(),
                   progress=False)  # fmt: skip
    assert not worst_case_margins(nominal.config, box, n_samples=0, scale=False).gate().passed


def test_report_section_over_the_box() -> None:
    from depth_design.reporting.design_report import design_report

    cfg = load_config(PASSING)
    cfg = replace(cfg, scenario=replace(cfg.scenario, duration=8.0, steps=((1.0, 10.0),),
                                        disturbance=()))  # fmt: skip
    report = design_report(cfg, consistency_runs=2, uncertain="b1=±20%", uncertain_samples=100)
    section = report.section("Over the parameter box")
    # at b1 = 3 the continuous loop keeps 6.17 dB (7.75 − 20·log10 1.2), the discrete one
    # 5.45 dB (7.03 − 1.58): under the 6 dB threshold
    assert section.status == "fail"
    html = report.to_html()
    assert "robust stability scale" in html and "b1 = 3" in html
    assert "worst_case.discrete: gain_margin FAILED" in html
    assert "worst_case.continuous: gain_margin ok" in html


def test_worst_plants_join_the_tuners_constraints() -> None:
    """The misses of a worst case, as the tuner adds them: each miss's plant, put in the
    constraint set, gives the constraint the same shortfall."""
    from depth_design.tuning.requirements import MarginRequirements, criteria_names
    from depth_design.tuning.search import _box_rows, robust_shortfalls

    config = load_config(PASSING)
    models = build_models(config)
    box = UncertainBox.parse("b1=±20%", config)
    wc = worst_case_margins(models, box, n_samples=0, scale=False)
    req = MarginRequirements(min_gm_db=6.0, min_pm_deg=45.0)
    missed = robust_shortfalls(wc, req)
    # the discrete and estimator loops keep 5.45 dB at b1 = 3 (7.03 − 1.58): 0.55 dB short
    # (worst first: the estimator loop's 5.445 dB before the discrete loop's 5.446 dB)
    assert sorted(text.split(":")[0] for _, text, _ in missed) == ["discrete", "estimator_loop"]
    amount, _, u = next(m for m in missed if m[1].startswith("discrete"))
    assert amount == pytest.approx(6.0 - wc.worst["discrete"]["gm_db"].value)
    row = _box_rows([models], box, u[None, :], req)[0]
    names = criteria_names(req)
    gm_col = len(names) * 1 + names.index("gm_upper")  # the discrete loop's upper GM
    assert row[gm_col] == pytest.approx(amount, abs=1e-6)
