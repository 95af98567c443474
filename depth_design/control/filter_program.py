"""The Kalman filter's update and prediction, written once for the export and the batch engine.

The functions here write the filter's statements with an
:class:`~.emitter.Emitter`, in filterpy's order of operations:

* :func:`write_innovation` — ``r = y − H x`` and, for a filter of its own covariance,
  ``P Hᵀ``, ``S = H (P Hᵀ) + R`` and ``S⁻¹`` by the adjugate (``m = 3``, as
  :func:`~depth_design.estimation.runaxis.inv3`);
* :func:`write_nis` — ``rᵀ S⁻¹ r``, of ``S⁻¹`` above or of a given one;
* :func:`write_correction` — ``K = (P Hᵀ) S⁻¹``, ``x += K r`` and the Joseph form
  ``P = (I − K H) P (I − K H)ᵀ + (K R) Kᵀ``, or ``x += M r`` with a given gain ``M``;
* :func:`write_update` — the three, with the NIS gate that gives way after so many
  rejections in a row (the exported controller's update, :mod:`depth_design.export.step`);
* :func:`write_predict_mean` and :func:`write_predict_covariance` — ``x = F x + B δ``
  and ``P = (F P) Fᵀ + Q``.

The statements name the filter as the exported controller does (the state ``@x``,
``@P``, the constants ``KF_H``, ``KF_R``, ``KF_F``, ``KF_B``, ``KF_Q``, the gain
``KF_M`` and ``KF_SI`` of the steady-state variant); the sizes, ``n`` states and
``m`` readings, are the model's. Rendered by the C and Python emitters they are the
export's ``step``; by a :class:`~.emitter.KernelEmitter`, :func:`kernel_filter_source`
renders them as the batch engine's per-run functions (runs last): the update with a
given gain (the nominal path's gain sequence), the update of a run's own covariance
(the path under faults, whose gate decides between them), and the prediction.

Examples
--------
>>> from depth_design.control.emitter import PythonEmitter
>>> e = PythonEmitter()
>>> write_predict_mean(e, 2, "u")
>>> print("\\n".join(e.lines[:4]))
kf_xp = [0.0] * 2
for i in range(2):
    kf_acc = 0.0
    for j in range(2):
"""

from __future__ import annotations

import contextlib

from .emitter import Emitter, KernelEmitter

__all__ = [
    "KERNEL_FILTER_FUNCTIONS",
    "kernel_filter_source",
    "write_correction",
    "write_innovation",
    "write_nis",
    "write_predict_covariance",
    "write_predict_mean",
    "write_sum",
    "write_update",
]

#: The functions of :func:`kernel_filter_source`'s module, with their arguments.
KERNEL_FILTER_FUNCTIONS = {
    "given_gain_update": "X, Y, UK, SI, t, mi, W, b",
    "innovation": "X, Y, P, R, W, b",
    "nis": "W, b",
    "correction": "X, P, R, W, b",
    "predict_mean": "X, FB, mi, d, W, b",
    "predict_covariance": "P, FB, Q, mi, W, b",
}


def write_sum(
    e: Emitter, target: str, shape: tuple[int, ...], n: int, term: str, result: str = "kf_acc"
) -> None:
    """``target[i]`` (or ``target[i][j]`` for a 2-d ``shape``) ``= result``, with ``kf_acc``
    the sum over ``k < n`` (``j < n`` for a vector) of ``term``, from 0 in that order."""
    index, var = ("[i][j]", "k") if len(shape) == 2 else ("[i]", "j")
    with contextlib.ExitStack() as loops:
        for name, size in zip(("i", "j"), shape, strict=False):
            loops.enter_context(e.loop(name, size))
        e.declare("kf_acc", init=e.lit(0.0))
        with e.loop(var, n):
            e.add("kf_acc", term)
        e.assign(target + index, result)


def write_innovation(e: Emitter, n: int, m: int, given_gain: bool) -> None:
    """The innovation ``kf_r`` and, without a ``given_gain``, ``kf_pht = P Hᵀ``,
    ``kf_s = H (P Hᵀ) + R`` and its inverse ``kf_si`` (by the adjugate over ``kf_det``)."""
    e.comment("the innovation r = y - H x")
    e.declare("kf_r", (m,))
    write_sum(e, "kf_r", (m,), n, e.h_term("i", "j", "@x[j]"), "y[i] - kf_acc")
    if given_gain:
        return
    adjugate = m == 3
    e.comment(f"P H', S = H (P H') + R and its inverse{' by the adjugate' if adjugate else ''}")
    e.declare("kf_pht", (n, m))
    write_sum(e, "kf_pht", (n, m), n, e.h_term("j", "k", "@P[i][k]", h_first=False))
    e.declare("kf_s", (m, m))
    write_sum(e, "kf_s", (m, m), n, e.h_term("i", "k", "kf_pht[k][j]"),
              f"kf_acc + {e.diag('i', 'j', 'KF_R[i]')}")  # fmt: skip
    if not adjugate:
        _write_elimination(e, m)
        return
    a, b, c = "kf_s[0][0]", "kf_s[0][1]", "kf_s[0][2]"
    d, f, g = "kf_s[1][0]", "kf_s[1][1]", "kf_s[1][2]"
    h, i, j = "kf_s[2][0]", "kf_s[2][1]", "kf_s[2][2]"
    adj = [
        [f"{f} * {j} - {g} * {i}", f"{c} * {i} - {b} * {j}", f"{b} * {g} - {c} * {f}"],
        [f"{g} * {h} - {d} * {j}", f"{a} * {j} - {c} * {h}", f"{c} * {d} - {a} * {g}"],
        [f"{d} * {i} - {f} * {h}", f"{b} * {h} - {a} * {i}", f"{a} * {f} - {b} * {d}"],
    ]
    e.declare("kf_si", (m, m))
    for p in range(m):
        for q in range(m):
            e.assign(f"kf_si[{p}][{q}]", adj[p][q])
    e.declare("kf_det", init=f"{a} * kf_si[0][0] + {b} * kf_si[1][0] + {c} * kf_si[2][0]")
    with e.loop("i", m), e.loop("j", m):
        e.assign("kf_si[i][j]", "kf_si[i][j] / kf_det")


def _write_elimination(e: Emitter, m: int) -> None:
    """``kf_si = S⁻¹`` by Gauss–Jordan elimination of ``kf_s`` (in place; ``S`` is positive
    definite: no pivoting), for other sizes than the adjugate's 3."""
    e.declare("kf_si", (m, m))
    with e.loop("i", m), e.loop("j", m):
        e.assign("kf_si[i][j]", e.eq_index("i", "j"))
    with e.loop("c", m):
        e.declare("kf_piv", init="kf_s[c][c]")
        with e.loop("j", m):
            e.assign("kf_s[c][j]", "kf_s[c][j] / kf_piv")
            e.assign("kf_si[c][j]", "kf_si[c][j] / kf_piv")
        with e.loop("i", m), e.if_("i != c"):
            e.declare("kf_f", init="kf_s[i][c]")
            with e.loop("j", m):
                e.assign("kf_s[i][j]", "kf_s[i][j] - kf_f * kf_s[c][j]")
                e.assign("kf_si[i][j]", "kf_si[i][j] - kf_f * kf_si[c][j]")


def write_nis(e: Emitter, m: int, si: str) -> None:
    """``kf_nis = rᵀ S⁻¹ r`` with ``S⁻¹`` the matrix ``si`` (``kf_si``, or ``KF_SI`` of a
    given gain), summed ``(rᵢ S⁻¹ᵢⱼ) rⱼ`` row by row from 0."""
    e.declare("kf_nis", init=e.lit(0.0))
    with e.loop("i", m), e.loop("j", m):
        e.add("kf_nis", f"kf_r[i] * {si}[i][j] * kf_r[j]")


def write_correction(e: Emitter, n: int, m: int, given_gain: bool) -> None:
    """``x += K r`` and the Joseph form of ``P`` (``K = (P Hᵀ) S⁻¹`` after
    :func:`write_innovation`), or ``x += M r`` with the ``given_gain`` ``KF_M``."""
    if not given_gain:
        e.comment("K = (P H') S^-1, x += K r, P = (I - K H) P (I - K H)' + (K R) K'")
        e.declare("kf_k", (n, m))
        write_sum(e, "kf_k", (n, m), m, "kf_pht[i][k] * kf_si[k][j]")
    else:
        e.comment("x += M r (the converged gain)")
    gain = "KF_M" if given_gain else "kf_k"
    write_sum(e, "@x", (n,), m, f"{gain}[i][j] * kf_r[j]", "@x[i] + kf_acc")
    if given_gain:
        return
    zero = e.lit(0.0)
    e.declare("kf_ikh", (n, n))
    write_sum(e, "kf_ikh", (n, n), m, e.h_term("k", "j", "kf_k[i][k]", h_first=False),
              f"({e.eq_index('i', 'j')}) - kf_acc")  # fmt: skip
    e.declare("kf_t", (n, n))
    write_sum(e, "kf_t", (n, n), n, "kf_ikh[i][k] * @P[k][j]")
    with e.loop("i", n), e.loop("j", n):
        e.declare("kf_acc", init=zero)
        e.declare("kf_acc2", init=zero)
        with e.loop("k", n):
            e.add("kf_acc", "kf_t[i][k] * kf_ikh[j][k]")
        with e.loop("k", m):
            e.add("kf_acc2", "kf_k[i][k] * KF_R[k] * kf_k[j][k]")
        e.assign("@P[i][j]", "kf_acc + kf_acc2")


def write_update(
    e: Emitter, n: int, m: int, given_gain: bool, gated: bool, max_rejections: int | None
) -> None:
    """The update of a reading: the innovation, the NIS gate (when ``gated``, against
    ``NIS_GATE``; giving way after ``max_rejections`` rejections in a row, counted in
    ``@kf_rejections``, unless None) and, when the reading passes, the correction."""
    write_innovation(e, n, m, given_gain)
    if gated:
        forced = max_rejections is not None
        e.comment(
            "the NIS gate"
            + (f"; it gives way after {max_rejections} rejections in a row" if forced else "")
        )
        write_nis(e, m, "KF_SI" if given_gain else "kf_si")
        reject = e.not_("kf_nis <= NIS_GATE")
        if forced:
            reject = e.and_(reject, f"@kf_rejections < {max_rejections}")
        with e.if_(reject):
            e.comment("rejected: predict only")
            if forced:
                e.add("@kf_rejections", "1")
            elif e.dialect.name == "python":
                e.line("pass")
        e.else_()
    write_correction(e, n, m, given_gain)
    if gated:
        if max_rejections is not None:
            e.assign("@kf_rejections", "0")
        e.end_else()


def write_predict_mean(e: Emitter, n: int, cmd: str) -> None:
    """``x = F x + B cmd`` (through ``kf_xp``, every element from the old ``x``)."""
    e.declare("kf_xp", (n,))
    write_sum(e, "kf_xp", (n,), n, "KF_F[i][j] * @x[j]", f"kf_acc + KF_B[i] * {cmd}")
    with e.loop("i", n):
        e.assign("@x[i]", "kf_xp[i]")


def write_predict_covariance(e: Emitter, n: int) -> None:
    """``P = (F P) Fᵀ + Q``."""
    e.declare("kf_fp", (n, n))
    write_sum(e, "kf_fp", (n, n), n, "KF_F[i][k] * @P[k][j]")
    write_sum(e, "@P", (n, n), n, "kf_fp[i][k] * KF_F[j][k]",
              f"kf_acc + {e.diag('i', 'j', 'KF_Q[i]')}")  # fmt: skip


def kernel_filter_source(n: int, m: int) -> str:
    """The Python source of the batch engine's filter of ``n`` states and ``m`` readings:
    the module of :data:`KERNEL_FILTER_FUNCTIONS`, each this module's statements for one
    run ``b`` (numba's subset of Python; the engine inlines them).

    The filter's state is ``X`` (n, B) and ``P`` (n, n, B), updated and predicted in
    place; the reading is ``Y[0, :, b]``; ``R``, ``Q`` (m, B), (n, B) are each run's
    diagonals, ``FB[mi]`` its model ``[F B]`` (n, n + 1) and ``d`` the command; a given
    gain is ``UK[t, mi, :, n:]`` (of ``[I − K H, K]``) with ``S⁻¹ = SI[t, mi]``. ``W``
    ``(B, SCRATCH)`` is scratch (the module's ``SCRATCH``): a call allocates nothing.
    ``given_gain_update`` and ``nis`` return the NIS; ``innovation`` leaves ``r`` and
    ``S⁻¹`` in ``W[b]`` for ``nis`` and ``correction``.

    Examples
    --------
    >>> src = kernel_filter_source(4, 3)
    >>> print(src.split("def predict_mean")[1].split("def")[0].strip())
    (X, FB, mi, d, W, b):
        for i in range(4):
            kf_acc = 0.0
            for j in range(4):
                kf_acc += FB[mi, i, j] * X[j, b]
            W[b, 77 + i] = kf_acc + FB[mi, i, 4] * d
        for i in range(4):
            X[i, b] = W[b, 77 + i]
    """
    e = KernelEmitter(
        {
            "@x": "X[{0}, b]", "@P": "P[{0}, {1}, b]", "y": "Y[0, {0}, b]",
            "KF_R": "R[{0}, b]", "KF_Q": "Q[{0}, b]", "KF_F": "FB[mi, {0}, {1}]",
            "KF_B": f"FB[mi, {{0}}, {n}]", "KF_M": f"UK[t, mi, {{0}}, {n} + {{1}}]",
            "KF_SI": "SI[t, mi, {0}, {1}]",
        }
    )  # fmt: skip
    for name, args in KERNEL_FILTER_FUNCTIONS.items():
        e.line("")
        e.line("")
        with e.function(name, args):
            _write_kernel_function(e, name, n, m)
    header = [
        f'"""The batch engine\'s Kalman filter of {n} states and {m} readings, rendered by',
        'depth_design.control.filter_program.kernel_filter_source."""',
        "",
        "#: Doubles of one run's scratch row.",
        f"SCRATCH = {e.scratch}",
    ]
    return "\n".join(header + e.lines) + "\n"


def _write_kernel_function(e: KernelEmitter, name: str, n: int, m: int) -> None:
    """The body of :data:`KERNEL_FILTER_FUNCTIONS` ``name``."""
    if name in ("given_gain_update", "innovation"):
        write_innovation(e, n, m, given_gain=name == "given_gain_update")
    if name in ("given_gain_update", "nis"):
        write_nis(e, m, "KF_SI" if name == "given_gain_update" else "kf_si")
    if name in ("given_gain_update", "correction"):
        write_correction(e, n, m, given_gain=name == "given_gain_update")
    if name in ("given_gain_update", "nis"):
        e.line("return kf_nis")
    if name == "predict_mean":
        write_predict_mean(e, n, "d")
    if name == "predict_covariance":
        write_predict_covariance(e, n)
