"""Sensor faults: dropouts, outliers with NIS gating, a stuck sensor, non-finite values.

References: a missing measurement leaves the filter with its prediction, so the
estimate must equal ``F x̂_{k−1} + B δ_cmd,k−1`` (filterpy's ``predict``, computed
here independently from the recorded run); a stuck sensor delivers the previous
reading exactly; a spike is exactly ``±outlier_size`` on top of the healthy reading
(recomputed from the run's noise). Rates are checked against the binomial
distribution to four standard deviations.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from depth_design import Config, ConfigError, Faults, simulate
from depth_design.config.toml import config_from_toml, config_to_toml
from depth_design.model.faults import (
    FAULT_COUNTS,
    MISSING,
    REJECTED,
    UPDATED,
    FaultPlan,
    fault_plan,
)
from depth_design.model.sensors import draw_noise
from depth_design.simulation.figures import fig_depth
from depth_design.simulation.metrics import metrics_dict
from depth_design.system.models import filter_model

from .conftest import short_config

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

GATE_999 = 16.266  # scipy.stats.chi2.ppf(0.999, 3) = 16.2662...


def with_faults(cfg: Config, **faults: object) -> Config:
    return replace(cfg, faults=Faults(**faults))  # type: ignore[arg-type]


def quiet(duration: float = 20.0) -> Config:
    """A run without the unmodelled disturbance, so the filter's model is the plant's."""
    return short_config(duration, steps=((0.5, 5.0),), disturbance=())


def plan_of(cfg: Config) -> FaultPlan:
    """The run's fault plan (drawn from the run's seed)."""
    return fault_plan(cfg.faults, cfg.scenario, cfg.sensor.seed)


def healthy_readings(cfg: Config, x: np.ndarray) -> np.ndarray:
    v, _ = draw_noise(cfg.sensor, cfg.scenario)
    return x[:, :3] + v


def test_default_is_no_fault_and_a_gate_that_never_fires_changes_nothing() -> None:
    cfg = short_config(6.0)
    base = simulate(cfg)
    assert not cfg.faults.any
    assert np.all(base.fault_log.status == UPDATED)
    m = base.metrics().faults
    assert m["configured"] is False and m["filter"]["prediction_only"] == 0
    gated = simulate(with_faults(cfg, nis_gate=1e300))
    for name in ("x", "y", "x_hat", "P_diag", "delta_cmd"):
        np.testing.assert_array_equal(getattr(gated, name), getattr(base, name), err_msg=name)


def test_dropout_window_filter_only_predicts() -> None:
    cfg = with_faults(short_config(6.0), dropout_windows=((2.0, 3.0),))
    r = simulate(cfg)
    ts = cfg.scenario.ts
    k0, k1 = round(2.0 / ts), round(3.0 / ts)
    status = r.fault_log.status
    assert np.all(status[k0:k1] == MISSING) and np.all(status[:k0] == UPDATED)
    assert np.all(status[k1:] == UPDATED)
    assert np.all(np.isnan(r.y[k0:k1])) and np.all(np.isnan(r.nis[k0:k1]))
    model = filter_model(cfg)
    for k in range(k0, k1):
        predicted = model.A @ r.x_hat[k - 1] + model.B[:, 0] * r.delta_cmd[k - 1]
        np.testing.assert_allclose(r.x_hat[k], predicted, rtol=0, atol=1e-12)
    # the depth variance only grows while nothing is measured, and drops at the first update
    assert np.all(np.diff(r.P_diag[k0 - 1 : k1, 0]) > 0)
    assert r.P_diag[k1, 0] < r.P_diag[k1 - 1, 0]
    assert np.all(np.isfinite(r.x_hat))


def test_dropout_probability_rate_and_reproducibility() -> None:
    cfg = with_faults(quiet(20.0), dropout_probability=0.3)
    plan = plan_of(cfg)
    n = cfg.n_steps
    count = int(plan.dropout.sum())
    sigma = math.sqrt(n * 0.3 * 0.7)
    assert abs(count - 0.3 * n) < 4 * sigma, count
    np.testing.assert_array_equal(plan_of(cfg).dropout, plan.dropout)
    other = replace(cfg, sensor=replace(cfg.sensor, seed=1))
    assert not np.array_equal(plan_of(other).dropout, plan.dropout)
    # the faults have their own generator: the run's noise is the same with and without them
    r, clean = simulate(cfg), simulate(quiet(20.0))
    ok = ~plan.dropout
    np.testing.assert_array_equal(r.y[0], clean.y[0])
    np.testing.assert_allclose(
        r.y[ok] - r.x[ok, :3], clean.y[ok] - clean.x[ok, :3], rtol=0, atol=1e-9
    )
    assert int(np.sum(r.fault_log.status == MISSING)) == count


def test_stuck_sensor_repeats_its_last_reading() -> None:
    cfg = with_faults(short_config(6.0), stuck_windows=((2.0, 2.5),))
    r = simulate(cfg)
    ts = cfg.scenario.ts
    k0, k1 = round(2.0 / ts), round(2.5 / ts)
    for k in range(k0, k1):
        np.testing.assert_array_equal(r.y[k], r.y[k0 - 1])
    assert not np.array_equal(r.y[k1], r.y[k0 - 1])
    assert np.all(r.fault_log.status[k0:k1] == UPDATED)  # no gate: the filter believes it
    assert r.metrics().faults["stuck"]["samples"] == k1 - k0


def test_gate_rejects_a_stuck_sensor_while_the_vehicle_moves() -> None:
    cfg = with_faults(short_config(6.0), stuck_windows=((2.0, 3.0),), nis_gate=GATE_999)
    r = simulate(cfg)
    ts = cfg.scenario.ts
    k0, k1 = round(2.0 / ts), round(3.0 / ts)
    rejected = r.fault_log.status[k0:k1] == REJECTED
    # the vehicle is in its limit cycle (pitch rate up to ~1 rad/s): the frozen
    # reading is soon many standard deviations from the prediction
    assert rejected.sum() > 0.8 * (k1 - k0)
    gate = r.metrics().faults["gate"]
    assert gate["rejected_stuck"] == rejected.sum() and gate["rejected_healthy"] < 5
    assert np.max(np.abs(r.x[k0:k1, 0] - r.x_hat[k0:k1, 0])) < 0.5


def test_outliers_are_exact_spikes_at_the_declared_rate() -> None:
    size = (2.0, 0.2, 0.3)
    cfg = with_faults(quiet(20.0), outlier_rate=0.05, outlier_size=size)
    r = simulate(cfg)
    spikes = r.y - healthy_readings(cfg, r.x)
    hit = np.abs(spikes) > 1e-9
    np.testing.assert_allclose(
        np.abs(spikes[hit]), np.broadcast_to(size, spikes.shape)[hit], rtol=1e-12
    )
    assert (spikes > 0).any() and (spikes < 0).any()
    n = hit.size
    sigma = math.sqrt(n * 0.05 * 0.95)
    assert abs(hit.sum() - 0.05 * n) < 4 * sigma
    # y = (C x + v) + spike, so the difference is the spike to one rounding
    np.testing.assert_allclose(spikes, plan_of(cfg).spikes, rtol=0, atol=1e-12)


def estimation_rmse(cfg: Config) -> float:
    r = simulate(cfg)
    return float(np.sqrt(np.mean((r.x[:, 0] - r.x_hat[:, 0]) ** 2)))


def test_nis_gate_removes_outliers_from_the_estimate() -> None:
    base = quiet(20.0)
    spiky = {"outlier_rate": 0.02, "outlier_size": (2.0, 0.2, 0.2)}
    clean = estimation_rmse(base)
    ungated = estimation_rmse(with_faults(base, **spiky))
    gated_cfg = with_faults(base, nis_gate=GATE_999, **spiky)
    gated = estimation_rmse(gated_cfg)
    m = simulate(gated_cfg).metrics().faults
    print(
        f"\ndepth estimation RMSE: clean {clean:.4f} m, outliers {ungated:.4f} m, "
        f"outliers + gate {gated:.4f} m; spikes {m['outliers']['samples']}, rejected "
        f"{m['outliers']['rejected']}, good measurements rejected "
        f"{m['gate']['rejected_healthy']}"
    )
    assert ungated > 3 * clean
    assert gated < 1.5 * clean
    assert m["outliers"]["rejected"] >= 0.9 * m["outliers"]["samples"]
    # a 99.9 % gate rejects about one good measurement in a thousand
    assert m["gate"]["rejected_healthy"] <= 0.01 * m["samples"]


@pytest.mark.parametrize("feedback", ["estimate", "measurement"])
def test_non_finite_measurements_are_missing_and_never_propagate(feedback: str) -> None:
    cfg = short_config(6.0)
    cfg = replace(cfg, controller=replace(cfg.controller, feedback=feedback))
    v, _ = draw_noise(cfg.sensor, cfg.scenario)
    v = v.copy()
    v[50, 0] = np.nan
    v[60, 1] = np.inf
    v[70:80, 2] = -np.inf
    r = simulate(cfg, noise=v)
    bad = [50, 60, *range(70, 80)]
    assert np.all(r.fault_log.status[bad] == MISSING)
    assert np.all(r.fault_log.nonfinite[bad]) and r.fault_log.nonfinite.sum() == len(bad)
    for name in ("x", "x_hat", "P_diag", "delta_cmd", "u_unsat"):
        assert np.all(np.isfinite(getattr(r, name))), name
    m = metrics_dict(r)
    assert m["faults"]["nonfinite"]["samples"] == len(bad)
    json.dumps(m, allow_nan=False)


def test_loop_survives_every_fault_at_once_and_reports_them() -> None:
    cfg = with_faults(
        short_config(20.0, disturbance=((15.0, 17.0, 1.2),)),
        dropout_probability=0.1,
        dropout_windows=((4.0, 5.0),),
        outlier_rate=0.02,
        outlier_size=(2.0, 0.2, 0.2),
        nis_gate=GATE_999,
        stuck_windows=((8.0, 9.0),),
    )
    r = simulate(cfg)
    assert np.all(np.isfinite(r.x_hat)) and np.all(np.isfinite(r.delta_cmd))
    m = metrics_dict(r)
    json.dumps(m, allow_nan=False)
    f, plan, status = m["faults"], r.fault_log.plan, r.fault_log.status
    assert f["configured"] is True and f["samples"] == cfg.n_steps
    assert f["dropout"]["samples"] == int(plan.dropout.sum()) > 50
    assert f["dropout"]["windows"] == [[4.0, 5.0]] and f["stuck"]["windows"] == [[8.0, 9.0]]
    assert f["filter"]["updates"] + f["filter"]["prediction_only"] == cfg.n_steps
    assert f["filter"]["updates"] == int(np.sum(status == UPDATED))
    assert f["gate"]["rejected"] == int(np.sum(status == REJECTED)) > 0
    assert f["filter"]["longest_prediction_only_s"] >= 1.0  # the dropout window
    assert set(m["filter"]) >= {"diverging", "mean_nis", "above_fraction", "window_s"}


def test_divergence_flag() -> None:
    healthy = simulate(quiet(20.0))
    assert healthy.metrics().filter.diverging is False
    # a filter that believes the sensors 10⁴ times better than they are
    cfg = quiet(20.0)
    overconfident = replace(
        cfg, kalman=replace(cfg.kalman, r_diag=tuple(1e-4 * np.asarray(cfg.kalman.r_diag)))
    )
    h = simulate(overconfident).metrics().filter
    assert h.diverging is True and h.above_fraction > 0.9
    # a sensor stuck from 12 s to the end, behind a gate: the filter locks out
    locked = with_faults(quiet(20.0), stuck_windows=((12.0, 20.0),), nis_gate=GATE_999)
    assert simulate(locked).metrics().filter.diverging is True


def test_figures_shade_the_fault_windows() -> None:
    cfg = with_faults(
        short_config(6.0), dropout_windows=((2.0, 3.0),), stuck_windows=((4.0, 4.5),)
    )
    fig = fig_depth(simulate(cfg))
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "measurement missing" in labels and "sensor stuck" in labels
    spans = sorted(
        (round(p.get_x(), 6), round(p.get_x() + p.get_width(), 6))
        for p in ax.patches
        if hasattr(p, "get_width")
    )
    if not spans:  # axvspan returns Polygons in some matplotlib versions
        spans = sorted(
            (round(float(p.get_xy()[:, 0].min()), 6), round(float(p.get_xy()[:, 0].max()), 6))
            for p in ax.patches
        )
    assert spans == [(2.0, 3.0), (4.0, 4.5)]


def test_faults_section_round_trips_and_windows_stay_inside_the_run() -> None:
    toml = (
        "[faults]\ndropout_probability = 0.1\ndropout_windows = [[1, 2]]\noutlier_rate = 0.01\n"
        "outlier_size = [1, 0.1, 0.1]\nnis_gate = 16.27\nstuck_windows = [[3.0, 4.0]]\n"
    )
    cfg = config_from_toml(toml)
    assert cfg.faults.dropout_windows == ((1.0, 2.0),) and cfg.faults.nis_gate == 16.27
    assert config_from_toml(config_to_toml(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"faults.stuck_windows must start inside the run"):
        config_from_toml(
            "[scenario]\nduration = 5.0\nsteps = []\ndisturbance = []\n"
            "[faults]\nstuck_windows = [[6, 7]]\n"
        )
    with pytest.raises(ConfigError, match=r"^faults.dropout_windows must be .*not overlapping"):
        Faults(dropout_windows=((1.0, 3.0), (2.0, 4.0)))
    with pytest.raises(ConfigError, match=r"^faults.nis_gate must be unset or a float"):
        Faults(nis_gate=0.0)


def test_cli_summary_and_metrics_report_the_faults(tmp_path: Any, capsys: Any) -> None:
    from depth_design.cli import main

    cfg = tmp_path / "faulty.toml"
    cfg.write_text(
        "[scenario]\nduration = 4.0\nsteps = [[0.5, 5.0]]\ndisturbance = []\n"
        "[faults]\ndropout_windows = [[1.0, 1.5]]\noutlier_rate = 0.05\nnis_gate = 16.27\n"
    )
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "faults    missing 25," in out and "diverging: no" in out
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["faults"]["dropout"]["samples"] == 25
    assert metrics["faults"]["outliers"]["rejected"] > 0
    assert metrics["filter"]["diverging"] is False


def test_batch_engine_applies_the_same_faults() -> None:
    # reference: fault_metrics of simulate() on each seed (tests/test_batch.py checks the rest)
    from depth_design.simulation.batch import simulate_batch
    from depth_design.simulation.metrics import metrics_dict
    from depth_design.simulation.streamed import flatten_metrics

    cfg = with_faults(quiet(2.0), dropout_probability=0.1, outlier_rate=0.05, nis_gate=16.27)
    configs = [replace(cfg, sensor=replace(cfg.sensor, seed=s)) for s in (0, 1)]
    out = simulate_batch(configs)
    for i, c in enumerate(configs):
        ref = flatten_metrics(metrics_dict(simulate(c)))
        for key in FAULT_COUNTS:
            assert out.metrics[f"faults.{key}"][i] == ref[f"faults.{key}"], key
    assert out.metrics["faults.dropout.samples"].tolist() != [0.0, 0.0]


def test_the_gate_gives_way_after_max_rejections_and_ends_a_lock_out() -> None:
    # the paper's 15-17 s vertical disturbance, which the filter does not model: the gated
    # prediction drifts away and the gate rejects the healthy measurements that follow
    cfg = short_config(22.0, steps=((2.0, 10.0),), disturbance=((15.0, 17.0, 1.2),))
    cfg = replace(cfg, sensor=replace(cfg.sensor, seed=3))
    locked = simulate(with_faults(cfg, nis_gate=GATE_999))
    guarded = simulate(with_faults(cfg, nis_gate=GATE_999, gate_max_rejections=5))
    assert locked.fault_log is not None and guarded.fault_log is not None
    from depth_design.simulation.metrics import _longest_run

    assert _longest_run(locked.fault_log.status == REJECTED) > 50  # over a second: a lock-out
    assert _longest_run(guarded.fault_log.status == REJECTED) <= 5
    m = guarded.metrics().faults["gate"]
    assert m["max_rejections"] == 5 and m["reacquired"] == int(guarded.fault_log.reacquired.sum())
    assert m["reacquired"] > 0
    # each step the gate gave way on comes right after 5 rejections in a row
    for k in np.flatnonzero(guarded.fault_log.reacquired):
        assert np.all(guarded.fault_log.status[k - 5 : k] == REJECTED)
        assert guarded.fault_log.status[k] == UPDATED and guarded.nis[k] > GATE_999
    err = [float(np.sqrt(np.mean((r.x[:, 0] - r.x_hat[:, 0]) ** 2))) for r in (locked, guarded)]
    assert err[1] < err[0] / 3
    # and the batch engine gives way at the same steps
    from depth_design.simulation.batch import simulate_batch

    faulty = with_faults(cfg, nis_gate=GATE_999, gate_max_rejections=5)
    out = simulate_batch([faulty], keep="trajectories")
    assert out.trajectories is not None
    np.testing.assert_array_equal(out.trajectories.status[0], guarded.fault_log.status)
    assert out.metrics["faults.gate.reacquired"][0] == m["reacquired"]


def test_gate_max_rejections_needs_a_gate() -> None:
    with pytest.raises(ConfigError, match=r"faults\.gate_max_rejections needs faults\.nis_gate"):
        Faults(gate_max_rejections=5)
    with pytest.raises(ConfigError, match=r"faults\.gate_max_rejections must be None or an int"):
        Faults(nis_gate=GATE_999, gate_max_rejections=0)
