"""Monte Carlo campaigns: seeds, sampling, statistics, stability and filter consistency.

The NEES/NIS tests are two-sided χ² tests at 95 % confidence on the ensemble
average over N = 200 runs at each step (a run of 20 s, 1,001 steps, without
the deterministic disturbance, which the filter does not model); a filter
passes when at least 90 % of the steps after its start-up transient fall
inside. With 200 runs the interval is [3.62, 4.40] for NEES (4 dof) and
[2.67, 3.35] for NIS (3 dof), from ``scipy.stats.chi2``.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from depth_design import Config, ConfigError, simulate
from depth_design.campaigns import (
    VARY_FIELDS,
    MetricSummary,
    parse_vary,
    run_montecarlo,
    run_seeds,
    sample_parameters,
)
from depth_design.estimation.consistency import chi2_bounds, ensemble_test
from depth_design.simulation.metrics import metrics_dict
from depth_design.simulation.streamed import flatten_metrics

from .conftest import short_config

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")


def small() -> Config:
    return short_config(3.0, steps=((0.5, 10.0), (2.0, 5.0)), disturbance=())


def consistency_case() -> Config:
    return short_config(20.0, steps=((0.5, 10.0), (10.0, 5.0)), disturbance=())


def matched(cfg: Config) -> Config:
    std = tuple(math.sqrt(q) for q in cfg.kalman.q_diag)
    return replace(cfg, scenario=replace(cfg.scenario, process_noise_std=std))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("u0=±10%,a2=±20%", [("u0", 0.1, True), ("a2", 0.2, True)]),
        (" b1 = +-20 % , tau_act=+/-30%", [("b1", 0.2, True), ("tau_act", 0.3, True)]),
        ("kd=±0.05", [("kd", 0.05, False)]),
        ("", []),
    ],
)
def test_vary_specs_parse(text: str, expected: list[tuple[str, float, bool]]) -> None:
    items = parse_vary(text, Config())
    assert [(i.name, i.half_width, i.relative) for i in items] == [
        (n, pytest.approx(w), r) for n, w, r in expected
    ]


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("a3=±10%", r"--vary item 'a3=±10%' names an unknown parameter 'a3'; allowed: u0, a1"),
        ("u0=10%", r"--vary item 'u0=10%' must look like 'name=±10%'"),
        ("u0=±10%,u0=±5%", r"--vary item 'u0=±5%' repeats the parameter 'u0'"),
        ("a2=±0%", r"--vary item 'a2=±0%' must have a width > 0"),
        ("tau_act=±100%", r"--vary item 'tau_act=±100%' reaches tau_act = 0, outside a float"),
        ("u_limit_deg=±25", r"reaches u_limit_deg = -5, outside a float in the range \(0, 90\)"),
        ("u0=±abc%", r"must look like"),
    ],
)
def test_bad_vary_specs_are_refused_naming_the_item(text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern) as info:
        parse_vary(text, Config())
    assert "\n" not in str(info.value)


def test_seeds_and_samples_are_reproducible_and_independent() -> None:
    a, b = run_seeds(0, 500), run_seeds(0, 500)
    np.testing.assert_array_equal(a, b)
    assert len(set(a.tolist())) == 500 and a.min() >= 0
    assert not np.array_equal(run_seeds(1, 500), a)
    np.testing.assert_array_equal(run_seeds(0, 600)[:500], a)  # more runs extend, not reshuffle
    cfg = Config()
    one = sample_parameters(cfg, 4000, parse_vary("a2=±20%", cfg))
    two = sample_parameters(cfg, 4000, parse_vary("u0=±10%,a2=±20%,kd=±0.05", cfg))
    np.testing.assert_array_equal(one["a2"], two["a2"])  # varying u0 leaves a2's samples
    a2 = one["a2"]
    assert a2.min() >= 1.2 * 0.8 and a2.max() <= 1.2 * 1.2
    # uniform on [0.96, 1.44]: Kolmogorov–Smirnov at the 1 % level
    assert stats.kstest(a2, stats.uniform(loc=0.96, scale=0.48).cdf).pvalue > 0.01
    assert two["kd"].min() >= 0.3 and two["kd"].max() <= 0.4
    assert set(VARY_FIELDS) >= set(two)


def test_a_campaigns_run_is_simulate_with_its_seed() -> None:
    cfg = small()
    mc = run_montecarlo(cfg, 3, progress=False)
    for i in (0, 2):
        ref = flatten_metrics(metrics_dict(simulate(replace(cfg, sensor=replace(
            cfg.sensor, seed=int(mc.seeds[i]))))))  # fmt: skip
        for k in ("tracking.z.rmse", "estimation.theta.mae", "control.saturated_fraction"):
            assert mc.per_run[k][i] == pytest.approx(ref[k], rel=1e-9)


def test_the_fan_keeps_the_first_fan_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the first FAN_RUNS runs keep their sampled depth (over chunks, on both engines),
    so that a campaign's memory does not grow with N; they are those of an uncapped run."""
    from depth_design.campaigns import chunks

    cfg = small()
    whole = run_montecarlo(cfg, 7, progress=False, chunk_size=3)
    monkeypatch.setattr(chunks, "FAN_RUNS", 4)
    for engine in ("batch", "reference"):
        capped = run_montecarlo(cfg, 7, progress=False, chunk_size=3, engine=engine)
        assert capped.depth_samples.shape == (4, whole.depth_samples.shape[1])
        np.testing.assert_allclose(capped.depth_samples, whole.depth_samples[:4], atol=1e-9)
        assert capped.per_run["tracking.z.rmse"].shape == (7,)
    fan = capped.plot()["fan"]  # the fan says it shows the first runs
    assert "(the first 4)" in fan.axes[0].get_title()


def test_batch_and_reference_engines_agree_with_sampled_parameters() -> None:
    cfg = small()
    vary = "u0=±10%,a2=±20%,b1=±20%,tau_act=±30%,kp=±10%,u_limit_deg=±10%"
    a = run_montecarlo(cfg, 4, vary=vary, progress=False, chunk_size=3)
    b = run_montecarlo(cfg, 4, vary=vary, progress=False, engine="reference", chunk_size=3)
    assert set(a.per_run) == set(b.per_run)
    for k in a.per_run:
        np.testing.assert_allclose(a.per_run[k], b.per_run[k], rtol=1e-9, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(
        a.consistency["nees"].ensemble_mean, b.consistency["nees"].ensemble_mean, rtol=1e-8
    )
    np.testing.assert_array_equal(a.stable, b.stable)
    np.testing.assert_allclose(a.depth_samples, b.depth_samples, atol=1e-9)


def test_same_config_same_numbers_and_chunking_does_not_matter() -> None:
    cfg = small()
    a = run_montecarlo(cfg, 10, vary="a2=±20%", progress=False, chunk_size=4)
    b = run_montecarlo(cfg, 10, vary="a2=±20%", progress=False, chunk_size=4)
    c = run_montecarlo(cfg, 10, vary="a2=±20%", progress=False, chunk_size=10)
    for k in a.per_run:
        np.testing.assert_array_equal(a.per_run[k], b.per_run[k])
        np.testing.assert_allclose(a.per_run[k], c.per_run[k], rtol=1e-12, atol=1e-15)
    other = run_montecarlo(replace(cfg, sensor=replace(cfg.sensor, seed=1)), 10, progress=False)
    assert not np.array_equal(other.per_run["tracking.z.rmse"], a.per_run["tracking.z.rmse"])


def test_metric_summary_against_numpy_and_scipy() -> None:
    rng = np.random.default_rng(8)
    v = rng.normal(3.0, 2.0, 57)
    v[[3, 9]] = np.nan  # e.g. a step that never settled
    s = MetricSummary.of(v)
    finite = v[np.isfinite(v)]
    assert (s.count, s.undefined) == (55, 2)
    assert s.mean == pytest.approx(finite.mean()) and s.std == pytest.approx(finite.std(ddof=1))
    lo, hi = stats.t.interval(0.95, 54, loc=finite.mean(), scale=stats.sem(finite))
    assert (s.ci_low, s.ci_high) == (pytest.approx(lo), pytest.approx(hi))
    assert s.p95 == pytest.approx(np.percentile(finite, 95))
    assert MetricSummary.of(np.array([np.nan])).to_dict()["mean"] is None


def test_chi2_interval_is_scipys() -> None:
    lo, hi = chi2_bounds(4, 200, 0.95)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 800) / 200)
    assert hi == pytest.approx(stats.chi2.ppf(0.975, 800) / 200)
    assert (round(lo, 2), round(hi, 2)) == (3.62, 4.40)


def test_consistency_conservative_matched_and_mismatched_filters() -> None:
    n = 200
    cases = {
        "paper (no process noise, Q > 0)": consistency_case(),
        "matched process noise": matched(consistency_case()),
        "a2_est = 0.8 ≠ a2 = 1.2": matched(
            replace(consistency_case(), kalman=replace(Config().kalman, a2_est=0.8))
        ),
    }
    out = {k: run_montecarlo(cfg, n, progress=False) for k, cfg in cases.items()}
    paper, good, bad = out.values()
    for stat in ("nees", "nis"):
        assert not paper.consistency[stat].passed
        assert paper.consistency[stat].verdict == "conservative"
        assert good.consistency[stat].passed, good.consistency[stat].to_dict()
        assert not bad.consistency[stat].passed
        assert bad.consistency[stat].verdict == "optimistic"
    t = good.consistency["nees"]
    assert (t.runs, t.dof, t.confidence) == (n, 4, 0.95)
    assert t.lower < t.mean < t.upper and t.first_step > 0
    assert good.consistency["nis"].mean == pytest.approx(3.0, abs=0.1)


def test_stability_and_margins_over_the_samples() -> None:
    cfg = small()
    paper = run_montecarlo(cfg, 6, vary="a2=±20%", progress=False)
    assert paper.stable_fraction == 0.0 and paper.bounded_fraction == 0.0
    d = paper.to_dict()
    assert d["margins"]["gm_db"]["percentiles"]["p50"] == pytest.approx(-31.6, abs=3)
    gentle = replace(cfg, controller=replace(cfg.controller, kp=0.018, ki=0.003, kd=0.01))
    calm = run_montecarlo(gentle, 6, vary="a2=±5%", progress=False)
    assert calm.stable_fraction == 1.0
    assert np.all(calm.margins.gm_db > 0) and np.all(calm.margins.pm_deg > 0)


def test_to_dict_is_the_documented_json() -> None:
    mc = run_montecarlo(small(), 5, vary="a2=±20%", progress=False)
    d = json.loads(json.dumps(mc.to_dict(), allow_nan=False))
    assert {"n", "elapsed_s", "metrics", "stable_fraction", "consistency", "margins"} <= set(d)
    assert d["n"] == 5 and d["elapsed_s"] > 0
    m = d["metrics"]["estimation.z.rmse"]
    assert {"mean", "std", "percentiles", "ci", "count"} <= set(m)
    assert set(m["percentiles"]) == {"p5", "p50", "p95"} and m["ci"]["level"] == 0.95
    for stat in ("nees", "nis"):
        assert {"mean", "lower", "upper", "passed"} <= set(d["consistency"][stat])
    assert mc.runs_csv().splitlines()[0].startswith("run,seed,a2,tracking.z.mae")
    figs = mc.plot()
    assert set(figs) == {"histograms", "fan", "margins", "consistency_nees", "consistency_nis"}


@pytest.mark.parametrize("engine", ["batch", "reference"])
def test_a_diverging_campaign_reports_its_diverged_runs(engine: str) -> None:
    """Run 2 leaves the floating-point range: the campaign ends, the run counted as
    diverged, its metrics not finite (null in the JSON, left out of the statistics)."""
    cfg = short_config(40.0, steps=((0.5, 5.0),), disturbance=())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # overflow in the diverged run's own arithmetic
        mc = run_montecarlo(cfg, 4, vary="a2=±3000", progress=False, engine=engine)
    assert mc.diverged_runs == 1 and mc.diverged.tolist() == [False, False, True, False]
    assert not math.isfinite(mc.per_run["tracking.z.rmse"][2])
    assert mc.metrics["tracking.z.rmse"].count == 3
    d = json.loads(json.dumps(mc.to_dict(), allow_nan=False))
    assert d["diverged"]["runs"] == 1 and d["diverged"]["fraction"] == 0.25
    assert "diverged  1 of 4 runs" in mc.summary()
    assert "diverged runs" in mc._repr_html_()


def test_progress_bar_on_request(capsys: pytest.CaptureFixture[str]) -> None:
    run_montecarlo(small(), 4, progress=True, chunk_size=2)
    assert "4/4" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"n": 1}, r"n must be an integer ≥ 2; got 1"),
        ({"n": 4, "engine": "fast"}, r"engine must be one of 'batch', 'reference'"),
        ({"n": 4, "chunk_size": 0}, r"chunk_size must be an integer ≥ 1"),
        ({"n": 4, "tail_bound_m": -1.0}, r"tail_bound_m must be a float in the range"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        run_montecarlo(small(), **kwargs)  # type: ignore[arg-type]


def test_ensemble_test_rejects_bad_input() -> None:
    with pytest.raises(ConfigError, match=r"first_step must be in \[0, 9\]"):
        ensemble_test("nis", np.ones(10), runs=2, dof=3, first_step=10)
    with pytest.raises(ConfigError, match=r"confidence must be a float in the range \(0, 1\)"):
        chi2_bounds(3, 10, 1.0)


def test_campaign_with_sensor_faults_batch_and_reference_agree() -> None:
    cfg = small()
    cfg = replace(cfg, faults=replace(cfg.faults, dropout_probability=0.2, nis_gate=16.27))
    a = run_montecarlo(cfg, 3, progress=False)
    b = run_montecarlo(cfg, 3, progress=False, engine="reference")
    for k in b.per_run:
        if k != "filter.mean_nees":
            np.testing.assert_allclose(
                a.per_run[k], b.per_run[k], rtol=1e-9, atol=1e-12, err_msg=k
            )
    assert np.all(a.per_run["faults.dropout.samples"] > 0)
    # the batch engine keeps each run's covariance: its NEES; with faults no NIS ensemble test
    assert sorted(a.consistency) == ["nees"] and sorted(b.consistency) == []
    assert np.all(np.isfinite(a.per_run["filter.mean_nees"]))
    assert np.all(np.isnan(b.per_run["filter.mean_nees"]))


@pytest.mark.parametrize("structure", ["cascade", "lqi"])
def test_cascade_and_lqi_campaigns_batch_and_reference_agree(structure: str) -> None:
    cfg = small()
    cfg = replace(cfg, controller=replace(cfg.controller, structure=structure))
    vary = "u0=±10%,a2=±20%,tau_act=±30%,u_limit_deg=±10%"
    a = run_montecarlo(cfg, 3, vary=vary, progress=False)
    b = run_montecarlo(cfg, 3, vary=vary, progress=False, engine="reference")
    for k in b.per_run:
        np.testing.assert_allclose(a.per_run[k], b.per_run[k], rtol=1e-9, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(
        a.consistency["nees"].ensemble_mean, b.consistency["nees"].ensemble_mean, rtol=1e-8
    )
    with pytest.raises(ConfigError, match=r"varies a PID gain, but controller.structure is"):
        run_montecarlo(cfg, 3, vary="kp=±10%", progress=False)
