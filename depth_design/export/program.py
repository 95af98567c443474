"""A control law's step as a small program, rendered in C and Python for the export.

The program and its dialects live in :mod:`depth_design.control.program`, beside the
:class:`~depth_design.control.base.StepWriter` every structure writes its step with
(the batch engine's compiled step is rendered from the same program); the exporter
takes them from here.

Examples
--------
>>> prog = LawProgram()
>>> k = prog.const("K", 2.0, "1", "a gain")
>>> b = prog.state("b", "m", "a state")
>>> v = prog.let("v", k * b + 1.0)
>>> prog.update("b", prog.clip(v, 3.0))
>>> PYTHON.render(prog.lets[0][1])
'((K * s.b) + 1.0)'
>>> C_DOUBLE.render(prog.updates[0][1])
'clip(v, 3.0)'
"""

from __future__ import annotations

from ..control.program import (
    C_DOUBLE,
    C_FLOAT,
    PYTHON,
    Constant,
    Dialect,
    Expr,
    LawProgram,
    State,
    lift,
    used_names,
    walk,
)

__all__ = [
    "C_DOUBLE",
    "C_FLOAT",
    "PYTHON",
    "Constant",
    "Dialect",
    "Expr",
    "LawProgram",
    "State",
    "lift",
    "used_names",
    "walk",
]
