"""The documentation site builds with ``mkdocs build --strict`` (warnings are errors).

The generated pages (configuration and CLI reference, API pages, notebooks with
their outputs, measured figures) are checked against the code they come from.
The notebooks are executed once for the whole test session
(:mod:`depth_design.interactive.notebooks`) and handed to the build as ``.ipynb`` files.
"""

from __future__ import annotations

import dataclasses
import html
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

from depth_design.cli import build_parser
from depth_design.config import SECTIONS
from depth_design.interactive.notebooks import execute_notebook, notebook_sources

ROOT = Path(__file__).resolve().parents[1]

# the first test to use the site executes the six notebooks (when the notebook tests have not
# yet) and builds the site: more than the suite's default per-test timeout on a busy machine.
# Under pytest-xdist (``make test``) the site and the notebook tests share one worker, so
# each notebook is executed once in the whole run.
pytestmark = [pytest.mark.timeout(1800), pytest.mark.xdist_group("notebooks")]


def _hooks() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("docs")
    notebooks = tmp / "notebooks"
    for source in notebook_sources(ROOT):
        execute_notebook(source).write_ipynb(notebooks / f"{source.stem}.ipynb")
    out = tmp / "site"
    env = dict(
        os.environ,
        DEPTH_DESIGN_EXECUTED_NOTEBOOKS=str(notebooks),
        NO_MKDOCS_2_WARNING="1",
        MPLBACKEND="Agg",
    )
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", "mkdocs.yml", "-d", out],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "WARNING" not in proc.stderr, proc.stderr
    return out


def _page(site: Path, path: str) -> str:
    return html.unescape((site / path / "index.html").read_text(encoding="utf-8"))


def test_site_has_every_page(site: Path) -> None:
    for page in ("architecture", "model", "algorithm", "reference/configuration",
                 "reference/cli", "report", "tuning", "faults"):  # fmt: skip
        assert (site / page / "index.html").is_file(), page
    assert (site / "ci-gate" / "index.html").is_file()
    assert (site / "index.html").is_file()


def test_configuration_reference_lists_every_key(site: Path) -> None:
    text = _page(site, "reference/configuration")
    for section, cls in SECTIONS.items():
        assert f"[{section}]" in text
        for f in dataclasses.fields(cls):
            assert f"{f.name}" in text, f"{section}.{f.name}"
            constraint = f.metadata.get("constraint")
            if constraint is not None:
                assert constraint.describe() in text, f"{section}.{f.name}"
            if f.metadata.get("unit"):
                assert f.metadata["unit"] in text


def test_configuration_reference_rows_match_the_dataclasses() -> None:
    page = _hooks().configuration_reference()
    from depth_design.config import Controller

    row = next(line for line in page.splitlines() if line.startswith("| `u_limit_deg`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == f"`{Controller().u_limit_deg!r}`"
    assert cells[3] == "deg"
    assert cells[4] == "a float in the range (0, 90)"


def test_cli_reference_has_every_subcommand_and_option(site: Path) -> None:
    text = _page(site, "reference/cli")
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, subparser in sub.choices.items():  # type: ignore[attr-defined]
        assert f"depth-design {name}" in text
        for action in subparser._actions:
            for option in action.option_strings:
                assert option in text, f"{name} {option}"


def test_step_order_comes_from_the_loop_docstring(site: Path) -> None:
    import depth_design.simulation.loop as loop

    text = _page(site, "algorithm")
    first_step = re.search(r"\n1\. ``(.*?)``", loop.__doc__ or "")
    assert first_step is not None
    assert first_step.group(1) in text
    assert "<!-- generated" not in (site / "algorithm" / "index.html").read_text()


def test_notebooks_are_rendered_with_their_outputs(site: Path) -> None:
    sources = notebook_sources(ROOT)
    assert sources
    for source in sources:
        page = (site / "notebooks" / source.stem / "index.html").read_text(encoding="utf-8")
        assert "data:image/png;base64," in page, source.stem


def test_api_reference_renders_docstrings(site: Path) -> None:
    text = _page(site, "api/depth_design.simulation.loop")
    assert "simulate" in text and "SimulationResult" in text
    assert "Run the closed loop" in text


def test_measured_figures_are_generated(site: Path) -> None:
    text = _page(site, "model")
    assert "<!-- generated" not in text
    assert "saturated" in text and "% of the run" in text
