"""A box of uncertain parameters, and the loops of one fixed design on every plant in it.

:class:`UncertainBox` is ``--uncertain "a2=±20%,b1=±20%,tau_act=±30%,u0=±10%"``
(the syntax of ``montecarlo --vary``, :mod:`depth_design.core.ranges`) read
against a design: each parameter's nominal value and its interval. The
parameters are those of the **true** plant, ``[vehicle]``'s ``u0, a1, a2, b1,
tau_act``, and of the filter, ``a2_est`` (the restoring coefficient of the
filter's model). The controller and the filter are the design as built: the law
is not redesigned on the perturbed plant, and the filter keeps the nominal model
(but for ``a2_est``, which moves the filter's model and its steady-state gain).

Points of the box are given in normalised coordinates ``u ∈ [−1, 1]^d``, one
column per parameter in the box's order; ``scale`` multiplies every half-width
(the robust stability scale of :mod:`.worst_case` scales the box this way).

:func:`box_loops` composes the design's three loops (:data:`~depth_design.system.loops.LOOP_KEYS`)
on every plant of a set of points with numpy over a stack, by the formulas of
:mod:`depth_design.system.loop_matrices` (the discrete plant and the law, the
filtered controller, each broken at the plant input); the continuous loop is the
law's own continuous controller on the continuous plant (for a PID the error law
``C(s) = kp + ki/s + kd·s``, whose ``kd·s`` acts on ``ż = C_z A x``, the depth's
derivative, which the plant's command does not reach directly). At the nominal
point they are the loops :func:`~depth_design.system.loops.design_loops` builds
with python-control (the tests compare the frequency responses and poles).
:func:`box_margins` gives their stability and margins
(:func:`~.stacked_margins.stacked_margins`).

Examples
--------
>>> import numpy as np
>>> from depth_design.config import Config
>>> box = UncertainBox.parse("a2=±20%,u0=±10%", Config())
>>> box.names, box.lower.tolist(), box.upper.tolist()
(('a2', 'u0'), [0.96, 9.0], [1.44, 11.0])
>>> box.absolute(np.array([[1.0, -1.0]])).tolist()
[[1.44, 9.0]]
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.config import Config
from ..control.base import STATE_LAW_INPUTS
from ..core.errors import ConfigError
from ..core.ranges import RangeItem, range_items
from ..estimation.kalman import steady_state_kalman_gain
from ..model.stacked import VEHICLE_FIELDS, discretize_stack, vehicle_matrices, vehicle_params
from ..model.vehicle import Vehicle
from ..system.loop_matrices import _filtered_controller, _realisation, broken_at_input
from ..system.loops import LOOP_KEYS, _checked_law
from ..system.models import LoopModels, as_models, filter_model
from .frequency import POINTS_PER_DECADE
from .stacked_margins import StackedMargins, stacked_margins

__all__ = [
    "UNCERTAIN_FIELDS",
    "LoopStack",
    "UncertainBox",
    "box_loops",
    "box_margins",
]

#: The parameters a box may hold: the true plant's, then the filter's model's.
UNCERTAIN_FIELDS = (*VEHICLE_FIELDS, "a2_est")

_FILTER_FIELDS = ("a2_est",)


@dataclass(frozen=True)
class UncertainBox:
    """The uncertain parameters of a design and their intervals.

    Attributes
    ----------
    items : tuple of RangeItem
        The parameters as written (``a2=±20%``), in order.
    nominal : ndarray, shape (d,)
        Their nominal values (the design's).
    lower, upper : ndarray, shape (d,)
        The box's ends at scale 1.
    limit_scale : float
        The largest scale of the box whose every parameter stays valid (``u0``,
        ``tau_act`` > 0); ``inf`` when no parameter bounds it.
    limit_reason : str
        Which parameter sets :attr:`limit_scale` (``"tau_act > 0"``), or ``""``.
    """

    items: tuple[RangeItem, ...]
    nominal: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    limit_scale: float
    limit_reason: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.items)

    @property
    def dim(self) -> int:
        return len(self.items)

    def describe(self) -> str:
        """The box as written: ``a2=±20%,u0=±10%``."""
        return ",".join(i.describe() for i in self.items)

    @classmethod
    def parse(cls, spec: str | Sequence[RangeItem], config: Config) -> UncertainBox:
        """The box ``spec`` (``"a2=±20%,b1=±0.5"``) around ``config``'s values.

        Raises
        ------
        ConfigError
            Naming the item, on a malformed item, a repeat, a zero width, an unknown
            parameter (the allowed ones listed), or an interval the parameter does not
            allow (``tau_act`` must stay > 0), or an empty box.
        """
        items = range_items(spec, "--uncertain") if isinstance(spec, str) else tuple(spec)
        if not items:
            raise ConfigError(
                "--uncertain must name at least one parameter, e.g. 'a2=±20%'; allowed: "
                + ", ".join(UNCERTAIN_FIELDS)
            )
        nominal, lower, upper = [], [], []
        limit, reason = math.inf, ""
        for item in items:
            if item.name not in UNCERTAIN_FIELDS:
                raise ConfigError(
                    f"--uncertain item {item.text or item.describe()!r} names an unknown "
                    f"parameter {item.name!r}; allowed: {', '.join(UNCERTAIN_FIELDS)}"
                )
            nom = _nominal(item.name, config)
            lo, hi = item.bounds(nom)
            constraint = _constraint(item.name)
            for end in (lo, hi):
                if not constraint.contains(end):
                    raise ConfigError(
                        f"--uncertain item {item.text or item.describe()!r} reaches "
                        f"{item.name} = {end:g}, outside {constraint.describe()}"
                    )
            # the scale at which the interval reaches the constraint's end (u0, tau_act > 0)
            low_end = getattr(constraint, "lo", None)
            if low_end is not None and math.isfinite(low_end) and nom - lo > 0:
                s = (nom - low_end) / (nom - lo)
                if s < limit:
                    limit, reason = s, f"{item.name} > {low_end:g}"
            nominal.append(nom)
            lower.append(lo)
            upper.append(hi)
        return cls(items, np.array(nominal), np.array(lower), np.array(upper), limit, reason)

    def absolute(self, u: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """The parameters' values ``(N, d)`` at the normalised points ``u`` (N, d)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        half = 0.5 * (self.upper - self.lower)
        return self.nominal + scale * half * u

    def parameters(self, u: np.ndarray, scale: float = 1.0) -> dict[str, float]:
        """One point's values by name (absolute)."""
        values = self.absolute(np.asarray(u, dtype=float)[None, :], scale)[0]
        return {n: float(v) for n, v in zip(self.names, values, strict=True)}

    def vertices(self) -> np.ndarray:
        """The ``2^d`` corners of the box, normalised, ``(2^d, d)``.

        Examples
        --------
        >>> box = UncertainBox.parse("a2=±20%,u0=±10%", Config())
        >>> box.vertices().tolist()
        [[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]
        """
        grids = np.meshgrid(*([np.array([-1.0, 1.0])] * self.dim), indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)

    def sample(self, n: int, seed: int) -> np.ndarray:
        """``n`` points drawn uniformly from the box (normalised), seeded."""
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        return rng.uniform(-1.0, 1.0, (n, self.dim))

    def to_dict(self) -> dict[str, Any]:
        return {
            "spec": self.describe(),
            "parameters": {
                n: {"nominal": float(v), "lower": float(lo), "upper": float(hi)}
                for n, v, lo, hi in zip(self.names, self.nominal, self.lower, self.upper,
                                        strict=True)
            },
            "limit_scale": None if math.isinf(self.limit_scale) else float(self.limit_scale),
        }  # fmt: skip


def _nominal(name: str, config: Config) -> float:
    if name == "a2_est":
        return float(config.a2_est)
    return float(getattr(config.vehicle, name))


def _constraint(name: str) -> Any:
    field_name = "a2" if name == "a2_est" else name  # a2_est: any real, as a2
    return next(f for f in dataclasses.fields(Vehicle) if f.name == field_name).metadata[
        "constraint"
    ]


@dataclass(frozen=True, eq=False)
class LoopStack:
    """N SISO loops of one order: ``A`` (N, n, n), ``B`` (N, n, 1), ``C`` (N, 1, n),
    ``D`` (N, 1, 1); ``dt`` the sampling time of discrete loops, ``None`` continuous."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None

    def margins(
        self, *, disk: bool = True, points_per_decade: int | None = None
    ) -> StackedMargins:
        ppd = POINTS_PER_DECADE if points_per_decade is None else points_per_decade
        return stacked_margins(
            self.A, self.B, self.C, self.D, self.dt, points_per_decade=ppd, disk=disk
        )

    def poles(self) -> np.ndarray:
        """Closed-loop poles ``(N, n)`` of ``feedback(L, 1)``."""
        Acl = self.A - self.B @ self.C / (1.0 + self.D)
        return np.linalg.eigvals(Acl)

    def stability_index(self) -> np.ndarray:
        """Largest ``Re p`` (continuous) or ``|p| − 1`` (discrete) of each closed loop:
        < 0 when stable."""
        p = self.poles()
        return p.real.max(axis=1) if self.dt is None else np.abs(p).max(axis=1) - 1.0


def box_loops(
    design: Config | LoopModels,
    box: UncertainBox,
    u: np.ndarray,
    scale: float = 1.0,
    loops: Sequence[str] = LOOP_KEYS,
) -> dict[str, LoopStack]:
    """The design's loops on the plants at the normalised points ``u`` (N, d) of ``box``.

    Parameters
    ----------
    design : Config or LoopModels
        The design, held fixed (its law and filter as built).
    box : UncertainBox
        The uncertain parameters.
    u : ndarray, shape (N, d)
        Points of the box, normalised (``[−1, 1]`` at scale 1).
    scale : float
        Multiplies every half-width.
    loops : sequence of str
        Which of :data:`~depth_design.system.loops.LOOP_KEYS` to build.

    Returns
    -------
    dict of str to LoopStack

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.config import Config
    >>> from depth_design.system.loops import design_loops
    >>> box = UncertainBox.parse("b1=±20%", Config())
    >>> stacks = box_loops(Config(), box, np.zeros((1, 1)))
    >>> s = 0.4j
    >>> L = stacks["continuous"]
    >>> x = np.linalg.solve(s * np.eye(L.A.shape[1]) - L.A[0], L.B[0])
    >>> bool(np.isclose((L.C[0] @ x)[0, 0], design_loops(Config())["continuous"](s)))
    True
    """
    m = as_models(design)
    unknown = [k for k in loops if k not in LOOP_KEYS]
    if unknown:
        raise ConfigError(f"loops must be among {', '.join(LOOP_KEYS)}; got {unknown[0]!r}")
    values = box.absolute(u, scale)
    N = values.shape[0]
    vehicles = np.tile(vehicle_params(m.config.vehicle), (N, 1))
    a2_est = np.full(N, float(m.config.a2_est))
    for j, name in enumerate(box.names):
        if name in _FILTER_FIELDS:
            a2_est = values[:, j]
        else:
            vehicles[:, VEHICLE_FIELDS.index(name)] = values[:, j]
    A, B = vehicle_matrices(vehicles)
    Bu = B[:, :, :1]
    out: dict[str, LoopStack] = {}
    if "continuous" in loops:
        out["continuous"] = _continuous(m, A, Bu)
    if "discrete" in loops or "estimator_loop" in loops:
        law = _checked_law(m)
        uses_act = list(law.input_labels) == STATE_LAW_INPUTS
        Ak, Bk, Ck, Dk = (np.asarray(v, dtype=float) for v in (law.A, law.B, law.C, law.D))
        Bkv, Dkv = Bk[:, 1:], Dk[:, 1:]
        method = m.plant_model.method
        plant_meas = _discrete_plant(A, Bu, m.ts, method, m)
        # a law fed the whole state (the LQI) sees the same discrete plant through C = I
        N = A.shape[0]
        plant_law = (
            (*plant_meas[:2], np.broadcast_to(np.eye(4), (N, 4, 4)), np.zeros((N, 4, 1)))
            if uses_act
            else plant_meas
        )
        discrete = _broken(Ak, Bkv, Ck, Dkv, plant_law, m.ts)
        if "discrete" in loops:
            out["discrete"] = discrete
        if "estimator_loop" in loops:
            feedback = m.config.controller.feedback
            if feedback == "truth" or (feedback == "measurement" and not uses_act):
                out["estimator_loop"] = discrete
            else:
                K = _filtered_controllers(m, a2_est, Ak, Bkv, Ck, Dkv, uses_act, feedback)
                out["estimator_loop"] = _broken(K[0], K[1], K[2], K[3], plant_meas, m.ts)
    return {k: out[k] for k in LOOP_KEYS if k in out}


def box_margins(
    design: Config | LoopModels,
    box: UncertainBox,
    u: np.ndarray,
    scale: float = 1.0,
    loops: Sequence[str] = LOOP_KEYS,
    *,
    points_per_decade: int | None = None,
) -> dict[str, StackedMargins]:
    """Stability and margins (disk margin included) of :func:`box_loops`' loops.

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.config import Config
    >>> from depth_design.analysis.summary import design_margins
    >>> box = UncertainBox.parse("b1=±20%", Config())
    >>> m = box_margins(Config(), box, np.zeros((1, 1)))["discrete"]
    >>> bool(np.isclose(m.gm_db[0], design_margins(Config())["discrete"].gm_db, rtol=1e-9))
    True
    """
    stacks = box_loops(design, box, u, scale, loops)
    return {k: s.margins(points_per_decade=points_per_decade) for k, s in stacks.items()}


# ----------------------------------------------------------------------------- the pieces


def _broken(
    Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray, Dk: np.ndarray,
    plant: tuple[np.ndarray, ...], ts: float | None,
) -> LoopStack:  # fmt: skip
    """``L = −K·P`` over a stack (:func:`~depth_design.system.loop_matrices.broken_at_input`);
    the controller's arrays may be one controller's or a stack's."""
    return LoopStack(*broken_at_input(Ak, Bk, Ck, Dk, *plant), ts)


def _continuous(m: LoopModels, A: np.ndarray, Bu: np.ndarray) -> LoopStack:
    """The law's continuous controller on each continuous plant (see the module notes)."""
    N = A.shape[0]
    Cy = np.asarray(m.plant_ss.C, dtype=float)  # [z, θ, q] of the state
    kind, parts = _continuous_law(m)
    if kind == "error":  # a SISO law on the depth error: L = C(s)·G(s)
        q1, Ac, Bc, Cc, Dc = parts
        Cz = Cy[:1]  # the depth
        nc = Ac.shape[0]
        out_A = np.zeros((N, 4 + nc, 4 + nc))
        out_A[:, :4, :4] = A
        out_A[:, 4:, :4] = Bc @ Cz
        out_A[:, 4:, 4:] = Ac
        B = np.concatenate([Bu, np.zeros((N, nc, 1))], axis=1)
        C = np.concatenate([Dc @ Cz + q1 * (Cz @ A), np.broadcast_to(Cc, (N, 1, nc))], axis=2)
        D = q1 * (Cz @ Bu)
        return LoopStack(out_A, B, C, D, None)
    Ak, Bk, Ck, Dk = parts
    if Bk.shape[1] == 4:  # the whole state is fed back
        Cp, Dp = np.eye(4), np.zeros((4, 1))
    else:
        Cp, Dp = Cy, np.zeros((3, 1))
    plant = (A, Bu, np.broadcast_to(Cp, (N, *Cp.shape)), np.broadcast_to(Dp, (N, *Dp.shape)))
    return _broken(Ak, Bk, Ck, Dk, plant, None)


def _continuous_law(m: LoopModels) -> tuple[str, tuple[Any, ...]]:
    """The law's continuous controller as arrays, built once per design and kept: for a
    law on the depth error ``C(s) = q1·s + P(s)`` (``P`` proper, realised), else the
    matrices of its ``continuous_feedback``."""
    key = "box:continuous_law"
    if key in m.cache:
        return m.cache[key]
    law = m.law
    error_law = law.error_law()
    if error_law is not None:
        C_tf = error_law[0]
        num = np.atleast_1d(np.asarray(C_tf.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(C_tf.den[0][0], dtype=float))
        q, r = np.polydiv(num, den)
        if q.size > 2:
            raise ConfigError(
                f"the continuous law of controller.structure = {m.config.controller.structure!r}"
                " has a numerator of degree > denominator + 1: the loop is improper"
            )
        q1 = float(q[0]) if q.size == 2 else 0.0
        proper = np.asarray(np.polyadd(float(q[-1]) * den, r), dtype=float)
        out: tuple[str, tuple[Any, ...]] = ("error", (q1, *_realisation(proper, den)))
    else:
        feedback = getattr(law, "continuous_feedback", None)
        if feedback is None:
            raise ConfigError(
                f"controller.structure = {m.config.controller.structure!r} has no continuous "
                "law (error_law or continuous_feedback) to analyse over a parameter box"
            )
        K = feedback()
        out = ("state", tuple(np.asarray(v, dtype=float) for v in (K.A, K.B, K.C, K.D)))
    m.cache[key] = out
    return out


def _discrete_plant(
    A: np.ndarray, Bu: np.ndarray, ts: float, method: str, m: LoopModels
) -> tuple[np.ndarray, ...]:
    """The discrete plants from ``delta_cmd`` to ``[z, θ, q]``, discretised as
    :func:`control.c2d` does (:func:`~depth_design.model.stacked.discretize_stack`; Euler
    and ZOH, the scenario's methods, keep ``C`` and ``D``)."""
    N = A.shape[0]
    Ad, Bd = discretize_stack(A, Bu, ts, method)
    Cy = np.asarray(m.plant_ss.C, dtype=float)
    return Ad, Bd, np.broadcast_to(Cy, (N, 3, 4)), np.zeros((N, 3, 1))


def _filtered_controllers(
    m: LoopModels, a2_est: np.ndarray, Ak: np.ndarray, Bkv: np.ndarray, Ck: np.ndarray,
    Dkv: np.ndarray, uses_act: bool, feedback: str,
) -> tuple[np.ndarray, ...]:  # fmt: skip
    """The filtered controller, one per distinct ``a2_est`` (the nominal one when all are)."""
    values, inverse = np.unique(a2_est, return_inverse=True)
    parts = []
    for v in values:
        if v == m.config.a2_est:  # the design's own filter: built once and kept
            key = "box:filtered_controller"
            if key not in m.cache:
                m.cache[key] = _filtered_controller(m, Ak, Bkv, Ck, Dkv, uses_act, feedback)
            parts.append(m.cache[key])
            continue
        config = m.config.with_(kalman=dataclasses.replace(m.config.kalman, a2_est=float(v)))
        model = filter_model(config, m.plant_model.method)
        gain, _ = steady_state_kalman_gain(config.kalman, model)
        parts.append(_filtered_controller(m, Ak, Bkv, Ck, Dkv, uses_act, feedback, model, gain))
    stacked = [np.stack([p[i] for p in parts]) for i in range(4)]
    return tuple(s[inverse.reshape(-1)] for s in stacked)
