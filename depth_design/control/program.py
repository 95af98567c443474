"""A control law's step as a small program, written once and rendered in C and Python.

A law writes its step (:meth:`~depth_design.control.base.ControlLaw.export_step`) with
a :class:`LawProgram`, the :class:`~depth_design.control.base.StepWriter` that records
it: it declares its constants and states, names its intermediate values and
gives every state's next value. The values are :class:`Expr` trees; a
:class:`Dialect` renders them with full parentheses, so that the target evaluates
them in the order Python does (left to right), the order of the reference loop's
python-control blocks, and a ``select`` rather than a branch, so that the rendered
step is one straight sequence of assignments.

The one program is rendered three ways: as the exported controller's C and Python
(:mod:`depth_design.export`, dialects :data:`C_DOUBLE`, :data:`C_FLOAT` and
:data:`PYTHON`), and as the batch engine's compiled step (:func:`kernel_source`,
dialect :data:`KERNEL`): a function of numba's subset of Python that reads run ``b``'s
constants from the batch's arrays (runs last) and its states from the rows of the
engine's state array.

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
>>> KERNEL.render(prog.lets[0][1])
'((P.K[b] * s_b) + 1.0)'
"""

from __future__ import annotations

import keyword
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.errors import ConfigError

__all__ = [
    "C_DOUBLE",
    "C_FLOAT",
    "KERNEL",
    "KERNEL_INPUTS",
    "PYTHON",
    "Constant",
    "Dialect",
    "Expr",
    "LawProgram",
    "State",
    "kernel_source",
    "lift",
    "used_names",
    "walk",
]

_BINARY = ("+", "-", "*", "/")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: C keywords and the names the generated code uses itself.
_RESERVED = {
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch",
    "typedef", "union", "unsigned", "void", "volatile", "while", "s", "y", "valid", "z_ref",
    "clip", "real", "math", "i", "j", "k", "state", "init", "step", "x", "y_held",
}  # fmt: skip


class Expr:
    """A value of a law's step: a literal, a name, an element of a constant, or an operation.

    Attributes
    ----------
    op : str
        ``"lit"``, ``"const"``, ``"state"``, ``"local"``, ``"input"``, ``"index"``,
        ``"+"``, ``"-"``, ``"*"``, ``"/"``, ``"neg"``, ``"clip"``, ``"select"``, ``"ne"``
        or ``"or"``.
    args : tuple
        The operands (for ``"lit"`` the float; for a name the name; for ``"index"``
        the constant's name and the indices).
    """

    __slots__ = ("args", "op")

    def __init__(self, op: str, *args: Any) -> None:
        self.op = op
        self.args = args

    def _bin(self, op: str, other: Any, swap: bool = False) -> Expr:
        o = lift(other)
        return Expr(op, o, self) if swap else Expr(op, self, o)

    def __add__(self, other: Any) -> Expr:
        return self._bin("+", other)

    def __radd__(self, other: Any) -> Expr:
        return self._bin("+", other, swap=True)

    def __sub__(self, other: Any) -> Expr:
        return self._bin("-", other)

    def __rsub__(self, other: Any) -> Expr:
        return self._bin("-", other, swap=True)

    def __mul__(self, other: Any) -> Expr:
        return self._bin("*", other)

    def __rmul__(self, other: Any) -> Expr:
        return self._bin("*", other, swap=True)

    def __truediv__(self, other: Any) -> Expr:
        return self._bin("/", other)

    def __rtruediv__(self, other: Any) -> Expr:
        return self._bin("/", other, swap=True)

    def __neg__(self) -> Expr:
        return Expr("neg", self)

    def __bool__(self) -> bool:
        raise TypeError("an exported step's value has no truth value: use StepWriter.select")

    def __repr__(self) -> str:
        return f"Expr({PYTHON.render(self)})"


def lift(value: Any) -> Expr:
    """``value`` as an expression (a Python number becomes a literal)."""
    if isinstance(value, Expr):
        return value
    if isinstance(value, (bool, np.bool_)):
        raise TypeError("a condition is not a number: use StepWriter.select")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"an exported step's literal must be finite; got {v!r}")
    return Expr("lit", v)


class _Matrix:
    """The elements of a named constant array, as :class:`Expr` (``m[i]``, ``m[i][j]``)."""

    def __init__(self, name: str, shape: tuple[int, ...], index: tuple[int, ...] = ()) -> None:
        self.name, self.shape, self.index = name, shape, index

    def __getitem__(self, i: int) -> Any:
        depth = len(self.index)
        if not 0 <= i < self.shape[depth]:
            raise IndexError(f"{self.name}{list(self.index)}[{i}] is outside {self.shape}")
        index = (*self.index, i)
        if len(index) == len(self.shape):
            return Expr("index", self.name, *index)
        return _Matrix(self.name, self.shape, index)


@dataclass(frozen=True)
class Constant:
    """A named constant of the design: its value, unit and where it comes from."""

    name: str
    value: np.ndarray  # a 0-d array for a scalar
    unit: str
    doc: str

    @property
    def scalar(self) -> bool:
        return self.value.ndim == 0


@dataclass(frozen=True)
class State:
    """A state of the exported law (zero at ``init``)."""

    name: str
    unit: str
    doc: str


def _check_name(name: str, upper: bool) -> str:
    if not isinstance(name, str) or not _NAME.match(name) or keyword.iskeyword(name):
        raise ValueError(f"an exported name must be an identifier; got {name!r}")
    if upper:
        taken = name.startswith("DEPTH_CONTROLLER")  # the header's macros
    else:
        taken = name in _RESERVED or name.startswith(("kf_", "fb_", "next_"))
    if taken:
        raise ValueError(f"{name!r} is a name the exported code uses itself")
    if upper != name.isupper():
        kind = "a constant's name must be upper case" if upper else "lower case"
        raise ValueError(f"{kind}: got {name!r}")
    return name


@dataclass
class LawProgram:
    """The exporter's :class:`~depth_design.control.base.StepWriter`: what a law's
    :meth:`~depth_design.control.base.ControlLaw.export_step` wrote.

    Attributes
    ----------
    constants : dict of str to Constant
        In the order they were declared.
    states : dict of str to State
        In the order they were declared.
    lets : list of (str, Expr)
        The step's named values, in order.
    updates : list of (str, Expr)
        Each state's next value (every state has one).
    """

    constants: dict[str, Constant] = field(default_factory=dict)
    states: dict[str, State] = field(default_factory=dict)
    lets: list[tuple[str, Expr]] = field(default_factory=list)
    updates: list[tuple[str, Expr]] = field(default_factory=list)
    inputs: tuple[str, ...] = ()

    def const(self, name: str, value: float, unit: str, doc: str) -> Expr:
        self._constant(name, np.asarray(float(value)), unit, doc)
        return Expr("const", name)

    def matrix(self, name: str, value: np.ndarray, unit: str, doc: str) -> _Matrix:
        arr = np.array(value, dtype=float)
        if arr.ndim not in (1, 2):
            raise ValueError(f"constant {name!r} must be a vector or a matrix; got {arr.shape}")
        self._constant(name, arr, unit, doc)
        return _Matrix(name, arr.shape)

    def _constant(self, name: str, value: np.ndarray, unit: str, doc: str) -> None:
        _check_name(name, upper=True)
        if not np.all(np.isfinite(value)):
            raise ConfigError(f"the design's {name} ({doc}) must be finite; got {value.tolist()}")
        old = self.constants.get(name)
        if old is not None:
            if old.value.shape != value.shape or not np.array_equal(old.value, value):
                raise ValueError(f"constant {name!r} declared twice with different values")
            return
        if name.lower() in self.states or any(n == name.lower() for n, _ in self.lets):
            raise ValueError(f"{name!r} names a state or a value already")
        self.constants[name] = Constant(name, value, unit, doc)

    def state(self, name: str, unit: str, doc: str) -> Expr:
        _check_name(name, upper=False)
        if name in self.states or name in self.inputs or any(n == name for n, _ in self.lets):
            raise ValueError(f"state {name!r} declared twice")
        self.states[name] = State(name, unit, doc)
        return Expr("state", name)

    def let(self, name: str, value: Any) -> Expr:
        _check_name(name, upper=False)
        if name in self.states or name in self.inputs or any(n == name for n, _ in self.lets):
            raise ValueError(f"value {name!r} named twice")
        self.lets.append((name, lift(value)))
        return Expr("local", name)

    def update(self, name: str, value: Any) -> None:
        if name not in self.states:
            raise ValueError(f"update of {name!r}, which is not a declared state")
        if any(n == name for n, _ in self.updates):
            raise ValueError(f"state {name!r} updated twice")
        self.updates.append((name, lift(value)))

    def input(self, name: str) -> Expr:
        """One of the step's inputs (the exporter's, not the law's: ``z_ref``, the fed-back
        signals)."""
        self.inputs = (*self.inputs, name)
        return Expr("input", name)

    def clip(self, value: Any, limit: Any) -> Expr:
        return Expr("clip", lift(value), lift(limit))

    def select(self, condition: Expr, if_true: Any, if_false: Any) -> Expr:
        if not isinstance(condition, Expr) or condition.op not in ("ne", "or"):
            raise TypeError("select needs a condition from StepWriter.ne or StepWriter.or_")
        return Expr("select", condition, lift(if_true), lift(if_false))

    def ne(self, a: Any, b: Any) -> Expr:
        return Expr("ne", lift(a), lift(b))

    def or_(self, a: Expr, b: Expr) -> Expr:
        for c in (a, b):
            if not isinstance(c, Expr) or c.op not in ("ne", "or"):
                raise TypeError("or_ needs conditions from StepWriter.ne or StepWriter.or_")
        return Expr("or", a, b)

    def check_complete(self) -> None:
        """Every state must have its next value."""
        missing = [n for n in self.states if n not in dict(self.updates)]
        if missing:
            raise ValueError(f"the law's step gives no next value to {', '.join(missing)}")


@dataclass(frozen=True)
class Dialect:
    """How a target language writes an expression.

    Attributes
    ----------
    name : str
        ``"c"`` or ``"python"``.
    state : str
        Format of a state's read (``{}`` the name).
    single : bool
        Whether literals are single precision (C ``float``).
    const, local : str
        Format of a constant's and of a named value's read (``{}`` the name).
    index : str
        Format of an element of a constant array (``{0}`` the name, ``{1}`` the indices
        joined by ``", "``); empty: ``NAME[i][j]``.
    """

    name: str
    state: str
    single: bool = False
    const: str = "{}"
    local: str = "{}"
    index: str = ""

    def literal(self, value: float) -> str:
        """A float literal that reads back as ``value`` (rounded to float when single)."""
        if self.single:
            text = f"{float(np.float32(value)):.9g}"
        else:
            text = repr(float(value))
        if not math.isfinite(float(text)):
            raise ConfigError(f"an exported constant must be finite; got {value!r}")
        if "." not in text and "e" not in text and "n" not in text:
            text += ".0"
        return text + ("f" if self.single and self.name == "c" else "")

    def render(self, e: Expr) -> str:
        """``e`` in this language, every operation in parentheses."""
        op, a = e.op, e.args
        if op == "lit":
            return self.literal(a[0])
        if op == "const":
            return self.const.format(a[0])
        if op == "local":
            return self.local.format(a[0])
        if op == "input":
            return str(a[0])
        if op == "state":
            return self.state.format(a[0])
        if op == "index":
            if self.index:
                return self.index.format(a[0], ", ".join(str(i) for i in a[1:]))
            return a[0] + "".join(f"[{i}]" for i in a[1:])
        if op in _BINARY:
            return f"({self.render(a[0])} {op} {self.render(a[1])})"
        if op == "neg":
            return f"(-{self.render(a[0])})"
        if op == "clip":
            return f"clip({self.render(a[0])}, {self.render(a[1])})"
        if op == "ne":
            return f"({self.render(a[0])} != {self.render(a[1])})"
        if op == "or":
            word = "||" if self.name == "c" else "or"
            return f"({self.render(a[0])} {word} {self.render(a[1])})"
        if op == "select":
            c, t, f = (self.render(x) for x in a)
            return f"({c} ? {t} : {f})" if self.name == "c" else f"({t} if {c} else {f})"
        raise ValueError(f"unknown operation {op!r}")

    def array(self, value: np.ndarray) -> str:
        """A constant array's initialiser (C braces, Python tuples)."""
        open_, close = ("{", "}") if self.name == "c" else ("(", ")")

        def rows(v: np.ndarray) -> str:
            if v.ndim == 1:
                items = [self.literal(x) for x in v]
                trail = "," if self.name == "python" and len(items) == 1 else ""
                return open_ + ", ".join(items) + trail + close
            return open_ + ", ".join(rows(r) for r in v) + close

        return rows(np.asarray(value, dtype=float))


C_DOUBLE = Dialect("c", "s->{}")
C_FLOAT = Dialect("c", "s->{}", single=True)
PYTHON = Dialect("python", "s.{}")
#: The batch engine's step: run ``b``'s constants from the batch's arrays ``P`` (runs
#: last), the states read into ``s_…`` and the named values ``v_…`` (apart from the
#: step's arguments ``P``, ``S``, ``b`` and the inputs).
KERNEL = Dialect("python", "s_{}", const="P.{}[b]", local="v_{}", index="P.{}[{}, b]")
#: The inputs of a law's step as the batch engine passes them, in its calling order
#: ``(params, state, b, z_ref, z, theta, q, delta_act)``: the names
#: :func:`kernel_source`'s function gives them (the exported step's names).
KERNEL_INPUTS = ("z_ref", "fb_z", "fb_theta", "fb_q", "fb_delta_act")


_LEAVES = ("lit", "const", "local", "input", "state", "index")


def walk(exprs: Sequence[Expr]) -> Iterator[Expr]:
    """Every node of ``exprs``, operations and their operands."""
    stack = list(exprs)
    while stack:
        e = stack.pop()
        yield e
        if e.op not in _LEAVES:
            stack.extend(e.args)


def used_names(exprs: Sequence[Expr], op: str) -> set[str]:
    """The names of kind ``op`` (``"const"``, ``"index"``, ``"state"`` …) ``exprs`` read."""
    return {e.args[0] for e in walk(exprs) if e.op == op}


def kernel_source(program: LawProgram, u: Expr, delta_cmd: Expr, class_name: str) -> str:
    """The Python source of a module holding ``program`` as the batch engine's step.

    The module defines ``class_name``, a ``NamedTuple`` with one field per constant
    (each an array with the runs on its last axis: ``(B,)`` for a scalar, ``(n, B)``
    for a vector, ``(n, m, B)`` for a matrix), and ``step(P, S, b, z_ref, z, theta, q,
    delta_act) -> (u, delta_cmd, saturated)``, in numba's subset of Python: for run
    ``b`` it reads the states from the rows of ``S`` (in the order they were declared),
    computes the named values in order, writes every state's next value and returns
    the command before saturation, the saturated one and whether they differ. The
    floating-point operations are the program's, in its order.

    Examples
    --------
    >>> prog = LawProgram()
    >>> e = prog.let("e", prog.input("z_ref") - prog.input("fb_z"))
    >>> k = prog.const("K", 0.5, "rad/m", "a gain")
    >>> acc = prog.state("acc", "m", "the sum of the errors")
    >>> u = prog.let("u", k * (e + acc))
    >>> d = prog.let("delta_cmd", prog.clip(u, 0.3))
    >>> prog.update("acc", prog.select(prog.ne(d, u), acc, acc + e))
    >>> print(kernel_source(prog, u, d, "Gain").split("\\n\\n\\n")[-1])
    def step(P, S, b, z_ref, fb_z, fb_theta, fb_q, fb_delta_act):
        s_acc = S[0, b]
        v_e = (z_ref - fb_z)
        v_u = (P.K[b] * (v_e + s_acc))
        v_delta_cmd = clip(v_u, 0.3)
        S[0, b] = (s_acc if (v_delta_cmd != v_u) else (s_acc + v_e))
        return v_u, v_delta_cmd, (v_delta_cmd != v_u)
    <BLANKLINE>
    """
    program.check_complete()
    if not _NAME.match(class_name) or keyword.iskeyword(class_name):
        raise ValueError(f"class_name must be an identifier; got {class_name!r}")
    for name in program.inputs:
        if name not in KERNEL_INPUTS:
            passed = ", ".join(KERNEL_INPUTS)
            raise ValueError(f"the step reads input {name!r}; the batch engine passes {passed}")
    r = KERNEL.render
    fields = [f"    {c}: np.ndarray" for c in program.constants] or ["    pass"]
    body = [f"    s_{n} = S[{i}, b]" for i, n in enumerate(program.states)]
    body += [f"    v_{n} = {r(v)}" for n, v in program.lets]
    rows = {n: i for i, n in enumerate(program.states)}
    body += [f"    S[{rows[n]}, b] = {r(v)}" for n, v in program.updates]
    ru, rd = r(u), r(delta_cmd)
    body.append(f"    return {ru}, {rd}, ({rd} != {ru})")
    return "\n".join(
        [
            '"""A control law\'s step for the batch engine, rendered from its program by',
            'depth_design.control.program.kernel_source."""',
            "",
            "from typing import NamedTuple",
            "",
            "import numpy as np",
            "",
            "from depth_design.core.compiled import clip",
            "",
            "",
            f"class {class_name}(NamedTuple):",
            '    """Each constant of the step, per run (runs last)."""',
            "",
            *fields,
            "",
            "",
            f"def step(P, S, b, {', '.join(KERNEL_INPUTS)}):",
            *body,
            "",
        ]
    )
