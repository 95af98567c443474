"""The notebooks of ``notebooks/`` run top to bottom on a fresh kernel.

Each ``py:percent`` file is read with jupytext and executed with nbclient on a new
``python3`` kernel of this interpreter (:mod:`depth_design.interactive.notebooks`). A guard
counts them, so a notebook cannot silently drop out of the run, and each run time
is written to ``test-artifacts/notebook_times.json``.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from depth_design.interactive.notebooks import execute_notebook, notebook_sources

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"

#: The notebooks the documentation promises, in order.
EXPECTED = (
    "01_paper_reproduction",
    "02_loop_shaping",
    "03_discretisation",
    "04_kalman_filter",
    "05_tuning",
    "06_limit_cycle",
    "07_remus100_vehicle",
    "08_over_the_envelope",
)

SOURCES = notebook_sources(ROOT)
# one worker executes the notebooks for these tests and for the docs site (tests/test_docs.py)
pytestmark = pytest.mark.xdist_group("notebooks")


def test_exactly_the_eight_notebooks_are_executed() -> None:
    # The parametrised test below runs over SOURCES, the same glob of notebooks/*.py.
    assert [p.stem for p in SOURCES] == list(EXPECTED)


def _own_definitions(text: str) -> list[str]:
    """Functions and classes a notebook defines for itself (its cells parsed as Python)."""
    kinds = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
    return [
        f"{type(n).__name__} {n.name} (line {n.lineno})"
        for n in ast.walk(ast.parse(text))
        if isinstance(n, kinds)
    ]


def test_the_helper_check_finds_a_definition() -> None:
    text = "import depth_design as dd\n\ndef evaluate(d):\n    return d.margins()\n"
    assert _own_definitions(text) == ["FunctionDef evaluate (line 3)"]


@pytest.mark.parametrize("source", SOURCES, ids=[p.stem for p in SOURCES])
def test_notebook_defines_no_helper_of_its_own(source: Path) -> None:
    # The notebooks are written on ``Design``: an evaluation helper or a result class
    # defined in a notebook is something the library should provide.
    text = source.read_text(encoding="utf-8")
    assert _own_definitions(text) == []
    assert "dd.Design" in text


def _record_time(name: str, seconds: float, cpu_seconds: float) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / "notebook_times.json"
    times = json.loads(path.read_text()) if path.exists() else {}
    times[name] = {"wall_s": round(seconds, 2), "kernel_cpu_s": round(cpu_seconds, 2)}
    path.write_text(json.dumps(dict(sorted(times.items())), indent=2) + "\n")


def _text(cell: dict) -> str:
    return "".join(
        o.get("text", "") for o in cell.get("outputs", []) if o["output_type"] == "stream"
    )


@pytest.mark.parametrize("source", SOURCES, ids=[p.stem for p in SOURCES])
def test_notebook_runs_and_reports_what_it_found(source: Path) -> None:
    run = execute_notebook(source)
    _record_time(source.stem, run.seconds, run.cpu_seconds)
    print(f"{source.stem}: {run.seconds:.1f} s wall, {run.cpu_seconds:.1f} s kernel CPU")
    cells = run.notebook.cells
    errors = [o for c in cells for o in c.get("outputs", []) if o["output_type"] == "error"]
    assert not errors
    # opens with what it shows ...
    assert cells[0].cell_type == "markdown" and cells[0].source.lstrip().startswith("# ")
    # ... and closes with what it found, printed from the notebook's own variables
    code = [c for c in cells if c.cell_type == "code"]
    closing = _text(code[-1])
    assert "found" in "".join(c.source for c in cells[-3:]).lower()
    assert any(ch.isdigit() for ch in closing), closing
    # every notebook shows figures
    images = [o for c in code for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert images
