"""The filterpy-based estimator against an independent few-line Kalman filter.

Reference: eqs. (13)–(20) written here with numpy alone, with the Joseph-form
covariance update (algebraically equal to eq. 20's ``(I−KH)P`` for the optimal
gain); agreement to 1e-10 over 500 steps with random measurements and inputs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from depth_design import Config
from depth_design.estimation.kalman import kalman_filter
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
