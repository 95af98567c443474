"""The exported controller's ``init`` and ``step``, written once for every target language.

:func:`write_init` and :func:`write_step` write the bodies of the two functions
with an :class:`~.code.Emitter`, in the order of the reference loop
(:mod:`depth_design.simulation.loop`):

1. the readings are used when every one is valid and finite, else the step
   predicts only (the path of a dropout);
2. the Kalman update (:func:`~depth_design.control.filter_program.write_update`, the
   filter written once for the export and the batch engine) in filterpy's order of operations
   (``r = y − H x``, ``S = H (P Hᵀ) + R``, ``K = (P Hᵀ) S⁻¹``, ``x += K r``, and the
   Joseph form ``P = (I − KH) P (I − KH)ᵀ + (K R) Kᵀ``), or with the converged gain;
   ``S⁻¹`` by the adjugate, as the batch engine inverts it
   (:func:`~depth_design.estimation.runaxis.inv3`) — the C target has no linear
   algebra library, and a 3 × 3 symmetric positive definite matrix needs none;
3. the NIS gate (``rᵀ S⁻¹ r`` against ``faults.nis_gate``, the gate giving way after
   ``faults.gate_max_rejections`` rejections in a row);
4. the law's step (:class:`~.program.LawProgram`), its saturation included, every
   state's next value applied after all its values are computed;
5. the prediction ``x = F x + B δ``, ``P = (F P) Fᵀ + Q``
   (:func:`~depth_design.control.filter_program.write_predict_mean`,
   :func:`~depth_design.control.filter_program.write_predict_covariance`).

The filter's sizes, ``n`` states and ``m`` readings, are those of its measurement
matrix ``KF_H`` (:func:`filter_sizes`).
"""

from __future__ import annotations

from ..control.emitter import Emitter
from ..control.filter_program import (
    write_predict_covariance,
    write_predict_mean,
    write_sum,
    write_update,
)
from ..control.program import used_names
from ..core.errors import ConfigError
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
        write_sum(e, "@y_held", (m,), n, "KF_H[i][j] * KF_X0[j]")
    for name in ex.law.states:
        e.assign(f"@{name}", e.lit(0.0))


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
        write_update(e, n, m, ex.steady_state_gain, ex.nis_gate is not None, ex.max_rejections)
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
    write_predict_mean(e, n, cmd)
    if not ex.steady_state_gain:
        write_predict_covariance(e, n)
