"""A Kalman filter's discrete model and settings, of any size: :class:`FilterModel`.

The batch engine's filter is, by default, the design model's: the vehicle of eq. (4)
with ``a2 = a2_est``, its 4 states, the 3 outputs of ``C = [I 0]`` (eq. 6) and the
``[kalman]`` diagonals. A :class:`FilterModel` gives it another model instead —
``x⁺ = F x + B δ_cmd``, ``y = H x`` with diagonal ``Q``, ``R`` and ``P0`` and a prior
mean ``x0`` — of ``n`` states and ``m`` outputs, measuring its first ``m`` states
(``H = [I 0]``). Its first states are the design model's, in their order
(``z, θ, q, δ_act``): the law is fed those, and a run's NEES compares those with the
truth's (the marginal covariance of those states); the states after them (a heave
velocity, say) are the filter's own.

Examples
--------
>>> import numpy as np
>>> F = np.eye(5)
>>> fm = FilterModel(F=F, B=np.ones(5), H=np.eye(3, 5), q_diag=np.full(5, 1e-4),
...                  r_diag=np.full(3, 1e-2), p0_diag=np.ones(5), x0=np.zeros(5))
>>> fm.n_states, fm.n_outputs, fm.kalman_row().shape
(5, 3, (13,))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import ConfigError

__all__ = ["FilterModel"]

#: The design model's states, those the truth plant's step returns and a filter's first
#: states must be (the law's fed-back signals and the NEES's states).
DESIGN_STATES = 4


@dataclass(frozen=True, eq=False)
class FilterModel:
    """A discrete Kalman filter's model and settings for the batch engine.

    Attributes
    ----------
    F : ndarray, shape (n, n)
        State matrix of the discrete model.
    B : ndarray, shape (n,)
        The command's column of its input matrix.
    H : ndarray, shape (m, n)
        Measurement matrix: ``[I 0]``, the first ``m`` states measured.
    q_diag, r_diag, p0_diag : ndarray, shapes (n,), (m,), (n,)
        Diagonals of ``Q``, ``R`` (in the measurements' units squared) and ``P0``, all > 0.
    x0 : ndarray, shape (n,)
        The prior mean at k = 0.
    """

    F: np.ndarray
    B: np.ndarray
    H: np.ndarray
    q_diag: np.ndarray
    r_diag: np.ndarray
    p0_diag: np.ndarray
    x0: np.ndarray

    def __post_init__(self) -> None:
        for name in ("F", "B", "H", "q_diag", "r_diag", "p0_diag", "x0"):
            a = np.array(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"FilterModel.{name} must be finite; got {a.tolist()}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        n = self.F.shape[0] if self.F.ndim == 2 else -1
        m = self.H.shape[0] if self.H.ndim == 2 else -1
        if n < DESIGN_STATES or self.F.shape != (n, n):
            raise ConfigError(
                f"FilterModel.F must be square with at least the design model's "
                f"{DESIGN_STATES} states; got shape {self.F.shape}"
            )
        if not (1 <= m <= n) or not np.array_equal(self.H, np.eye(m, n)):
            raise ConfigError(
                f"FilterModel.H must be [I 0] of shape (m, {n}), the first m states "
                f"measured; got {self.H.tolist()}"
            )
        for name, size in (("B", n), ("q_diag", n), ("r_diag", m), ("p0_diag", n), ("x0", n)):
            if getattr(self, name).shape != (size,):
                raise ConfigError(
                    f"FilterModel.{name} must have shape ({size},); got "
                    f"{getattr(self, name).shape}"
                )
        for name in ("q_diag", "r_diag", "p0_diag"):
            if np.any(getattr(self, name) <= 0):
                raise ConfigError(f"FilterModel.{name} must be > 0; got {getattr(self, name)}")

    @property
    def n_states(self) -> int:
        """The filter's states ``n``."""
        return int(self.F.shape[0])

    @property
    def n_outputs(self) -> int:
        """The filter's outputs ``m``."""
        return int(self.H.shape[0])

    def kalman_row(self) -> np.ndarray:
        """``q_diag``, ``r_diag`` and ``p0_diag`` in one row (the batch's ``kalman`` row)."""
        return np.concatenate([self.q_diag, self.r_diag, self.p0_diag])
