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
from pathlib import Path

import numpy as np
import pytest

from depth_design import Config, ConfigError, simulate
from depth_design.analysis import continuous_loop
from depth_design.analysis.margins import loop_margins
from depth_design.config.toml import load_config
from depth_design.control.registry import STRUCTURES
from depth_design.model.vehicle import depth_tf
from depth_design.simulation.metrics import metrics_dict
from depth_design.system.models import build_models
from depth_design.tuning import (
    LOOPS,
    InfeasibleTuningError,
    MarginRequirements,
    design_cost,
    pid_from_crossover,
    search_space,
    tune,
    tune_cascade,
    tune_lqi,
    tune_pid,
)
from depth_design.tuning.cost import COST_RUNS, COST_WEIGHTS, W_SAT, step_run_name
from depth_design.tuning.evaluation import (
    STEP_SIZES_M,
    event_times,
    rmse_window,
    step_config,
    step_report,
)
from depth_design.tuning.requirements import StepRequirements
from depth_design.tuning.settings import AnalyticSettings, SearchSettings

from .conftest import short_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


#: The search's mechanics on short runs, without the structures' time-domain requirements
#: (a few candidates of a 12 s scenario cannot meet them; the test below shows they apply)
NO_TIME_DOMAIN = StepRequirements()


@pytest.fixture(scope="module")
def cfg12() -> Config:
    """A 12 s scenario with a step, a disturbance and the sine."""
    return short_config(12.0, steps=((1.0, 10.0),), disturbance=((6.0, 7.0, 1.2),))


@pytest.fixture(scope="module")
def tuned(cfg12: Config):  # type: ignore[no-untyped-def]
    return tune_pid(cfg12, seed=3, maxiter=2, popsize=3, time_domain=NO_TIME_DOMAIN)


def test_tuner_is_deterministic_for_a_seed(cfg12: Config, tuned) -> None:  # type: ignore[no-untyped-def]
    again = tune_pid(cfg12, seed=3, maxiter=2, popsize=3, time_domain=NO_TIME_DOMAIN)
    assert again.config == tuned.config
    assert (again.n_candidates, again.n_simulated) == (tuned.n_candidates, tuned.n_simulated)
    assert again.cost == tuned.cost
    assert tuned.n_candidates >= 9  # 3 parameters × popsize 3, then the generations
    assert tuned.settings.best_x == again.settings.best_x
    other = tune_pid(cfg12, seed=4, maxiter=2, popsize=3, time_domain=NO_TIME_DOMAIN)
    assert other.settings.best_x != tuned.settings.best_x


def test_the_structure_tuners_are_tune_with_the_structure_given(cfg12: Config, tuned) -> None:  # type: ignore[no-untyped-def]
    for alias, name in ((tune_pid, "pid"), (tune_cascade, "cascade"), (tune_lqi, "lqi")):
        assert alias.func is tune and alias.keywords == {"structure": name}
    # the same search, bit for bit (the same seed: the same candidates, design and cost)
    same = tune(cfg12, structure="pid", seed=3, maxiter=2, popsize=3, time_domain=NO_TIME_DOMAIN)
    assert same.config == tuned.config and same.cost == tuned.cost
    assert same.settings == tuned.settings
    assert (same.n_candidates, same.n_simulated) == (tuned.n_candidates, tuned.n_simulated)
    # the margins stay positional, the structure a keyword
    with pytest.raises(ConfigError, match=r"^tune: min_pm_deg must be .*; got 200\.0$"):
        tune_cascade(cfg12, 6.0, 200.0)
    with pytest.raises(TypeError, match="positional"):
        tune(cfg12, 6.0, 45.0, None, None, 0, "pid")  # type: ignore[call-arg]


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
    # J = Σ_runs w·ITAE + W_SAT·v·T_sat, the weights written out here from the cost's
    # definition: each step's ITAE scaled to a 10 m step (× 10 m / size) and averaged over
    # the sizes, its saturated time averaged; the scenario and the hold run as they are
    n = len(STEP_SIZES_M)
    weights = {step_run_name(s): (10.0 / s / n, 1.0 / n) for s in STEP_SIZES_M}
    weights.update(scenario=(1.0, 1.0), hold=(1.0, 1.0))
    assert set(weights) == set(COST_RUNS) == set(COST_WEIGHTS)
    assert len(COST_RUNS) == n + 2 and n >= 8  # every size is a run of its own
    parts = 0.0
    for r, (w, v) in weights.items():
        assert COST_WEIGHTS[r] == pytest.approx((w, v), rel=1e-15)
        part = w * terms[f"itae_{r}"] + W_SAT * v * terms[f"saturated_s_{r}"]
        assert terms[f"term_{r}"] == pytest.approx(part, rel=1e-12)
        parts += part
    assert parts == pytest.approx(d["cost"], rel=1e-12)
    # the sweep's runs all count: none of them is without error
    assert all(terms[f"itae_{step_run_name(s)}"] > 0 for s in STEP_SIZES_M)
    # the hold run: a persistent 0.1 m/s pushes the vehicle off its depth
    assert d["hold"]["max_abs_error_m"] >= abs(d["hold"]["final_error_m"]) > 0
    assert d["hold"]["max_abs_error_m"] >= d["hold"]["end_error_m"] > 0
    assert d["sweep"]["sizes_m"] == list(STEP_SIZES_M)
    fig = tuned.plot()
    assert len(fig.axes) == 2 and fig.axes[0].get_title() == "pid: 10 m step"


def test_the_result_reads_by_attribute_what_its_json_prints(tuned) -> None:  # type: ignore[no-untyped-def]
    """The result's records are named fields; the JSON is derived from them, with the keys
    of ``metrics.json`` for the scenario (the same values: built from ``metrics_dict``)."""
    d = tuned.to_dict()
    run = tuned.scenario_run
    assert d["scenario"] == {**metrics_dict(run), "rmse_z_30_40": tuned.scenario.rmse_z_30_40}
    sc = tuned.scenario
    assert sc.tracking.z.rmse == d["scenario"]["tracking"]["z"]["rmse"] > 0
    assert sc.control.saturated_fraction == d["scenario"]["control"]["saturated_fraction"]
    assert sc.filter.diverging is d["scenario"]["filter"]["diverging"] is False
    assert [s.t_step for s in sc.steps] == [s["t_step"] for s in d["scenario"]["steps"]]
    assert tuned.hold.to_dict() == d["hold"] and tuned.hold.end_error_m > 0
    terms = tuned.cost_terms
    assert terms.J == d["cost"] == d["cost_terms"]["J"]
    assert terms.step(10.0).itae == d["cost_terms"]["itae_step_10m"]
    assert terms.hold.term == d["cost_terms"]["term_hold"]
    assert terms.scenario.saturated_s == d["cost_terms"]["saturated_s_scenario"]
    assert list(terms.runs) == list(COST_RUNS)
    s = tuned.settings
    assert isinstance(s, SearchSettings) and s.robust is None
    assert (s.maxiter, s.popsize, list(s.best_x)) == (2, 3, d["settings"]["best_x"])
    assert "uncertain" not in d["settings"] and d["settings"]["optimizer"] == s.optimizer


def test_peak_sensitivity_of_one_is_infeasible(cfg12: Config) -> None:
    """Bode's sensitivity integral: a stable loop of relative degree ≥ 2 has
    ∫ ln|S(jω)| dω = 0, so |S| > 1 somewhere and Ms = 1 cannot be met."""
    with pytest.raises(InfeasibleTuningError, match=r"no pid design .* Ms ≤ 1 .* Ms \d"):
        tune_pid(cfg12, max_ms=1.0, seed=0, maxiter=1, popsize=3, time_domain=NO_TIME_DOMAIN)


def test_bad_requests_are_config_errors(cfg12: Config) -> None:
    with pytest.raises(ConfigError, match=r"tune: min_pm_deg must be .*\[0, 180\)"):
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
    assert isinstance(res.settings, AnalyticSettings)
    assert (res.settings.crossover_rad_s, res.settings.target_pm_deg) == (w, pm)
    assert res.to_dict()["settings"] == res.settings.to_dict()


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
    t_event = event_times(cfg12)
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
    res = tune_lqi(cfg12, seed=1, maxiter=1, popsize=2, time_domain=NO_TIME_DOMAIN)
    assert res.structure == "lqi" and res.n_candidates >= 18
    assert MarginRequirements().shortfalls(res.margins) == []
    assert res.config.lqi.r == 1.0 and res.config.kalman.q_diag[:3] == (1e-4, 1e-5, 1e-5)


def test_batched_constraints_are_the_per_candidate_path() -> None:
    """The constraint values scipy sees for a whole population (one batched call) are
    the ones ``criteria`` gives on ``design_margins`` of each candidate alone, on the
    search's grid: to 1e-6 (the two computations' rounding, see ``test_stacked_margins``),
    the disk margin's and Ms's rows to 1e-4 of their values (grid-dependent, ibid.).
    A candidate whose law cannot run violates every constraint by 1e3 in both."""
    from depth_design.analysis.summary import design_margins
    from depth_design.tuning.requirements import criteria, criteria_names
    from depth_design.tuning.search import SEARCH_POINTS_PER_DECADE, _Problem

    req = MarginRequirements(min_gm_db=6.0, min_pm_deg=45.0, max_ms=2.0, min_disk_margin=0.5)
    names = criteria_names(req)
    loose = np.array([n in ("ms", "disk") for n in names] * 3)
    for name, path in (("pid", "passing_pid.toml"), ("cascade", "cascade.toml"),
                       ("lqi", "lqi.toml")):  # fmt: skip
        base = build_models(load_config(EXAMPLES / path))
        problem = _Problem(base, STRUCTURES[name], req, NO_TIME_DOMAIN)
        space = problem.space
        X = np.random.default_rng(8).uniform(space.lower, space.upper, (12, len(space.lower))).T
        batched = problem.constraint(X)
        assert batched.shape == (problem.n_constraints, 12) and problem.n_candidates == 12
        for s in range(X.shape[1]):
            m = base.with_config(problem.config(X[:, s]))
            try:
                m.law.validate()
                margins = design_margins(m, SEARCH_POINTS_PER_DECADE)
                one = np.array([v for key in LOOPS for v, _ in criteria(margins[key], req)])
            except ConfigError:
                one = np.full(problem.n_constraints, 1e3)
            got = batched[:, s]
            np.testing.assert_allclose(got[~loose], one[~loose], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(got[loose], one[loose], rtol=0, atol=1e-4 * 2.0)
        # the cache answers a second call, and one candidate alone (the 1-D form)
        assert np.array_equal(problem.constraint(X), batched) and problem.n_candidates == 12
        assert np.array_equal(problem.constraint(X[:, 3]), batched[:, 3])


def test_a_budget_stops_the_search_with_the_best_design_so_far(cfg12: Config) -> None:
    lines: list[str] = []
    res = tune_pid(
        cfg12,
        seed=3,
        maxiter=50,
        popsize=3,
        budget_s=1e-3,
        progress=lines.append,
        time_domain=NO_TIME_DOMAIN,
    )
    assert res.settings.stopped_by_budget is True and res.settings.budget_s == 1e-3
    assert res.n_generations == 1 and len(lines) == 1  # checked after each generation
    assert lines[0].startswith("generation 1: best cost ") and "candidates" in lines[0]
    assert MarginRequirements().shortfalls(res.margins) == []
    free = tune_pid(cfg12, seed=3, maxiter=2, popsize=3, time_domain=NO_TIME_DOMAIN)
    assert free.settings.stopped_by_budget is False and free.settings.budget_s is None


def test_a_budget_spent_before_anything_feasible_is_infeasible(cfg12: Config) -> None:
    with pytest.raises(InfeasibleTuningError, match=r"the budget of 0.001 s stopped the search"):
        tune_pid(
            cfg12,
            max_ms=1.0,
            seed=0,
            maxiter=50,
            popsize=3,
            budget_s=1e-3,
            time_domain=NO_TIME_DOMAIN,
        )


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "10", True])
def test_bad_budgets_are_one_line_errors(cfg12: Config, bad: object) -> None:
    for tuner in (tune_pid, tune_lqi):
        with pytest.raises(ConfigError, match=r"budget_s must be unset or a float in the range "
                           r"\(0, inf\); got ") as info:  # fmt: skip
            tuner(cfg12, budget_s=bad)  # type: ignore[arg-type]
        assert "\n" not in str(info.value)


def test_progress_bar_on_stderr_when_asked(
    cfg12: Config, capsys: pytest.CaptureFixture[str]
) -> None:
    tune_pid(cfg12, seed=3, maxiter=1, popsize=3, progress=True, time_domain=NO_TIME_DOMAIN)
    out, err = capsys.readouterr()
    assert out == "" and "tune pid" in err and "candidates" in err
    tune_pid(
        cfg12, seed=3, maxiter=1, popsize=3, time_domain=NO_TIME_DOMAIN
    )  # stderr is not a terminal: no bar
    assert capsys.readouterr().err == ""


def test_the_structures_time_domain_requirements_constrain_the_search(cfg12: Config) -> None:
    # the PID's: the hold run must end within 0.03 m; a few candidates do not manage it,
    # and the error says which requirement the closest one missed, by how much
    with pytest.raises(InfeasibleTuningError, match=r"the hold run ends 0\.\d+ m off > 0\.03 m"):
        tune_pid(cfg12, seed=3, maxiter=1, popsize=3)
    # a requirement that a few candidates do meet: the result holds to it
    loose = StepRequirements(max_hold_error_m=5.0)
    res = tune_pid(cfg12, seed=3, maxiter=1, popsize=3, time_domain=loose)
    assert res.hold.end_error_m <= 5.0 and res.step_requirements == loose


def test_time_domain_rows_of_the_constraints_are_the_requirements_own() -> None:
    """For candidates that meet the margins, the search's time-domain constraint rows are
    :func:`time_domain_violations` of each candidate alone (the same runs, flown for a
    population at once); for the others they are not flown (1e3). The cost then reuses
    the runs: it equals ``design_cost`` flying them again."""
    from depth_design.tuning.requirements import step_requirements, time_domain_violations
    from depth_design.tuning.search import _Problem

    req = MarginRequirements(min_gm_db=6.0, min_pm_deg=45.0)
    base = build_models(load_config(EXAMPLES / "cascade.toml"))
    sreq = step_requirements("cascade")
    problem = _Problem(base, STRUCTURES["cascade"], req, sreq)
    space = problem.space
    x0 = np.array([np.log10(v) if n.startswith("log10:") else v for n, v in zip(
        space.names, [0.18658, 0.00439, 0.65953, 0.93265, 2.6418, 32.02, 0.8977, 0.006258],
        strict=True)])  # fmt: skip  # the committed design's vector
    X = np.column_stack([x0, np.random.default_rng(2).uniform(space.lower, space.upper,
                                                              (5, len(x0))).T])  # fmt: skip
    rows = problem.constraint(X)
    n_td = len(sreq.names())
    assert rows.shape == (problem.n_margin_constraints + n_td, 6) and n_td == 25
    met = np.all(rows[: problem.n_margin_constraints] <= 0, axis=0)
    assert met[0]  # the committed design meets the margins
    for s in range(6):
        td = rows[problem.n_margin_constraints :, s]
        if met[s]:
            alone = time_domain_violations([problem.models(X[:, s])], sreq)[:, 0]
            np.testing.assert_allclose(td, alone, rtol=1e-9, atol=1e-12)
        else:
            assert np.all(td == 1e3)
    feasible = X[:, met]
    J = problem.objective(feasible)
    again = design_cost([problem.models(feasible[:, s]) for s in range(feasible.shape[1])])
    np.testing.assert_allclose(J, again, rtol=1e-12)
