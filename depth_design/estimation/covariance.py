"""The Kalman filter's covariance recursion over a stack of filters, and its health.

A linear filter's covariance does not depend on the measured values, only on
which steps were updated, so the covariance of a million steps, or of many
filters at once, can be run without the measurements. :func:`covariance_run`
applies, to ``B`` filters at once, exactly the arithmetic of filterpy's
``KalmanFilter.update`` (Joseph form) and ``predict`` with the measurement
matrix ``C`` of eq. (6):

``S = C P Cᵀ + R``, ``K = P Cᵀ S⁻¹``, ``P ← (I − K C) P (I − K C)ᵀ + K R Kᵀ``
(on an updated step), then ``P ← F P Fᵀ + Q``.

It exists because filterpy steps one filter at a time at about 50 µs per step
in Python, which makes a 10⁶-step check of many filters take minutes; numpy
over the stack costs the same per step for one filter or for ten.
A step that is not updated (a dropout) keeps ``P`` exactly: ``K = 0`` makes the
Joseph form the identity.

Every ``check_every`` steps the run records the smallest eigenvalue of each
``P`` relative to its largest, and the largest asymmetry ``|P − Pᵀ|`` relative to
``max |P|``.

Examples
--------
>>> import numpy as np
>>> from depth_design.estimation.kalman import Kalman, kalman_filter
>>> from depth_design.model.discretization import discretize
>>> from depth_design.model.vehicle import Vehicle, vehicle_ss
>>> kf = kalman_filter(Kalman(), discretize(vehicle_ss(Vehicle()), 0.02, "euler"))
>>> run = covariance_run(kf.F, kf.Q, kf.R, kf.P, np.ones((1000, 1), dtype=bool))
>>> run.steps, bool(run.positive_definite[0]), bool(run.max_asymmetry[0] < 1e-12)
(1000, True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import ConfigError
from ..core.validation import Array, Covariance, IntInterval, checked

__all__ = ["CovarianceRun", "covariance_run"]


@dataclass(frozen=True)
class CovarianceRun:
    """The covariance of ``B`` filters after ``steps`` steps, and what was seen on the way.

    Attributes
    ----------
    P : ndarray, shape (B, 4, 4)
        Final covariance (after the last predict).
    steps : int
        Number of steps run.
    checks : int
        Number of times the covariance was checked.
    min_relative_eigenvalue : ndarray, shape (B,)
        Smallest ``λ_min(P)/λ_max(P)`` seen at the checks.
    max_asymmetry : ndarray, shape (B,)
        Largest ``max|P − Pᵀ| / max|P|`` seen at the checks.
    finite : ndarray of bool, shape (B,)
        Whether every checked ``P`` was finite.
    """

    P: np.ndarray
    steps: int
    checks: int
    min_relative_eigenvalue: np.ndarray
    max_asymmetry: np.ndarray
    finite: np.ndarray

    @property
    def positive_definite(self) -> np.ndarray:
        """Per filter: finite and every checked ``P`` had a positive smallest eigenvalue."""
        return self.finite & (self.min_relative_eigenvalue > 0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "checks": self.checks,
            "min_relative_eigenvalue": self.min_relative_eigenvalue.tolist(),
            "max_asymmetry": self.max_asymmetry.tolist(),
            "positive_definite": self.positive_definite.tolist(),
        }


def _stack(name: str, a: np.ndarray, shape: tuple[int, int], b: int) -> np.ndarray:
    if a.shape == shape:
        a = np.broadcast_to(a, (b, *shape))
    if a.shape != (b, *shape):
        raise ConfigError(
            f"covariance_run: {name} must have shape {shape} or ({b}, {shape[0]}, {shape[1]}); "
            f"got {a.shape}"
        )
    return np.ascontiguousarray(a)


_MATRIX = Array((None, None), stack=True)


@checked(
    F=_MATRIX,
    Q=_MATRIX,
    R=_MATRIX,
    P0=_MATRIX,
    updates=Array((None, None), finite=False),
    check_every=IntInterval(1, None),
)
def covariance_run(
    F: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P0: np.ndarray,
    updates: np.ndarray,
    check_every: int = 100,
) -> CovarianceRun:
    """Run the covariance recursion of ``B`` filters over ``n`` steps.

    Parameters
    ----------
    F, Q : ndarray, shape (4, 4) or (B, 4, 4)
        Transition matrix of the filter's model and process-noise covariance.
    R : ndarray, shape (3, 3) or (B, 3, 3)
        Measurement-noise covariance.
    P0 : ndarray, shape (4, 4) or (B, 4, 4)
        Initial covariance (the prior at step 0).
    updates : ndarray of bool, shape (n, B)
        Whether filter ``b`` is updated at step ``k`` (False: prediction only).
    check_every : int
        Check symmetry and definiteness every this many steps (and at the end).

    Returns
    -------
    CovarianceRun

    Raises
    ------
    ConfigError
        On arrays of the wrong shapes, or covariances that are not symmetric positive
        semidefinite (``R``: definite).
    """
    n, b = updates.shape
    Fs = _stack("F", F, (4, 4), b)
    Qs = _stack("Q", Q, (4, 4), b)
    Rs = _stack("R", R, (3, 3), b)
    P = _stack("P0", P0, (4, 4), b).copy()
    for name, stack, constraint in (
        ("Q", Qs, Covariance(4, "semi")),
        ("R", Rs, Covariance(3)),
        ("P0", P, Covariance(4, "semi")),
    ):
        for i, matrix in enumerate(stack):
            constraint.check(f"covariance_run: {name}[{i}]", matrix)
    gain_on = updates.astype(bool)[:, :, None, None].astype(float)
    Ft = Fs.swapaxes(1, 2)
    IKH = np.broadcast_to(np.eye(4), (b, 4, 4)).copy()
    eye_cols = np.eye(4)[:, :3]
    min_rel = np.full(b, np.inf)
    asym = np.zeros(b)
    finite = np.ones(b, dtype=bool)
    checks = 0

    def check(P: np.ndarray) -> None:
        nonlocal checks
        checks += 1
        ok = np.all(np.isfinite(P), axis=(1, 2))
        finite[:] &= ok
        Pf = np.where(ok[:, None, None], P, np.eye(4))
        scale = np.max(np.abs(Pf), axis=(1, 2))
        asym[:] = np.maximum(asym, np.max(np.abs(Pf - Pf.swapaxes(1, 2)), axis=(1, 2)) / scale)
        # eigvalsh reads one triangle; the asymmetry is recorded separately above
        eig = np.linalg.eigvalsh(Pf)
        min_rel[:] = np.minimum(min_rel, eig[:, 0] / eig[:, -1])

    for k in range(n):
        # update (filterpy's KalmanFilter.update, Joseph form), C = [I 0] of eq. (6)
        S = P[:, :3, :3] + Rs
        K = P[:, :, :3] @ np.linalg.inv(S)
        K *= gain_on[k]  # no measurement: K = 0 and the Joseph form leaves P as it is
        IKH[:, :, :3] = eye_cols - K
        P = IKH @ P @ IKH.swapaxes(1, 2) + K @ Rs @ K.swapaxes(1, 2)
        # predict (filterpy's KalmanFilter.predict)
        P = Fs @ P @ Ft + Qs
        if (k + 1) % check_every == 0 or k == n - 1:
            check(P)
    return CovarianceRun(
        P=P,
        steps=n,
        checks=checks,
        min_relative_eigenvalue=min_rel,
        max_asymmetry=asym,
        finite=finite,
    )
