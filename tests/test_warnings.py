"""Stated warnings: coarse Euler sampling, an unstable loop, a filter model unlike the plant.

References: the continuous closed-loop poles are the roots of the characteristic
polynomial ``s²(s² + a1 s + a2)(s + 1/τ) + (u0 b1/τ)(kd s² + kp s + ki)``, written
out here by hand (the loop ``L = C(s)G(s)`` with the ideal PID); the discrete poles
are the eigenvalues of the closed-loop matrix of the Euler plant and the PID of
eq. (11) (integral and previous error as states), also built here by hand. The
paper's published gains give continuous poles 1.27 ± 2.42j (common knowledge of
this project, measured independently). Euler's amplification of a mode ``λ`` is
``|1 + ts·λ|``; the actuator mode is ``λ = −1/τ = −2`` s⁻¹.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from depth_design import Config, Controller, Kalman, Scenario, Sensor, simulate
from depth_design.system.warnings import (
    DepthDesignWarning,
    closed_loop_poles,
    design_warnings,
    warn_design,
)

from .conftest import run_command, short_config

STABLE = Controller(kp=0.02, ki=0.001, kd=0.05)


def codes(cfg: Config) -> list[str]:
    return [w.code for w in design_warnings(cfg)]


def test_paper_design_warns_of_its_unstable_loop_only() -> None:
    found = design_warnings(Config())
    assert [w.code for w in found] == ["unstable_loop"]
    assert "1.27+2.42j" in found[0].message and "kp = 1.2" in found[0].message
    assert "\n" not in found[0].message


def test_continuous_poles_against_the_characteristic_polynomial() -> None:
    for gains in (Controller(), STABLE, Controller(kp=0.5, ki=0.0, kd=0.1)):
        cfg = Config(controller=gains)
        v, c = cfg.vehicle, gains
        plant = np.polymul(np.polymul([1, 0, 0], [1, v.a1, v.a2]), [1, 1 / v.tau_act])
        pid = np.array([c.kd, c.kp, c.ki]) * v.u0 * v.b1 / v.tau_act
        expected = np.sort_complex(np.roots(np.polyadd(plant, pid)))
        got = np.sort_complex(closed_loop_poles(cfg)["continuous"])
        got = got[np.abs(got) > 1e-9] if c.ki == 0 else got  # ki = 0: a cancelled s = 0
        expected = expected[np.abs(expected) > 1e-9] if c.ki == 0 else expected
        np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9)
    poles = closed_loop_poles(Config())["continuous"]
    assert np.max(poles.real) == pytest.approx(1.27, abs=0.005)
    assert np.max(np.abs(poles.imag)) == pytest.approx(2.42, abs=0.005)


def test_discrete_poles_against_a_hand_built_closed_loop() -> None:
    for gains in (Controller(), STABLE):
        cfg = Config(controller=gains)
        v, c, ts = cfg.vehicle, gains, cfg.scenario.ts
        A = np.array(
            [[0, v.u0, 0, 0], [0, 0, 1, 0], [0, -v.a2, -v.a1, v.b1], [0, 0, 0, -1 / v.tau_act]]
        )
        Ad, Bd = np.eye(4) + ts * A, ts * np.array([0, 0, 0, 1 / v.tau_act])
        # states [x, I, e_prev], z_ref = 0, e = -z:
        # u = kp e + ki (I + e ts) + kd (e - e_prev)/ts; I' = I + e ts; e_prev' = e
        d = c.kp + c.ki * ts + c.kd / ts
        gain_z = np.array([-d, 0, 0, 0])
        M = np.zeros((6, 6))
        M[:4, :4] = Ad + np.outer(Bd, gain_z)
        M[:4, 4] = Bd * c.ki
        M[:4, 5] = Bd * (-c.kd / ts)
        M[4, :4], M[4, 4] = np.array([-ts, 0, 0, 0]), 1.0
        M[5, :4] = np.array([-1.0, 0, 0, 0])
        expected = np.sort_complex(np.linalg.eigvals(M))
        got = np.sort_complex(closed_loop_poles(cfg)["discrete"])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_stable_design_is_silent_and_simulate_warns_only_for_a_reason() -> None:
    cfg = replace(short_config(2.0, steps=((0.5, 1.0),), disturbance=()), controller=STABLE)
    assert codes(cfg) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error", DepthDesignWarning)
        simulate(cfg)


def test_simulate_states_the_warning_at_the_callers_line() -> None:
    cfg = short_config(2.0, steps=((0.5, 1.0),), disturbance=())
    with pytest.warns(DepthDesignWarning, match=r"^unstable_loop: the linear closed loop") as rec:
        simulate(cfg)
    assert rec[0].filename == __file__


@pytest.mark.parametrize(
    ("ts", "expected"),
    [
        (0.02, []),  # ts·|λ| = 0.04
        (0.06, ["is coarse for forward Euler", "ts·|λ| = 0.12"]),  # |1 − 0.12| < 1
        (1.0, ["too coarse for forward Euler", "|1 + ts·λ| = 1 ≥ 1"]),  # actuator: 1 − 2 = −1
        (1.5, ["too coarse for forward Euler", "|1 + ts·λ| = 2 ≥ 1"]),
    ],
)
def test_euler_sampling_warning(ts: float, expected: list[str]) -> None:
    cfg = Config(
        controller=STABLE,
        scenario=Scenario(ts=ts, duration=30.0, steps=((1.5, 1.0),), disturbance=()),
    )
    found = [w for w in design_warnings(cfg) if w.code == "euler_sampling"]
    if not expected:
        assert found == []
        return
    assert len(found) == 2  # the plant and the filter's model (the same a2 here)
    for text in expected:
        assert text in found[0].message, found[0].message
    assert "λ = -2" in found[0].message
    zoh = replace(cfg, scenario=replace(cfg.scenario, discretization="zoh"))
    assert "euler_sampling" not in codes(zoh)


def test_filter_model_and_noise_mismatch_warnings() -> None:
    cfg = Config(controller=STABLE, kalman=Kalman(a2_est=1.5))
    (w,) = design_warnings(cfg)
    assert w.code == "filter_model_mismatch"
    assert "kalman.a2_est = 1.5 but vehicle.a2 = 1.2" in w.message
    noisy = Config(controller=STABLE, sensor=Sensor(noise_std=(0.1, 0.01, 0.01)))
    (w,) = design_warnings(noisy)
    assert w.code == "measurement_noise_mismatch" and "sensor.noise_std²" in w.message


def test_warn_design_issues_python_warnings() -> None:
    cfg = Config(kalman=Kalman(a2_est=1.5))
    with pytest.warns(DepthDesignWarning) as rec:
        found = warn_design(cfg)
    assert [str(r.message).split(":")[0] for r in rec] == [w.code for w in found]
    assert {w.code for w in found} == {"unstable_loop", "filter_model_mismatch"}


def test_cli_prints_each_warning_once_on_stderr(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[kalman]\na2_est = 1.5\n[scenario]\nduration = 2.0\nsteps = [[0.5, 1.0]]\n"
        "disturbance = []\n"
    )
    proc = run_command("simulate", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 2, proc.stderr
    assert lines[0].startswith("depth-design simulate: warning: unstable_loop: ")
    assert lines[1].startswith("depth-design simulate: warning: filter_model_mismatch: ")
