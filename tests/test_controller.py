"""The python-control PID interconnection against a plain loop of eq. (11).

Reference: a few-line loop of eq. (11) with conditional integration, written
here independently of the package: I_k = I_{k−1} + e_k·ts, D_k = (e_k − e_{k−1})/ts
with e_{−1} = e_0, u = kp·e + ki·I + kd·D, clipped; I_k = I_{k−1} when clipped.
Agreement to 1e-12 (the two compute the same float operations up to ordering).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from depth_design import Controller
from depth_design.control.pid import initial_state, pid_controller


def plain_pid(
    z_ref: np.ndarray, z: np.ndarray, c: Controller, ts: float
) -> tuple[np.ndarray, np.ndarray]:
    lim = math.radians(c.u_limit_deg)
    integral, e_prev = 0.0, None
    cmd, unsat = [], []
    for r, y in zip(z_ref, z, strict=True):
        e = r - y
        if e_prev is None:
            e_prev = e
        cand = integral + e * ts
        u = c.kp * e + c.ki * cand + c.kd * (e - e_prev) / ts
        d = min(max(u, -lim), lim)
        integral = integral if d != u else cand
        e_prev = e
        cmd.append(d)
        unsat.append(u)
    return np.array(cmd), np.array(unsat)


@pytest.mark.parametrize(
    "gains",
    [
        Controller(),
        Controller(kp=0.5, ki=0.2, kd=0.3, u_limit_deg=10.0),
        Controller(kp=2.0, ki=-0.1, kd=0.0),
    ],
)
def test_pid_block_matches_plain_loop(gains: Controller) -> None:
    ts = 0.02
    rng = np.random.default_rng(7)
    n = 1500
    t = np.arange(n) * ts
    z_ref = np.where(t > 2, 10.0, 0.0) + 0.2 * np.sin(0.3 * t)
    e = 0.5 * np.sin(0.5 * t) + 1e-4 * rng.standard_normal(n)
    z = z_ref - e  # |e| up to 0.5 m: saturates in stretches, linear in between
    pid = pid_controller(gains, ts)
    x = initial_state(pid)
    got_cmd, got_u = np.empty(n), np.empty(n)
    for k in range(n):
        u = [z_ref[k], z[k]]
        got_cmd[k], got_u[k] = pid.output(t[k], x, u)
        x = pid.dynamics(t[k], x, u)
    ref_cmd, ref_u = plain_pid(z_ref, z, gains, ts)
    saturated = ref_cmd != ref_u
    assert 0.1 < saturated.mean() < 0.9  # the test covers both regimes
    np.testing.assert_allclose(got_cmd, ref_cmd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_u, ref_u, rtol=0, atol=1e-12)


def test_pid_is_an_interconnection_with_saturation() -> None:
    import control as ct

    pid = pid_controller(Controller(), 0.02)
    assert isinstance(pid, ct.InterconnectedSystem)
    assert pid.dt == 0.02
    names = [s.name for s in pid.syslist]
    assert names == ["error", "pid", "saturation"]


def test_anti_windup_freezes_the_integral_while_clipped() -> None:
    ts = 0.1
    pid = pid_controller(Controller(kp=1.0, ki=1.0, kd=0.0, u_limit_deg=10.0), ts)
    x = initial_state(pid)
    for _ in range(20):  # e = 5 m, u = 5 + ... ≫ 0.17 rad: clipped every step
        x = pid.dynamics(0.0, x, [5.0, 0.0])
    assert x[0] == 0.0
    x = pid.dynamics(0.0, x, [0.01, 0.0])  # back in the linear range: integrates
    assert x[0] == pytest.approx(0.01 * ts)
