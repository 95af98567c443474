"""Names a package re-exports, imported from their modules when first used (PEP 562).

A package's ``__init__`` lists what it re-exports under ``if TYPE_CHECKING:`` (for
type checkers and editors) and in a table of the same names by module, which
:func:`lazy_exports` turns into the package's ``__getattr__`` and ``__dir__``:
importing the package imports none of its modules, and a name's module (with
what it imports: python-control, scipy, matplotlib, …) is imported when the
name is first looked up. A name re-exported from a submodule of the same name
(``analysis.discretization_study``, the function of the module
``analysis/discretization_study.py``) stays the function once the submodule is
imported, as it would after ``from .discretization_study import discretization_study``.

Examples
--------
>>> import types
>>> pkg = types.ModuleType("pkg")
>>> sys.modules["pkg"] = pkg
>>> pkg.__getattr__, pkg.__dir__ = lazy_exports("pkg", {"json.decoder": ("JSONDecodeError",)})
>>> pkg.JSONDecodeError.__name__
'JSONDecodeError'
>>> "JSONDecodeError" in dir(pkg)
True
>>> pkg.nothing
Traceback (most recent call last):
...
AttributeError: module 'pkg' has no attribute 'nothing'
>>> del sys.modules["pkg"]
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_exports"]

#: The names of each package that are re-exported from a submodule of the same name.
_SHADOWED: dict[str, frozenset[str]] = {}


class _Package(types.ModuleType):
    """A package that keeps a name it re-exports from the submodule of the same name when
    the import system sets that submodule as its attribute."""

    def __setattr__(self, name: str, value: Any) -> None:
        if (
            isinstance(value, types.ModuleType)
            and name in _SHADOWED.get(self.__name__, ())
            and value.__name__ == f"{self.__name__}.{name}"
        ):
            value = getattr(value, name)
        super().__setattr__(name, value)


def lazy_exports(
    package: str, exports: Mapping[str, Iterable[str]], submodules: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package that imports its names on first use.

    Parameters
    ----------
    package : str
        The module each name's module is relative to (the ``__init__``'s
        ``__name__``): the modules are imported with :func:`importlib.import_module`
        relative to it.
    exports : mapping of str to iterable of str
        The names re-exported, by the module that defines them, written as in a
        ``from`` import relative to ``package`` (``".config"``, ``"..core.errors"``) or
        absolute.
    submodules : iterable of str
        Modules of the package that are attributes of it too (``package.config``),
        imported when first looked up.

    Returns
    -------
    __getattr__, __dir__
        For the package's namespace. A name is looked up in its module once, then
        kept in the package's namespace.
    """
    where = {name: module for module, names in exports.items() for name in names}
    modules = frozenset(submodules)
    shadowed = frozenset(
        name
        for name, module in where.items()
        if importlib.util.resolve_name(module, package) == f"{package}.{name}"
    )
    if shadowed:
        _SHADOWED[package] = shadowed
        sys.modules[package].__class__ = _Package

    def __getattr__(name: str) -> Any:
        if name in where:
            value = getattr(importlib.import_module(where[name], package), name)
        elif name in modules:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *where, *modules})

    return __getattr__, __dir__
