"""The closed loop: plant, sensors, Kalman filter and controller over a scenario.

This is the reference implementation, written with the field's libraries: the
plant is the discrete :class:`control.StateSpace` from
:mod:`~depth_design.discretization`, the controller the python-control
interconnection of :mod:`~depth_design.controller`, the filter filterpy's
``KalmanFilter``. Within step ``k`` (``t_k = k·ts``), in this order:

1. ``y_k = C x_k + v_k``, ``v_k ~ N(0, diag(noise_std²))``, through the sensor
   faults of ``[faults]`` (:meth:`~depth_design.faults.FaultPlan.measure`: a
   dropout gives NaN, a stuck sensor repeats its last reading, an outlier adds
   a spike);
2. filter update with ``y_k`` (the prior at k = 0 is ``x0``, ``diag(p0_diag)``)
   when it is finite and passes the NIS gate (or the gate has rejected
   ``gate_max_rejections`` in a row), else prediction only
   (:func:`~depth_design.faults.update_filter`);
3. the controller computes ``delta_cmd,k`` from ``z_ref,k`` and the fed-back
   depth (posterior estimate, measurement or truth) and updates its state
   (integral with anti-windup, previous error);
4. ``x_{k+1} = A_d x_k + B_d delta_cmd,k + G_d w_z,k + w_k``,
   ``w_k ~ N(0, diag(process_noise_std²))``;
5. filter predict with ``delta_cmd,k``.

The noise of the whole run is drawn first from
``numpy.random.default_rng(seed)``: the measurement noise as one
``(n_steps, 3)`` array of standard normals scaled by ``noise_std``, then the
process noise as one ``(n_steps, 4)`` array scaled by ``process_noise_std``
(always drawn, so the measurement noise of a seed does not depend on it).

Examples
--------
>>> from dataclasses import replace
>>> from depth_design import Config, simulate
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=1.0, steps=((0.2, 1.0),),
...                                        disturbance=()))
>>> result = simulate(cfg)
>>> result.t.shape, result.x.shape
((51,), (51, 4))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from .config import Config
from .controller import build_controller, initial_state
from .diagnostics import warn_design
from .discretization import DiscreteModel, filter_model, plant_model
from .errors import ConfigError, SimulationDivergedError
from .estimator import kalman_filter
from .faults import REJECTED, UPDATED, FaultLog, fault_plan, update_filter
from .scenario import ScenarioSignals, scenario_signals
from .validation import Array, InstanceOf, Optional, checked

__all__ = ["SimulationResult", "draw_measurement_noise", "draw_noise", "simulate"]

_CONFIG = InstanceOf(Config, "a Config")

TRAJECTORY_COLUMNS = (
    "t", "z_ref", "z", "theta", "q", "delta_act", "z_meas", "theta_meas", "q_meas",
    "z_hat", "theta_hat", "q_hat", "delta_act_hat", "delta_cmd", "w_z",
)  # fmt: skip


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run, sample by sample (index k = 0 … n−1).

    Attributes
    ----------
    config : Config
        The configuration that produced it.
    signals : ScenarioSignals
        Time grid, reference and disturbance.
    x : ndarray, shape (n, 4)
        True state ``[z, theta, q, delta_act]`` at ``t_k``.
    y : ndarray, shape (n, 3)
        Measurements ``[z, theta, q]`` as delivered (NaN where missing).
    x_hat : ndarray, shape (n, 4)
        Posterior estimate at step k (after the update with ``y_k``).
    P_diag : ndarray, shape (n, 4)
        Diagonal of the posterior covariance.
    innovation : ndarray, shape (n, 3)
        ``y_k − C x̂⁻_k`` (NaN where the measurement is missing).
    nis : ndarray, shape (n,)
        Normalised innovation squared ``rᵀ S⁻¹ r`` (NaN where missing; computed
        also for a measurement the NIS gate rejected).
    delta_cmd : ndarray, shape (n,)
        Saturated command sent to the actuator [rad].
    u_unsat : ndarray, shape (n,)
        Command before saturation [rad].
    saturated : ndarray of bool, shape (n,)
        Whether the command was clipped at step k.
    fault_log : FaultLog or None
        The sensor faults applied and the filter's status at each step
        (:mod:`~depth_design.faults`); None from an engine that records none.
    """

    config: Config
    signals: ScenarioSignals
    x: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    P_diag: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    delta_cmd: np.ndarray
    u_unsat: np.ndarray
    saturated: np.ndarray
    fault_log: FaultLog | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.signals.t

    @property
    def z_ref(self) -> np.ndarray:
        return self.signals.z_ref

    def columns(self) -> dict[str, np.ndarray]:
        """The trajectory columns of ``trajectories.csv``, by name."""
        x, y, xh = self.x, self.y, self.x_hat
        return {
            "t": self.t, "z_ref": self.z_ref,
            "z": x[:, 0], "theta": x[:, 1], "q": x[:, 2], "delta_act": x[:, 3],
            "z_meas": y[:, 0], "theta_meas": y[:, 1], "q_meas": y[:, 2],
            "z_hat": xh[:, 0], "theta_hat": xh[:, 1], "q_hat": xh[:, 2], "delta_act_hat": xh[:, 3],
            "delta_cmd": self.delta_cmd, "w_z": self.signals.w_z,
        }  # fmt: skip

    def to_csv(self) -> str:
        """The trajectories as CSV text with the columns of :data:`TRAJECTORY_COLUMNS`."""
        cols = self.columns()
        data = np.column_stack([cols[c] for c in TRAJECTORY_COLUMNS])
        lines = [",".join(TRAJECTORY_COLUMNS)]
        lines += [",".join(repr(float(v)) for v in row) for row in data]
        return "\n".join(lines) + "\n"


@checked(config=_CONFIG, rng=Optional(InstanceOf(np.random.Generator, "a numpy Generator")))
def draw_measurement_noise(config: Config, rng: np.random.Generator | None = None) -> np.ndarray:
    """The run's measurement noise, ``(n_steps, 3)``, from ``default_rng(seed)``."""
    rng = rng if rng is not None else np.random.default_rng(config.sensor.seed)
    return rng.standard_normal((config.n_steps, 3)) * np.asarray(config.sensor.noise_std)


@checked(config=_CONFIG)
def draw_noise(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """The run's measurement noise ``(n_steps, 3)`` and process noise ``(n_steps, 4)``.

    Both come from one ``default_rng(seed)``: first the measurement noise
    (:func:`draw_measurement_noise`), then ``(n_steps, 4)`` standard normals
    scaled by ``scenario.process_noise_std`` (drawn even when it is zero).

    Examples
    --------
    >>> from depth_design import Config
    >>> v, w = draw_noise(Config())
    >>> v.shape, w.shape, float(abs(w).max())
    ((4001, 3), (4001, 4), 0.0)
    """
    rng = np.random.default_rng(config.sensor.seed)
    v = draw_measurement_noise(config, rng)
    w = rng.standard_normal((config.n_steps, 4)) * np.asarray(config.scenario.process_noise_std)
    return v, w


def _check_noise(noise: np.ndarray, n: int, width: int = 3, name: str = "noise") -> np.ndarray:
    arr = np.asarray(noise, dtype=float)
    if arr.shape != (n, width):
        raise ConfigError(
            f"{name} must be an array of shape ({n}, {width}); got shape {arr.shape}"
        )
    return arr


@checked(
    config=_CONFIG,
    noise=Optional(Array((None, 3), finite=False)),
    process_noise=Optional(Array((None, 4))),
    controller=Optional(InstanceOf(ct.InputOutputSystem, "a control.InputOutputSystem")),
    plant=Optional(InstanceOf(DiscreteModel, "a DiscreteModel")),
)
def simulate(
    config: Config,
    *,
    noise: np.ndarray | None = None,
    process_noise: np.ndarray | None = None,
    controller: ct.InputOutputSystem | None = None,
    plant: DiscreteModel | None = None,
) -> SimulationResult:
    """Run the closed loop of ``config`` over its scenario.

    Parameters
    ----------
    config : Config
        Vehicle, controller, filter, sensors and scenario.
    noise : ndarray, shape (n_steps, 3), optional
        Measurement noise to use instead of drawing it from the seed.
    process_noise : ndarray, shape (n_steps, 4), optional
        Process noise ``w_k`` added to ``x_{k+1}``, instead of drawing it from the seed.
    controller : control.InputOutputSystem, optional
        A discrete controller (``dt = ts``) to use instead of
        :func:`~depth_design.controller.build_controller`'s: its inputs
        are any of ``z_ref, z, theta, q`` (fed back as ``controller.feedback``
        says) and ``delta_act`` (the filter's estimate; the true angle under
        ``"truth"``), and it has an output ``delta_cmd`` (and, optionally, ``u``,
        the command before saturation).
    plant : DiscreteModel, optional
        The true plant; default the scenario's discretisation of ``config.vehicle``.

    Returns
    -------
    SimulationResult
    """
    warn_design(config)  # stated warnings: coarse Euler sampling, unstable loop, model mismatch
    signals = scenario_signals(config.scenario)
    n = config.n_steps
    plant = plant or plant_model(config)
    if noise is None or process_noise is None:
        v_seed, w_seed = draw_noise(config)
    v = v_seed if noise is None else _check_noise(noise, n)
    w = w_seed if process_noise is None else _check_noise(process_noise, n, 4, "process_noise")
    kf = kalman_filter(config, filter_model(config))
    ctrl = controller if controller is not None else build_controller(config)
    out_labels = list(ctrl.output_labels)
    i_cmd = out_labels.index("delta_cmd")
    i_u = out_labels.index("u") if "u" in out_labels else i_cmd
    feedback = config.controller.feedback
    C = plant.C
    plan = fault_plan(config)
    status = np.zeros(n, dtype=np.int8)
    nonfinite = np.zeros(n, dtype=bool)
    reacquired = np.zeros(n, dtype=bool)
    rejections = 0  # consecutive rejections by the NIS gate
    max_rejections = plan.gate_max_rejections
    last: np.ndarray | None = None  # last finite measurement delivered
    # Fed back under feedback = "measurement" while y_k is missing: the last finite
    # measurement, or the filter's prior before the first one.
    y_held = C @ np.asarray(config.kalman.x0, dtype=float)

    x = np.array(config.scenario.x0, dtype=float)
    xc = initial_state(ctrl)
    X = np.empty((n, 4))
    Y = np.empty((n, 3))
    XH = np.empty((n, 4))
    PD = np.empty((n, 4))
    R = np.empty((n, 3))
    NIS = np.empty(n)
    CMD = np.empty(n)
    U = np.empty(n)
    for k in range(n):
        t = signals.t[k]
        # 1. measure, through the sensor faults of the plan
        y = plan.measure(k, C @ x + v[k], last)
        # 2. filter update (filterpy, Joseph form) if y is finite and passes the gate
        force = max_rejections is not None and rejections >= max_rejections
        status[k], innovation, nis = update_filter(kf, y, plan.nis_gate, force=force)
        if status[k] == REJECTED:
            rejections += 1
        elif status[k] == UPDATED:
            reacquired[k] = force and plan.nis_gate is not None and not nis <= plan.nis_gate
            rejections = 0
        if np.all(np.isfinite(y)):
            last = y_held = y
        else:
            nonfinite[k] = not plan.dropout[k]
        x_hat = kf.x[:, 0]
        # 3. controller: fed-back signals chosen by `feedback`
        fb = {"estimate": x_hat[:3], "measurement": y_held, "truth": x[:3]}[feedback]
        available = {"z_ref": signals.z_ref[k], "z": fb[0], "theta": fb[1], "q": fb[2],
                     "delta_act": x[3] if feedback == "truth" else x_hat[3]}  # fmt: skip
        uc = np.array([available[name] for name in ctrl.input_labels])
        yc = ctrl.output(t, xc, uc)
        xc = ctrl.dynamics(t, xc, uc)
        delta_cmd = float(yc[i_cmd])
        X[k], Y[k], XH[k], PD[k] = x, y, x_hat, np.diag(kf.P)
        R[k], NIS[k] = innovation, nis
        CMD[k], U[k] = delta_cmd, float(yc[i_u])
        # 4. plant
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported just below
            x = plant.sys.dynamics(t, x, [delta_cmd, signals.w_z[k]]) + w[k]
        if not np.all(np.isfinite(x)):
            t_next = signals.t[k] + config.scenario.ts
            raise SimulationDivergedError(
                f"the simulated state is not finite at t = {t_next:g} s "
                "(the closed loop diverged beyond the floating-point range)"
            )
        # 5. filter predict
        kf.predict(u=np.array([[delta_cmd]]))
    return SimulationResult(
        config=config,
        signals=signals,
        x=X,
        y=Y,
        x_hat=XH,
        P_diag=PD,
        innovation=R,
        nis=NIS,
        delta_cmd=CMD,
        u_unsat=U,
        saturated=CMD != U,
        fault_log=FaultLog(plan=plan, status=status, nonfinite=nonfinite, reacquired=reacquired),
    )
