"""The exported controller as one dependency-free Python module (``depth_controller.py``).

The module imports :mod:`math` alone and has ``init() -> State`` and
``step(state, z_ref, y, valid) -> float``, the C functions' counterparts, with
the same arithmetic in the same order (:mod:`.step`), for a Python autopilot or
a hardware-in-the-loop rig.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> from depth_design.export.controller import exported_controller
>>> text = python_module(exported_controller(build_models(Config())))
>>> namespace = {}
>>> exec(compile(text, "depth_controller.py", "exec"), namespace)
>>> s = namespace["init"]()
>>> round(namespace["step"](s, 1.0, [0.0, 0.0, 0.0], [1, 1, 1]), 6)  # kp·1 + ki·ts, clipped
0.349066
"""

from __future__ import annotations

from ..control.emitter import PythonEmitter
from .controller import ControllerExport
from .step import state_fields, write_init, write_step

__all__ = ["python_module"]


def python_module(ex: ControllerExport) -> str:
    """The text of ``ex``'s controller as a Python module."""
    e = PythonEmitter()
    consts = []
    for c in ex.constants.values():
        value = e.lit(float(c.value)) if c.scalar else e.dialect.array(c.value)
        unit = f" [{c.unit}]" if c.unit else ""
        consts.append(f"{c.name} = {value}  # {c.doc}{unit}")
    fields = state_fields(ex)
    slots = ", ".join(repr(name) for name, _, _ in fields)
    field_doc = "\n".join(f"    {name} : {doc}" for name, _, doc in fields)
    init = PythonEmitter(level=1)
    init.line("s = State()")
    for name, shape, _ in fields:
        if shape:
            init.declare(f"s.{name}", shape)
    write_init(ex, init)
    init.line("return s")
    step = PythonEmitter(level=1)
    for line in ("z_ref = float(z_ref)", "y = [float(y[0]), float(y[1]), float(y[2])]"):
        step.line(line)
    write_step(ex, step)
    step.line(f"return {step.dialect.render(ex.delta_cmd)}")
    about = "\n".join(ex.header_lines())
    return (
        f'"""The depth controller of a depth_design design.\n\n{about}\n\n'
        "Usage: ``s = init()`` once, then every ``TS`` seconds\n"
        "``delta_cmd = step(s, z_ref, y, valid)``, with ``y`` = depth [m], pitch [rad],\n"
        "pitch rate [rad/s] (the design model's convention) and ``valid[i]`` true for a\n"
        "valid reading; a step with a reading not valid or not finite predicts only.\n"
        "``delta_cmd`` is the saturated rudder command [rad].\n"
        '"""\n\n'
        "import math\n\n"
        '__all__ = ["TS", "State", "init", "step"]\n\n'
        "# the design's numbers\n" + "\n".join(consts) + "\n"
        "\n\n"
        "def clip(x, limit):\n"
        '    """min(max(x, -limit), limit)."""\n'
        "    low = -limit if -limit > x else x\n"
        "    return limit if limit < low else low\n\n\n"
        "class State:\n"
        f'    """The controller\'s state (written by init and step only).\n\n'
        f'    Attributes\n    ----------\n{field_doc}\n    """\n\n'
        f"    __slots__ = ({slots},)\n\n\n"
        "def init():\n"
        '    """The state at k = 0."""\n' + "\n".join(init.lines) + "\n\n\n"
        "def step(s, z_ref, y, valid):\n"
        '    """One step: the saturated command [rad] from the reference [m], the readings."""\n'
        + "\n".join(step.lines)
        + "\n"
    )
