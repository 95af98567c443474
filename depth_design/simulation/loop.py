"""The closed loop: plant, sensors, Kalman filter and controller over a scenario.

This is the reference implementation, written with the field's libraries: the
plant is the truth plant of the design's models (by default the discrete
:class:`control.StateSpace` of :mod:`~depth_design.model.discretization`,
:class:`~depth_design.model.plant.LinearPlant`), the controller the
python-control interconnection its structure builds (:mod:`depth_design.control`),
the filter filterpy's ``KalmanFilter``. Every model comes from the design's
:class:`~depth_design.system.models.LoopModels`, built once. Within step ``k``
(``t_k = k·ts``), in this order:

1. ``y_k = C x_k + v_k``, ``v_k ~ N(0, diag(noise_std²))``, through the sensor
   faults of ``[faults]`` (:meth:`~depth_design.model.faults.FaultPlan.measure`: a
   dropout gives NaN, a stuck sensor repeats its last reading, an outlier adds
   a spike);
2. filter update with ``y_k`` (the prior at k = 0 is ``x0``, ``diag(p0_diag)``)
   when it is finite and passes the NIS gate (or the gate has rejected
   ``gate_max_rejections`` in a row), else prediction only
   (:func:`~depth_design.estimation.kalman.update_filter`);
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
(always drawn, so the measurement noise of a seed does not depend on it;
:func:`~depth_design.model.sensors.draw_noise`).

Examples
--------
>>> from depth_design.config import Config
>>> cfg = Config().with_(scenario={"duration": 1.0, "steps": [[0.2, 1.0]], "disturbance": []})
>>> result = simulate(cfg)
>>> result.t.shape, result.x.shape
((51,), (51, 4))
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..config.config import Config
from ..control.base import initial_state
from ..core.errors import ConfigError, SimulationDivergedError
from ..core.validation import Array, InstanceOf, Optional, checked
from ..estimation.kalman import kalman_filter, update_filter
from ..model.discretization import DiscreteModel
from ..model.faults import REJECTED, UPDATED, FaultLog, fault_plan
from ..model.plant import LinearPlant, Plant
from ..model.sensors import draw_noise
from ..system.models import LoopModels, as_models
from ..system.warnings import warn_design
from .result import SimulationResult

__all__ = ["simulate"]

_DESIGN = InstanceOf((Config, LoopModels), "a Config or LoopModels")


def _check_noise(noise: np.ndarray, n: int, width: int = 3, name: str = "noise") -> np.ndarray:
    arr = np.asarray(noise, dtype=float)
    if arr.shape != (n, width):
        raise ConfigError(
            f"{name} must be an array of shape ({n}, {width}); got shape {arr.shape}"
        )
    return arr


@checked(
    design=_DESIGN,
    noise=Optional(Array((None, 3), finite=False)),
    process_noise=Optional(Array((None, 4))),
    controller=Optional(InstanceOf(ct.InputOutputSystem, "a control.InputOutputSystem")),
    plant=Optional(InstanceOf((Plant, DiscreteModel), "a Plant or DiscreteModel")),
)
def simulate(
    design: Config | LoopModels,
    *,
    noise: np.ndarray | None = None,
    process_noise: np.ndarray | None = None,
    controller: ct.InputOutputSystem | None = None,
    plant: Plant | DiscreteModel | None = None,
) -> SimulationResult:
    """Run the closed loop of a design over its scenario.

    Parameters
    ----------
    design : Config or LoopModels
        Vehicle, controller, filter, sensors and scenario (a configuration's models
        are built once, here).
    noise : ndarray, shape (n_steps, 3), optional
        Measurement noise to use instead of drawing it from the seed.
    process_noise : ndarray, shape (n_steps, 4), optional
        Process noise ``w_k`` added to ``x_{k+1}``, instead of drawing it from the seed.
    controller : control.InputOutputSystem, optional
        A discrete controller (``dt = ts``) to use instead of the design's own: its
        inputs are any of ``z_ref, z, theta, q`` (fed back as ``controller.feedback``
        says) and ``delta_act`` (the filter's estimate; the true angle under
        ``"truth"``), and it has an output ``delta_cmd`` (and, optionally, ``u``,
        the command before saturation).
    plant : Plant or DiscreteModel, optional
        The truth plant (:mod:`depth_design.model.plant`; a discretised linear model is
        wrapped in :class:`~depth_design.model.plant.LinearPlant`); default the design's.

    Returns
    -------
    SimulationResult
    """
    m = as_models(design)
    config = m.config
    warn_design(m)  # stated warnings: coarse Euler sampling, unstable loop, model mismatch
    signals = m.signals
    n = config.n_steps
    if plant is None:
        truth: Plant = m.plant
    elif isinstance(plant, DiscreteModel):
        truth = LinearPlant(plant)
    else:
        truth = plant
    if noise is None or process_noise is None:
        v_seed, w_seed = draw_noise(config.sensor, config.scenario)
    v = v_seed if noise is None else _check_noise(noise, n)
    w = w_seed if process_noise is None else _check_noise(process_noise, n, 4, "process_noise")
    kf = kalman_filter(config.kalman, m.filter_model)
    ctrl = controller if controller is not None else m.controller()
    out_labels = list(ctrl.output_labels)
    i_cmd = out_labels.index("delta_cmd")
    i_u = out_labels.index("u") if "u" in out_labels else i_cmd
    feedback = config.controller.feedback
    plan = fault_plan(config.faults, config.scenario, config.sensor.seed)
    status = np.zeros(n, dtype=np.int8)
    nonfinite = np.zeros(n, dtype=bool)
    reacquired = np.zeros(n, dtype=bool)
    rejections = 0  # consecutive rejections by the NIS gate
    max_rejections = plan.gate_max_rejections
    last: np.ndarray | None = None  # last finite measurement delivered
    # Fed back under feedback = "measurement" while y_k is missing: the last finite
    # measurement, or the filter's prior before the first one.
    y_held = m.filter_model.C @ np.asarray(config.kalman.x0, dtype=float)

    x = truth.initial_state(np.array(config.scenario.x0, dtype=float))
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
        xd = truth.design_state(x)  # [z, θ, q, δ_act] in the design model's convention
        # 1. measure, through the sensor faults of the plan
        y = plan.measure(k, truth.measure(x) + v[k], last)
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
        fb = {"estimate": x_hat[:3], "measurement": y_held, "truth": xd[:3]}[feedback]
        available = {"z_ref": signals.z_ref[k], "z": fb[0], "theta": fb[1], "q": fb[2],
                     "delta_act": xd[3] if feedback == "truth" else x_hat[3]}  # fmt: skip
        uc = np.array([available[name] for name in ctrl.input_labels])
        yc = ctrl.output(t, xc, uc)
        xc = ctrl.dynamics(t, xc, uc)
        delta_cmd = float(yc[i_cmd])
        X[k], Y[k], XH[k], PD[k] = xd, y, x_hat, np.diag(kf.P)
        R[k], NIS[k] = innovation, nis
        CMD[k], U[k] = delta_cmd, float(yc[i_u])
        # 4. plant
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported just below
            x = truth.perturb(truth.step(t, x, delta_cmd, signals.w_z[k]), w[k])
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
        models=m,
    )
