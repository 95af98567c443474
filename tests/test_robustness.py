"""Numerical robustness: the filter's covariance over 10⁶ steps and under bad scaling.

The covariance recursion is run by :func:`depth_design.estimation.covariance.covariance_run`,
which is checked here to be the same arithmetic as filterpy's
``KalmanFilter.update``/``predict`` (bit for bit: the same numpy and LAPACK calls
in the same order), and then run for 10⁶ steps on a stack of filters at once:
the paper's ``Q``/``R``, and ``Q``/``R``/``P0`` whose entries span 12 orders of
magnitude, each with every step updated and with random and long dropouts.
Invariant checked: every ``P`` stays finite, symmetric to round-off and
positive definite (smallest eigenvalue > 0), checked every 1000 steps.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from depth_design import Config, simulate
from depth_design.core.errors import SimulationDivergedError
from depth_design.estimation.covariance import covariance_run
from depth_design.estimation.kalman import kalman_filter
from depth_design.system.models import filter_model

from .conftest import run_command, short_config

PAPER = kalman_filter(Config().kalman, filter_model(Config()))

#: (Q, R, P0): entries from 1e-12 to 1e0 (Q, R) and 1e-6 to 1e6 (P0).
BADLY_SCALED = {
    "depth barely measured, pitch exactly": (
        np.diag([1e-12, 1e-3, 1e0, 1e-9]),
        np.diag([1e0, 1e-12, 1e-6]),
        np.diag([1e6, 1e-6, 1.0, 1e-6]),
    ),
    "depth exactly, pitch barely": (
        np.diag([1e0, 1e-12, 1e-6, 1e-12]),
        np.diag([1e-12, 1e0, 1e-3]),
        np.diag([1e-6, 1e6, 1e-6, 1e6]),
    ),
}


def _cases() -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    names = ["paper", *list(BADLY_SCALED)]
    Q = np.stack([PAPER.Q] + [c[0] for c in BADLY_SCALED.values()])
    R = np.stack([PAPER.R] + [c[1] for c in BADLY_SCALED.values()])
    P0 = np.stack([PAPER.P] + [c[2] for c in BADLY_SCALED.values()])
    return names, Q, R, P0


def test_fast_path_is_filterpys_arithmetic_bit_for_bit() -> None:
    names, Q, R, P0 = _cases()
    n = 1500
    rng = np.random.default_rng(7)
    updates = rng.random((n, len(names))) < 0.6
    run = covariance_run(PAPER.F, Q, R, P0, updates, check_every=n)
    for b in range(len(names)):
        kf = kalman_filter(Config().kalman, filter_model(Config()))
        kf.Q, kf.R, kf.P = Q[b].copy(), R[b].copy(), P0[b].copy()
        for k in range(n):
            if updates[k, b]:
                kf.update(np.zeros((3, 1)))
            kf.predict(u=np.zeros((1, 1)))
        np.testing.assert_array_equal(run.P[b], kf.P, err_msg=names[b])


def test_covariance_stays_symmetric_positive_definite_over_a_million_steps() -> None:
    names, Q, R, P0 = _cases()
    n = 1_000_000
    rng = np.random.default_rng(2026)
    # each case twice: every step updated, and ~40 % random dropouts plus a 5,000-step gap
    dropouts = rng.random((n, len(names))) < 0.6
    dropouts[400_000:405_000] = False
    updates = np.concatenate([np.ones((n, len(names)), dtype=bool), dropouts], axis=1)
    stack = [np.concatenate([a, a]) for a in (Q, R, P0)]
    t0 = time.perf_counter()
    run = covariance_run(PAPER.F, *stack, updates, check_every=1000)
    elapsed = time.perf_counter() - t0
    print(f"\n10^6 steps x {updates.shape[1]} filters: {elapsed:.1f} s; {run.to_dict()}")
    assert run.steps == n and run.checks == 1000
    labels = [f"{name} ({mode})" for mode in ("all updates", "dropouts") for name in names]
    for i, label in enumerate(labels):
        assert run.finite[i], label
        assert run.min_relative_eigenvalue[i] > 0, (label, run.min_relative_eigenvalue[i])
        # Round-off asymmetry stays at the level of one rounding (2.2e-16), it does not grow.
        assert run.max_asymmetry[i] < 1e-13, (label, run.max_asymmetry[i])
    # The all-updates paper filter converged: its covariance is filterpy's steady state
    # to 1e-12 (same recursion, 10^6 steps against 5,000).
    kf = kalman_filter(Config().kalman, filter_model(Config()))
    for _ in range(5000):
        kf.update(np.zeros((3, 1)))
        kf.predict(u=np.zeros((1, 1)))
    np.testing.assert_allclose(run.P[0], kf.P, rtol=1e-12, atol=0)


def test_badly_scaled_filter_in_the_closed_loop_stays_finite_and_tracks() -> None:
    """The full loop with Q/R spanning 12 orders of magnitude: finite, estimates bounded."""
    base = short_config(6.0)
    for q, r, p0 in BADLY_SCALED.values():
        cfg = replace(
            base,
            kalman=replace(
                base.kalman,
                q_diag=tuple(np.diag(q)),
                r_diag=tuple(np.diag(r)),
                p0_diag=tuple(np.diag(p0)),
            ),
        )
        with pytest.warns(UserWarning):  # the unstable-loop and noise-mismatch warnings
            res = simulate(cfg)
        assert np.all(np.isfinite(res.x_hat)) and np.all(np.isfinite(res.P_diag))
        assert np.all(res.P_diag > 0)
        # the depth estimate stays within a few metres of the truth even when the filter
        # is told depth is measured with a 1 m standard deviation
        assert np.max(np.abs(res.x[:, 0] - res.x_hat[:, 0])) < 5.0


def test_state_overflow_stops_with_a_one_line_error() -> None:
    """A statically unstable vehicle (a2 = −1e6) overflows float64 within the run."""
    cfg = short_config(6.0)
    cfg = replace(cfg, vehicle=replace(cfg.vehicle, a2=-1e6))
    with pytest.warns(UserWarning), pytest.raises(SimulationDivergedError) as info:
        simulate(cfg)
    message = str(info.value)
    assert "not finite at t = " in message and "\n" not in message


def test_cli_reports_overflow_on_one_line(tmp_path: object) -> None:
    import pathlib

    root = pathlib.Path(str(tmp_path))
    cfg = root / "unstable.toml"
    cfg.write_text(
        "[vehicle]\na2 = -1e6\n[scenario]\nduration = 6.0\nsteps = [[0.5, 1.0]]\n"
        "disturbance = []\n"
    )
    proc = run_command("simulate", "--config", str(cfg), "--out", str(root / "o"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "not finite" in proc.stderr, proc.stderr
    assert not (root / "o").exists()
