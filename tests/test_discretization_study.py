"""Euler, ZOH and Tustin side by side; the largest stable Euler sampling time.

References: the pole maps z = 1 + s·ts (Euler), exp(s·ts) (ZOH) and
(1 + s·ts/2)/(1 − s·ts/2) (Tustin) in closed form; the closed loop at the largest
stable ts built by hand from eq. (8) and eq. (11).
"""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from depth_design import Config, ConfigError
from depth_design.analysis import (
    closed_loop_spectral_radius,
    discretization_study,
    max_stable_ts,
)
from depth_design.model.vehicle import vehicle_ss

from .test_analysis_loops import pid_closed_loop_by_hand

PASSING: dict[str, Any] = dict(kp=0.016, ki=0.001, kd=0.015)


def passing(ts: float | None = None) -> Config:
    cfg = Config()
    cfg = replace(cfg, controller=replace(cfg.controller, **PASSING))
    if ts is not None:
        cfg = replace(cfg, scenario=replace(cfg.scenario, ts=ts))
    return cfg


MAPS = {
    "euler": lambda s, ts: 1 + s * ts,
    "zoh": lambda s, ts: np.exp(s * ts),
    "tustin": lambda s, ts: (1 + s * ts / 2) / (1 - s * ts / 2),
}


@pytest.mark.parametrize("ts", [0.02, 0.2])
def test_pole_maps_in_closed_form(ts: float) -> None:
    cfg = replace(Config(), scenario=replace(Config().scenario, ts=ts))
    study = discretization_study(cfg, scan_ts=False)
    s = np.linalg.eigvals(np.asarray(vehicle_ss(cfg.vehicle).A))
    for method, comp in study.methods.items():
        expected = MAPS[method](s, ts)  # the map of every continuous pole
        got = np.array(comp.poles)
        # matched to exp(s·ts) one to one; each discrete pole is its map of one s
        dist = np.abs(got[:, None] - expected[None, :]).min(axis=1)
        assert dist.max() < 1e-12, method
    assert study.methods["zoh"].max_pole_error < 1e-12


def test_euler_error_is_second_order_and_tustin_third() -> None:
    """Halving ts divides the pole error by ~4 (Euler) and ~8 (Tustin)."""
    e = {}
    for ts in (0.04, 0.02):
        cfg = replace(Config(), scenario=replace(Config().scenario, ts=ts))
        study = discretization_study(cfg, methods=("euler", "tustin"), scan_ts=False)
        e[ts] = {m: c.max_pole_error for m, c in study.methods.items()}
    assert e[0.04]["euler"] / e[0.02]["euler"] == pytest.approx(4.0, rel=0.05)
    assert e[0.04]["tustin"] / e[0.02]["tustin"] == pytest.approx(8.0, rel=0.05)


def test_euler_pushes_the_pitch_mode_out_of_the_unit_circle() -> None:
    """|1 + s·ts| > 1 once ts > −2·Re(s)/|s|² = 2·0.4/1.2 s for the pitch mode s = −0.4 ± 1.02j."""
    limit = 2 * 0.4 / 1.2
    for ts, unstable in ((0.95 * limit, False), (1.05 * limit, True)):
        cfg = replace(Config(), scenario=replace(Config().scenario, ts=ts))
        study = discretization_study(cfg, methods=("euler", "zoh"), scan_ts=False)
        assert bool(study.methods["euler"].max_pole_modulus > 1.0) is unstable
        assert study.methods["zoh"].max_pole_modulus == pytest.approx(1.0)  # the z integrator


def test_largest_stable_euler_ts_for_the_passing_design() -> None:
    result = max_stable_ts(passing())
    assert result.ts_max is not None
    ts_max = result.ts_max
    assert 0.02 < ts_max < 2.0
    # independent: the loop built by hand from eq. (8) + eq. (11) at ts_max(1 ∓ 1e-6)
    for factor, stable in ((1 - 1e-6, True), (1 + 1e-6, False)):
        rho = np.max(np.abs(np.linalg.eigvals(pid_closed_loop_by_hand(passing(ts_max * factor)))))
        assert bool(rho < 1.0) is stable
    # and stable everywhere below it on a fine scan
    for ts in np.geomspace(1e-3, ts_max * 0.999, 40):
        assert closed_loop_spectral_radius(passing(), ts) < 1.0


def test_paper_gains_have_no_stable_euler_ts() -> None:
    result = max_stable_ts(Config())
    assert result.ts_max is None and "unstable already" in result.note
    assert result.spectral_radius_at_ts == pytest.approx(1.0270927, abs=1e-6)


def test_study_to_dict_and_plot() -> None:
    study = discretization_study(passing())
    d = study.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(d["methods"]) == {"euler", "zoh", "tustin"}
    assert study.euler_stability is not None
    assert d["euler_stability"]["ts_max"] == pytest.approx(study.euler_stability.ts_max)
    assert all(m["margins"]["stable"] for m in d["methods"].values())
    assert len(study.plot().axes) == 1


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="method must be one of"):
        max_stable_ts(Config(), "rk4")
    with pytest.raises(ConfigError, match="ts_lo < ts_hi"):
        max_stable_ts(Config(), ts_lo=1.0, ts_hi=0.5)
    with pytest.raises(ConfigError, match="loop must be one of"):
        closed_loop_spectral_radius(Config(), loop="other")
