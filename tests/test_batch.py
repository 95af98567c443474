"""The batch engine against the reference loop, run by run.

Reference: :func:`depth_design.simulate` (python-control interconnection and
filterpy) on each run's configuration and the same noise. Tolerance 1e-9 on
every trajectory (the same arithmetic in another order over a few hundred
steps; measured differences are about 1e-12), 1e-9 relative on the metrics of
:func:`depth_design.simulation.metrics.metrics_dict`. Short scenarios keep the reference
runs fast.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest

from depth_design import Config, ConfigError, Faults, simulate
from depth_design.estimation import gains as gains_mod
from depth_design.estimation.gains import FilterGains, riccati_step
from depth_design.estimation.kalman import kalman_filter
from depth_design.model.scenario import scenario_signals
from depth_design.model.sensors import draw_noise
from depth_design.model.stacked import vehicle_params
from depth_design.simulation.batch import simulate_batch
from depth_design.simulation.batch_result import BatchResult, BatchTrajectories
from depth_design.simulation.metrics import metrics_dict, step_figures
from depth_design.simulation.spec import BatchSpec
from depth_design.simulation.streamed import StreamedMetrics, flatten_metrics, metric_names
from depth_design.system.models import build_models, filter_model, plant_model

from .conftest import short_config

TRAJECTORIES = ("x", "y", "x_hat", "P_diag", "innovation", "nis", "delta_cmd", "u_unsat")


# simulate() states the paper design's warnings (unstable loop) on every run
pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")


def assert_run_equal(result: object, traj: BatchTrajectories, i: int) -> None:
    for key in TRAJECTORIES:
        np.testing.assert_allclose(
            getattr(traj, key)[i], getattr(result, key), rtol=0, atol=1e-9, err_msg=key
        )
    np.testing.assert_array_equal(traj.saturated[i], result.saturated)  # type: ignore[attr-defined]


def assert_batch_is_the_reference(configs: list[Config]) -> None:
    """One batch of ``configs`` against ``simulate`` of each, run by run."""
    out = simulate_batch(configs, keep="trajectories")
    assert out.trajectories is not None
    for i, c in enumerate(configs):
        assert_run_equal(simulate(c), out.trajectories, i)


def with_seeds(cfg: Config, seeds: list[int]) -> list[Config]:
    return [replace(cfg, sensor=replace(cfg.sensor, seed=s)) for s in seeds]


@pytest.mark.parametrize("method", ["euler", "zoh"])
@pytest.mark.parametrize("feedback", ["estimate", "measurement", "truth"])
def test_equal_to_reference_for_the_same_noise_arrays(feedback: str, method: str) -> None:
    cfg = short_config(3.0, steps=((0.5, 10.0), (2.0, 5.0)), discretization=method)
    cfg = replace(cfg, controller=replace(cfg.controller, feedback=feedback))
    configs = with_seeds(cfg, [3, 4])
    noise = np.stack([draw_noise(c.sensor, c.scenario)[0] for c in configs])
    out = simulate_batch(configs, noise=noise, keep="trajectories")
    assert out.trajectories is not None
    for i, c in enumerate(configs):
        ref = simulate(c, noise=noise[i])
        assert ref.saturated.any() and not ref.saturated.all()  # both branches of the clip
        assert_run_equal(ref, out.trajectories, i)


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_equal_to_reference_without_noise(method: str) -> None:
    cfg = short_config(3.0, steps=((0.5, 10.0), (2.0, 5.0)), discretization=method)
    cfg = replace(cfg, sensor=replace(cfg.sensor, noise_std=(0.0, 0.0, 0.0)))
    out = simulate_batch([cfg], keep="trajectories")
    assert out.trajectories is not None
    assert_run_equal(simulate(cfg), out.trajectories, 0)


def test_noise_drawn_from_the_seeds_block_by_block_is_the_references() -> None:
    # measurement noise, then process noise (skipped ahead per run), in blocks of 16 steps
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    std = tuple(math.sqrt(q) for q in cfg.kalman.q_diag)
    cfg = replace(cfg, scenario=replace(cfg.scenario, process_noise_std=std))
    configs = with_seeds(cfg, [0, 11, 2**62])
    out = simulate_batch(configs, keep="trajectories", block_steps=16)
    assert out.trajectories is not None
    for i, c in enumerate(configs):
        assert_run_equal(simulate(c), out.trajectories, i)


def test_mixed_batch_of_gains_vehicles_filters_seeds_and_process_noise() -> None:
    base = short_config(2.5, steps=((0.5, 10.0), (1.5, 5.0)))
    configs = [
        base,
        replace(base, controller=replace(base.controller, kp=0.6, kd=0.5, u_limit_deg=10.0)),
        replace(base, vehicle=replace(base.vehicle, a2=1.5, tau_act=0.3), sensor=replace(
            base.sensor, seed=7, noise_std=(0.05, 0.01, 0.02))),
        replace(base, kalman=replace(base.kalman, a2_est=0.9, x0=(0.5, 0.0, 0.0, 0.0))),
        replace(base, scenario=replace(base.scenario, process_noise_std=(0.01, 0.0, 0.001, 0.0))),
    ]  # fmt: skip
    assert_batch_is_the_reference(configs)


def test_true_plant_other_than_the_filters_model() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    plants = [replace(cfg.vehicle, u0=11.0, b1=2.0), replace(cfg.vehicle, a1=0.6)]
    out = simulate_batch(BatchSpec.from_configs([cfg, cfg], plants=plants), keep="trajectories")
    assert out.trajectories is not None
    for i, v in enumerate(plants):
        ref = simulate(cfg, plant=plant_model(replace(cfg, vehicle=v)))
        assert_run_equal(ref, out.trajectories, i)


def test_streamed_metrics_equal_metrics_dict() -> None:
    cfg = short_config(4.0, steps=((0.5, 10.0), (2.5, 5.0)))
    gentle = replace(cfg, controller=replace(cfg.controller, kp=0.3, ki=0.0, kd=0.6))
    configs = [*with_seeds(cfg, [0, 1]), gentle]
    out = simulate_batch(configs, block_steps=37)  # blocks that do not divide the run
    names = set(metric_names(scenario_signals(cfg.scenario)))
    assert set(out.metrics) == names
    for i, c in enumerate(configs):
        ref = flatten_metrics(metrics_dict(simulate(c)))
        shared = [k for k in names if k in ref]
        # every metric of the tracking, estimation, control and step blocks is streamed
        assert {k for k in ref if k.split(".")[0] in ("tracking", "estimation", "control")} <= (
            set(shared)
        )
        assert {k for k in ref if k.startswith("steps.")} <= set(shared)
        for k in shared:
            np.testing.assert_allclose(out.metrics[k][i], ref[k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_nees_is_that_of_the_filterpy_covariance() -> None:
    # independent NEES: the posterior covariance of filterpy's own filter over the run
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    out = simulate_batch([cfg], keep="trajectories")
    assert out.trajectories is not None
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    ref = simulate(cfg)
    e = ref.x - ref.x_hat
    nees = np.empty(cfg.n_steps)
    for k in range(cfg.n_steps):
        kf.update(np.zeros(3))
        nees[k] = e[k] @ np.linalg.solve(kf.P, e[k])
        kf.predict(u=np.zeros((1, 1)))
    np.testing.assert_allclose(out.trajectories.nees[0], nees, rtol=1e-8)
    np.testing.assert_allclose(out.nees_step_sum, nees, rtol=1e-8)
    assert out.metrics["filter.mean_nees"][0] == pytest.approx(np.mean(nees), rel=1e-8)


def test_step_figures_streamed_across_blocks_equal_step_figures() -> None:
    # synthetic responses that rise, overshoot and settle (or not) inside one window
    cfg = short_config(6.0, steps=((0.5, 1.0), (3.0, 0.5)), sine_amplitude=0.0, disturbance=())
    sig = scenario_signals(cfg.scenario)
    n, t = cfg.n_steps, sig.t
    tau = np.array([0.2, 0.5, 3.0])  # settles, settles later, never settles in the window
    z = np.zeros((n, 3))
    for k0, k1 in ((sig.step_indices[0], sig.step_indices[1]), (sig.step_indices[1], n)):
        before, level = sig.z_base[k0 - 1], sig.z_base[k0]
        s = t[k0:k1, None] - t[k0]
        z[k0:k1] = level + (before - level) * np.exp(-s / tau) * np.cos(2 * s)
    acc = StreamedMetrics(3, n, sig, tail_start=n - 1, ts=cfg.scenario.ts)
    for k0 in range(0, n, 23):
        k1 = min(k0 + 23, n)
        X = np.zeros((k1 - k0, 4, 3))
        X[:, 0] = z[k0:k1]
        zeros = np.zeros((k1 - k0, 3))
        acc.add(k0, sig.z_ref[k0:k1], X, X.copy(), zeros, zeros.astype(bool), zeros, zeros)
    spec = BatchSpec.from_config(cfg, seeds=[0, 1, 2])
    got = acc.result(spec.gains[:, 3], cfg.scenario.ts)
    for i in range(3):
        ref = step_figures(t, z[:, i], sig.z_ref, sig.z_base, sig.step_indices)
        for j, fig in enumerate(ref):
            for name, value in dataclasses.asdict(fig).items():
                expected = math.nan if value is None else value
                np.testing.assert_allclose(got[f"steps.{j}.{name}"][i], expected, rtol=1e-12)
    assert np.isnan(got["steps.0.settling_time"][2]) and np.isfinite(
        got["steps.0.settling_time"][0]
    )


def test_blocks_threads_and_groups_do_not_change_the_numbers() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    spec = BatchSpec.from_config(cfg, seeds=np.arange(5))
    a = simulate_batch(spec, keep="trajectories")
    b = simulate_batch(spec, keep="trajectories", threads=False)
    c = simulate_batch(spec, keep="trajectories", block_steps=9, max_runs=2)
    assert a.trajectories is not None and b.trajectories is not None
    assert c.trajectories is not None
    for key in TRAJECTORIES:
        np.testing.assert_array_equal(getattr(a.trajectories, key), getattr(b.trajectories, key))
        np.testing.assert_allclose(
            getattr(a.trajectories, key), getattr(c.trajectories, key), rtol=0, atol=1e-12
        )
    for k in a.metrics:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k])
        np.testing.assert_allclose(a.metrics[k], c.metrics[k], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.nees_step_sum, c.nees_step_sum, rtol=1e-12)


def test_filter_gains_follow_filterpy_and_stop_at_the_fixed_point() -> None:
    cfg = Config()
    n = 1000
    gains = FilterGains(
        vehicle_params(cfg.vehicle, a2=cfg.a2_est)[None, :],
        np.array([[*cfg.kalman.q_diag, *cfg.kalman.r_diag, *cfg.kalman.p0_diag]]),
        cfg.scenario.ts, "euler", n,
    )  # fmt: skip
    block = gains.block(0, n)
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    for k in range(n):
        kf.update(np.zeros(3))
        np.testing.assert_allclose(block.UK[k, :, 4:, 0], kf.K, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(block.Pdiag[k, :, 0], np.diag(kf.P), rtol=1e-10)
        np.testing.assert_allclose(block.SI[k, :, :, 0], kf.SI, rtol=1e-10)
        kf.predict(u=np.zeros((1, 1)))
    assert gains.fixed_step is not None and 0 < gains.fixed_step < n
    np.testing.assert_array_equal(block.UK[gains.fixed_step], block.UK[-1])
    assert 0 < gains.settled_step() <= gains.fixed_step


def test_block_by_block_filter_recursion_equals_the_kept_sequence(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    configs = [cfg, replace(cfg, kalman=replace(cfg.kalman, a2_est=1.0))]
    kept = simulate_batch(configs, keep="trajectories")
    monkeypatch.setattr(gains_mod, "_FILTER_BUDGET_BYTES", 0)
    monkeypatch.setattr(gains_mod, "_gain_cache", {})
    stepped = simulate_batch(configs, keep="trajectories", block_steps=13)
    assert kept.trajectories is not None and stepped.trajectories is not None
    for key in TRAJECTORIES:
        np.testing.assert_allclose(
            getattr(kept.trajectories, key), getattr(stepped.trajectories, key), atol=1e-12
        )


def test_metrics_only_keeps_no_trajectories() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    out = simulate_batch(BatchSpec.from_config(cfg, seeds=[1, 2, 3]), sample_every=10)
    assert out.trajectories is None
    assert out.depth_samples is not None and out.depth_samples.shape == (3, 11)
    assert out.nees_step_sum.shape == (cfg.n_steps,)
    assert all(v.shape == (3,) for v in out.metrics.values())
    assert out.to_dict()["n_runs"] == 3
    assert out.plot().axes


def test_batches_share_one_structure() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    cascade = replace(cfg, controller=replace(cfg.controller, structure="cascade"))
    with pytest.raises(ConfigError, match=r"configs\[1\]\.controller\.structure is 'cascade'"):
        simulate_batch([cfg, cascade])
    with pytest.raises(ConfigError, match=r"designs\[0\]\.controller\.structure is 'cascade'"):
        replace(BatchSpec.from_config(cfg, seeds=[0]), designs=(build_models(cascade),))


def test_bad_batches_are_refused_naming_what() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    other = replace(cfg, scenario=replace(cfg.scenario, ts=0.01))
    with pytest.raises(ConfigError, match=r"configs\[1\]\.scenario differs"):
        simulate_batch([cfg, other])
    fb = replace(cfg, controller=replace(cfg.controller, feedback="truth"))
    with pytest.raises(ConfigError, match=r"configs\[1\]\.controller\.feedback"):
        simulate_batch([cfg, fb])
    with pytest.raises(ConfigError, match=r"noise must be an array of shape \(1, 101, 3\)"):
        simulate_batch([cfg], noise=np.zeros((1, 100, 3)))
    with pytest.raises(ConfigError, match=r"process_noise must be finite; got a non-finite"):
        simulate_batch([cfg], process_noise=np.full((1, 101, 4), np.nan))
    with pytest.raises(ConfigError, match=r"keep must be one of 'metrics', 'trajectories'"):
        simulate_batch([cfg], keep="all")
    with pytest.raises(ConfigError, match=r"plant must have shape \(2, 5\)"):
        BatchSpec.from_config(cfg, seeds=[0, 1], plant=np.ones((2, 4)))
    with pytest.raises(ConfigError, match=r"seeds must be integers"):
        BatchSpec.from_config(cfg, seeds=[-1])
    with pytest.raises(ConfigError, match=r"u0 and tau_act must be > 0"):
        BatchSpec.from_config(cfg, seeds=[0], plant=np.array([[10.0, 0.8, 1.2, 2.5, 0.0]]))


# --- sensor faults: per-run covariances ------------------------------------------------

FAULTS = Faults(
    dropout_probability=0.15,
    dropout_windows=((1.0, 1.4),),
    outlier_rate=0.04,
    outlier_size=(2.0, 0.2, 0.0),  # no spike on q: a channel without outliers
    nis_gate=16.27,
    stuck_windows=((2.2, 2.8),),
)


def assert_metrics_equal(out: BatchResult, i: int, result: object) -> None:
    flat = flatten_metrics(metrics_dict(result))  # type: ignore[arg-type]
    names = metric_names(out.signals)
    streamed = [k for k in names if k in flat]
    # everything of metrics.json that is a number per run, but the constants of [faults]
    assert {k for k in names if k not in flat} == {"filter.mean_nees", "filter.nees_dof"}
    for k in streamed:
        np.testing.assert_allclose(out.metrics[k][i], flat[k], rtol=1e-9, atol=1e-12, err_msg=k)


@pytest.mark.parametrize("method", ["euler", "zoh"])
@pytest.mark.parametrize("feedback", ["estimate", "measurement", "truth"])
def test_faults_equal_to_reference(feedback: str, method: str) -> None:
    cfg = short_config(3.5, steps=((0.5, 10.0), (2.0, 5.0)), discretization=method)
    cfg = replace(cfg, controller=replace(cfg.controller, feedback=feedback), faults=FAULTS)
    configs = with_seeds(cfg, [0, 3, 9])
    out = simulate_batch(configs, keep="trajectories", block_steps=29)
    assert out.trajectories is not None
    statuses = set()
    for i, c in enumerate(configs):
        ref = simulate(c)
        assert ref.fault_log is not None
        assert_run_equal(ref, out.trajectories, i)
        np.testing.assert_array_equal(out.trajectories.status[i], ref.fault_log.status)
        statuses |= set(np.unique(ref.fault_log.status).tolist())
        assert_metrics_equal(out, i, ref)
    assert statuses == {0, 1, 2}  # updated, missing and rejected steps all exercised
    # 2.2-2.8 s at 0.02 s is 30 samples, less those of them that dropped out
    assert np.all(
        (out.metrics["faults.stuck.samples"] > 0) & (out.metrics["faults.stuck.samples"] <= 30)
    )
    assert np.all(out.metrics["faults.outliers.rejected"] > 0)


def test_faults_in_a_mixed_batch_of_plants_and_filters() -> None:
    base = replace(short_config(2.5, steps=((0.5, 10.0),)), faults=FAULTS)
    configs = [
        base,
        replace(base, kalman=replace(base.kalman, a2_est=0.9, q_diag=(1e-4, 1e-5, 1e-4, 1e-6))),
        replace(base, vehicle=replace(base.vehicle, a2=1.5), sensor=replace(base.sensor, seed=4)),
    ]
    assert_batch_is_the_reference(configs)


def test_non_finite_noise_is_missing_in_the_batch_as_in_the_reference() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    noise = np.stack([draw_noise(c.sensor, c.scenario)[0] for c in with_seeds(cfg, [0, 1])])
    noise[0, 10:14, 1] = np.nan
    noise[1, 30, 0] = np.inf
    noise[1, 31, 2] = -np.inf
    out = simulate_batch(with_seeds(cfg, [0, 1]), noise=noise, keep="trajectories")
    assert out.trajectories is not None
    for i, c in enumerate(with_seeds(cfg, [0, 1])):
        ref = simulate(c, noise=noise[i])
        assert_run_equal(ref, out.trajectories, i)
        assert np.all(np.isfinite(out.trajectories.x_hat[i]))
    np.testing.assert_array_equal(out.metrics["faults.nonfinite.samples"], [4, 2])
    np.testing.assert_array_equal(out.metrics["faults.filter.prediction_only"], [4, 2])


def test_a_filter_fed_bad_spikes_is_flagged_diverging_by_the_stream() -> None:
    # spikes 30 σ on every channel at 30 %, no gate: the NIS windows sit far above their bounds
    cfg = short_config(8.0, steps=((0.5, 10.0),))
    bad = replace(cfg, faults=Faults(outlier_rate=0.3, outlier_size=(3.0, 0.3, 0.3)))
    out = simulate_batch(with_seeds(bad, [0, 1]) + with_seeds(bad, [2]))
    healthy = simulate_batch(with_seeds(cfg, [0]))
    assert np.all(out.metrics["filter.diverging"] == 1.0)
    assert healthy.metrics["filter.diverging"][0] == 0.0
    ref = flatten_metrics(metrics_dict(simulate(with_seeds(bad, [1])[0])))
    assert ref["filter.diverging"] == out.metrics["filter.diverging"][1] == 1.0


def test_windowed_nis_streamed_across_blocks_equals_filter_divergence() -> None:
    # synthetic NIS: consistent, inflated 50×, and deflated, with missing and gated steps
    from depth_design.estimation.nis import filter_divergence
    from depth_design.model.faults import MISSING, REJECTED

    cfg = short_config(12.0, steps=((0.5, 1.0),), disturbance=())
    sig = scenario_signals(cfg.scenario)
    n, ts = cfg.n_steps, cfg.scenario.ts
    rng = np.random.default_rng(5)
    nis = rng.chisquare(3, (n, 3)) * np.array([1.0, 50.0, 0.05])
    status = np.zeros((n, 3), dtype=np.int8)
    status[rng.random((n, 3)) < 0.1] = MISSING
    status[rng.random((n, 3)) < 0.05] = REJECTED
    status[200:260, 0] = REJECTED  # a gate lock-out of more than a window
    status[400:520, 2] = MISSING  # windows with no measurement at all
    nis[status == MISSING] = np.nan
    acc = StreamedMetrics(3, n, sig, tail_start=n - 1, ts=ts)
    for k0 in range(0, n, 37):
        k1 = min(k0 + 37, n)
        X = np.zeros((k1 - k0, 4, 3))
        zeros = np.zeros((k1 - k0, 3))
        acc.add(k0, sig.z_ref[k0:k1], X, X.copy(), zeros, zeros.astype(bool), nis[k0:k1],
                zeros, status[k0:k1])  # fmt: skip
    got = acc.result(BatchSpec.from_config(cfg, seeds=[0, 1, 2]).gains[:, 3], ts)
    for i in range(3):
        ref = filter_divergence(nis[:, i], ts, status[:, i] == REJECTED).to_dict()
        for key in ("window_s", "windows", "above_fraction", "below_fraction",
                    "longest_above_s", "diverging", "mean_nis"):  # fmt: skip
            np.testing.assert_allclose(got[f"filter.{key}"][i], float(ref[key]), rtol=1e-12)
    assert got["filter.diverging"].tolist() == [0.0, 1.0, 0.0]


def test_a_batch_shares_one_faults_section() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    with pytest.raises(ConfigError, match=r"configs\[1\]\.faults differs from configs\[0\]"):
        simulate_batch([cfg, replace(cfg, faults=Faults(dropout_probability=0.1))])


def test_filter_gains_freeze_fixed_points_and_two_cycles_bit_for_bit() -> None:
    # reference: the plain recursion of riccati_step over every step, no freezing. Filters
    # whose Q differ reach their floating-point fixed points at different steps, and some
    # end in a 2-cycle between neighbouring values; the frozen sequence must equal it exactly
    cfg = Config()
    M, n = 64, 2400  # more than the 64 MB kept whole: computed block by block
    models = np.tile(vehicle_params(cfg.vehicle, a2=cfg.a2_est), (M, 1))
    kal = np.array(
        [[*cfg.kalman.q_diag[:3], 1e-6 * (1 + i), *cfg.kalman.r_diag, *cfg.kalman.p0_diag]
         for i in range(M)]
    )  # fmt: skip
    gains = FilterGains(models, kal, cfg.scenario.ts, "euler", n)
    got = [gains.block(a, min(a + 37, n)) for a in range(0, n, 37)]  # the block-by-block path
    assert gains._full is None and gains.fixed_step is not None and gains.fixed_step < n - 2
    P = np.stack([np.diag(r) for r in kal[:, 7:11]])
    cycling = np.zeros(M, dtype=bool)
    k = 0
    for blk in got:
        for t in range(blk.UK.shape[0]):
            K, S_inv, P_post, P_next = riccati_step(P, gains.F, gains.H, gains.Q, gains.R)
            np.testing.assert_array_equal(blk.UK[t, :, 4:], K.transpose(1, 2, 0))
            np.testing.assert_array_equal(blk.SI[t], S_inv.transpose(1, 2, 0))
            np.testing.assert_array_equal(blk.Ppost[t], P_post.transpose(1, 2, 0))
            if k == n - 1:
                cycling = ~np.all(P_next == P, axis=(1, 2))
            P, k = P_next, k + 1
    assert cycling.any() and not cycling.all()  # both kinds of repetition were frozen
