"""The exported controller's ``init`` and ``step``, written once for every target language.

:func:`write_init` and :func:`write_step` write the bodies of the two functions
with an :class:`~.code.Emitter`, in the order of the reference loop
(:mod:`depth_design.simulation.loop`):

1. the readings are used when every one is valid and finite, else the step
   predicts only (the path of a dropout);
2. the Kalman update in filterpy's order of operations
   (``r = y − H x``, ``S = H (P Hᵀ) + R``, ``K = (P Hᵀ) S⁻¹``, ``x += K r``, and the
   Joseph form ``P = (I − KH) P (I − KH)ᵀ + (K R) Kᵀ``), or with the converged gain;
   ``S⁻¹`` by the adjugate, as the batch engine inverts it
   (:func:`~depth_design.estimation.runaxis.inv3`) — the C target has no linear
   algebra library, and a 3 × 3 symmetric positive definite matrix needs none;
3. the NIS gate (``rᵀ S⁻¹ r`` against ``faults.nis_gate``, the gate giving way after
   ``faults.gate_max_rejections`` rejections in a row);
4. the law's step (:class:`~.program.LawProgram`), its saturation included, every
   state's next value applied after all its values are computed;
5. the prediction ``x = F x + B δ``, ``P = (F P) Fᵀ + Q``.

The filter's sizes, ``n`` states and ``m`` readings, are those of its measurement
matrix ``KF_H`` (:func:`filter_sizes`).
"""

from __future__ import annotations

import contextlib

from ..control.program import used_names
from ..core.errors import ConfigError
from .code import Emitter
from .controller import FED_BACK, ControllerExport

__all__ = ["filter_sizes", "state_fields", "write_init", "write_step"]


def filter_sizes(ex: ControllerExport) -> tuple[int, int]:
    """The exported filter's states ``n`` and readings ``m``: the shape of ``KF_H`` (m, n).

    The update inverts ``S`` (m × m) by the adjugate, written for ``m = 3``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> from depth_design.export.controller import exported_controller
    >>> from depth_design.system import build_models
    >>> filter_sizes(exported_controller(build_models(Config())))
    (4, 3)
    """
    m, n = ex.constants["KF_H"].value.shape
    if m != 3:
        raise ConfigError(
            f"KF_H of an exported filter must have 3 rows (the adjugate inverts a 3 x 3 S); "
            f"got {m}"
        )
    return n, m


def state_fields(ex: ControllerExport) -> list[tuple[str, tuple[int, ...], str]]:
    """The fields of the exported state: ``(name, shape, comment)``, the filter's first."""
    n, m = filter_sizes(ex)
    fields: list[tuple[str, tuple[int, ...], str]] = [
        ("x", (n,), "the filter's prior estimate [z, theta, q, delta_act] for the next step")
    ]
    if not ex.steady_state_gain:
        fields.append(("P", (n, n), "its covariance"))
    if ex.nis_gate is not None and ex.max_rejections is not None:
        fields.append(("kf_rejections", (), "readings rejected by the NIS gate in a row"))
    if ex.feedback == "measurement":
        fields.append(("y_held", (m,), "the last valid readings (fed back while one is missing)"))
    for st in ex.law.states.values():
        fields.append((st.name, (), f"[{st.unit}] {st.doc}"))
    return fields


def _sum(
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


def write_init(ex: ControllerExport, e: Emitter) -> None:
    """The state at k = 0: the prior ``x0``, ``P0``, and every law state zero."""
    n, m = filter_sizes(ex)
    with e.loop("i", n):
        e.assign("@x[i]", "KF_X0[i]")
        if not ex.steady_state_gain:
            with e.loop("j", n):
                e.assign("@P[i][j]", f"({e.eq_index('i', 'j')}) * KF_P0[i]")
    if ex.nis_gate is not None and ex.max_rejections is not None:
        e.assign("@kf_rejections", "0")
    if ex.feedback == "measurement":
        e.comment("fed back before the first valid reading: the prior's, H x0")
        _sum(e, "@y_held", (m,), n, "KF_H[i][j] * KF_X0[j]")
    for name in ex.law.states:
        e.assign(f"@{name}", e.lit(0.0))


def _update(ex: ControllerExport, e: Emitter) -> None:
    zero = e.lit(0.0)
    n, m = filter_sizes(ex)
    e.comment("the innovation r = y - H x")
    e.declare("kf_r", (m,))
    _sum(e, "kf_r", (m,), n, "KF_H[i][j] * @x[j]", "y[i] - kf_acc")
    if ex.steady_state_gain:
        gain, si = "KF_M", "KF_SI"
    else:
        gain, si = "kf_k", "kf_si"
        e.comment("P H', S = H (P H') + R and its inverse by the adjugate")
        e.declare("kf_pht", (n, m))
        _sum(e, "kf_pht", (n, m), n, "@P[i][k] * KF_H[j][k]")
        e.declare("kf_s", (m, m))
        _sum(e, "kf_s", (m, m), n, "KF_H[i][k] * kf_pht[k][j]",
             f"kf_acc + ({e.eq_index('i', 'j')}) * KF_R[i]")  # fmt: skip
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
    gated = ex.nis_gate is not None
    if gated:
        forced = ex.max_rejections is not None
        e.comment(
            "the NIS gate"
            + (f"; it gives way after {ex.max_rejections} rejections in a row" if forced else "")
        )
        e.declare("kf_nis", init=zero)
        with e.loop("i", m), e.loop("j", m):
            e.add("kf_nis", f"kf_r[i] * {si}[i][j] * kf_r[j]")
        reject = e.not_("kf_nis <= NIS_GATE")
        if forced:
            reject = e.and_(reject, f"@kf_rejections < {ex.max_rejections}")
        with e.if_(reject):
            e.comment("rejected: predict only")
            if forced:
                e.add("@kf_rejections", "1")
            elif e.dialect.name == "python":
                e.line("pass")
        e.else_()
    if not ex.steady_state_gain:
        e.comment("K = (P H') S^-1, x += K r, P = (I - K H) P (I - K H)' + (K R) K'")
        e.declare("kf_k", (n, m))
        _sum(e, "kf_k", (n, m), m, "kf_pht[i][k] * kf_si[k][j]")
    else:
        e.comment("x += M r (the converged gain)")
    _sum(e, "@x", (n,), m, f"{gain}[i][j] * kf_r[j]", "@x[i] + kf_acc")
    if not ex.steady_state_gain:
        e.declare("kf_ikh", (n, n))
        _sum(e, "kf_ikh", (n, n), m, "kf_k[i][k] * KF_H[k][j]",
             f"({e.eq_index('i', 'j')}) - kf_acc")  # fmt: skip
        e.declare("kf_t", (n, n))
        _sum(e, "kf_t", (n, n), n, "kf_ikh[i][k] * @P[k][j]")
        with e.loop("i", n), e.loop("j", n):
            e.declare("kf_acc", init=zero)
            e.declare("kf_acc2", init=zero)
            with e.loop("k", n):
                e.add("kf_acc", "kf_t[i][k] * kf_ikh[j][k]")
            with e.loop("k", m):
                e.add("kf_acc2", "kf_k[i][k] * KF_R[k] * kf_k[j][k]")
            e.assign("@P[i][j]", "kf_acc + kf_acc2")
    if gated:
        if ex.max_rejections is not None:
            e.assign("@kf_rejections", "0")
        e.end_else()


def write_step(ex: ControllerExport, e: Emitter) -> None:
    """The step: update, fed-back signals, law and saturation, prediction. The caller
    returns the saturated command (``ex.delta_cmd`` rendered), which the law named."""
    d = e.dialect
    n, m = filter_sizes(ex)
    e.comment("1. the readings are used only when all three are valid and finite")
    e.declare_int("kf_ok", "1")
    with e.loop("i", m), e.if_(e.or_(e.not_("valid[i]"), e.not_(e.isfinite("y[i]")))):
        e.assign("kf_ok", "0")
    filt = "the converged gain" if ex.steady_state_gain else "filterpy's Joseph form"
    e.comment(f"2. the Kalman update ({filt}); a missing reading: prediction only")
    with e.if_("kf_ok"):
        _update(ex, e)
        if ex.feedback == "measurement":
            with e.loop("i", m):
                e.assign("@y_held[i]", "y[i]")
    exprs = [x for _, x in ex.law.lets] + [x for _, x in ex.law.updates]
    inputs = used_names(exprs, "input")
    src = "@y_held" if ex.feedback == "measurement" else "@x"
    e.comment(f"3. the control law ({ex.structure}) on the fed-back {ex.feedback}")
    for i, (signal, name) in enumerate(FED_BACK.items()):
        if name in inputs:
            value = "@x[3]" if signal == "delta_act" else f"{src}[{i}]"
            e.declare(name, init=value, const=d.name == "c")
    for name, expr in ex.law.lets:
        e.declare(name, init=d.render(expr), const=d.name == "c")
    for name, expr in ex.law.updates:
        e.declare(f"next_{name}", init=d.render(expr), const=d.name == "c")
    for name, _ in ex.law.updates:
        e.assign(f"@{name}", f"next_{name}")
    cmd = d.render(ex.delta_cmd)
    e.comment("4. the prediction with the saturated command")
    e.declare("kf_xp", (n,))
    _sum(e, "kf_xp", (n,), n, "KF_F[i][j] * @x[j]", f"kf_acc + KF_B[i] * {cmd}")
    with e.loop("i", n):
        e.assign("@x[i]", "kf_xp[i]")
    if not ex.steady_state_gain:
        e.declare("kf_fp", (n, n))
        _sum(e, "kf_fp", (n, n), n, "KF_F[i][k] * @P[k][j]")
        _sum(e, "@P", (n, n), n, "kf_fp[i][k] * KF_F[j][k]",
             f"kf_acc + ({e.eq_index('i', 'j')}) * KF_Q[i]")  # fmt: skip
