"""The exported controller as C99: ``depth_controller.h`` and ``depth_controller.c``.

The header declares the state struct and the two functions; the source holds
the design's numbers as ``static const`` values, each with its unit and source,
and the step (:mod:`.step`). No dynamic memory, no recursion, nothing beyond
``<math.h>`` (for ``isfinite``). ``single`` makes the floating type ``float``
(the interface's too: ``depth_controller_real``).

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> from depth_design.export.controller import exported_controller
>>> header, source = c_files(exported_controller(build_models(Config())))
>>> "double depth_controller_step" in header.replace("depth_controller_real", "double")
True
>>> "static const real KP = 1.2;" in source
True
"""

from __future__ import annotations

from ..control.emitter import CEmitter
from ..control.program import Constant, walk
from .controller import ControllerExport
from .step import state_fields, write_init, write_step

__all__ = ["C_FLAGS", "c_files"]

#: The warnings the generated C is checked clean under (``-Werror``), with the standard.
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")

_GUARD = "DEPTH_CONTROLLER_H"

#: The C files are ASCII (a compiler for a vehicle's computer need not read UTF-8): the
#: comments' symbols are spelled out.
_ASCII = {
    "·": "*", "²": "^2", "Δ": "d", "⁻¹": "^-1", "⁻": "-", "ᵀ": "'", "θ": "theta", "−": "-",
    "°": " deg", "ξ": "xi", "δ": "delta", "≤": "<=", "≥": ">=", "—": "-", "–": "-",
}  # fmt: skip


def _ascii(text: str) -> str:
    for symbol, spelled in _ASCII.items():
        text = text.replace(symbol, spelled)
    return text.encode("ascii", "backslashreplace").decode("ascii")


def _comment_block(lines: list[str]) -> str:
    body = "\n".join(f" * {line}" if line else " *" for line in lines)
    return f"/*\n{body}\n */\n"


def _constant(c: Constant, e: CEmitter) -> str:
    dims = "".join(f"[{n}]" for n in c.value.shape)
    value = e.lit(float(c.value)) if c.scalar else e.dialect.array(c.value)
    unit = f" [{c.unit}]" if c.unit else ""
    return f"static const real {c.name}{dims} = {value}; /* {c.doc}{unit} */"


def c_files(ex: ControllerExport, single: bool = False) -> tuple[str, str]:
    """The header and the source of ``ex``'s controller (``single``: ``float`` arithmetic).

    Returns
    -------
    header, source : str
        ``depth_controller.h`` and ``depth_controller.c``.
    """
    real = "float" if single else "double"
    about = ex.header_lines()
    ts = CEmitter(single=single).lit(ex.ts)
    fields = []
    for name, shape, doc in state_fields(ex):
        kind = "int" if name == "kf_rejections" else "depth_controller_real"
        dims = "".join(f"[{n}]" for n in shape)
        fields.append(f"    {kind} {name}{dims}; /* {doc} */")
    header = (
        _comment_block(
            [
                "depth_controller.h - the depth controller of a depth_design design.",
                *about,
                f"Arithmetic: {real}. No dynamic memory, no recursion; needs <math.h> alone.",
                "",
                "Usage: depth_controller_init(&s) once, then every DEPTH_CONTROLLER_TS seconds",
                "delta_cmd = depth_controller_step(&s, z_ref, y, valid), with y = depth [m],",
                "pitch [rad], pitch rate [rad/s] (the design model's convention) and valid[i]",
                "nonzero for a valid reading; a step with a reading not valid or not finite",
                "predicts only. delta_cmd is the saturated rudder command [rad].",
            ]
        )
        + f"#ifndef {_GUARD}\n#define {_GUARD}\n\n"
        + '#ifdef __cplusplus\nextern "C" {\n#endif\n\n'
        + f"/* the controller's floating type */\ntypedef {real} depth_controller_real;\n\n"
        + "/* [s] the sampling time: call depth_controller_step once every period */\n"
        + f"#define DEPTH_CONTROLLER_TS {ts}\n\n"
        + "/* the controller's state (written by init and step only) */\n"
        + "typedef struct {\n"
        + "\n".join(fields)
        + "\n} depth_controller_state;\n\n"
        + "/* the state at k = 0 */\n"
        + "void depth_controller_init(depth_controller_state *s);\n\n"
        + "/* one step: the saturated command [rad] from the reference [m] and the readings */\n"
        + "depth_controller_real depth_controller_step(depth_controller_state *s,\n"
        + "                                            depth_controller_real z_ref,\n"
        + "                                            const depth_controller_real y[3],\n"
        + "                                            const int valid[3]);\n\n"
        + "#ifdef __cplusplus\n}\n#endif\n\n"
        + f"#endif /* {_GUARD} */\n"
    )
    e = CEmitter(level=1, single=single)
    consts = "\n".join(_constant(c, e) for c in ex.constants.values())
    uses_clip = any(x.op == "clip" for x in walk([x for _, x in [*ex.law.lets, *ex.law.updates]]))
    clip = (
        "\n/* min(max(x, -limit), limit) */\n"
        "static real clip(real x, real limit)\n{\n"
        "    const real low = (-limit > x) ? -limit : x;\n"
        "    return (limit < low) ? limit : low;\n}\n"
        if uses_clip
        else ""
    )
    init = CEmitter(level=1, single=single)
    write_init(ex, init)
    step = CEmitter(level=1, single=single)
    write_step(ex, step)
    cmd = step.dialect.render(ex.delta_cmd)
    source = (
        _comment_block(["depth_controller.c - see depth_controller.h.", *about])
        + '#include "depth_controller.h"\n\n#include <math.h>\n\n'
        + "typedef depth_controller_real real;\n\n"
        + "/* the design's numbers */\n"
        + consts
        + "\n"
        + clip
        + "\nvoid depth_controller_init(depth_controller_state *s)\n{\n"
        + "\n".join(init.lines)
        + "\n}\n\n"
        + "depth_controller_real depth_controller_step(depth_controller_state *s,\n"
        + "                                            depth_controller_real z_ref,\n"
        + "                                            const depth_controller_real y[3],\n"
        + "                                            const int valid[3])\n{\n"
        + "\n".join(step.lines)
        + f"\n    return {cmd};\n}}\n"
    )
    return _ascii(header), _ascii(source)
