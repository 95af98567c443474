"""The package's layers: every import goes down a layer, none goes up, none closes a cycle.

Every module of ``depth_design`` is parsed (:mod:`ast`, nothing is imported) and
every import statement of it is read, those inside functions included and
``if TYPE_CHECKING:`` blocks left out (they are for type checkers only) but in a
package's ``__init__``, where they list the names it re-exports (imported on first
use, :mod:`depth_design.core.lazy`). An import of ``depth_design.x.y`` from
``depth_design.a.b`` must go to the same package or to a lower layer of
:data:`LAYERS`; and the graph of module imports must have no cycle at all (a
package's ``__init__`` counts as a module that imports what it re-exports).

The layers, bottom to top, are written down here and in ``docs/architecture.md``;
a new package must be placed in :data:`LAYERS` before its modules can import or
be imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "depth_design"

#: The layers, bottom first. A module may import from its own package and from any
#: package of a lower layer; packages on one line are siblings and do not import
#: each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("model",),
    ("estimation",),
    ("control",),
    ("config",),
    ("system",),
    ("simulation",),
    ("analysis", "identification", "export"),
    ("tuning", "campaigns"),
    ("scheduling",),
    ("reporting",),
    ("interactive",),
    ("cli",),
    ("",),  # the package root: depth_design/__init__.py and __main__.py
)
RANK = {pkg: i for i, row in enumerate(LAYERS) for pkg in row}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_package(name: str) -> bool:
    return (ROOT.parent / name.replace(".", "/") / "__init__.py").exists()


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for inner in node.body:
                skip.update(id(n) for n in ast.walk(inner))
    return skip


def imports_of(path: Path, name: str | None = None) -> list[tuple[str, int]]:
    """The ``depth_design`` modules ``path`` imports, with the line of each import.

    ``name`` is the module's dotted name (default: from its place in the package).
    ``from . import x`` is an import of the submodule ``x`` when there is one, else of
    the package itself.
    """
    name = _module_name(path) if name is None else name
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    skip = set() if path.name == "__init__.py" else _type_checking_nodes(tree)
    out: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.startswith("depth_design")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("depth_design"):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.append((sub if _is_package(sub) or _exists(sub) else target, node.lineno))
    return out


def _exists(module: str) -> bool:
    return (ROOT.parent / (module.replace(".", "/") + ".py")).exists()


def _layer_of(module: str) -> str:
    """The package of a module (``""`` for the root's own modules: ``__init__``, ``__main__``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and _is_package(f"depth_design.{parts[1]}") else ""


MODULES = sorted(ROOT.rglob("*.py"))
GRAPH = {_module_name(p): imports_of(p) for p in MODULES}


def test_every_package_has_a_layer() -> None:
    packages = {_layer_of(m) for m in GRAPH}
    assert packages <= set(RANK), f"packages without a layer: {sorted(packages - set(RANK))}"
    # the root holds no modules but the package's __init__ and __main__
    assert {m for m in GRAPH if _layer_of(m) == ""} == {"depth_design", "depth_design.__main__"}


@pytest.mark.parametrize("module", sorted(GRAPH), ids=sorted(GRAPH))
def test_imports_go_down(module: str) -> None:
    here = _layer_of(module)
    bad = []
    for target, line in GRAPH[module]:
        there = _layer_of(target)
        if there != here and RANK[there] >= RANK[here]:
            bad.append(f"line {line}: {target} (layer {there!r} is not below {here!r})")
    assert not bad, f"{module} imports up or sideways: " + "; ".join(bad)


def test_no_import_cycle() -> None:
    edges = {m: {t for t, _ in targets if t in GRAPH and t != m} for m, targets in GRAPH.items()}
    state: dict[str, int] = {}  # 1 on the path, 2 done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                return [*stack[stack.index(t) :], t]
            if t not in state and (cycle := visit(t)) is not None:
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (cycle := visit(m)) is not None:
            pytest.fail("import cycle: " + " → ".join(cycle))


def test_the_checker_sees_imports_inside_functions_and_skips_type_checking(
    tmp_path: Path,
) -> None:
    # the checker itself: an import inside a function is seen, one under TYPE_CHECKING is not
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from ..reporting import report\n"
        "def f():\n"
        "    from ..analysis import margins\n"
        "    import depth_design.cli\n"
        "    return margins\n"
    )
    found = {t for t, _ in imports_of(probe, "depth_design.model.probe")}
    assert found == {"depth_design.analysis.margins", "depth_design.cli"}


def test_modules_are_about_one_thing_in_size() -> None:
    # a guide, not a rule of style: a module past ~800 lines is holding several subjects
    long = {_module_name(p): n for p in MODULES if (n := len(p.read_text().splitlines())) > 800}
    assert not long, f"modules over 800 lines: {long}"
