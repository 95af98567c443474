"""Metrics against closed forms.

References: for a first-order step response ``z = 1 − exp(−t/τ)`` the 10–90 %
rise time is ``τ·ln 9`` and the 2 % settling time ``τ·ln 50`` (to one sample);
statistics of a known sequence by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from depth_design.simulation.metrics import error_stats, running_stats, step_figures


def test_error_stats_by_hand() -> None:
    s = error_stats(np.array([3.0, -1.0, -1.0, 3.0]))
    assert (s.mae, s.bias, s.max_abs) == (2.0, 1.0, 3.0)
    assert s.rmse == pytest.approx(math.sqrt(5.0), rel=1e-15)
    assert s.std == pytest.approx(2.0, rel=1e-15)


def test_running_stats_end_equals_whole() -> None:
    e = np.random.default_rng(0).normal(size=200)
    r, s = running_stats(e), error_stats(e)
    assert r["mae"][-1] == pytest.approx(s.mae)
    assert r["rmse"][-1] == pytest.approx(s.rmse)
    assert r["std"][-1] == pytest.approx(s.std)


def test_first_order_step_figures() -> None:
    ts, tau = 0.001, 0.5
    t = np.arange(0, 6, ts)
    k0 = 1000
    z = np.where(t >= t[k0], 1 - np.exp(-(t - t[k0]) / tau), 0.0)
    base = np.where(np.arange(t.size) >= k0, 1.0, 0.0)
    (f,) = step_figures(t, z, base, base, (k0,))
    assert f.rise_time == pytest.approx(tau * math.log(9), abs=ts)
    assert f.settling_time == pytest.approx(tau * math.log(50), abs=ts)
    assert f.overshoot_pct == 0.0
    assert f.band == pytest.approx(0.02)


def test_step_that_never_settles() -> None:
    t = np.arange(0, 10, 0.01)
    base = np.ones_like(t)
    z = 1 + np.sin(t)
    (f,) = step_figures(t, z, base, np.where(t > 0, 1.0, 0.0), (1,))
    assert f.settling_time is None


def test_rise_time_undefined_when_already_past_ten_percent() -> None:
    t = np.arange(0, 5, 0.01)
    base = np.where(t >= 1.0, 1.0, 0.0)
    z = np.full_like(t, 0.99)  # already at 99 % of the new level when the step comes
    (f,) = step_figures(t, z, base, base, (100,))
    assert f.rise_time is None
    assert f.settling_time == 0.0
