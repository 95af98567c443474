"""The closed loop of :func:`depth_design.loop.simulate` for many designs at once, in plain numpy.

Why this exists: a tuner evaluates thousands of candidate designs, each over a
whole scenario. The reference loop steps python-control interconnections and
filterpy's filter one sample at a time (about 0.4 ms a step, 1.7 s for the
paper's 80 s run), which is too slow inside an optimiser. This module runs the
*same* loop — the same plant matrices, the same noise draws, the same Kalman
recursion (filterpy's update with the Joseph-form covariance, then predict),
the same step order and the same controllers with their limits and
anti-windup — for a batch of ``S`` designs side by side, every signal an array
over the batch. The tests check it against :func:`~depth_design.loop.simulate`
sample by sample; the tuner checks its final design with the reference loop.

What it does not model: the sensor faults of ``[faults]`` (a batch is refused
unless every design has none).

Examples
--------
>>> from dataclasses import replace
>>> import numpy as np
>>> from depth_design import Config
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=2.0, steps=((0.5, 1.0),),
...                                        disturbance=()))
>>> gains = [replace(cfg, controller=replace(cfg.controller, kp=kp)) for kp in (0.01, 0.02)]
>>> run = simulate_batch(gains)
>>> run.x.shape, run.delta_cmd.shape
((101, 2, 4), (101, 2))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import Config
from .discretization import filter_model, plant_model
from .errors import ConfigError
from .faults import Faults
from .loop import draw_noise
from .scenario import ScenarioSignals, scenario_signals

__all__ = ["BatchResult", "simulate_batch"]


@dataclass(frozen=True)
class BatchResult:
    """A batch of closed-loop runs over one scenario (index k = 0 … n−1, design s = 0 … S−1).

    Attributes
    ----------
    signals : ScenarioSignals
        Time grid, reference and disturbance (shared).
    x : ndarray, shape (n, S, 4)
        True state ``[z, theta, q, delta_act]``.
    x_hat : ndarray, shape (n, S, 4)
        Posterior estimate.
    delta_cmd : ndarray, shape (n, S)
        Saturated command [rad].
    u_unsat : ndarray, shape (n, S)
        Command before saturation [rad].
    """

    signals: ScenarioSignals
    x: np.ndarray
    x_hat: np.ndarray
    delta_cmd: np.ndarray
    u_unsat: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.signals.t

    @property
    def saturated(self) -> np.ndarray:
        """Whether the command was clipped, ``(n, S)``."""
        return self.delta_cmd != self.u_unsat


# Fields every design of a batch must share (they make the loop, not the design).
_SHARED = ("vehicle", "sensor", "scenario")


def _check_batch(configs: Sequence[Config]) -> Config:
    if not configs:
        raise ConfigError("configs must hold at least one Config; got an empty sequence")
    first = configs[0]
    for i, c in enumerate(configs):
        if not isinstance(c, Config):
            raise ConfigError(f"configs[{i}] must be a Config; got {type(c).__name__}")
        if c.faults != Faults():
            raise ConfigError(
                f"configs[{i}] has sensor faults; the batch loop does not model [faults]"
            )
        for name in _SHARED:
            if getattr(c, name) != getattr(first, name):
                raise ConfigError(
                    f"configs[{i}].{name} differs from configs[0]: a batch shares it"
                )
        a, b = c.controller, first.controller
        for name in ("structure", "feedback", "u_limit_deg"):
            if getattr(a, name) != getattr(b, name):
                raise ConfigError(
                    f"configs[{i}].controller.{name} differs from configs[0]: a batch shares it"
                )
        k, k0 = c.kalman, first.kalman
        if (k.r_diag, k.p0_diag, k.x0, c.a2_est) != (k0.r_diag, k0.p0_diag, k0.x0, first.a2_est):
            raise ConfigError(
                f"configs[{i}].kalman differs from configs[0] in more than q_diag: "
                "a batch shares r_diag, p0_diag, x0 and a2_est"
            )
    return first


class _Kalman:
    """filterpy's ``update`` (Joseph form) and ``predict``, for a batch of ``Q``.

    The gain sequence does not depend on the data, so designs with the same
    ``Q`` share one covariance recursion (``index`` maps design → recursion).
    """

    def __init__(self, configs: Sequence[Config]) -> None:
        first = configs[0]
        model = filter_model(first)
        self.F, self.B, self.H = model.A, model.B[:, 0], model.C
        qs = [c.kalman.q_diag for c in configs]
        unique = sorted(set(qs))
        self.index = np.array([unique.index(q) for q in qs])
        self.Q = np.stack([np.diag(q) for q in unique])  # (G, 4, 4)
        self.R = np.diag(first.kalman.r_diag)
        self.P = np.repeat(np.diag(first.kalman.p0_diag)[None], len(unique), axis=0)
        self.x = np.repeat(np.asarray(first.kalman.x0, dtype=float)[None], len(configs), axis=0)
        self._I = np.eye(4)

    def update(self, y: np.ndarray) -> np.ndarray:
        H, R, P = self.H, self.R, self.P
        PHT = P @ H.T  # (G, 4, 3)
        S = H @ PHT + R
        K = PHT @ np.linalg.inv(S)
        resid = y - self.x @ H.T  # (S, 3)
        self.x = self.x + np.einsum("sij,sj->si", K[self.index], resid)
        I_KH = self._I - K @ H
        self.P = I_KH @ P @ I_KH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
        return self.x

    def predict(self, u: np.ndarray) -> None:
        self.x = self.x @ self.F.T + u[:, None] * self.B
        self.P = self.F @ self.P @ self.F.T + self.Q


class _PID:
    def __init__(self, configs: Sequence[Config]) -> None:
        ts = configs[0].scenario.ts
        c = [cfg.controller for cfg in configs]
        self.kp = np.array([g.kp for g in c])
        self.ki = np.array([g.ki for g in c])
        self.kd = np.array([g.kd for g in c])
        self.ts = ts
        n = len(configs)
        self.integral, self.e_prev, self.primed = np.zeros(n), np.zeros(n), 0.0

    def command(self, z_ref: float, fb: np.ndarray) -> np.ndarray:
        self._e = e = z_ref - fb[:, 0]
        derivative = self.primed * (e - self.e_prev) / self.ts
        return self.kp * e + self.ki * (self.integral + e * self.ts) + self.kd * derivative

    def update(self, delta_cmd: np.ndarray, u: np.ndarray) -> None:
        e = self._e
        self.integral = np.where(delta_cmd != u, self.integral, self.integral + e * self.ts)
        self.e_prev, self.primed = e, 1.0


class _Reference:
    """The shaped state reference of :mod:`depth_design.reference`, per design."""

    def __init__(self, configs: Sequence[Config]) -> None:
        from .reference import pitch_form_gain

        first = configs[0]
        model = filter_model(first)
        self.A, self.B = model.A, model.B[:, 0]
        gains = [pitch_form_gain(c) for c in configs]
        self.K = np.stack([K for K, _ in gains])  # (S, 4)
        self.kz = np.array([kz for _, kz in gains])
        self.theta_lim = np.array([math.radians(c.reference.theta_limit_deg) for c in configs])
        self.u_lim = np.array([c.reference.u_fraction * c.controller.u_limit for c in configs])
        self.ts_u0 = first.scenario.ts * first.vehicle.u0
        self.x = np.zeros((len(configs), 4))
        self.z_prev, self.primed = 0.0, 0.0

    def command(self, z_ref: float) -> np.ndarray:
        x, K = self.x, self.K
        theta_ff = self.primed * (z_ref - self.z_prev) / self.ts_u0
        theta_c = np.clip(theta_ff + self.kz * (z_ref - x[:, 0]), -self.theta_lim, self.theta_lim)
        u = K[:, 1] * (theta_c - x[:, 1]) - K[:, 2] * x[:, 2] - K[:, 3] * x[:, 3]
        self.u_m = np.clip(u, -self.u_lim, self.u_lim)
        return self.u_m

    def update(self, z_ref: float) -> None:
        self.x = self.x @ self.A.T + self.u_m[:, None] * self.B
        self.z_prev, self.primed = z_ref, 1.0


class _Cascade:
    def __init__(self, configs: Sequence[Config]) -> None:
        self.ref = _Reference(configs)
        g = [c.cascade for c in configs]
        self.kz = np.array([x.kz for x in g])
        self.kiz = np.array([x.kiz for x in g])
        self.ktheta = np.array([x.ktheta for x in g])
        self.kq = np.array([x.kq for x in g])
        self.theta_lim = np.array([math.radians(x.theta_limit_deg) for x in g])
        self.ts = configs[0].scenario.ts
        self.integral = np.zeros(len(configs))

    def command(self, z_ref: float, fb: np.ndarray) -> np.ndarray:
        u_m = self.ref.command(z_ref)
        xm = self.ref.x
        self._e = e = xm[:, 0] - fb[:, 0]
        raw = xm[:, 1] + self.kz * e + self.kiz * (self.integral + e * self.ts)
        theta_c = np.clip(raw, -self.theta_lim, self.theta_lim)
        self._theta_clip = raw - theta_c
        return u_m + self.ktheta * (theta_c - fb[:, 1]) + self.kq * (xm[:, 2] - fb[:, 2])

    def update(self, delta_cmd: np.ndarray, u: np.ndarray, z_ref: float) -> None:
        clipped = (self._theta_clip != 0.0) | (delta_cmd != u)
        self.integral = np.where(clipped, self.integral, self.integral + self._e * self.ts)
        self.ref.update(z_ref)


class _Lqi:
    def __init__(self, configs: Sequence[Config]) -> None:
        from .lqi import lqi_gain

        self.ref = _Reference(configs)
        K = np.stack([lqi_gain(c) for c in configs])
        self.Kx, self.Kxi = K[:, :4], K[:, 4]
        self.ts = configs[0].scenario.ts
        self.xi = np.zeros(len(configs))

    def command(self, z_ref: float, fb: np.ndarray) -> np.ndarray:
        u_m = self.ref.command(z_ref)
        xm = self.ref.x
        self._dz = xm[:, 0] - fb[:, 0]
        return u_m - np.einsum("si,si->s", self.Kx, fb - xm) - self.Kxi * self.xi

    def update(self, delta_cmd: np.ndarray, u: np.ndarray, z_ref: float) -> None:
        self.xi = np.where(delta_cmd != u, self.xi, self.xi + self.ts * self._dz)
        self.ref.update(z_ref)


def simulate_batch(
    configs: Sequence[Config],
    *,
    noise: np.ndarray | None = None,
    process_noise: np.ndarray | None = None,
) -> BatchResult:
    """Run the closed loop of every design in ``configs`` over their shared scenario.

    Parameters
    ----------
    configs : sequence of Config
        The designs. They share ``vehicle``, ``sensor``, ``scenario``, the
        controller's structure, feedback and limit, and the filter's ``R``,
        ``P0``, ``x0`` and model; they may differ in gains, ``[cascade]``,
        ``[lqi]``, ``[reference]`` and ``kalman.q_diag``. No sensor faults.
    noise, process_noise : ndarray, optional
        Measurement ``(n, 3)`` and process ``(n, 4)`` noise; default drawn from
        the seed exactly as :func:`~depth_design.loop.simulate` draws them.

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        When the designs do not share what a batch shares, or one has faults.
    """
    first = _check_batch(configs)
    signals = scenario_signals(first.scenario)
    n, S = first.n_steps, len(configs)
    if noise is None or process_noise is None:
        v_seed, w_seed = draw_noise(first)
    v = v_seed if noise is None else np.asarray(noise, dtype=float)
    w = w_seed if process_noise is None else np.asarray(process_noise, dtype=float)
    if v.shape != (n, 3) or w.shape != (n, 4):
        raise ConfigError(
            f"noise and process_noise must have shapes ({n}, 3) and ({n}, 4); "
            f"got {v.shape} and {w.shape}"
        )
    plant = plant_model(first)
    A, B, G = plant.A, plant.B[:, 0], plant.G[:, 0]
    C = plant.C
    kf = _Kalman(configs)
    structure = first.controller.structure
    ctrl: _PID | _Cascade | _Lqi
    if structure == "cascade":
        ctrl = _Cascade(configs)
    elif structure == "lqi":
        ctrl = _Lqi(configs)
    else:
        ctrl = _PID(configs)
    feedback = first.controller.feedback
    lim = first.controller.u_limit

    x = np.repeat(np.asarray(first.scenario.x0, dtype=float)[None], S, axis=0)
    X = np.empty((n, S, 4))
    XH = np.empty((n, S, 4))
    CMD = np.empty((n, S))
    U = np.empty((n, S))
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            z_ref = float(signals.z_ref[k])
            y = x @ C.T + v[k]
            x_hat = kf.update(y)
            if feedback == "estimate":
                fb = x_hat if structure == "lqi" else x_hat[:, :3]
            elif feedback == "measurement":
                fb = y
            else:
                fb = x if structure == "lqi" else x[:, :3]
            u = ctrl.command(z_ref, fb)
            cmd = np.clip(u, -lim, lim)
            if isinstance(ctrl, _PID):
                ctrl.update(cmd, u)
            else:
                ctrl.update(cmd, u, z_ref)
            X[k], XH[k], CMD[k], U[k] = x, x_hat, cmd, u
            x = x @ A.T + cmd[:, None] * B + signals.w_z[k] * G + w[k]
            kf.predict(cmd)
    return BatchResult(signals=signals, x=X, x_hat=XH, delta_cmd=CMD, u_unsat=U)
