"""Discretised plant models against closed forms.

References: forward Euler is ``A_d = I + ts·A``, ``B_d = ts·B`` exactly (eq. 8);
ZOH is ``expm([[A, B], [0, 0]]·ts)`` (Van Loan's block form, computed with
``scipy.linalg.expm``, independent of ``scipy.signal.cont2discrete``); a ZOH model's
step response equals the continuous step response at the sample times.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from depth_design import Config, Vehicle
from depth_design.model.discretization import discretize
from depth_design.model.vehicle import depth_tf, vehicle_ss
from depth_design.system.models import filter_model, plant_model

TS_VALUES = [0.005, 0.02, 0.1, 0.5]


@pytest.mark.parametrize("ts", TS_VALUES)
def test_euler_is_identity_plus_ts_a(ts: float) -> None:
    sys = vehicle_ss(Vehicle())
    m = discretize(sys, ts, "euler")
    np.testing.assert_array_equal(m.A, np.eye(4) + ts * sys.A)
    np.testing.assert_array_equal(m.sys.B, ts * sys.B)
    assert m.dt == ts


@pytest.mark.parametrize("ts", TS_VALUES)
def test_zoh_against_block_expm(ts: float) -> None:
    sys = vehicle_ss(Vehicle(a2=0.7, b1=-1.5))
    m = discretize(sys, ts, "zoh")
    block = np.zeros((6, 6))
    block[:4, :4] = sys.A
    block[:4, 4:] = sys.B
    phi = scipy.linalg.expm(block * ts)
    np.testing.assert_allclose(m.A, phi[:4, :4], rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.sys.B, phi[:4, 4:], rtol=0, atol=1e-13)


def test_zoh_step_invariance() -> None:
    """x(k·ts) of the continuous model under a unit step equals the ZOH recursion."""
    sys = vehicle_ss(Vehicle())
    ts = 0.05
    m = discretize(sys, ts, "zoh")
    A, B = np.asarray(sys.A), np.asarray(sys.B[:, :1])
    x = np.zeros(4)
    block = np.zeros((5, 5))
    block[:4, :4], block[:4, 4:] = A, B
    for k in range(1, 60):
        x = m.A @ x + m.B[:, 0]
        # closed form of x(t) under u = 1, x(0) = 0: the top-right block of expm(block·t)
        exact = scipy.linalg.expm(block * k * ts)[:4, 4]
        np.testing.assert_allclose(x, exact, rtol=1e-10, atol=1e-12)


def test_plant_has_named_signals_and_plus_b1() -> None:
    sys = vehicle_ss(Vehicle())
    assert sys.state_labels == ["z", "theta", "q", "delta_act"]
    assert sys.input_labels == ["delta_cmd", "w_z"]
    assert sys.A[2, 3] == pytest.approx(2.5)  # NOTES 1: +b1
    assert sys.B[0, 1] == 1.0  # w_z adds to dz/dt


def test_filter_model_uses_a2_est() -> None:
    from dataclasses import replace

    cfg = Config()
    cfg = replace(cfg, kalman=replace(cfg.kalman, a2_est=0.9))
    assert filter_model(cfg).A[2, 1] == pytest.approx(-0.9 * cfg.scenario.ts)
    assert plant_model(cfg).A[2, 1] == pytest.approx(-1.2 * cfg.scenario.ts)


def test_depth_tf_closed_form_matches_state_space() -> None:
    """G(jw) from the closed form equals C (jwI − A)⁻¹ B of the state space."""
    v = Vehicle()
    G = depth_tf(v)
    sys = vehicle_ss(v)
    for w in (0.01, 0.3, 1.0, 7.0):
        direct = sys.C[0] @ np.linalg.solve(1j * w * np.eye(4) - sys.A, sys.B[:, 0])
        assert complex(G(1j * w)) == pytest.approx(complex(direct), rel=1e-12)


def test_discretize_rejects_bad_method_and_ts() -> None:
    from depth_design import ConfigError

    sys = vehicle_ss(Vehicle())
    with pytest.raises(ConfigError, match=r"discretize: method must be one of .*got 'rk4'"):
        discretize(sys, 0.02, "rk4")
    with pytest.raises(ConfigError, match=r"ts must be a float in the range \(0, inf\); got -0.1"):
        discretize(sys, -0.1, "zoh")
