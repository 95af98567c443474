"""The reference closed loop against an independent plain-numpy loop of the five steps.

Reference: the plant matrices built here by hand (Euler: ``I + ts·A``; ZOH:
``scipy.linalg.expm`` of the block matrix), the PID of eq. (11) with
conditional integration and a Kalman filter in a few lines of numpy, run in the
documented order (measure, update, control, plant, predict). Tolerance 1e-9:
the same arithmetic in a different order, accumulated over thousands of steps.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from depth_design import Config, simulate
from depth_design.model.scenario import scenario_signals
from depth_design.model.sensors import draw_measurement_noise

from .conftest import short_config

# the paper's gains give an unstable linear loop: simulate() says so on every run
# (tests/test_warnings.py checks the warnings themselves)
pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")


def plain_matrices(cfg: Config, a2: float) -> tuple[np.ndarray, np.ndarray]:
    v, ts = cfg.vehicle, cfg.scenario.ts
    A = np.array(
        [[0, v.u0, 0, 0], [0, 0, 1, 0], [0, -a2, -v.a1, v.b1], [0, 0, 0, -1 / v.tau_act]],
        dtype=float,
    )
    B = np.array([[0, 1], [0, 0], [0, 0], [1 / v.tau_act, 0]], dtype=float)
    if cfg.scenario.discretization == "euler":
        return np.eye(4) + ts * A, ts * B
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4:] = A, B
    phi = scipy.linalg.expm(block * ts)
    return phi[:4, :4], phi[:4, 4:]


def plain_loop(
    cfg: Config, noise: np.ndarray, process_noise: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    sig = scenario_signals(cfg.scenario)
    ts, n = cfg.scenario.ts, cfg.n_steps
    Ad, Bd = plain_matrices(cfg, cfg.vehicle.a2)
    F, Bf = plain_matrices(cfg, cfg.a2_est)
    H = np.eye(3, 4)
    Q, R = np.diag(cfg.kalman.q_diag), np.diag(cfg.kalman.r_diag)
    c = cfg.controller
    lim = math.radians(c.u_limit_deg)
    x = np.array(cfg.scenario.x0)
    xh, P = np.array(cfg.kalman.x0), np.diag(cfg.kalman.p0_diag)
    integral, e_prev = 0.0, None
    X, XH, CMD = np.empty((n, 4)), np.empty((n, 4)), np.empty(n)
    for k in range(n):
        y = H @ x + noise[k]  # 1
        S = H @ P @ H.T + R  # 2
        K = P @ H.T @ np.linalg.inv(S)
        xh = xh + K @ (y - H @ xh)
        P = (np.eye(4) - K @ H) @ P @ (np.eye(4) - K @ H).T + K @ R @ K.T
        z_fb = {"estimate": xh[0], "measurement": y[0], "truth": x[0]}[c.feedback]
        e = sig.z_ref[k] - z_fb  # 3
        e_prev = e if e_prev is None else e_prev
        cand = integral + e * ts
        u = c.kp * e + c.ki * cand + c.kd * (e - e_prev) / ts
        d = min(max(u, -lim), lim)
        integral, e_prev = (integral if d != u else cand), e
        X[k], XH[k], CMD[k] = x, xh, d
        x = Ad @ x + Bd @ np.array([d, sig.w_z[k]])  # 4
        if process_noise is not None:
            x = x + process_noise[k]
        xh = F @ xh + Bf[:, 0] * d  # 5
        P = F @ P @ F.T + Q
    return {"x": X, "x_hat": XH, "delta_cmd": CMD}


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_noise_free_truth_feedback_matches_plain_loop(method: str) -> None:
    cfg = short_config(8.0, discretization=method)
    cfg = replace(
        cfg,
        controller=replace(cfg.controller, feedback="truth"),
        sensor=replace(cfg.sensor, noise_std=(0.0, 0.0, 0.0)),
    )
    result = simulate(cfg)
    ref = plain_loop(cfg, np.zeros((cfg.n_steps, 3)))
    assert result.saturated.any() and not result.saturated.all()
    for key in ("x", "x_hat", "delta_cmd"):
        np.testing.assert_allclose(getattr(result, key), ref[key], rtol=0, atol=1e-9)


@pytest.mark.parametrize("feedback", ["estimate", "measurement"])
def test_noisy_loop_matches_plain_loop(feedback: str) -> None:
    cfg = short_config(5.0)
    cfg = replace(
        cfg,
        controller=replace(cfg.controller, feedback=feedback),
        kalman=replace(cfg.kalman, a2_est=1.0),
    )
    noise = draw_measurement_noise(cfg.sensor, cfg.n_steps)
    result = simulate(cfg)
    ref = plain_loop(cfg, noise)
    for key in ("x", "x_hat", "delta_cmd"):
        np.testing.assert_allclose(getattr(result, key), ref[key], rtol=0, atol=1e-9)


def test_same_seed_same_numbers_other_seed_other_numbers() -> None:
    cfg = short_config(2.0, steps=((0.5, 10.0),))
    a, b = simulate(cfg), simulate(cfg)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.y, b.y)
    c = simulate(replace(cfg, sensor=replace(cfg.sensor, seed=1)))
    assert not np.array_equal(a.y, c.y)


def test_trajectory_csv_columns(short_cfg: Config) -> None:
    text = simulate(short_cfg).to_csv()
    header = text.splitlines()[0]
    assert header == (
        "t,z_ref,z,theta,q,delta_act,z_meas,theta_meas,q_meas,"
        "z_hat,theta_hat,q_hat,delta_act_hat,delta_cmd,w_z"
    )
    assert len(text.splitlines()) == short_cfg.n_steps + 1


def test_event_times_take_effect_at_first_sample_at_or_after() -> None:
    cfg = short_config(
        1.0, steps=((0.1, 1.0), (0.30000000001, 2.0)), disturbance=((0.5, 0.7, 1.0),)
    )
    sig = scenario_signals(cfg.scenario)
    k = np.flatnonzero(np.diff(sig.z_base))
    assert list(k + 1) == [5, 15]  # 0.3 + 1e-11 is within 1e-9·ts of t_15
    w = np.flatnonzero(sig.w_z)
    assert (w[0], w[-1]) == (25, 34)  # 0.5 ≤ t < 0.7


def test_process_noise_is_drawn_after_measurement_noise_and_added_to_the_state() -> None:
    cfg = short_config(3.0, steps=((0.5, 10.0),))
    std = tuple(math.sqrt(q) for q in cfg.kalman.q_diag)
    noisy = replace(cfg, scenario=replace(cfg.scenario, process_noise_std=std))
    rng = np.random.default_rng(cfg.sensor.seed)
    v = rng.standard_normal((cfg.n_steps, 3)) * np.asarray(cfg.sensor.noise_std)
    w = rng.standard_normal((cfg.n_steps, 4)) * np.asarray(std)
    result = simulate(noisy)
    # the measurement noise of a seed does not depend on the process noise
    np.testing.assert_allclose(result.y - result.x[:, :3], v, rtol=0, atol=1e-12)
    ref = plain_loop(noisy, v, w)
    for key in ("x", "x_hat", "delta_cmd"):
        np.testing.assert_allclose(getattr(result, key), ref[key], rtol=0, atol=1e-9)
    # zero process noise leaves the run exactly as without it
    np.testing.assert_array_equal(simulate(cfg).x, simulate(cfg, process_noise=0 * w).x)
