"""The filterpy-based estimator against an independent few-line Kalman filter, and the
batch engine's filter step against filterpy on a 5-state model.

Reference: eqs. (13)–(20) written here with numpy alone, with the Joseph-form
covariance update (algebraically equal to eq. 20's ``(I−KH)P`` for the optimal
gain); agreement to 1e-10 over 500 steps with random measurements and inputs.
The engine's filter (:mod:`depth_design.control.filter_program`) takes its sizes
from the model: a 5-state model with 3 and with 2 outputs is filtered by it and by
filterpy's ``KalmanFilter``, with missing readings and the NIS gate.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from depth_design import Config, Faults
from depth_design.estimation.fault_filter import FaultyFilters, fault_reading
from depth_design.estimation.filter_step import nis_gate
from depth_design.estimation.kalman import kalman_filter
from depth_design.model.faults import MISSING, REJECTED, UPDATED
from depth_design.simulation import kernel
from depth_design.simulation.kernel import StepScratch
from depth_design.system.models import filter_model


def test_filterpy_estimator_matches_plain_kalman_filter() -> None:
    cfg = Config()
    cfg = replace(cfg, kalman=replace(cfg.kalman, a2_est=0.9, x0=(0.5, 0.01, 0.0, 0.0)))
    model = filter_model(cfg)
    F, B, H = model.A, model.B, model.C
    Q, R = np.diag(cfg.kalman.q_diag), np.diag(cfg.kalman.r_diag)
    x = np.array(cfg.kalman.x0)
    P = np.diag(cfg.kalman.p0_diag)
    kf = kalman_filter(cfg.kalman, model)
    rng = np.random.default_rng(3)
    for _ in range(500):
        y = rng.normal(size=3) * [1.0, 0.1, 0.1]
        u = rng.uniform(-0.3, 0.3)
        # independent update
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (y - H @ x)
        IKH = np.eye(4) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        kf.update(y.reshape(3, 1))
        np.testing.assert_allclose(kf.x[:, 0], x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(kf.P, P, rtol=0, atol=1e-10)
        # independent predict
        x = F @ x + B[:, 0] * u
        P = F @ P @ F.T + Q
        kf.predict(u=np.array([[u]]))
        np.testing.assert_allclose(kf.x[:, 0], x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(kf.P, P, rtol=0, atol=1e-10)


def _five_state_model(m: int) -> tuple[np.ndarray, ...]:
    """A stable 5-state discrete model measuring its first ``m`` states (seeded), with
    diagonal Q, R and P0."""
    rng = np.random.default_rng(11)
    F = np.eye(5) + 0.02 * rng.normal(size=(5, 5))
    F *= 0.98 / max(abs(np.linalg.eigvals(F)))  # spectral radius 0.98
    Bf = rng.normal(size=5) * 0.05
    H = np.eye(m, 5)
    q = rng.uniform(1e-5, 1e-4, 5)
    r = rng.uniform(1e-3, 1e-2, m)
    p0 = rng.uniform(0.01, 1.0, 5)
    return F, Bf, H, q, r, p0


def _steps(n: int, m: int) -> tuple[Callable[..., Any], ...]:
    """The engine's filter of ``n`` states and ``m`` readings, composed as its loop composes
    it (:func:`~depth_design.simulation.kernel.run_block`): the update under faults (step
    2: the reading under its plan, the innovation, the NIS gate, the correction, of the
    filter's state ``x`` and ``P`` in place), the prediction under faults (step 5), and the
    nominal update with a given gain and the prediction of the mean."""
    kf = kernel.filter_kernel(n, m)
    innovation, nis_of, correction = kf.innovation, kf.nis, kf.correction
    predict_covariance, predict_mean, given = (
        kf.predict_covariance,
        kf.predict_mean,
        kf.given_gain_update,
    )

    def update(
        fs: Any, rej: Any, reacq: Any, status: Any, nonfin: Any, last: Any, has_last: Any,
        held: Any, P: Any, k: int, b: int, Y: Any, YF: Any, x: Any, W: Any,
    ) -> float:  # fmt: skip
        finite = fault_reading(fs, nonfin, last, has_last, held, k, 0, b, Y, YF, m)
        nis = np.nan
        if finite:
            innovation(x, Y, P, fs.r, W, b)
            nis = nis_of(W, b)
        rejected = nis_gate(nis, finite, fs.gate, fs.max_rejections, rej, reacq, k, b)
        if finite and not rejected:
            correction(x, P, fs.r, W, b)
        status[k, b] = MISSING if not finite else (REJECTED if rejected else UPDATED)
        return nis

    def predict(fs: Any, P: Any, FB: Any, u: float, x: Any, W: Any, b: int) -> None:
        predict_covariance(P, FB, fs.q, 0, W, b)
        predict_mean(x, FB, 0, u, W, b)

    def nominal(G: Any, SI: Any, Y: Any, x: Any, W: Any) -> float:
        return given(x, Y, G, SI, 0, 0, W, 0)  # type: ignore[no-any-return]

    def mean(FB: Any, u: float, x: Any, W: Any) -> None:
        predict_mean(x, FB, 0, u, W, 0)

    return update, predict, nominal, mean


@functools.cache
def _engine(n: int, m: int, engine: str) -> tuple[Callable[..., Any], ...]:
    """:func:`_steps` as plain Python or compiled by numba with the filter's functions
    inlined, as the engine's loop compiles them (once per test run)."""
    steps = _steps(n, m)
    if engine == "python":
        return steps
    import numba

    kernel.compiled(n, m)  # registers the helpers and the filter's functions
    return tuple(numba.njit(fn) for fn in steps)


@pytest.mark.parametrize("engine", ["python", "compiled"])
@pytest.mark.parametrize("m", [3, 2])
def test_batch_filter_step_filters_a_five_state_model_as_filterpy(m: int, engine: str) -> None:
    # The batch engine's per-run filter (the reading under its plan, then the filter
    # written once, as the engine's loop composes them: S⁻¹ by the adjugate for m = 3 and
    # by elimination otherwise, the NIS gate, the gain, the Joseph form, the prediction),
    # its sizes from F and H, on a
    # 5-state model against filterpy's update / predict, as plain Python and compiled as
    # the engine compiles it. Steps with a NaN reading predict only; spikes of 50 σ are
    # rejected by the gate. Agreement to 1e-10 (the states and covariances are O(1), the
    # NIS O(10)) over 300 steps: the same operations as filterpy's, in other orders.
    from filterpy.kalman import KalmanFilter

    update, predict, _, _ = _engine(5, m, engine)
    F, Bf, H, q, r, p0 = _five_state_model(m)
    n, runs, steps, gate = 5, 2, 300, 16.0
    rng = np.random.default_rng(12)
    y_all = rng.normal(size=(steps, runs, m)) * np.sqrt(r)
    y_all[rng.random((steps, runs)) < 0.05] = np.nan
    spiked = rng.random((steps, runs)) < 0.03
    y_all[spiked, 0] += 50 * np.sqrt(r[0])
    u_all = rng.uniform(-0.3, 0.3, (steps, runs))
    kalman = np.tile(np.concatenate([q, r, p0]), (runs, 1))
    x0 = np.zeros((runs, n))
    ff = FaultyFilters(Faults(nis_gate=gate), steps, 0.02, np.arange(runs), kalman, x0, H)
    fs = ff.kernel_state()
    sc = StepScratch.empty(runs, n, m)
    W = np.zeros((runs, kernel.filter_kernel(n, m).SCRATCH))
    FB = np.concatenate([F, Bf[:, None]], axis=1)[None]
    xp = np.zeros((n, runs))
    kfs = []
    for _ in range(runs):
        kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=1)
        kf.F, kf.B, kf.H = F.copy(), Bf[:, None].copy(), H.copy()
        kf.Q, kf.R, kf.P = np.diag(q), np.diag(r), np.diag(p0)
        kfs.append(kf)
    counts = {MISSING: 0, REJECTED: 0, UPDATED: 0}
    for k in range(steps):
        for b, kf in enumerate(kfs):
            y = y_all[k, b]
            sc.Y[0, :, b] = y
            got = update(fs, *ff.written(), k, b, sc.Y, sc.YF, xp, W)
            # the reference: filterpy's update when finite and through the gate
            status = MISSING
            if np.all(np.isfinite(y)):
                res = y - H @ kf.x[:, 0]
                S = H @ kf.P @ H.T + kf.R
                nis = float(res @ np.linalg.solve(S, res))
                np.testing.assert_allclose(got, nis, rtol=1e-10)
                status = REJECTED if nis > gate else UPDATED
                if status == UPDATED:
                    kf.update(y.reshape(m, 1))
            assert ff.status[k, b] == status
            counts[status] += 1
            np.testing.assert_allclose(xp[:, b], kf.x[:, 0], rtol=0, atol=1e-10)
            np.testing.assert_allclose(ff.P[:, :, b], kf.P, rtol=1e-10, atol=1e-14)
            predict(fs, ff.P, FB, u_all[k, b], xp, W, b)
            kf.predict(u=np.array([[u_all[k, b]]]))
            np.testing.assert_allclose(xp[:, b], kf.x[:, 0], rtol=0, atol=1e-10)
            np.testing.assert_allclose(ff.P[:, :, b], kf.P, rtol=1e-10, atol=1e-14)
    assert min(counts.values()) >= 5  # every branch was taken: missing, rejected, updated


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_batch_gain_update_filters_a_five_state_model_as_filterpy(engine: str) -> None:
    # The engine's nominal path: the update with a given gain, filterpy's own gain of each
    # step as [I − K H, K], its NIS with that S⁻¹, the prediction, on a 5-state model with 3
    # outputs; 1e-10 over 300 steps (states O(1), the same operations in other orders).
    from filterpy.kalman import KalmanFilter

    _, _, step, predict = _engine(5, 3, engine)
    F, Bf, H, q, r, p0 = _five_state_model(3)
    n, m, steps = 5, 3, 300
    rng = np.random.default_rng(13)
    kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=1)
    kf.F, kf.B, kf.H = F.copy(), Bf[:, None].copy(), H.copy()
    kf.Q, kf.R, kf.P = np.diag(q), np.diag(r), np.diag(p0)
    sc = StepScratch.empty(1, n, m)
    FB = np.concatenate([F, Bf[:, None]], axis=1)[None]
    xp = np.zeros((n, 1))
    W = np.zeros((1, kernel.filter_kernel(n, m).SCRATCH))
    for _ in range(steps):
        y, u = rng.normal(size=m) * np.sqrt(r), rng.uniform(-0.3, 0.3)
        S = H @ kf.P @ H.T + kf.R
        K = kf.P @ H.T @ np.linalg.inv(S)
        G = np.ascontiguousarray(np.concatenate([np.eye(n) - K @ H, K], axis=1)[None, None])
        SI = np.ascontiguousarray(np.linalg.inv(S)[None, None])
        sc.Y[0, :, 0] = y
        res = y - H @ kf.x[:, 0]
        kf.update(y.reshape(m, 1))
        nis = step(G, SI, sc.Y, xp, W)
        np.testing.assert_allclose(xp[:, 0], kf.x[:, 0], rtol=0, atol=1e-10)
        np.testing.assert_allclose(nis, res @ np.linalg.solve(S, res), rtol=1e-10)
        predict(FB, u, xp, W)
        kf.predict(u=np.array([[u]]))
        np.testing.assert_allclose(xp[:, 0], kf.x[:, 0], rtol=0, atol=1e-10)


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_steady_state_gain_is_the_fixed_point_of_the_engines_step(method: str) -> None:
    # The steady-state variant (control.dlqe's DARE solution, the gain of the export's
    # --steady-state-gain and of the loop analysis) is where the engine's own step
    # (riccati_step, the batch's gain sequence) arrives: its update gain at the
    # sequence's floating-point fixed point. The two are computed apart (a Schur
    # solution against some 440 steps of the recursion), so they agree to the DARE
    # solver's accuracy, not to the last bit: measured 1.0e-14 (Euler) and 2.6e-14 (ZOH)
    # of the largest entry; one update from the DARE's prior, to 3e-16.
    from depth_design.estimation.gains import FilterGains, riccati_step
    from depth_design.estimation.kalman import steady_state_kalman_gain
    from depth_design.model.stacked import vehicle_params

    cfg = Config()
    k = cfg.kalman
    cfg = replace(cfg, scenario=replace(cfg.scenario, discretization=method))
    n = cfg.n_steps
    g = FilterGains(
        vehicle_params(cfg.vehicle, a2=cfg.a2_est)[None, :],
        np.array([[*k.q_diag, *k.r_diag, *k.p0_diag]]), cfg.scenario.ts, method, n,
    )  # fmt: skip
    assert g.fixed_step is not None and g.fixed_step < n
    M, P_prior = steady_state_kalman_gain(k, filter_model(cfg))
    K_fixed = g.block(n - 1, n).UK[0, :, 4:, 0]
    np.testing.assert_allclose(K_fixed, M, rtol=0, atol=1e-9 * np.abs(M).max())
    # and one step of the engine's update from the DARE's prior gives its gain
    K, _, _, _ = riccati_step(P_prior[None], g.F, g.H, g.Q, g.R)
    np.testing.assert_allclose(K[0], M, rtol=0, atol=1e-12 * np.abs(M).max())


def _exported_python(folder: Path, steady_state_gain: bool = False) -> ModuleType:
    """The paper design's exported Python controller, written into ``folder`` and imported."""
    from depth_design.export import write_export
    from depth_design.export.check import python_module
    from depth_design.system import build_models

    out = folder / "export"
    write_export(build_models(Config()), "python", out, steady_state_gain=steady_state_gain)
    return python_module(out / "depth_controller.py")


def test_the_engines_filter_is_the_exported_controllers_bit_for_bit(tmp_path: Any) -> None:
    # One definition (depth_design.control.filter_program): the engine's update of a run's
    # own covariance and its prediction give the exported Python controller's estimate and
    # covariance to the last bit, step by step, on the same readings and commands (the
    # engine leaves out the measurement matrix's products by zero, which change no value).
    ctl = _exported_python(tmp_path)
    kf = kernel.filter_kernel(4, 3)
    s = ctl.init()
    X = np.array(ctl.KF_X0)[:, None]
    P = np.diag(ctl.KF_P0)[:, :, None].copy()
    FB = np.concatenate([np.array(ctl.KF_F), np.array(ctl.KF_B)[:, None]], axis=1)[None]
    R, Q = np.array(ctl.KF_R)[:, None], np.array(ctl.KF_Q)[:, None]
    Y, W = np.zeros((1, 3, 1)), np.zeros((1, kf.SCRATCH))
    rng = np.random.default_rng(21)
    for k in range(200):
        y = rng.normal(size=3) * np.sqrt(ctl.KF_R)
        cmd = ctl.step(s, 10.0, tuple(y), (True, True, True))
        Y[0, :, 0] = y
        kf.innovation(X, Y, P, R, W, 0)
        kf.correction(X, P, R, W, 0)
        kf.predict_covariance(P, FB, Q, 0, W, 0)
        kf.predict_mean(X, FB, 0, cmd, W, 0)
        assert X[:, 0].tolist() == list(s.x), k
        assert P[:, :, 0].tolist() == [list(row) for row in s.P], k


def test_the_engines_given_gain_update_is_the_steady_state_exports(tmp_path: Any) -> None:
    # The update with a given gain (the engine's nominal path, with its gain sequence's K)
    # is the exported --steady-state-gain controller's x += M r, bit for bit.
    ctl = _exported_python(tmp_path, steady_state_gain=True)
    kf = kernel.filter_kernel(4, 3)
    s = ctl.init()
    M = np.array(ctl.KF_M)
    UK = np.concatenate([np.eye(4) - M @ np.array(ctl.KF_H), M], axis=1)[None, None]
    SI = np.eye(3)[None, None]  # the NIS's (the export without a gate computes none)
    FB = np.concatenate([np.array(ctl.KF_F), np.array(ctl.KF_B)[:, None]], axis=1)[None]
    X = np.array(ctl.KF_X0)[:, None]
    Y, W = np.zeros((1, 3, 1)), np.zeros((1, kf.SCRATCH))
    rng = np.random.default_rng(22)
    for k in range(200):
        y = rng.normal(size=3) * 0.01
        cmd = ctl.step(s, 10.0, tuple(y), (True, True, True))
        Y[0, :, 0] = y
        kf.given_gain_update(X, Y, UK, SI, 0, 0, W, 0)
        kf.predict_mean(X, FB, 0, cmd, W, 0)
        assert X[:, 0].tolist() == list(s.x), k
