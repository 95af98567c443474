"""The stability a campaign reports is that of the design's own law on each sampled plant.

Reference: the same loop built with python-control for each sampled plant —
``control.c2d`` of the plant, the design's linear law (``LoopModels.law_ss``) fed the
plant's outputs, ``control.feedback(−K_y·P, 1).poles()`` — against
:func:`~depth_design.analysis.batch_margins.law_loop_stable`, which stacks the closed
loops' state matrices with numpy. They must agree on every sample (the samples are
drawn wide enough that some loops are unstable, and none lies within 1e-6 of
the unit circle, so the verdicts are not decided by round-off). For the PID the
verdict must also agree with the PID's own vectorised margins
(:func:`~depth_design.analysis.batch_margins.batch_margins`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import control as ct
import numpy as np
import pytest

import depth_design as dd
from depth_design.analysis.batch_margins import batch_margins, law_loop_stable
from depth_design.campaigns import run_montecarlo
from depth_design.model.vehicle import Vehicle, vehicle_ss

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _samples(n: int, spread: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    nominal = np.array([10.0, 0.8, 1.2, 2.5, 0.5])
    return nominal * (1.0 + spread * rng.uniform(-1.0, 1.0, (n, 5)))


def _python_control_radius(law: ct.StateSpace, v: np.ndarray, method: str) -> float:
    P = ct.c2d(vehicle_ss(Vehicle(*v)), 0.02, method=method)
    full = "delta_act" in law.input_labels
    rows = 4 if full else 3
    Py = ct.ss(P.A, P.B[:, :1], np.eye(rows, 4), np.zeros((rows, 1)), dt=0.02)
    return float(np.max(np.abs(ct.feedback(-(law[:, 1:] * Py), 1).poles())))


@pytest.mark.parametrize("design", ["passing_pid", "cascade", "lqi"])
@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_law_loop_stability_matches_python_control(design: str, method: str) -> None:
    law = dd.build_models(dd.load_config(EXAMPLES / f"{design}.toml")).law_ss()
    V = _samples(60, 0.9, seed=1)
    radius = np.array([_python_control_radius(law, v, method) for v in V])
    keep = np.abs(radius - 1.0) > 1e-6
    assert keep.sum() >= 50 and 0 < (radius[keep] < 1).sum() < keep.sum()  # both kinds
    got = law_loop_stable(law, V[keep], 0.02, method)
    np.testing.assert_array_equal(got, radius[keep] < 1.0)


def test_for_the_pid_it_agrees_with_the_vectorised_margins() -> None:
    cfg = dd.load_config(EXAMPLES / "passing_pid.toml")
    V = _samples(200, 0.9, seed=2)
    c = cfg.controller
    gains = np.tile([c.kp, c.ki, c.kd], (len(V), 1))
    pid = batch_margins(V, gains, loop="euler", ts=0.02)
    law = law_loop_stable(dd.build_models(cfg).law_ss(), V, 0.02, "euler")
    np.testing.assert_array_equal(law, pid.stable)


@pytest.mark.parametrize("design", ["cascade", "lqi"])
def test_a_campaign_of_a_model_following_design_reports_its_own_loops(design: str) -> None:
    cfg = dd.load_config(EXAMPLES / f"{design}.toml")
    short = cfg.with_(scenario={"duration": 6.0, "steps": ((1.0, 5.0),), "disturbance": ()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mc = run_montecarlo(short, 40, vary="a2=±60%,b1=±60%", progress=False)
    plants = np.tile([10.0, 0.8, 1.2, 2.5, 0.5], (40, 1))
    plants[:, 2], plants[:, 3] = mc.samples["a2"], mc.samples["b1"]
    law = dd.build_models(short).law_ss()
    expected = [_python_control_radius(law, v, "euler") < 1.0 for v in plants]
    np.testing.assert_array_equal(mc.stable, expected)
    d = mc.to_dict()
    assert d["margins"]["loop"].startswith("not computed for structure")
    assert d["margins"]["gm_db"]["count"] == 0 and mc.margins is None
    assert "margins" not in mc.plot()
