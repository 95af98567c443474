"""Statements in C, Python and the batch engine's Python, so that the exported step and the
Kalman filter are written once (:mod:`depth_design.export.step`, :mod:`.filter_program`).

An :class:`Emitter` collects the lines of one function body. Its methods write
the few statement forms the step needs (declarations, assignments, counted loops,
conditions) in its language; expressions are strings in the syntax the two
languages share (arithmetic, indexing, calls, ``!=``), with a state field written
``@name`` (``s->name`` in C, ``s.name`` in Python) and literals from
:meth:`Emitter.lit`. A :class:`KernelEmitter` writes the same statements as the
compiled engine's functions of one run ``b`` (runs last, :mod:`.filter_program`).

Examples
--------
>>> for e in (CEmitter(), PythonEmitter()):
...     e.declare("acc", init=e.lit(0.0))
...     with e.loop("j", 4):
...         e.add("acc", "KF_H[0][j] * @x[j]")
...     print("\\n".join(e.lines))
real acc = 0.0;
for (int j = 0; j < 4; ++j) {
    acc += KF_H[0][j] * s->x[j];
}
acc = 0.0
for j in range(4):
    acc += KF_H[0][j] * s.x[j]
"""

from __future__ import annotations

import contextlib
import re
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from .program import C_DOUBLE, C_FLOAT, PYTHON, Dialect

__all__ = ["CEmitter", "Emitter", "KernelEmitter", "PythonEmitter"]

_FIELD = re.compile(r"@([A-Za-z_][A-Za-z0-9_]*)")
#: A name and its indices: ``kf_s[0][j]``, ``@P[i][k]``.
_INDEXED = re.compile(r"(@?[A-Za-z_][A-Za-z0-9_]*)((?:\[[A-Za-z0-9_]+\])+)")


class Emitter(ABC):
    """The lines of one function body in a target language.

    A language is its :attr:`dialect` (expressions, literals), the ``str.format``
    templates of its statement forms (:attr:`forms`) and the line that closes a block
    (:attr:`block_end`, none where indentation alone does); a block's body is one
    level deeper than its opening line.
    """

    dialect: Dialect
    indent_unit = "    "
    #: The statement forms: ``isfinite``, ``not``, ``or``, ``and`` (conditions),
    #: ``comment``, ``int`` (an integer local), ``assign``, ``add``, and the opening lines
    #: of ``loop`` (``{var}``, ``{n}``) and ``if`` blocks.
    forms: ClassVar[dict[str, str]]
    block_end: ClassVar[str | None] = None

    def __init__(self, level: int = 0) -> None:
        self.lines: list[str] = []
        self.level = level

    # ------------------------------------------------------------------ expressions
    def lit(self, value: float) -> str:
        """A float literal."""
        return self.dialect.literal(value)

    def x(self, text: str) -> str:
        """``text`` with its ``@field`` state reads in this language."""
        return _FIELD.sub(lambda m: self.dialect.state.format(m.group(1)), text)

    def eq_index(self, i: str, j: str) -> str:
        """The literal 1 when ``i == j``, else 0 (of ``real`` type)."""
        return f"({i} == {j} ? {self.lit(1.0)} : {self.lit(0.0)})"

    def diag(self, i: str, j: str, value: str) -> str:
        """Element ``[i][j]`` of the diagonal matrix of ``value`` (written for index ``i``)."""
        return f"({self.eq_index(i, j)}) * {value}"

    def h_term(self, i: str, j: str, term: str, h_first: bool = True) -> str:
        """The product of ``KF_H[i][j]``, the measurement matrix's element, and ``term``."""
        h = f"KF_H[{i}][{j}]"
        return f"{h} * {term}" if h_first else f"{term} * {h}"

    def isfinite(self, value: str) -> str:
        """The condition that ``value`` is finite."""
        return self.forms["isfinite"].format(value)

    def not_(self, cond: str) -> str:
        """The negation of ``cond``."""
        return self.forms["not"].format(cond)

    def or_(self, a: str, b: str) -> str:
        """``a`` or ``b``."""
        return self.forms["or"].format(a, b)

    def and_(self, a: str, b: str) -> str:
        """``a`` and ``b``."""
        return self.forms["and"].format(a, b)

    # ------------------------------------------------------------------ statements
    def line(self, text: str) -> None:
        """One line at the current indentation."""
        self.lines.append(self.indent_unit * self.level + text)

    def comment(self, text: str) -> None:
        """A comment line."""
        self.line(self.forms["comment"].format(text))

    @abstractmethod
    def declare(
        self, name: str, shape: tuple[int, ...] = (), init: str | None = None, const: bool = False
    ) -> None:
        """A ``real`` local: an array of ``shape`` (zero), or a scalar with ``init``."""

    def declare_int(self, name: str, init: str) -> None:
        """An integer local."""
        self.line(self.forms["int"].format(name, init))

    def assign(self, lhs: str, rhs: str) -> None:
        """``lhs = rhs``."""
        self.line(self.forms["assign"].format(self.x(lhs), self.x(rhs)))

    def add(self, lhs: str, rhs: str) -> None:
        """``lhs += rhs``."""
        self.line(self.forms["add"].format(self.x(lhs), self.x(rhs)))

    def loop(self, var: str, n: int) -> contextlib.AbstractContextManager[None]:
        """The block of a loop of ``var`` over ``0 … n−1``."""
        return self._block(self.forms["loop"].format(var=var, n=n))

    def if_(self, cond: str) -> contextlib.AbstractContextManager[None]:
        """The block run when ``cond`` holds."""
        return self._block(self.forms["if"].format(self.x(cond)))

    @contextlib.contextmanager
    def _block(self, opening: str) -> Iterator[None]:
        self.line(opening)
        self.level += 1
        yield
        self._close()

    def _close(self) -> None:
        self.level -= 1
        if self.block_end is not None:
            self.line(self.block_end)

    @abstractmethod
    def else_(self) -> None:
        """Right after an :meth:`if_` block: open its ``else`` block."""

    def end_else(self) -> None:
        """Close the ``else`` block."""
        self._close()


class CEmitter(Emitter):
    """C99: ``real`` is the generated file's floating type (``double`` or ``float``)."""

    forms: ClassVar[dict[str, str]] = {
        "isfinite": "isfinite({})", "not": "!({})", "or": "({} || {})", "and": "({} && {})",
        "comment": "/* {} */", "int": "int {} = {};", "assign": "{} = {};", "add": "{} += {};",
        "loop": "for (int {var} = 0; {var} < {n}; ++{var}) {{", "if": "if ({}) {{",
    }  # fmt: skip
    block_end = "}"

    def __init__(self, level: int = 0, single: bool = False) -> None:
        super().__init__(level)
        self.dialect = C_FLOAT if single else C_DOUBLE

    def declare(
        self, name: str, shape: tuple[int, ...] = (), init: str | None = None, const: bool = False
    ) -> None:
        dims = "".join(f"[{n}]" for n in shape)
        value = "" if init is None else f" = {self.x(init)}"
        self.line(f"{'const ' if const else ''}real {name}{dims}{value};")

    def else_(self) -> None:
        # the closing brace of the if_ block above is replaced by "} else {"
        last = self.lines.pop()
        self.lines.append(last[: len(last) - 1] + "} else {")
        self.level += 1


class PythonEmitter(Emitter):
    """Python: plain floats and lists (the generated module imports ``math`` alone)."""

    dialect = PYTHON
    forms: ClassVar[dict[str, str]] = {
        "isfinite": "math.isfinite({})", "not": "not ({})", "or": "({} or {})",
        "and": "({} and {})", "comment": "# {}", "int": "{} = {}", "assign": "{} = {}",
        "add": "{} += {}", "loop": "for {var} in range({n}):", "if": "if {}:",
    }  # fmt: skip

    def eq_index(self, i: str, j: str) -> str:
        return f"({self.lit(1.0)} if {i} == {j} else {self.lit(0.0)})"

    def declare(
        self, name: str, shape: tuple[int, ...] = (), init: str | None = None, const: bool = False
    ) -> None:
        if shape:
            value = f"[{self.lit(0.0)}] * {shape[-1]}"
            for n in reversed(shape[:-1]):
                value = f"[{value} for _ in range({n})]"
            self.line(f"{name} = {value}")
        else:
            self.line(f"{name} = {self.x(init) if init is not None else self.lit(0.0)}")

    def else_(self) -> None:
        self.line("else:")
        self.level += 1


class KernelEmitter(PythonEmitter):
    """The batch engine's Python: the statements of one run ``b``, read and written in the
    engine's arrays (runs last), for numba to compile.

    ``arrays`` maps each indexed name the statements read or write (a state field
    ``@x``, a constant ``KF_F``, the input ``y``) to the engine's element, a
    ``str.format`` template of the indices (``"P[{0}, {1}, b]"``). A local array
    (:meth:`declare` with a shape) is a slice of the run's scratch row ``W[b]``, at an
    offset kept for every function this emitter writes, so that one function's local
    is read by the next (:attr:`scratch` doubles in all); it is not zeroed (the filter
    writes each element before reading it).

    The measurement matrix is ``[I 0]`` (the engine's filters measure their first
    states, :class:`~depth_design.estimation.filter_model.FilterModel`), and a diagonal
    matrix is zero off its diagonal: their products are written as the element's term
    where it is 1 and as ``-0.0`` (which adding leaves unchanged) where it is 0 — the
    values of the exported products, without the products by zero.

    Examples
    --------
    >>> e = KernelEmitter({"@x": "X[{0}, b]", "y": "Y[0, {0}, b]"})
    >>> e.declare("kf_r", (3,))
    >>> with e.loop("i", 3):
    ...     e.assign("kf_r[i]", "y[i] - @x[i]")
    >>> print("\\n".join(e.lines))
    for i in range(3):
        W[b, 0 + i] = Y[0, i, b] - X[i, b]
    >>> e.scratch
    3
    """

    def __init__(self, arrays: dict[str, str], level: int = 0) -> None:
        super().__init__(level)
        self.arrays = dict(arrays)
        self.scratch = 0

    def x(self, text: str) -> str:
        def element(m: re.Match[str]) -> str:
            template = self.arrays.get(m.group(1))
            if template is None:
                return m.group(0)
            return template.format(*m.group(2)[1:-1].split("]["))

        out = _INDEXED.sub(element, text)
        if "@" in out:
            raise ValueError(f"a state field the engine does not hold: {text!r}")
        return out

    def diag(self, i: str, j: str, value: str) -> str:
        return f"({value} if {i} == {j} else -0.0)"

    def h_term(self, i: str, j: str, term: str, h_first: bool = True) -> str:
        return f"({term} if {i} == {j} else -0.0)"

    def declare(
        self, name: str, shape: tuple[int, ...] = (), init: str | None = None, const: bool = False
    ) -> None:
        if not shape:
            super().declare(name, shape, init, const)
            return
        if name not in self.arrays:
            strides = [int(np.prod(shape[d + 1 :])) for d in range(len(shape))]
            index = " + ".join(f"{{{d}}} * {s}" if s != 1 else f"{{{d}}}"
                               for d, s in enumerate(strides))  # fmt: skip
            self.arrays[name] = f"W[b, {self.scratch} + {index}]"
            self.scratch += int(np.prod(shape))

    @contextlib.contextmanager
    def function(self, name: str, args: str) -> Iterator[None]:
        """The block of a function ``name(args)``."""
        with self._block(f"def {name}({args}):"):
            yield
