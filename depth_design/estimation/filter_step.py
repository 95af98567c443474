"""One step of the batch engine's Kalman filters, for any number of states and outputs.

The compiled engine (:mod:`depth_design.simulation.kernel`) holds B runs side by
side, the runs on the last axis: a step's measurements ``Y`` (rows, m, B), priors
``XP`` and posteriors ``XH`` (rows, n, B), covariances ``P`` (n, n, B). Every
function here is the arithmetic of one part of filterpy's ``update`` / ``predict``
for one run ``b`` (row ``j`` of those arrays), with the state size ``n`` and the
output size ``m`` given (the engine passes its filter model's, which numba then
compiles as constants: the loops unrolled as if written out), for ``C = [I 0]``
(eq. 6: the first ``m`` states are measured) and diagonal ``Q`` and ``R``:

* :func:`gain_update` — the update with a given gain, ``x̂ = (I − K C) x̂⁻ + K y``
  (the shared gain sequence of :mod:`.gains`);
* :func:`innovation_nis` — the NIS ``rᵀ S⁻¹ r`` of a given ``S⁻¹``, and
  :func:`state_nees` the NEES ``eᵀ P⁻¹ e`` of a given ``P⁻¹``;
* :func:`innovation_inverse`, :func:`scratch_nis`, :func:`nis_gate`,
  :func:`gain_from_inverse`, :func:`mean_update` and :func:`joseph_update_c` — the
  update of a run's own covariance: ``S = C P Cᵀ + R`` and its inverse (by the
  adjugate for ``m = 3``, as :func:`~.runaxis.inv3`), the NIS and its gate,
  ``K = P Cᵀ S⁻¹``, ``x̂ = x̂⁻ + K r`` and the Joseph form
  ``(I − K C) P (I − K C)ᵀ + K R Kᵀ``;
* :func:`predict_mean` and :func:`predict_covariance` — ``x̂⁻ = F x̂ + B_f δ`` and
  ``P⁻ = F P Fᵀ + Q``.

Each is written in the subset of Python numba compiles and marked with
:func:`~depth_design.core.compiled.compiled_helper`, so the engine inlines it; a
call allocates nothing (the update's intermediate products go to a scratch row
of :func:`scratch_size` doubles). :mod:`.fault_filter` composes them into the
per-run filters under faults, the engine's nominal path uses the first three and
:func:`predict_mean`, and :mod:`.gains` computes the same update in numpy over a
stack of models (the gain sequence the nominal path reads).

Examples
--------
One run of a 2-state filter measuring its first state, as plain Python:

>>> import numpy as np
>>> G = np.array([[[[0.5, 0.0, 0.5], [0.1, 1.0, 0.2]]]])  # [I − K C, K] of step 0, model 0
>>> XP, Y, XH = np.zeros((1, 2, 1)), np.ones((1, 1, 1)), np.zeros((1, 2, 1))
>>> gain_update(G, 0, 0, XP, Y, XH, 0, 0, 2, 1)
>>> XH[0, :, 0].tolist()
[0.5, 0.2]
>>> scratch_size(4, 3)
56
"""

from __future__ import annotations

import numpy as np

from ..core.compiled import compiled_helper

__all__ = [
    "gain_from_inverse",
    "gain_update",
    "innovation_inverse",
    "innovation_nis",
    "joseph_update_c",
    "mean_update",
    "nis_gate",
    "predict_covariance",
    "predict_mean",
    "scratch_nis",
    "scratch_size",
    "state_nees",
]


@compiled_helper
def scratch_size(n: int, m: int) -> int:
    """Doubles of one run's scratch row for a filter of ``n`` states and ``m`` outputs.

    The row holds, in order: ``S⁻¹`` (times ``det S`` for ``m = 3``, the adjugate)
    ``m²``, the innovation ``m``, ``K`` ``n m``, ``I − K C`` ``n²``, ``(I − K C) P``
    ``n²`` and, but for ``m = 3`` (inverted by the adjugate), a copy of ``S`` for its
    inversion ``m²``; :func:`predict_covariance` reuses the first ``n²``.

    Examples
    --------
    >>> scratch_size(5, 3), scratch_size(5, 2)
    (77, 70)
    """
    copy = m * m * (m != 3)  # no branch: numba inlines this into the engine's loop
    return m * m + m + n * m + 2 * n * n + copy


@compiled_helper
def gain_update(
    G: np.ndarray, k: int, mi: int, XP: np.ndarray, Y: np.ndarray, XH: np.ndarray, j: int,
    b: int, n: int, m: int,
) -> None:  # fmt: skip
    """Run ``b``'s update with a given gain: ``x̂ = (I − K C) x̂⁻ + K y``.

    ``G[k, mi]`` is ``[I − K C, K]`` (n, n + m) of model ``mi`` at row ``k``; the prior
    is ``XP[j, :, b]``, the measurement ``Y[j, :, b]``, the posterior goes to
    ``XH[j, :, b]``. Each row is summed from 0, the prior's terms first.

    Examples
    --------
    >>> import numpy as np
    >>> G = np.concatenate([np.eye(2)[None, None], np.zeros((1, 1, 2, 1))], axis=3)
    >>> XH = np.zeros((1, 2, 1))
    >>> gain_update(G, 0, 0, np.full((1, 2, 1), 3.0), np.ones((1, 1, 1)), XH, 0, 0, 2, 1)
    >>> XH[0, :, 0].tolist()  # no gain: the prior
    [3.0, 3.0]
    """
    for i in range(n):
        a = G[k, mi, i, 0] * XP[j, 0, b]
        for t in range(1, n):
            a += G[k, mi, i, t] * XP[j, t, b]
        for t in range(m):
            a += G[k, mi, i, n + t] * Y[j, t, b]
        XH[j, i, b] = a


@compiled_helper
def innovation_nis(
    SI: np.ndarray, k: int, mi: int, Y: np.ndarray, XP: np.ndarray, j: int, b: int, m: int
) -> float:
    """Run ``b``'s NIS ``rᵀ S⁻¹ r`` with ``S⁻¹ = SI[k, mi]`` (m, m) and the innovation
    ``r = Y[j, :, b] − XP[j, :m, b]``, as ``Σᵢ rᵢ (Σₜ S⁻¹ᵢₜ rₜ)``.

    Examples
    --------
    >>> import numpy as np
    >>> SI = np.diag([1.0, 0.25])[None, None]
    >>> float(innovation_nis(SI, 0, 0, np.array([[[1.0], [2.0]]]), np.zeros((1, 3, 1)), 0, 0, 2))
    2.0
    """
    nis = 0.0
    for i in range(m):
        s = SI[k, mi, i, 0] * (Y[j, 0, b] - XP[j, 0, b])
        for t in range(1, m):
            s += SI[k, mi, i, t] * (Y[j, t, b] - XP[j, t, b])
        term = (Y[j, i, b] - XP[j, i, b]) * s
        nis = term if i == 0 else nis + term
    return nis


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
def innovation_inverse(
    P: np.ndarray, r: np.ndarray, Y: np.ndarray, XP: np.ndarray, j: int, b: int,
    W: np.ndarray, n: int, m: int,
) -> float:  # fmt: skip
    """Run ``b``'s innovation and ``S = C P Cᵀ + R`` inverted, into its scratch row ``W[b]``.

    ``P[:, :, b]`` is the prior covariance (n, n), ``r[:, b]`` the diagonal of ``R``
    (m,). The innovation ``Y[j, :, b] − XP[j, :m, b]`` goes to ``W[b, m² … m² + m − 1]``
    and ``S⁻¹ det S`` to ``W[b, 0 … m² − 1]`` (row-major); the return value is the
    divisor ``det S``. For ``m = 3`` that is ``S``'s adjugate, as
    :func:`~.runaxis.inv3` writes it; otherwise ``S⁻¹`` itself by Gauss–Jordan
    elimination (``S`` is positive definite: no pivoting), and 1.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.diag([1.0, 3.0])[:, :, None]
    >>> W = np.zeros((1, scratch_size(2, 1)))
    >>> float(innovation_inverse(P, np.ones((1, 1)), np.full((1, 1, 1), 4.0),
    ...                          np.zeros((1, 2, 1)), 0, 0, W, 2, 1))
    1.0
    >>> W[0, :2].tolist()  # S⁻¹ = 1 / (1 + 1), the innovation 4
    [0.5, 4.0]
    """
    for i in range(m):
        W[b, m * m + i] = Y[j, i, b] - XP[j, i, b]
    if m == 3:
        a, bb, c = P[0, 0, b] + r[0, b], P[0, 1, b], P[0, 2, b]
        d, e, f = P[1, 0, b], P[1, 1, b] + r[1, b], P[1, 2, b]
        g, h, i_ = P[2, 0, b], P[2, 1, b], P[2, 2, b] + r[2, b]
        W[b, 0], W[b, 1], W[b, 2] = e * i_ - f * h, c * h - bb * i_, bb * f - c * e
        W[b, 3], W[b, 4], W[b, 5] = f * g - d * i_, a * i_ - c * g, c * d - a * f
        W[b, 6], W[b, 7], W[b, 8] = d * h - e * g, bb * g - a * h, a * e - bb * d
        return a * W[b, 0] + bb * W[b, 3] + c * W[b, 6]
    o = scratch_size(n, m) - m * m  # the copy of S, reduced to I as W[b, :m²] becomes S⁻¹
    for i in range(m):
        for t in range(m):
            W[b, o + m * i + t] = P[i, t, b] + (r[i, b] if i == t else 0.0)
            W[b, m * i + t] = 1.0 if i == t else 0.0
    for c in range(m):
        piv = W[b, o + m * c + c]
        for t in range(m):
            W[b, o + m * c + t] /= piv
            W[b, m * c + t] /= piv
        for i in range(m):
            if i != c:
                f = W[b, o + m * i + c]
                for t in range(m):
                    W[b, o + m * i + t] -= f * W[b, o + m * c + t]
                    W[b, m * i + t] -= f * W[b, m * c + t]
    return 1.0


@compiled_helper
def scratch_nis(W: np.ndarray, b: int, m: int, det: float) -> float:
    """The NIS ``rᵀ S⁻¹ r`` from run ``b``'s scratch row after :func:`innovation_inverse`
    (``det`` its return value), as ``Σₘ Σₙ (rₘ S⁻¹ₘₙ) rₙ``.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[2.0, 3.0]])  # S⁻¹ det S = 2, r = 3
    >>> float(scratch_nis(W, 0, 1, 4.0))  # S⁻¹ = 2 / 4: 3 · ½ · 3
    4.5
    """
    nis = 0.0
    for p in range(m):
        for q in range(m):
            nis += W[b, m * m + p] * (W[b, m * p + q] / det) * W[b, m * m + q]
    return nis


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


@compiled_helper
def gain_from_inverse(
    P: np.ndarray, W: np.ndarray, b: int, n: int, m: int, det: float, used: bool
) -> None:
    """Run ``b``'s gain ``K = P Cᵀ S⁻¹`` into its scratch row (``W[b, m² + m …]``, n × m
    row-major) after :func:`innovation_inverse`; zero when the reading is not ``used``.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[1.0, 0.0, 0.0]])  # S⁻¹ det S = 1, r = 0, K
    >>> gain_from_inverse(np.array([[[1.0]]]), W, 0, 1, 1, 2.0, True)
    >>> float(W[0, 2])
    0.5
    """
    o = m * m + m
    for p in range(n):
        for q in range(m):
            acc = 0.0
            if used:
                acc = P[p, 0, b] * W[b, q]
                for t in range(1, m):
                    acc += P[p, t, b] * W[b, m * t + q]
                acc = acc / det
            W[b, o + m * p + q] = acc


@compiled_helper
def mean_update(
    XP: np.ndarray, XH: np.ndarray, W: np.ndarray, j: int, b: int, n: int, m: int, used: bool
) -> None:
    """Run ``b``'s posterior ``x̂ = x̂⁻ + K r`` (``XP[j, :, b]`` to ``XH[j, :, b]``) with ``K``
    and ``r`` from its scratch row (:func:`gain_from_inverse`); the prior itself when the
    reading is not ``used`` (its innovation may be NaN).

    Examples
    --------
    >>> import numpy as np
    >>> XH = np.zeros((1, 1, 1))
    >>> mean_update(np.ones((1, 1, 1)), XH, np.array([[0.0, 4.0, 0.5]]), 0, 0, 1, 1, True)
    >>> float(XH[0, 0, 0])
    3.0
    """
    o = m * m + m
    for p in range(n):
        corr = 0.0
        if used:
            corr = W[b, o + m * p] * W[b, m * m]
            for t in range(1, m):
                corr += W[b, o + m * p + t] * W[b, m * m + t]
        XH[j, p, b] = XP[j, p, b] + corr


@compiled_helper
def joseph_update_c(
    P: np.ndarray, r: np.ndarray, W: np.ndarray, PP: np.ndarray, j: int, b: int, n: int,
    m: int,
) -> None:  # fmt: skip
    """Run ``b``'s posterior covariance in Joseph form, ``(I − K C) P (I − K C)ᵀ + K R Kᵀ``
    with ``C = [I 0]``, ``R = diag(r[:, b])`` and ``K`` from its scratch row
    (:func:`gain_from_inverse`): from ``P[:, :, b]`` into ``PP[j, :, :, b]``. A zero gain
    leaves ``P`` as it is.

    Examples
    --------
    >>> import numpy as np
    >>> W, PP = np.array([[1.0, 0.0, 0.5, 0.0, 0.0]]), np.zeros((1, 1, 1, 1))
    >>> joseph_update_c(np.array([[[1.0]]]), np.ones((1, 1)), W, PP, 0, 0, 1, 1)
    >>> float(PP[0, 0, 0, 0])  # (1 − ½)² · 1 + ½ · 1 · ½
    0.5
    """
    ok = m * m + m
    oi = ok + n * m
    ot = oi + n * n
    for p in range(n):
        for q in range(n):
            kpq = W[b, ok + m * p + q] if q < m else 0.0
            W[b, oi + n * p + q] = (1.0 if p == q else 0.0) - kpq
    for p in range(n):
        for q in range(n):
            acc = 0.0
            for t in range(n):
                acc += W[b, oi + n * p + t] * P[t, q, b]
            W[b, ot + n * p + q] = acc
    for p in range(n):
        for q in range(n):
            acc = 0.0
            for t in range(n):
                acc += W[b, ot + n * p + t] * W[b, oi + n * q + t]
            for t in range(m):
                acc += W[b, ok + m * p + t] * r[t, b] * W[b, ok + m * q + t]
            PP[j, p, q, b] = acc


@compiled_helper
def predict_mean(
    FB: np.ndarray, mi: int, XH: np.ndarray, j: int, d: float, xp: np.ndarray, b: int, n: int
) -> None:
    """Run ``b``'s prior for the next step, ``x̂⁻ = F x̂ + B_f δ`` with ``FB[mi] = [F B_f]``
    (n, n + 1), from ``XH[j, :, b]`` into ``xp[:, b]``.

    Examples
    --------
    >>> import numpy as np
    >>> xp = np.zeros((2, 1))
    >>> predict_mean(np.array([[[1.0, 0.1, 0.0], [0.0, 1.0, 2.0]]]), 0,
    ...              np.array([[[1.0], [1.0]]]), 0, 0.5, xp, 0, 2)
    >>> xp[:, 0].tolist()
    [1.1, 2.0]
    """
    for i in range(n):
        a = FB[mi, i, 0] * XH[j, 0, b]
        for t in range(1, n):
            a += FB[mi, i, t] * XH[j, t, b]
        xp[i, b] = a + FB[mi, i, n] * d


@compiled_helper
def predict_covariance(
    F: np.ndarray, q: np.ndarray, PP: np.ndarray, j: int, b: int, P: np.ndarray,
    W: np.ndarray, n: int,
) -> None:  # fmt: skip
    """Run ``b``'s prior covariance for the next step, ``P⁻ = F P⁺ Fᵀ + Q`` (filterpy's
    predict, ``Q = diag(q[:, b])``), from ``PP[j, :, :, b]`` into ``P[:, :, b]``; ``F``
    (n, n, B) is each run's model, ``W[b, :n²]`` scratch (``F P⁺``).

    Examples
    --------
    >>> import numpy as np
    >>> P = np.zeros((1, 1, 1))
    >>> predict_covariance(np.full((1, 1, 1), 2.0), np.ones((1, 1)), np.ones((1, 1, 1, 1)),
    ...                    0, 0, P, np.zeros((1, 1)), 1)
    >>> float(P[0, 0, 0])
    5.0
    """
    for p in range(n):
        for s in range(n):
            acc = 0.0
            for t in range(n):
                acc += F[p, t, b] * PP[j, t, s, b]
            W[b, n * p + s] = acc
    for p in range(n):
        for s in range(n):
            acc = 0.0
            for t in range(n):
                acc += W[b, n * p + t] * F[s, t, b]
            P[p, s, b] = acc
        P[p, p, b] += q[p, b]
