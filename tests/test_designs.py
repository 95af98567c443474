"""The cascade and the LQI: blocks, linear parts, the batch loop, the committed designs.

References, each independent of the code under test:

* the reference model, cascade and LQI laws written out below as plain loops of
  the equations in their docstrings (not through python-control), agreement 1e-12;
* the LQI gain from scipy's discrete Riccati solver, ``K = (r + BᵀPB)⁻¹ BᵀPA``,
  agreement 1e-8 relative;
* the batch loop against the reference loop :func:`depth_design.simulation.loop.simulate`
  sample by sample, agreement 1e-9 (the same arithmetic in another order);
* ``controller_ss`` closed with the plant by hand (block matrices written here)
  against the closed-loop poles the analysis reports (``feedback(L)``), 1e-8;
  and its step response (:func:`control.forced_response`) against the
  simulation while no limit is active, 1e-9 m.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.optimize import linear_sum_assignment

from depth_design import Config, ConfigError, Faults, build_models, simulate
from depth_design.analysis import controller_ss, estimator_loop
from depth_design.analysis.margins import loop_margins
from depth_design.config.toml import config_from_toml, config_to_toml, load_config
from depth_design.control.base import initial_state
from depth_design.control.cascade import Cascade, cascade_block
from depth_design.control.lqi import Lqi, augmented_model, lqi_block, lqi_gain
from depth_design.control.reference import ReferenceModel, ShapedReference
from depth_design.simulation.batch import simulate_batch
from depth_design.system.models import filter_model, plant_model
from depth_design.system.warnings import DepthDesignWarning

from .conftest import short_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
LTR_Q = (1e-4, 1e-5, 1e-5, 1e-2)


def design(structure: str, cfg: Config | None = None, **controller: object) -> Config:
    """A design on ``cfg`` (default a 6 s scenario) whose rudder limit is reached: the
    reference model may use the whole limit and the cascade's gains are high."""
    cfg = cfg or short_config()
    cfg = replace(cfg, controller=replace(cfg.controller, structure=structure, **controller))
    return replace(
        cfg, kalman=replace(cfg.kalman, q_diag=LTR_Q),
        reference=ReferenceModel(bandwidth_rad_s=4.0, u_fraction=1.0),
        cascade=Cascade(kz=0.3, kiz=0.02, ktheta=4.0, kq=2.0),
    )  # fmt: skip


# ----------------------------------------------------------------------------- reference model


def shaped_reference(cfg: Config) -> ShapedReference:
    """The design's shaped reference (built as the cascade's and the LQI's laws build it)."""
    return ShapedReference(
        cfg.reference, filter_model(cfg), cfg.vehicle.u0, cfg.controller.u_limit
    )


def plain_reference(cfg: Config, z_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference model's equations as a plain loop."""
    m = filter_model(cfg)
    K = shaped_reference(cfg).K
    ts, u0 = cfg.scenario.ts, cfg.vehicle.u0
    th_lim = math.radians(cfg.reference.theta_limit_deg)
    u_lim = cfg.reference.u_fraction * math.radians(cfg.controller.u_limit_deg)
    x, prev = np.zeros(4), None
    X, U = [], []
    for r in z_ref:
        ff = 0.0 if prev is None else (r - prev) / (ts * u0)
        th_c = min(max(ff + K[0] / K[1] * (r - x[0]), -th_lim), th_lim)
        u = min(max(K[1] * (th_c - x[1]) - K[2] * x[2] - K[3] * x[3], -u_lim), u_lim)
        X.append(x.copy())
        U.append(u)
        x = m.A @ x + m.B[:, 0] * u
        prev = r
    return np.array(X), np.array(U)


def run_block(sys: ct.InputOutputSystem, inputs: np.ndarray) -> np.ndarray:
    x = initial_state(sys)
    out = []
    for u in inputs:
        out.append(np.asarray(sys.output(0.0, x, u), dtype=float))
        x = sys.dynamics(0.0, x, u)
    return np.array(out)


def test_reference_block_matches_its_equations_and_its_poles() -> None:
    cfg = Config()
    t = np.arange(600) * cfg.scenario.ts
    z_ref = np.where(t >= 1.0, 10.0, 0.0) + 0.2 * np.sin(0.3 * t)  # clips: 10 m in one sample
    got = run_block(shaped_reference(cfg).block(), z_ref[:, None])
    X, U = plain_reference(cfg, z_ref)
    np.testing.assert_allclose(got[:, :4], X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 4], U, rtol=0, atol=1e-12)
    assert np.max(np.abs(U)) == pytest.approx(0.6 * math.radians(20.0), abs=1e-15)
    # the placed poles: eig(A - B K) against the Bessel pattern exp(ω_m·p·ts)
    m = filter_model(cfg)
    eig = np.linalg.eigvals(m.A - m.B @ shaped_reference(cfg).K[None, :])
    from scipy.signal import besselap

    expected = np.exp(np.asarray(besselap(4, norm="phase")[1]) * 3.0 * cfg.scenario.ts)
    assert np.allclose(np.sort_complex(eig), np.sort_complex(expected), atol=1e-10)


def test_reference_ss_is_the_block_without_its_limits() -> None:
    cfg = Config()
    t = np.arange(800) * cfg.scenario.ts
    z_ref = 1e-3 * np.where(t >= 0.5, 1.0, 0.0) + 1e-3 * np.sin(0.5 * t)  # small: no limit
    ref = shaped_reference(cfg)
    nonlinear = run_block(ref.block(), z_ref[:, None])
    linear = ct.forced_response(ref.ss(), t, z_ref).outputs
    np.testing.assert_allclose(nonlinear, np.asarray(linear).T, rtol=0, atol=1e-12)
    assert np.max(np.abs(nonlinear[:, 1])) < math.radians(20.0)
    # the model follows a constant reference: unit DC gain from z_ref to z_m
    assert ref.ss().dcgain()[0, 0] == pytest.approx(1.0, rel=1e-9)


# ----------------------------------------------------------------------------- cascade and LQI


def test_cascade_block_limits_pitch_and_holds_its_integral_while_clipped() -> None:
    cfg = replace(Config(), cascade=Cascade(kz=0.2, kiz=0.05, ktheta=2.0, kq=1.0,
                                            theta_limit_deg=10.0))  # fmt: skip
    blk = cascade_block(cfg.cascade, cfg.scenario.ts)
    ts, lim = cfg.scenario.ts, math.radians(10.0)
    # 10 m below the model: theta_c = clip(0.2·10 + 0.05·(0 + 10·ts)) = the limit
    u = [10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    out = float(blk.output(0.0, [0.0], [*u, 0.0])[0])
    assert out == pytest.approx(2.0 * lim, abs=1e-15)
    assert blk.dynamics(0.0, [0.0], [*u, out]) == pytest.approx([0.0])  # theta_c clipped
    # 0.1 m: theta_c = 0.02 + 0.05·(0 + 0.1·ts) inside the limit, rudder not clipped
    u = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    out = float(blk.output(0.0, [0.0], [*u, 0.0])[0])
    assert out == pytest.approx(2.0 * (0.02 + 0.05 * 0.1 * ts), abs=1e-15)
    assert blk.dynamics(0.0, [0.0], [*u, out]) == pytest.approx([0.1 * ts], abs=1e-15)
    # the same with the rudder clipped (delta_cmd != u): the integral holds
    assert blk.dynamics(0.0, [0.0], [*u, 0.5 * out]) == pytest.approx([0.0])


def test_lqi_gain_solves_the_riccati_equation() -> None:
    cfg = replace(Config(), lqi=Lqi(q_diag=(2.0, 1.0, 0.5, 0.1, 3.0), r=7.0))
    A, B = augmented_model(filter_model(cfg))
    Q, R = np.diag(cfg.lqi.q_diag), np.array([[7.0]])
    P = solve_discrete_are(A, B, Q, R)
    K_ref = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A).ravel()
    np.testing.assert_allclose(lqi_gain(filter_model(cfg), cfg.lqi), K_ref, rtol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K_ref[None, :]))) < 1.0


def test_lqi_block_is_its_equation() -> None:
    cfg = Config()
    K = lqi_gain(filter_model(cfg), cfg.lqi)
    blk = lqi_block(K, cfg.scenario.ts)
    rng = np.random.default_rng(3)
    for _ in range(5):
        ref, est, xi = rng.normal(size=5), rng.normal(size=4), rng.normal()
        u_in = [*ref, *est, 0.0]
        expected = ref[4] - K[:4] @ (est - ref[:4]) - K[4] * xi
        out = float(blk.output(0.0, [xi], u_in)[0])
        assert out == pytest.approx(expected, abs=1e-12)
        nxt = blk.dynamics(0.0, [xi], [*ref, *est, out])  # not clipped: ξ + ts·(z_m − ẑ)
        assert nxt[0] == pytest.approx(xi + cfg.scenario.ts * (ref[0] - est[0]), abs=1e-15)
        assert blk.dynamics(0.0, [xi], [*ref, *est, out + 1.0])[0] == xi  # clipped: held


def test_structure_selects_the_controller_and_its_law() -> None:
    for structure, inputs in [("pid", ["z_ref", "z"]), ("cascade", ["z_ref", "z", "theta", "q"]),
                              ("lqi", ["z_ref", "z", "theta", "q", "delta_act"])]:  # fmt: skip
        cfg = design(structure)
        models = build_models(cfg)
        assert list(models.controller().input_labels) == inputs
        law = models.law_ss()
        assert law.noutputs == 1 and law.dt == cfg.scenario.ts
    assert list(build_models(design("lqi")).law_ss().input_labels)[-1] == "delta_act"


def test_lqi_needs_an_estimate_of_the_actuator() -> None:
    with pytest.raises(ConfigError, match=r"controller\.feedback must be 'estimate' or 'truth'"):
        replace(Config().controller, structure="lqi", feedback="measurement")


def test_new_sections_round_trip_through_toml() -> None:
    cfg = replace(
        design("lqi"), reference=ReferenceModel(bandwidth_rad_s=2.5, theta_limit_deg=15.0,
                                                u_fraction=0.5),
        lqi=Lqi(q_diag=(1.0, 2.0, 3.0, 0.0, 4.0), r=0.5), cascade=Cascade(kz=0.3),
    )  # fmt: skip
    assert config_from_toml(config_to_toml(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"unknown key lqi\.gain"):
        config_from_toml("[lqi]\ngain = [1.0]\n")
    with pytest.raises(ConfigError, match=r"reference\.u_fraction must be a float in the range"):
        config_from_toml("[reference]\nu_fraction = 1.5\n")


# ----------------------------------------------------------------------------- batch loop


@pytest.mark.parametrize(
    ("structure", "feedback"),
    [
        ("pid", "estimate"),
        ("cascade", "estimate"),
        ("cascade", "measurement"),
        ("lqi", "estimate"),
        ("lqi", "truth"),
    ],
)
@pytest.mark.parametrize("faults", [False, True])
@pytest.mark.filterwarnings("ignore:unstable_loop")
def test_batch_loop_is_the_reference_loop(structure: str, feedback: str, faults: bool) -> None:
    cfg = design(structure, short_config(5.0), feedback=feedback)  # the PID: paper gains
    cfg = replace(cfg, scenario=replace(cfg.scenario, process_noise_std=(1e-3, 0, 0, 0)))
    if faults:  # dropouts, spikes caught by the gate and a stuck sensor
        cfg = replace(cfg, faults=Faults(dropout_probability=0.1, outlier_rate=0.03,
                                         nis_gate=16.27, stuck_windows=((2.0, 2.5),)))  # fmt: skip
    other = replace(  # another design in the same batch: other gains and another Q
        cfg, kalman=replace(cfg.kalman, q_diag=(1e-4, 1e-5, 1e-5, 1e-6)),
        controller=replace(cfg.controller, kp=0.5), cascade=replace(cfg.cascade, kz=0.1),
        lqi=replace(cfg.lqi, r=10.0),
    )  # fmt: skip
    ref = simulate(cfg)
    out = simulate_batch([other, cfg], keep="trajectories")
    tr = out.trajectories
    assert tr is not None and ref.fault_log is not None
    assert ref.saturated.mean() > 0.05  # the limit and the anti-windup are exercised
    for key in ("x", "y", "x_hat", "P_diag", "innovation", "nis", "delta_cmd", "u_unsat"):
        np.testing.assert_allclose(getattr(tr, key)[1], getattr(ref, key), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(tr.status[1], ref.fault_log.status)
    assert (ref.fault_log.status != 0).any() == faults
    assert np.abs(tr.x[0] - ref.x).max() > 1e-6  # the other design is another run


def test_batch_refuses_designs_that_do_not_share_the_loop() -> None:
    a = design("pid")
    b = replace(a, scenario=replace(a.scenario, ts=0.01))
    with pytest.raises(ConfigError, match=r"configs\[1\]\.scenario differs"):
        simulate_batch([a, b])


# ----------------------------------------------------------------------------- controller_ss


def closed_loop_by_hand(
    cfg: Config,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Plant x⁺ = A x + B u, y = C x; controller ξ⁺ = Ak ξ + Bk [r; y], u = Ck ξ + Dk [r; y].

    Returns the closed loop's A, B (from z_ref), C and D (to z and u).
    """
    p = plant_model(cfg)
    A, B, C = p.A, p.B, p.C
    K = controller_ss(cfg)
    Ak, Bk, Ck, Dk = (np.asarray(M) for M in (K.A, K.B, K.C, K.D))
    Br, By, Dr, Dy = Bk[:, :1], Bk[:, 1:], Dk[:, :1], Dk[:, 1:]
    Acl = np.block([[A + B @ Dy @ C, B @ Ck], [By @ C, Ak]])
    Bcl = np.vstack([B @ Dr, Br])
    Ccl = np.block([[np.eye(1, 4), np.zeros((1, Ak.shape[0]))], [Dy @ C, Ck]])
    Dcl = np.vstack([np.zeros((1, 1)), Dr])
    return Acl, Bcl, Ccl, Dcl


def match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two sets of poles, optimally paired."""
    d = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(d)
    return float(d[i, j].max())


def example(name: str) -> Config:
    return load_config(EXAMPLES / name)


@pytest.mark.parametrize("name", ["tuned_pid.toml", "cascade.toml", "lqi.toml"])
def test_controller_ss_closed_with_the_plant_has_the_analysis_poles(name: str) -> None:
    cfg = example(name)
    Acl, _, _, _ = closed_loop_by_hand(cfg)
    mine = np.linalg.eigvals(Acl)
    reported = np.asarray(loop_margins(estimator_loop(cfg)).poles)
    assert mine.size == reported.size
    assert match(mine, reported) < 1e-8
    assert np.max(np.abs(mine)) < 1.0


@pytest.mark.parametrize(
    ("name", "size"), [("tuned_pid.toml", 0.5), ("cascade.toml", 1e-3), ("lqi.toml", 1e-3)]
)
def test_controller_ss_step_response_is_the_simulation_while_unsaturated(
    name: str, size: float
) -> None:
    """Noise off, filter model = plant: the estimate is exact, so the time-varying
    filter of the simulation and the steady-state one of controller_ss agree; the
    step is small enough that no limit acts (the reference model's included: its
    pitch feed-forward is Δz_ref/(ts·u0) on the step's sample)."""
    cfg = example(name)
    sc = replace(cfg.scenario, duration=15.0, steps=((1.0, size),), sine_amplitude=0.0,
                 disturbance=(), process_noise_std=(0.0,) * 4)  # fmt: skip
    cfg = replace(cfg, scenario=sc, sensor=replace(cfg.sensor, noise_std=(0.0, 0.0, 0.0)))
    with warnings.catch_warnings():  # R is the filter's, the sensors are silent here
        warnings.simplefilter("ignore", DepthDesignWarning)
        run = simulate(cfg)
    lin = ct.forced_response(
        ct.ss(*closed_loop_by_hand(cfg), dt=cfg.scenario.ts), run.t, run.z_ref
    )
    z_lin, u_lin = np.asarray(lin.outputs)
    below = np.flatnonzero(run.saturated)
    n = below[0] if below.size else run.t.size
    assert n > 100  # at least 2 s compared
    np.testing.assert_allclose(run.x[:n, 0], z_lin[:n], rtol=0, atol=1e-9 * max(size, 1.0))
    np.testing.assert_allclose(run.u_unsat[:n], u_lin[:n], rtol=0, atol=1e-9)
