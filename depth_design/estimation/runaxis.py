"""Small matrix algebra of the batch engine: 3×3 inverses over the run axis, one run's NEES,
the Joseph form.

The batch engine holds B runs side by side with the runs on the **last** axis
(``(3, 3, B)``, ``(4, 4, B)``), so that each operation is a handful of numpy
calls over B-long rows. :func:`numpy.linalg.inv` and
:func:`numpy.linalg.cholesky` take the matrices on the leading axes and call
LAPACK once per small matrix (about 1.1 ms for 1,000 3×3 inverses, most of a
faulty step); the products written out here over B-long rows take a thirtieth
of that. :func:`joseph_update` is filterpy's Joseph-form covariance update
over a stack (matrices on the trailing axes), shared by the gain sequence and
the covariance runs. :func:`nees_cholesky` is one run's NEES, for the compiled loop.

Examples
--------
>>> import numpy as np
>>> S = np.stack([np.diag([1.0, 2.0, 4.0]), np.eye(3)], axis=-1)  # (3, 3, 2)
>>> np.round(inv3(S)[..., 0], 12).diagonal().tolist()
[1.0, 0.5, 0.25]
>>> P = np.diag([1.0, 4.0, 4.0, 4.0])[None, :, :, None]  # (1, 4, 4, 1): step 0, run 0
>>> float(nees_cholesky(P, 0, 0, 1.0, 2.0, 0.0, 0.0))
2.0
"""

from __future__ import annotations

import numpy as np

from ..core.compiled import compiled_helper

__all__ = ["inv3", "joseph_update", "nees_cholesky"]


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


@compiled_helper
def nees_cholesky(
    P: np.ndarray, j: int, b: int, e0: float, e1: float, e2: float, e3: float
) -> float:
    """``eᵀ P⁻¹ e`` of the 4×4 covariance ``P[j, :, :, b]`` by Cholesky: ``P = L Lᵀ``,
    ``L w = e``, ``eᵀ P⁻¹ e = wᵀ w`` (NaN when ``P`` is not positive definite). Written out
    in scalars, so that the compiled loop allocates nothing for it.

    Examples
    --------
    >>> import numpy as np
    >>> float(nees_cholesky((4 * np.eye(4))[None, :, :, None], 0, 0, 1.0, 1.0, 1.0, 1.0))
    1.0
    """
    p00, p10, p11 = P[j, 0, 0, b], P[j, 1, 0, b], P[j, 1, 1, b]
    p20, p21, p22 = P[j, 2, 0, b], P[j, 2, 1, b], P[j, 2, 2, b]
    p30, p31, p32, p33 = P[j, 3, 0, b], P[j, 3, 1, b], P[j, 3, 2, b], P[j, 3, 3, b]
    l00 = np.sqrt(p00) if p00 >= 0.0 else np.nan
    l10, l20, l30 = p10 / l00, p20 / l00, p30 / l00
    d = p11 - l10 * l10
    l11 = np.sqrt(d) if d >= 0.0 else np.nan
    l21, l31 = (p21 - l20 * l10) / l11, (p31 - l30 * l10) / l11
    d = p22 - l20 * l20 - l21 * l21
    l22 = np.sqrt(d) if d >= 0.0 else np.nan
    l32 = (p32 - l30 * l20 - l31 * l21) / l22
    d = p33 - l30 * l30 - l31 * l31 - l32 * l32
    l33 = np.sqrt(d) if d >= 0.0 else np.nan
    w0 = e0 / l00
    w1 = (e1 - l10 * w0) / l11
    w2 = (e2 - l20 * w0 - l21 * w1) / l22
    w3 = (e3 - l30 * w0 - l31 * w1 - l32 * w2) / l33
    return w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3
