"""Loop transfer functions: they are the loops the simulation runs.

References: the PID of eq. (11) and the plant of eq. (8) written out here by hand
(not through python-control); the steady-state Kalman gain by iterating
filterpy's own predict/update until it stops changing (not through ``dlqe``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from depth_design import Config, ConfigError, simulate
from depth_design.analysis import (
    continuous_loop,
    controller_ss,
    discrete_loop,
    estimator_loop,
    open_controller_ss,
    steady_state_kalman_gain,
)
from depth_design.estimation.kalman import kalman_filter
from depth_design.model.vehicle import vehicle_ss
from depth_design.system.models import filter_model, plant_model

from .conftest import short_config

PASSING: dict[str, Any] = dict(kp=0.016, ki=0.001, kd=0.015)


def with_gains(cfg: Config, **gains: Any) -> Config:
    return replace(cfg, controller=replace(cfg.controller, **gains))


def with_feedback(cfg: Config, feedback: str) -> Config:
    return replace(cfg, controller=replace(cfg.controller, feedback=feedback))


def euler_plant(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (8) by hand: A_d = I + ts·A_c, B_d = ts·B_c (delta_cmd column)."""
    v, ts = cfg.vehicle, cfg.scenario.ts
    Ac = np.array(
        [
            [0.0, v.u0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, -v.a2, -v.a1, v.b1],
            [0.0, 0.0, 0.0, -1.0 / v.tau_act],
        ]
    )
    Bc = np.array([[0.0], [0.0], [0.0], [1.0 / v.tau_act]])
    return np.eye(4) + ts * Ac, ts * Bc


def converged_kalman_gain(cfg: Config, steps: int = 4000) -> np.ndarray:
    """filterpy's gain after many predict/update cycles (it converges to the steady state)."""
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    for _ in range(steps):
        kf.update(np.zeros((3, 1)))
        kf.predict(u=np.zeros((1, 1)))
    kf.update(np.zeros((3, 1)))
    return np.asarray(kf.K)


def same_spectrum(a: np.ndarray, b: np.ndarray, tol: float) -> float:
    """Largest distance between two sets of eigenvalues, matched one to one."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.shape == b.shape
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    err = float(np.max(np.abs(a[rows] - b[cols])))
    assert err < tol, (np.sort_complex(a), np.sort_complex(b))
    return err


def pid_closed_loop_by_hand(cfg: Config) -> np.ndarray:
    """The simulated loop's linear part with the PID fed the true depth: states
    [z, θ, q, δ_act, I, e_prev]; e = −z (z_ref = 0), eq. (11) without saturation."""
    A, B = euler_plant(cfg)
    c, ts = cfg.controller, cfg.scenario.ts
    # u = kp·e + ki·(I + e·ts) + kd·(e − e_prev)/ts,  e = −z
    g_e = c.kp + c.ki * ts + c.kd / ts
    u_row = np.zeros(6)
    u_row[0] = -g_e
    u_row[4] = c.ki
    u_row[5] = -c.kd / ts
    M = np.zeros((6, 6))
    M[:4, :4] = A
    M[:4, :] += B @ u_row[None, :]
    M[4, 4] = 1.0
    M[4, 0] = -ts  # I+ = I + e·ts
    M[5, 0] = -1.0  # e_prev+ = e
    return M


def estimator_closed_loop_by_hand(cfg: Config, law: ct.StateSpace | None = None) -> np.ndarray:
    """Plant, filter (current form, gain from filterpy) and law fed the posterior:
    states [x (4), x̂⁻ (4), law states]."""
    A, B = euler_plant(cfg)
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    Af, Bf, C = np.asarray(kf.F), np.asarray(kf.B), np.asarray(kf.H)
    M = converged_kalman_gain(cfg)
    # posterior x̂ = (I − MC) x̂⁻ + M C x  →  as a row map of [x, x̂⁻]
    post = np.hstack([M @ C, np.eye(4) - M @ C])  # 4 × 8
    if law is None:
        c, ts = cfg.controller, cfg.scenario.ts
        g_e = c.kp + c.ki * ts + c.kd / ts
        n_l = 2
        # u = −g_e·ẑ + ki·I − kd/ts·e_prev ; I+ = I − ts·ẑ ; e_prev+ = −ẑ
        u = np.hstack([-g_e * post[0], [c.ki, -c.kd / ts]])
        law_next = np.vstack(
            [np.hstack([-ts * post[0], [1.0, 0.0]]), np.hstack([-post[0], [0.0, 0.0]])]
        )
    else:
        Al, Bl, Cl, Dl = (np.asarray(m) for m in (law.A, law.B, law.C, law.D))
        n_l = Al.shape[0]
        nf = Bl.shape[1] - 1  # fed signals after z_ref: 3, or 4 with delta_act
        fed = post[:nf]
        u = np.hstack([Dl[0, 1:] @ fed, Cl[0]])
        law_next = np.hstack([Bl[:, 1:] @ fed, Al])
    n = 8 + n_l
    Mcl = np.zeros((n, n))
    Mcl[:4, :4] = A
    Mcl[:4, :] += B @ u[None, :]
    Mcl[4:8, :8] = Af @ post
    Mcl[4:8, :] += Bf @ u[None, :]
    Mcl[8:, :] = law_next
    return Mcl


# ---------------------------------------------------------------- the loops themselves


def test_continuous_loop_is_pid_times_depth_tf() -> None:
    """L(s) = (kp + ki/s + kd·s)·u0·b1/τ / (s(s² + a1 s + a2)(s + 1/τ)), evaluated by hand."""
    cfg = Config()
    L = continuous_loop(cfg)
    c, v = cfg.controller, cfg.vehicle
    for w in (0.05, 0.9, 3.0, 40.0):
        s = 1j * w
        G = v.u0 * v.b1 / v.tau_act / (s * (s**2 + v.a1 * s + v.a2) * (s + 1 / v.tau_act))
        expected = (c.kp + c.ki / s + c.kd * s) * G
        assert L(s) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("method", ["euler", "zoh", "tustin"])
def test_discrete_loop_is_c_of_z_times_g_d(method: str) -> None:
    """L(z) = C(z)·G_d(z) with C(z) = kp + ki·ts·z/(z−1) + kd·(z−1)/(ts·z) (the issue's form)."""
    cfg = Config()
    c, ts = cfg.controller, cfg.scenario.ts
    L = discrete_loop(cfg, method)
    Gd = ct.c2d(
        vehicle_ss(cfg.vehicle)[0, 0], ts, method={"tustin": "bilinear"}.get(method, method)
    )
    for w in (0.01, 0.8, 5.0, 150.0):
        z = np.exp(1j * w * ts)
        Cz = c.kp + c.ki * ts * z / (z - 1) + c.kd * (z - 1) / (ts * z)
        assert L(z) == pytest.approx(Cz * Gd(z), rel=1e-9)


def test_discrete_loop_euler_matrices_are_eq8() -> None:
    cfg = Config()
    A, _ = euler_plant(cfg)
    L = discrete_loop(cfg, "euler")
    # the plant's block of L's A matrix (its first four states) is eq. (8)'s A_d
    assert np.allclose(np.asarray(L.A)[:4, :4], A, rtol=0, atol=1e-15)


@pytest.mark.parametrize("gains", [{}, PASSING], ids=["paper", "passing"])
def test_discrete_closed_loop_poles_are_the_simulated_loop(gains: dict[str, Any]) -> None:
    """feedback(L) has the eigenvalues of the simulated loop's linear part (eq. 8 + eq. 11)."""
    cfg = with_gains(Config(), **gains)
    poles = ct.feedback(discrete_loop(cfg), 1).poles()
    same_spectrum(poles, np.linalg.eigvals(pid_closed_loop_by_hand(cfg)), tol=1e-9)


@pytest.mark.parametrize(
    "kalman",
    [{}, {"a2_est": 1.0}, {"q_diag": (1e-2, 1e-3, 1e-3, 1e-4)}],
    ids=["paper", "a2_mismatch", "large_Q"],
)
def test_estimator_closed_loop_poles_are_the_simulated_loop(kalman: dict[str, object]) -> None:
    """Plant + filter (current form, filterpy's converged gain) + PID, built by hand."""
    cfg = Config()
    cfg = replace(cfg, kalman=replace(cfg.kalman, **kalman))  # type: ignore[arg-type]
    L = estimator_loop(cfg)
    assert L.nstates == 10
    poles = ct.feedback(L, 1).poles()
    same_spectrum(poles, np.linalg.eigvals(estimator_closed_loop_by_hand(cfg)), tol=1e-7)


def test_estimator_loop_with_a_law_using_pitch_rate_and_actuator() -> None:
    """Any linear law from [z_ref, z, θ, q] (or with δ_act) to u works, not only the PID."""
    cfg = Config()
    ts = cfg.scenario.ts
    law4 = ct.ss(
        [[1.0]],
        [[ts, -ts, 0.0, 0.0]],
        [[0.01]],
        [[0.05, -0.05, -0.8, -0.4]],
        dt=ts,
        inputs=["z_ref", "z", "theta", "q"],
        outputs=["u"],
    )
    law5 = ct.ss(
        [[1.0]],
        [[ts, -ts, 0.0, 0.0, 0.0]],
        [[0.01]],
        [[0.05, -0.05, -0.8, -0.4, 0.3]],
        dt=ts,
        inputs=["z_ref", "z", "theta", "q", "delta_act"],
        outputs=["u"],
    )
    for law in (law4, law5):
        poles = ct.feedback(estimator_loop(cfg, law), 1).poles()
        same_spectrum(poles, np.linalg.eigvals(estimator_closed_loop_by_hand(cfg, law)), 1e-7)


def test_measurement_feedback_has_no_filter() -> None:
    cfg = with_feedback(Config(), "measurement")
    assert controller_ss(cfg).nstates == 2
    a = ct.feedback(estimator_loop(cfg), 1).poles()
    b = ct.feedback(discrete_loop(cfg), 1).poles()
    same_spectrum(a, b, tol=1e-12)


def test_steady_state_gain_matches_filterpy() -> None:
    cfg = Config()
    M, P = steady_state_kalman_gain(cfg.kalman, filter_model(cfg))
    assert np.allclose(M, converged_kalman_gain(cfg), rtol=1e-8, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_controller_ss_runs_the_loops_step_order() -> None:
    """Step by step against filterpy (update with y_k, the law on the posterior, predict with
    u_k) from the steady-state covariance, on random measurements and reference."""
    cfg = Config()
    ts = cfg.scenario.ts
    c = cfg.controller
    K = controller_ss(cfg)
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    _, P_prior = steady_state_kalman_gain(cfg.kalman, filter_model(cfg))
    kf.P = P_prior.copy()
    kf.x = np.zeros((4, 1))
    rng = np.random.default_rng(3)
    n = 200
    y = rng.normal(size=(n, 3)) * np.array([0.5, 0.05, 0.05])
    r = rng.normal(size=n)
    integral, e_prev = 0.0, 0.0
    u_ref = np.empty(n)
    for k in range(n):
        kf.update(y[k].reshape(3, 1))
        e = r[k] - float(kf.x[0, 0])
        u = c.kp * e + c.ki * (integral + e * ts) + c.kd * (e - e_prev) / ts
        integral, e_prev = integral + e * ts, e
        u_ref[k] = u
        kf.predict(u=np.array([[u]]))
    x = np.zeros(K.nstates)
    u_lin = np.empty(n)
    A, B, C, D = (np.asarray(m) for m in (K.A, K.B, K.C, K.D))
    for k in range(n):
        inp = np.concatenate([[r[k]], y[k]])
        u_lin[k] = float((C @ x + D @ inp)[0])
        x = A @ x + B @ inp
    assert np.allclose(u_lin, u_ref, rtol=1e-9, atol=1e-9)


@pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")
@pytest.mark.parametrize("feedback", ["truth", "estimate"])
def test_linear_loop_reproduces_the_simulation_without_saturation(feedback: str) -> None:
    """No noise, no disturbance, a 1 cm step (the command stays inside ±20°): the
    simulation's depth equals the linear closed loop's step response (with an exact
    model and a zero initial error the estimate equals the truth, whatever the gain)."""
    cfg = short_config(4.0, steps=((0.1, 0.01),), disturbance=(), sine_amplitude=0.0)
    cfg = with_gains(with_feedback(cfg, feedback), **PASSING)
    cfg = replace(cfg, sensor=replace(cfg.sensor, noise_std=(0.0, 0.0, 0.0)))
    result = simulate(cfg)
    assert not result.saturated.any()
    K = controller_ss(cfg)
    P = plant_model(cfg).sys
    plant = ct.ss(
        P.A,
        P.B[:, :1],
        P.C,
        P.D[:, :1],
        dt=P.dt,
        inputs=["delta_cmd"],
        outputs=["z_meas", "theta_meas", "q_meas"],
        name="p",
    )
    Kn = ct.ss(
        K.A, K.B, K.C, K.D, dt=K.dt, inputs=list(K.input_labels), outputs=["delta_cmd"], name="k"
    )
    T = ct.interconnect([plant, Kn], inplist=["k.z_ref"], outlist=["p.z_meas"])
    resp = ct.forced_response(T, T=result.t, U=result.z_ref)
    assert np.max(np.abs(resp.outputs - result.x[:, 0])) < 1e-10


def test_bad_law_is_a_config_error() -> None:
    cfg = Config()
    wrong_inputs = ct.ss([], [], [], [[1.0, 2.0]], dt=0.02)
    with pytest.raises(ConfigError, match="law must have inputs"):
        controller_ss(cfg, wrong_inputs)
    wrong_dt = ct.ss(
        [], [], [], [[1.0, -1.0, 0.0, 0.0]], dt=0.05, inputs=["z_ref", "z", "theta", "q"]
    )
    with pytest.raises(ConfigError, match=r"law\.dt must equal scenario\.ts"):
        discrete_loop(cfg, law=wrong_dt)
    with pytest.raises(ConfigError, match=r"law must be a control\.StateSpace"):
        open_controller_ss(cfg, ct.tf([1.0], [1.0, 0.5], dt=0.02))
    with pytest.raises(ConfigError, match="method must be"):
        discrete_loop(cfg, "rk4")
