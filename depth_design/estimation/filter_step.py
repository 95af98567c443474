"""The batch engine's filter statistics and NIS gate, for one run of B side by side.

The compiled engine (:mod:`depth_design.simulation.kernel`) holds B runs side by
side, the runs on the last axis. Its filter itself — the update with a given gain,
the update of a run's own covariance and the prediction — is written once for the
engine and the exported controller (:mod:`depth_design.control.filter_program`) and
rendered for the filter's sizes; these are the engine's own parts around it:

* :func:`state_nees` — a run's NEES ``eᵀ P⁻¹ e`` of a given ``P⁻¹``;
* :func:`nis_gate` — whether a run's reading is rejected by the NIS gate, which gives
  way after so many rejections in a row (and the counts the fault path reports).

Each is written in the subset of Python numba compiles and marked with
:func:`~depth_design.core.compiled.compiled_helper`, so the engine inlines it.

Examples
--------
>>> import numpy as np
>>> rej, reacq = np.zeros(1, dtype=np.int64), np.zeros((1, 1), dtype=bool)
>>> nis_gate(20.0, True, 9.0, -1, rej, reacq, 0, 0), int(rej[0])  # rejected, counted
(True, 1)
"""

from __future__ import annotations

import numpy as np

from ..core.compiled import compiled_helper

__all__ = ["nis_gate", "state_nees"]


@compiled_helper
def state_nees(
    PI: np.ndarray, k: int, mi: int, x: np.ndarray, XH: np.ndarray, j: int, b: int, t: int
) -> float:
    """Run ``b``'s NEES ``eᵀ P⁻¹ e`` over the first ``t`` states, with ``P⁻¹ = PI[k, mi]``
    (t, t) (the inverse of those states' block of ``P⁺``, their marginal covariance) and
    the error ``e = x[:t, b] − XH[j, :t, b]`` (the true state less the posterior), as
    ``Σᵢ eᵢ (Σₛ P⁻¹ᵢₛ eₛ)``.

    Examples
    --------
    >>> import numpy as np
    >>> PI = np.diag([1.0, 4.0])[None, None]
    >>> x, XH = np.array([[1.0], [1.0]]), np.zeros((1, 3, 1))
    >>> float(state_nees(PI, 0, 0, x, XH, 0, 0, 2))
    5.0
    """
    nees = 0.0
    for i in range(t):
        s = PI[k, mi, i, 0] * (x[0, b] - XH[j, 0, b])
        for u in range(1, t):
            s += PI[k, mi, i, u] * (x[u, b] - XH[j, u, b])
        term = (x[i, b] - XH[j, i, b]) * s
        nees = term if i == 0 else nees + term
    return nees


@compiled_helper
def nis_gate(
    nis: float, finite: bool, gate: float, max_rejections: int, rejections: np.ndarray,
    reacquired: np.ndarray, k: int, b: int,
) -> bool:  # fmt: skip
    """Whether run ``b``'s finite reading is rejected by the NIS gate at step ``k``.

    ``gate`` is NaN when there is none; a reading is rejected when its ``nis`` is not
    ``≤ gate``, unless the gate gives way: ``max_rejections ≥ 0`` rejections in a row
    (``rejections[b]``) already, which marks ``reacquired[k, b]``. The count of
    rejections in a row is kept: one more when rejected, zero when the reading is used.

    Examples
    --------
    >>> import numpy as np
    >>> rej, reacq = np.zeros(1, dtype=np.int64), np.zeros((2, 1), dtype=bool)
    >>> [nis_gate(20.0, True, 9.0, 1, rej, reacq, k, 0) for k in (0, 1)]  # gives way at 1
    [True, False]
    >>> bool(reacq[1, 0]), int(rej[0])
    (True, 0)
    """
    rejected = False
    if not np.isnan(gate):
        over = finite and not (nis <= gate)
        if max_rejections >= 0:  # the gate gives way after so many in a row
            give_way = over and rejections[b] >= max_rejections
            reacquired[k, b] = give_way
            over = over and not give_way
        rejected = over
    if rejected:
        rejections[b] += 1
    elif finite:
        rejections[b] = 0
    return rejected
