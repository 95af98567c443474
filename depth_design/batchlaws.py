"""The cascade and LQI control laws of the batch engine, vectorised over its runs.

:func:`~depth_design.batch.simulate_batch` runs B closed loops side by side;
its PID is written inline in the step loop (it is the hot path of the Monte
Carlo campaigns). The two other structures of
:mod:`~depth_design.structures` are here, each holding the parameters and
states of B controllers as arrays over the runs (the runs on the last axis)
and stepping them as the python-control blocks of the reference loop do:

- :class:`ReferenceModels`: the shaped state reference of
  :func:`~depth_design.reference.reference_block` (pitch-form feedback with its
  pitch and command limits, the ``Δz_ref`` feed-forward primed at k = 1);
- :class:`CascadeLaw`: :func:`~depth_design.cascade.cascade_block` (outer depth PI
  with the pitch-command limit, inner pitch and rate loops, conditional integration);
- :class:`LqiLaw`: :func:`~depth_design.lqi.lqi_block` (state feedback on the error
  to the model, integral with anti-windup).

At step k :meth:`CascadeLaw.step` / :meth:`LqiLaw.step` take ``z_ref,k`` and
the fed-back signals, write the command before saturation ``u``, the saturated
command ``δ_cmd`` and whether it was clipped, and advance the states. Each
design's gains come from the same functions as the reference blocks'
(:func:`~depth_design.reference.pitch_form_gain`,
:func:`~depth_design.lqi.lqi_gain`), computed once per distinct design. The
batch engine's tests check both laws against :func:`~depth_design.loop.simulate`
to 1e-9.

Examples
--------
>>> import numpy as np
>>> from dataclasses import replace
>>> from depth_design import Config
>>> cfg = Config()
>>> cfg = replace(cfg, controller=replace(cfg.controller, structure="cascade"))
>>> A, Bv = np.eye(4), np.zeros(4)
>>> law = make_law([cfg, cfg], np.array([cfg.controller.u_limit] * 2), A, Bv)
>>> u, d, sat = np.empty(2), np.empty(2), np.empty(2, dtype=bool)
>>> law.step(0.0, np.zeros((3, 2)), u, d, sat)  # at rest on the reference: no command
>>> u.tolist(), bool(sat.any())
([0.0, 0.0], False)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import numpy as np

from .config import Config
from .errors import ConfigError

__all__ = ["CascadeLaw", "LqiLaw", "ReferenceModels", "make_law"]


def _per_design(
    designs: Sequence[Config], key: Callable[[Config], Hashable], value: Callable[[Config], Any]
) -> list[Any]:
    """``value(design)`` for every design, computed once per distinct ``key(design)``."""
    seen: dict[Hashable, Any] = {}
    return [seen[k] if (k := key(d)) in seen else seen.setdefault(k, value(d)) for d in designs]


def _model_key(d: Config) -> tuple[Any, ...]:
    """What the filter's model (and so the reference model and the LQI gain) depends on."""
    return (d.vehicle, d.a2_est, d.scenario.ts, d.scenario.discretization)


def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A x`` for ``A`` (4, 4) shared or (4, 4, B) per run, ``x`` (4, B)."""
    return A @ x if A.ndim == 2 else np.einsum("ijb,jb->ib", A, x)


class ReferenceModels:
    """The reference models of B designs (:func:`~depth_design.reference.reference_block`).

    Parameters
    ----------
    designs : sequence of Config
        One design per run (its ``[reference]``, vehicle speed and filter model).
    u_limit : ndarray, shape (B,)
        Each run's rudder limit [rad]; the model's command limit is
        ``reference.u_fraction`` of it.
    A, B : ndarray
        The filter's model, ``(4, 4)`` and ``(4,)`` shared or ``(4, 4, B)`` and
        ``(4, B)`` per run.
    """

    def __init__(
        self, designs: Sequence[Config], u_limit: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> None:
        from .reference import pitch_form_gain

        gains = _per_design(designs, lambda d: (_model_key(d), d.reference), pitch_form_gain)
        self.K = np.array([K for K, _ in gains]).T  # (4, B)
        self.kz = np.array([kz for _, kz in gains])
        self.theta_lim = np.array([math.radians(d.reference.theta_limit_deg) for d in designs])
        self.u_lim = np.array([d.reference.u_fraction for d in designs]) * u_limit
        self.ts_u0 = np.array([d.scenario.ts * d.vehicle.u0 for d in designs])
        self.A, self.B = A, B if B.ndim == 2 else B[:, None]
        self.x = np.zeros((4, len(designs)))
        self.u_m = np.zeros(len(designs))
        self.z_prev, self.primed = 0.0, 0.0

    def command(self, z_ref: float) -> np.ndarray:
        """``u_m,k`` of every run (the model's limited command)."""
        x, K = self.x, self.K
        theta_ff = self.primed * (z_ref - self.z_prev) / self.ts_u0
        theta_c = np.clip(theta_ff + self.kz * (z_ref - x[0]), -self.theta_lim, self.theta_lim)
        u = K[1] * (theta_c - x[1]) - K[2] * x[2] - K[3] * x[3]
        self.u_m = np.clip(u, -self.u_lim, self.u_lim)
        return self.u_m

    def update(self, z_ref: float) -> None:
        """``x_m,k+1 = A x_m,k + B u_m,k``."""
        self.x = _matvec(self.A, self.x) + self.B * self.u_m
        self.z_prev, self.primed = z_ref, 1.0


class _ModelFollowingLaw:
    """What the cascade and the LQI share: the reference model, the limit, the step order.

    Step k: the model's command ``u_m``; the law's command ``u`` from the model's
    state and the fed-back signals (:meth:`_command`); ``δ_cmd = clip(u, ±u_limit)``;
    the law's integral with its anti-windup (:meth:`_integrate`); the model's update.
    """

    def __init__(
        self, designs: Sequence[Config], u_limit: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> None:
        self.ref = ReferenceModels(designs, u_limit, A, B)
        self.ts = designs[0].scenario.ts
        self.lim = np.asarray(u_limit, dtype=float)

    def _command(self, u_m: np.ndarray, xm: np.ndarray, fb: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _integrate(self, xm: np.ndarray, fb: np.ndarray, sat: np.ndarray) -> None:
        raise NotImplementedError

    def step(
        self, z_ref: float, fb: np.ndarray, u: np.ndarray, d: np.ndarray, sat: np.ndarray
    ) -> None:
        """Step k: ``fb`` the fed-back signals, runs last; writes ``u``, ``δ_cmd`` and ``sat``."""
        u_m = self.ref.command(z_ref)
        xm = self.ref.x
        u[:] = self._command(u_m, xm, fb)
        np.clip(u, -self.lim, self.lim, out=d)
        np.not_equal(d, u, out=sat)
        self._integrate(xm, fb, sat)
        self.ref.update(z_ref)


class CascadeLaw(_ModelFollowingLaw):
    """The cascades of B designs (:func:`~depth_design.cascade.cascade_block`).

    Fed back: ``z, θ, q``.
    """

    def __init__(
        self, designs: Sequence[Config], u_limit: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> None:
        super().__init__(designs, u_limit, A, B)
        g = [d.cascade for d in designs]
        self.kz = np.array([c.kz for c in g])
        self.kiz = np.array([c.kiz for c in g])
        self.ktheta = np.array([c.ktheta for c in g])
        self.kq = np.array([c.kq for c in g])
        self.theta_lim = np.array([math.radians(c.theta_limit_deg) for c in g])
        self.integral = np.zeros(len(designs))
        self._e = np.zeros(len(designs))  # this step's depth error, for the integral
        self._theta_clipped = np.zeros(len(designs), dtype=bool)

    def _command(self, u_m: np.ndarray, xm: np.ndarray, fb: np.ndarray) -> np.ndarray:
        self._e = e = xm[0] - fb[0]
        raw = xm[1] + self.kz * e + self.kiz * (self.integral + e * self.ts)
        theta_c = np.clip(raw, -self.theta_lim, self.theta_lim)
        self._theta_clipped = raw - theta_c != 0.0
        return u_m + self.ktheta * (theta_c - fb[1]) + self.kq * (xm[2] - fb[2])

    def _integrate(self, xm: np.ndarray, fb: np.ndarray, sat: np.ndarray) -> None:
        # conditional integration: neither the pitch command nor the rudder clipped
        grown = self.integral + self._e * self.ts
        self.integral = np.where(self._theta_clipped | sat, self.integral, grown)


class LqiLaw(_ModelFollowingLaw):
    """The LQI of B designs (:func:`~depth_design.lqi.lqi_block`); feedback ``z, θ, q, δ_act``."""

    def __init__(
        self, designs: Sequence[Config], u_limit: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> None:
        from .lqi import lqi_gain

        super().__init__(designs, u_limit, A, B)
        K = np.array(_per_design(designs, lambda d: (_model_key(d), d.lqi), lqi_gain)).T
        self.Kx, self.Kxi = K[:4], K[4]  # (4, B), (B,)
        self.xi = np.zeros(len(designs))

    def _command(self, u_m: np.ndarray, xm: np.ndarray, fb: np.ndarray) -> np.ndarray:
        return u_m - np.einsum("ib,ib->b", self.Kx, fb[:4] - xm) - self.Kxi * self.xi

    def _integrate(self, xm: np.ndarray, fb: np.ndarray, sat: np.ndarray) -> None:
        self.xi = np.where(sat, self.xi, self.xi + self.ts * (xm[0] - fb[0]))


def make_law(
    designs: Sequence[Config], u_limit: np.ndarray, A: np.ndarray, B: np.ndarray
) -> CascadeLaw | LqiLaw:
    """The law of the designs' ``controller.structure`` (``"cascade"`` or ``"lqi"``).

    Parameters
    ----------
    designs : sequence of Config
        One design per run, all of one structure.
    u_limit : ndarray, shape (B,)
        Each run's rudder limit [rad].
    A, B : ndarray
        The filter's model shared (``(4, 4)``, ``(4,)``) or per run
        (``(4, 4, B)``, ``(4, B)``).
    """
    structures = {d.controller.structure for d in designs}
    if len(structures) != 1:
        raise ConfigError(
            f"a batch shares one controller.structure; got {', '.join(sorted(structures))}"
        )
    structure = structures.pop()
    if structure == "cascade":
        return CascadeLaw(designs, u_limit, A, B)
    if structure == "lqi":
        return LqiLaw(designs, u_limit, A, B)
    raise ConfigError(
        f"make_law: controller.structure must be 'cascade' or 'lqi'; got {structure!r}"
    )
