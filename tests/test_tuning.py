"""The tuners: determinism for a seed, infeasible requests, the analytic PID, the cost.

The searches here run on a tiny budget (a few generations of a small
population over a 12 s scenario): they test the machinery, not the optimum.
The tuned designs themselves are committed in ``examples/`` and checked in
``test_tune_cli.py`` and ``test_designs.py``.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from depth_design import Config, ConfigError, simulate
from depth_design.analysis import continuous_loop
from depth_design.analysis.margins import loop_margins
from depth_design.control.registry import STRUCTURES
from depth_design.model.vehicle import depth_tf
from depth_design.tuning import (
    InfeasibleTuningError,
    MarginRequirements,
    design_cost,
    pid_from_crossover,
    search_space,
    tune_lqi,
    tune_pid,
)
from depth_design.tuning.cost import _event_times
from depth_design.tuning.evaluation import rmse_window, step_config, step_report

from .conftest import short_config


@pytest.fixture(scope="module")
def cfg12() -> Config:
    """A 12 s scenario with a step, a disturbance and the sine."""
    return short_config(12.0, steps=((1.0, 10.0),), disturbance=((6.0, 7.0, 1.2),))


@pytest.fixture(scope="module")
def tuned(cfg12: Config):  # type: ignore[no-untyped-def]
    return tune_pid(cfg12, seed=3, maxiter=2, popsize=3)


def test_tuner_is_deterministic_for_a_seed(cfg12: Config, tuned) -> None:  # type: ignore[no-untyped-def]
    again = tune_pid(cfg12, seed=3, maxiter=2, popsize=3)
    assert again.config == tuned.config
    assert (again.n_candidates, again.n_simulated) == (tuned.n_candidates, tuned.n_simulated)
    assert again.cost == tuned.cost
    assert tuned.n_candidates >= 9  # 3 parameters × popsize 3, then the generations
    assert tuned.settings["best_x"] == again.settings["best_x"]
    other = tune_pid(cfg12, seed=4, maxiter=2, popsize=3)
    assert other.settings["best_x"] != tuned.settings["best_x"]


def test_tuned_design_meets_the_constraints_and_the_fast_cost_is_the_reference_cost(
    tuned,  # type: ignore[no-untyped-def]
) -> None:
    req = MarginRequirements()
    assert req.shortfalls(tuned.margins) == []
    for m in tuned.margins.values():
        assert m.stable and m.gm_upper_db >= 6.0 and m.pm_deg >= 45.0
    # the search's batch loop and the reference loop give the same cost (1e-9 relative)
    assert tuned.cost_fast == pytest.approx(tuned.cost, rel=1e-9)
    d = tuned.to_dict()
    assert {"gains", "margins", "step", "scenario", "controller_ss"} <= set(d)
    assert set(d["controller_ss"]) >= {"A", "B", "C", "D", "dt"}
    assert d["controller_ss"]["inputs"] == ["z_ref", "z_meas", "theta_meas", "q_meas"]


def test_result_serialises_and_plots(tuned) -> None:  # type: ignore[no-untyped-def]
    d = json.loads(json.dumps(tuned.to_dict(), allow_nan=False))
    assert d["cost_terms"]["J"] == pytest.approx(d["cost"])
    terms = d["cost_terms"]
    parts = sum(
        terms[f"itae_{r}"] + terms[f"saturated_s_{r}"] for r in ("step", "scenario", "hold")
    )
    assert parts == pytest.approx(d["cost"], rel=1e-12)
    # the hold run: a persistent 0.1 m/s pushes the vehicle off its depth
    assert d["hold"]["max_abs_error_m"] >= abs(d["hold"]["final_error_m"]) > 0
    fig = tuned.plot()
    assert len(fig.axes) == 2 and fig.axes[0].get_title() == "pid: 10 m step"


def test_peak_sensitivity_of_one_is_infeasible(cfg12: Config) -> None:
    """Bode's sensitivity integral: a stable loop of relative degree ≥ 2 has
    ∫ ln|S(jω)| dω = 0, so |S| > 1 somewhere and Ms = 1 cannot be met."""
    with pytest.raises(InfeasibleTuningError, match=r"no pid design .* Ms ≤ 1 .* Ms \d"):
        tune_pid(cfg12, max_ms=1.0, seed=0, maxiter=1, popsize=3)


def test_bad_requests_are_config_errors(cfg12: Config) -> None:
    with pytest.raises(ConfigError, match=r"tune_pid: min_pm_deg must be .*\[0, 180\)"):
        tune_pid(cfg12, min_pm_deg=200.0)
    with pytest.raises(ConfigError, match=r"max_ms must be"):
        MarginRequirements(max_ms=0.5)
    with pytest.raises(ConfigError, match=r"structure must be one of"):
        search_space("mpc")


@pytest.mark.parametrize(("w", "pm"), [(0.1, 60.0), (0.2, 50.0), (0.4, 45.0), (0.05, 80.0)])
def test_analytic_pid_places_the_crossover(cfg12: Config, w: float, pm: float) -> None:
    """The closed form sets |L(jW)| = 1 and ∠L(jW) = −180° + P; the analysis finds
    the crossing numerically (brentq on the frequency response), 1e-7."""
    res = pid_from_crossover(cfg12, crossover_rad_s=w, target_pm_deg=pm)
    m = loop_margins(continuous_loop(res.config))
    assert any(abs(x - w) < 1e-7 * w and abs(p - pm) < 1e-6 for x, p in m.gain_crossings)
    c = res.config.controller
    assert c.kp > 0 and c.ki > 0 and c.kd >= 0
    # at W: C(jW)·G(jW) = e^{j(−180° + P)}, checked directly
    L = (c.kp + c.ki / (1j * w) + c.kd * 1j * w) * complex(depth_tf(Config().vehicle)(1j * w))
    assert abs(L) == pytest.approx(1.0, rel=1e-12)
    assert math.degrees(np.angle(-L)) == pytest.approx(pm, abs=1e-9)


def test_analytic_pid_refuses_phase_it_cannot_give(cfg12: Config) -> None:
    with pytest.raises(InfeasibleTuningError, match=r"no PID with kp > 0 gives PM 60° at 5 rad/s"):
        pid_from_crossover(cfg12, crossover_rad_s=5.0, target_pm_deg=60.0)
    with pytest.raises(InfeasibleTuningError, match=r"misses the requirements: .*upper GM"):
        pid_from_crossover(cfg12, crossover_rad_s=0.6, target_pm_deg=30.0, min_gm_db=6.0)


def test_search_space_writes_the_design_into_the_config() -> None:
    space = search_space("lqi")
    x = [0.0, 1.0, -1.0, -2.0, 0.5, 2.5, 15.0, 0.5, -3.0]
    cfg = STRUCTURES["lqi"].apply(Config(), space.values(x))
    assert cfg.controller.structure == "lqi"
    assert cfg.lqi.q_diag == pytest.approx((1.0, 10.0, 0.1, 0.01, 10**0.5))
    assert cfg.lqi.r == 1.0
    assert (cfg.reference.bandwidth_rad_s, cfg.reference.theta_limit_deg) == (2.5, 15.0)
    assert cfg.kalman.q_diag[3] == pytest.approx(1e-3)
    cas_space = search_space("cascade")
    cas = STRUCTURES["cascade"].apply(
        Config(), cas_space.values([-1, -2, 0, 0, 3.0, 20.0, 0.6, -2])
    )
    assert cas.cascade.theta_limit_deg == 25.0 and cas.cascade.kz == pytest.approx(0.1)


def test_cost_counts_time_from_the_latest_event(cfg12: Config) -> None:
    t_event = _event_times(cfg12)
    t = np.arange(cfg12.n_steps) * cfg12.scenario.ts
    assert t_event[t < 1.0].max() == 0.0
    assert np.all(t_event[(t >= 1.0) & (t < 6.0)] == 1.0)
    assert np.all(t_event[t >= 6.0] == 6.0)
    # a better design costs less: the tuned-looking PID against a sluggish one
    good = replace(cfg12, controller=replace(cfg12.controller, kp=0.016, ki=1e-4, kd=0.006))
    slow = replace(good, controller=replace(good.controller, kp=0.004))
    J = design_cost([good, slow])
    assert J[0] < J[1]


def test_step_figures_of_the_step_run() -> None:
    cfg = Config(controller=replace(Config().controller, kp=0.016, ki=1e-4, kd=0.006))
    run = simulate(step_config(cfg))
    rep = step_report(run)
    z = run.x[:, 0]
    k0 = run.signals.step_indices[0]
    outside = np.flatnonzero(np.abs(10.0 - z[k0:]) > 0.2)
    assert rep.settling_time_s == pytest.approx(run.t[k0 + outside[-1] + 1] - run.t[k0])
    assert rep.overshoot_pct == pytest.approx(max(0.0, z.max() - 10.0) * 10.0)
    t = np.array([29.98, 30.0, 39.98, 40.0])
    assert rmse_window(t, np.array([100.0, 3.0, 4.0, 100.0])) == pytest.approx(math.sqrt(12.5))


def test_lqi_tuner_runs_with_the_filter_in_the_search(cfg12: Config) -> None:
    res = tune_lqi(cfg12, seed=1, maxiter=1, popsize=2)
    assert res.structure == "lqi" and res.n_candidates >= 18
    assert MarginRequirements().shortfalls(res.margins) == []
    assert res.config.lqi.r == 1.0 and res.config.kalman.q_diag[:3] == (1e-4, 1e-5, 1e-5)
