"""The exported controller as JSON (``depth_controller.json``), for any other target.

The document holds every number the step uses, each with its unit and source
(the filter's matrices, the law's gains, limits and shaped reference), the law's
states, and the step itself: the law's named values and its states' next values
as expressions in Python syntax (``s.name`` a state at the step's start), in
order, so that a target in another language can be written from it alone.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> from depth_design.export.controller import exported_controller
>>> doc = json_document(exported_controller(build_models(Config())))
>>> doc["law"]["constants"]["KP"]
{'value': 1.2, 'unit': 'rad/m', 'doc': 'proportional gain (controller.kp)'}
>>> doc["law"]["step"][0]
{'name': 'e', 'value': '(z_ref - fb_z)'}
"""

from __future__ import annotations

import math
from typing import Any

from ..control.program import PYTHON, Constant
from .controller import FED_BACK, ControllerExport

__all__ = ["FORMAT", "json_document"]

#: The document's format name and version.
FORMAT = "depth_design.controller/1"

_STEP_ORDER = [
    "readings: used only when all three are valid and finite; otherwise prediction only",
    "filter update: r = y - H x; S = H P H' + R; K = P H' S^-1; x += K r; "
    "P = (I - K H) P (I - K H)' + K R K' (with steady_state_gain: x += M r, no P)",
    "NIS gate (when nis_gate is set): r' S^-1 r > nis_gate rejects the reading "
    "(the gate gives way after gate_max_rejections rejections in a row)",
    "fed-back signals: the posterior estimate x (or, with feedback 'measurement', the last "
    "valid readings), named fb_z, fb_theta, fb_q, fb_delta_act",
    "control law: the 'step' values in order, then every state's 'next' value",
    "prediction with the saturated command delta_cmd: x = F x + B delta_cmd; P = F P F' + Q",
]


def _constant(c: Constant) -> dict[str, Any]:
    value = float(c.value) if c.scalar else c.value.tolist()
    return {"value": value, "unit": c.unit, "doc": c.doc}


def json_document(ex: ControllerExport) -> dict[str, Any]:
    """The JSON document (a dict) of ``ex``'s controller."""
    consts = ex.constants
    lim = consts.get("U_LIMIT")
    return {
        "format": FORMAT,
        "generated_by": {
            "toolkit": "depth_design", "version": ex.version, "source": ex.source,
            "source_sha256": ex.source_sha256,
        },
        "structure": ex.structure,
        "feedback": ex.feedback,
        "sampling_time_s": ex.ts,
        "command_limit": None if lim is None else {
            "rad": float(lim.value), "deg": math.degrees(float(lim.value)),
        },
        "steady_state_gain": ex.steady_state_gain,
        "nis_gate": ex.nis_gate,
        "gate_max_rejections": ex.max_rejections,
        "step_order": _STEP_ORDER,
        "inputs": {
            "z_ref": "depth reference [m]",
            "y": "readings [depth m, pitch rad, pitch rate rad/s], the design model's convention",
            "valid": "per reading, whether it is valid",
        },
        "fed_back": dict(FED_BACK),
        "filter": {n: _constant(consts[n]) for n in ex.filter_names},
        "law": {
            "parameters": ex.parameters,
            "constants": {n: _constant(c) for n, c in consts.items() if n not in ex.filter_names},
            "states": {s.name: {"unit": s.unit, "doc": s.doc, "initial": 0.0}
                       for s in ex.law.states.values()},
            "step": [{"name": n, "value": PYTHON.render(v)} for n, v in ex.law.lets],
            "next": [{"state": n, "value": PYTHON.render(v)} for n, v in ex.law.updates],
            "u": PYTHON.render(ex.u),
            "delta_cmd": PYTHON.render(ex.delta_cmd),
        },
    }  # fmt: skip
