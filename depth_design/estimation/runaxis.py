"""Small matrix algebra over the run axis: the batch engine's 3×3 inverses, 4×4 NEES, Joseph form.

The batch engine holds B runs side by side with the runs on the **last** axis
(``(3, 3, B)``, ``(4, 4, B)``), so that each operation is a handful of numpy
calls over B-long rows. :func:`numpy.linalg.inv` and
:func:`numpy.linalg.cholesky` take the matrices on the leading axes and call
LAPACK once per small matrix (about 1.1 ms for 1,000 3×3 inverses, most of a
faulty step); the products written out here over B-long rows take a thirtieth
of that. :func:`joseph_update` is filterpy's Joseph-form covariance update
over a stack (matrices on the trailing axes), shared by the gain sequence and
the covariance runs.

Examples
--------
>>> import numpy as np
>>> S = np.stack([np.diag([1.0, 2.0, 4.0]), np.eye(3)], axis=-1)  # (3, 3, 2)
>>> np.round(inv3(S)[..., 0], 12).diagonal().tolist()
[1.0, 0.5, 0.25]
>>> P = np.stack([np.eye(4), 4 * np.eye(4)], axis=-1)
>>> nees4(P, np.ones((4, 2))).tolist()
[4.0, 1.0]
"""

from __future__ import annotations

import numpy as np

__all__ = ["inv3", "joseph_update", "nees4"]


def joseph_update(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """filterpy's Joseph-form update ``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` over a stack.

    ``P`` ``(..., n, n)``, ``K`` ``(..., n, m)``, ``H`` ``(m, n)``, ``R`` ``(..., m, m)``.
    A zero gain leaves ``P`` exactly as it is. Shared by the batch engine's
    gain sequence and its per-run covariances;
    :func:`~depth_design.estimation.covariance.covariance_run` writes the same
    product in place for ``C = [I 0]``, as its long runs need the speed.
    """
    I_KH = np.eye(P.shape[-1]) - K @ H
    return I_KH @ P @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)


def inv3(S: np.ndarray) -> np.ndarray:
    """Inverses of ``(3, 3, B)`` matrices (runs last), by the adjugate over the run axis.

    Written out because :func:`numpy.linalg.inv` calls LAPACK once per 3×3
    matrix (about 1.1 ms for 1,000 of them, most of a faulty step); these
    products over B-long rows take a thirtieth of that. The innovation
    covariances ``S = C P Cᵀ + R`` it inverts are positive definite.
    """
    (a, b, c), (d, e, f), (g, h, i) = S
    co = np.array(
        [
            [e * i - f * h, c * h - b * i, b * f - c * e],
            [f * g - d * i, a * i - c * g, c * d - a * f],
            [d * h - e * g, b * g - a * h, a * e - b * d],
        ]
    )
    return co / (a * co[0, 0] + b * co[1, 0] + c * co[2, 0])


def nees4(P: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``eᵀ P⁻¹ e`` for ``P`` ``(..., 4, 4, B)`` and ``e`` ``(..., 4, B)``, by Cholesky.

    Written out over the leading and run axes for the reason of :func:`inv3`:
    ``P = L Lᵀ``, ``L w = e``, ``eᵀ P⁻¹ e = wᵀ w``.
    """
    L = np.zeros_like(P)
    for j in range(4):
        d = P[..., j, j, :] - np.sum(L[..., j, :j, :] ** 2, axis=-2)
        L[..., j, j, :] = np.sqrt(d)
        for r in range(j + 1, 4):
            off = np.sum(L[..., r, :j, :] * L[..., j, :j, :], axis=-2)
            L[..., r, j, :] = (P[..., r, j, :] - off) / L[..., j, j, :]
    w = np.zeros_like(e)
    for r in range(4):
        off = np.sum(L[..., r, :r, :] * w[..., :r, :], axis=-2)
        w[..., r, :] = (e[..., r, :] - off) / L[..., r, r, :]
    return np.sum(w**2, axis=-2)
