"""MkDocs hooks: the pages generated from the code at build time.

Nothing here is written twice. At each build this hook

* writes the configuration reference from the dataclasses' field metadata
  (``doc``, ``unit``, the constraint's ``describe()``, the default) and the
  ``Attributes`` sections of their docstrings;
* writes the CLI reference from ``depth_design.cli.build_parser()``;
* writes one API page per public module of ``depth_design`` (rendered by
  mkdocstrings) and adds them, and the notebooks, to the navigation;
* adds the executed notebooks (``notebooks/*.py`` run on a fresh kernel; or the
  executed ``.ipynb`` files found in ``$DEPTH_DESIGN_EXECUTED_NOTEBOOKS``, as the
  test suite passes them) for mkdocs-jupyter to render with their outputs;
* replaces ``<!-- generated: NAME -->`` markers in the hand-written pages with
  text taken from the code (the loop's step order) or measured by the library
  (the paper design's poles, margins and simulated run).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import inspect
import math
import os
import pkgutil
import re
import shutil
import tempfile
import typing
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import tomli_w
from mkdocs.config.defaults import MkDocsConfig
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files
from mkdocs.structure.pages import Page

PACKAGE = "depth_design"
#: Modules left out of the API reference: the command-line shell (see the CLI reference)
#: and private helpers (a module whose name, at any level, starts with ``_``).
API_EXCLUDE = re.compile(r"^depth_design\.(cli(\..*)?|(.*\.)?_.*)$")
MARKER = re.compile(r"<!--\s*generated:\s*([a-z0-9-]+)\s*-->")
NOTEBOOKS_ENV = "DEPTH_DESIGN_EXECUTED_NOTEBOOKS"


def _root(config: MkDocsConfig) -> Path:
    return Path(config.config_file_path).resolve().parent


# --------------------------------------------------------------------------- API pages


def api_modules() -> list[str]:
    """Public modules of the package, sorted (the package itself first)."""
    pkg = importlib.import_module(PACKAGE)
    names = [PACKAGE]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{PACKAGE}."):
        if not API_EXCLUDE.match(info.name):
            names.append(info.name)
    return sorted(set(names), key=lambda n: (n != PACKAGE, n))


def _api_page(module: str) -> str:
    return f"# `{module}`\n\n::: {module}\n"


def _api_path(module: str) -> str:
    return f"api/{module}.md"


# ----------------------------------------------------------------- notebooks


def notebook_sources(root: Path) -> list[Path]:
    return sorted((root / "notebooks").glob("*.py"))


def _executed_notebooks(root: Path) -> dict[str, Path]:
    """Executed ``.ipynb`` of every notebook, by stem."""
    given = os.environ.get(NOTEBOOKS_ENV)
    sources = notebook_sources(root)
    if given:
        folder = Path(given)
        found = {p.stem: p for p in sorted(folder.glob("*.ipynb"))}
        missing = sorted({s.stem for s in sources} - set(found))
        if missing:
            raise RuntimeError(f"${NOTEBOOKS_ENV} ({folder}) lacks executed {', '.join(missing)}")
        return {s.stem: found[s.stem] for s in sources}
    from depth_design.interactive.notebooks import execute_notebook

    out = Path(tempfile.mkdtemp(prefix="depth-design-notebooks-"))
    return {s.stem: execute_notebook(s).write_ipynb(out / f"{s.stem}.ipynb") for s in sources}


def _notebook_title(source: Path) -> str:
    for line in source.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^#\s*#\s+(.+)$", line)
        if m:
            return m.group(1).strip()
    return source.stem


# --------------------------------------------------------- configuration reference


def _attribute_docs(cls: type) -> dict[str, str]:
    """The numpydoc ``Attributes`` descriptions of a class, by name, joined on one line."""
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    m = re.search(r"^Attributes\n-+\n(.*?)(?:\n\n[A-Z][a-z ]+\n-+\n|\Z)", doc, re.S | re.M)
    if not m:
        return out
    name: str | None = None
    for line in m.group(1).splitlines():
        head = re.match(r"^(\w+)\s*:", line)
        if head and not line.startswith(" "):
            name = head.group(1)
            out[name] = ""
        elif name and line.strip():
            out[name] = (out[name] + " " + line.strip()).strip()
    return out


def _toml_value(value: Any) -> str:
    """A default as it is written in a TOML file, on one line."""
    if value is None:
        return "unset"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return tomli_w.dumps({"k": value}).strip().removeprefix("k = ")


def rst_to_md(text: str) -> str:
    """Sphinx cross-reference roles (``:func:`~a.b.c```) as Markdown code (``c``)."""

    def role(m: re.Match[str]) -> str:
        target = m.group(2)
        return f"`{target.rsplit('.', 1)[-1] if m.group(1) else target}`"

    return re.sub(r":[a-z]+:`(~?)([\w.]+)`", role, text)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _type_name(cls: type, f: dataclasses.Field[Any]) -> str:
    try:
        hint = typing.get_type_hints(cls)[f.name]
    except Exception:
        return str(f.type)
    text = str(hint).replace("typing.", "")
    return {"<class 'float'>": "float", "<class 'int'>": "int", "<class 'str'>": "str"}.get(
        text, text
    )


def configuration_reference() -> str:
    """The configuration reference page, generated from :data:`depth_design.config.SECTIONS`."""
    from depth_design.config import SECTIONS

    lines = [
        "# Configuration reference",
        "",
        "Every key of a configuration file, generated from the parameter dataclasses at build",
        "time: the type, the default (the paper's value with the readings of its notes), the",
        "unit, what is allowed (the same constraint that validates a value at construction) and",
        "the meaning. Every key is optional; an unknown section or key is an error.",
        "",
    ]
    for section, cls in SECTIONS.items():
        summary = rst_to_md((inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " "))
        described = _attribute_docs(cls)
        lines += [f"## `[{section}]`", "", summary, ""]
        lines += [
            "| key | type | default | unit | allowed | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for f in dataclasses.fields(cls):
            meta = f.metadata
            if f.default is not dataclasses.MISSING:
                default: Any = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                default = None
            if dataclasses.is_dataclass(default):
                default = "(table)"
            constraint = meta.get("constraint")
            allowed = constraint.describe() if constraint is not None else "—"
            meaning = rst_to_md(described.get(f.name) or meta.get("doc", ""))
            row = [
                f"`{f.name}`",
                _type_name(cls, f),
                f"`{_toml_value(default)}`" if default != "(table)" else "table",
                meta.get("unit", "") or "—",
                allowed,
                meaning,
            ]
            lines.append("| " + " | ".join(_md_cell(str(c)) for c in row) + " |")
        lines.append("")
    from depth_design import Config, config_to_toml

    lines += [
        "## The whole default file",
        "",
        "`config_to_toml(Config())`, as `depth-design simulate` writes it beside every run:",
        "",
        "```toml",
        config_to_toml(Config()).rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------- CLI reference


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def cli_reference() -> str:
    """The CLI reference page, generated from ``depth_design.cli.build_parser()``."""
    from depth_design.cli import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "96"  # argparse wraps help to the terminal width
    try:
        parser = build_parser()
        lines = [
            "# CLI reference",
            "",
            "`depth-design` (also `python -m depth_design`), generated from the argument parser",
            "at build time. Every subcommand exits with status 0 on success and 2 on bad input",
            "(one line on stderr naming the key, the value and what is allowed); `--debug`",
            "shows the traceback instead. Subcommands that check a design say which other",
            "statuses they use in their own help.",
            "",
            "```text",
            parser.format_help().rstrip(),
            "```",
            "",
        ]
        for name, sub in _subcommands(parser).items():
            lines += [f"## `depth-design {name}`", "", "```text", sub.format_help().rstrip()]
            lines += ["```", ""]
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(lines)


# ------------------------------------------------------------ generated markers


def loop_step_order() -> str:
    """The step order of one sample, from :mod:`depth_design.simulation.loop`'s docstring."""
    import depth_design.simulation.loop as loop

    doc = inspect.getdoc(loop) or ""
    m = re.search(r"in this order:\n\n(.*?)\n\n", doc, re.S)
    if not m:
        raise RuntimeError(
            "depth_design.simulation.loop's docstring no longer lists its step order"
        )
    body = m.group(1)
    after = doc[m.end() :].split("\n\nExamples")[0].strip()
    return rst_to_md(f"{body}\n\n{after}\n")


@functools.cache
def _paper_run() -> tuple[Any, list[warnings.WarningMessage]]:
    """The paper's scenario simulated once per build, with the warnings it raised."""
    from depth_design import Config, simulate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = simulate(Config())
    return result, list(caught)


def paper_limit_cycle() -> str:
    """The describing function's limit cycle of the paper's design beside the simulated one."""
    from depth_design import Config
    from depth_design.analysis.limitcycle import limit_cycle

    result, _ = _paper_run()
    lc = limit_cycle(Config(), result)
    p, m = lc.prediction, lc.measured
    if not p.predicted or m is None:
        return "The describing function predicts no limit cycle for this design.\n"
    rows = [
        ("frequency", f"{p.frequency_rad_s:.4g} rad/s", f"{m.frequency_rad_s:.4g} rad/s"),
        ("period", f"{2 * math.pi / p.frequency_rad_s:.3g} s", f"{m.period_s:.3g} s"),
        ("depth amplitude", f"{p.amplitudes['z']:.3g} m", f"{m.first_harmonic['z']:.3g} m"),
        (
            "pitch amplitude",
            f"{p.amplitudes['theta']:.3g} rad",
            f"{m.first_harmonic['theta']:.3g} rad",
        ),
        ("rate amplitude", f"{p.amplitudes['q']:.3g} rad/s", f"{m.first_harmonic['q']:.3g} rad/s"),
    ]
    lines = [
        f"| limit cycle | describing function ({p.model}) | simulated (from {m.t_from:g} s) |",
        "|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


def paper_run_measured() -> str:
    """The paper's scenario with its published gains, simulated: the figures beside its claims."""
    result, caught = _paper_run()
    m = result.metrics()
    tr, co = m.tracking, m.control
    rows = [
        ("depth error, max", f"{tr.z.max_abs:.2f} m", "13 m (Fig. 5)"),
        ("pitch, max", f"{tr.theta.max_abs:.3f} rad", "1.24 rad (Fig. 5)"),
        ("pitch rate, max", f"{tr.q.max_abs:.3f} rad/s", "1.26 rad/s (Fig. 5)"),
        ("depth MAE over the run", f"{tr.z.mae:.2f} m", "≈ 0.5 m in steady state (Fig. 6)"),
        (
            "command saturated",
            f"{100 * co.saturated_fraction:.1f} % of the run "
            f"(longest {co.longest_saturation_s:.2f} s)",
            '"no prolonged saturation" (Fig. 4)',
        ),
    ]
    for s in m.steps:
        settle = "never" if s.settling_time is None else f"{s.settling_time:.2f} s"
        rows.append((f"settling after the {s.size:+g} m step", settle, "< 3 s (§3)"))
    lines = ["| quantity | simulated | the paper says |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    said = sorted({str(w.message) for w in caught})
    if said:
        lines += ["", "The simulation warned, before it ran:", ""]
        lines += [f"* `{text}`" for text in said]
    return "\n".join(lines) + "\n"


def _pole_text(p: complex) -> str:
    return f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g} {p.imag:+.4g}j"


def paper_loop_analysis() -> str:
    """Stability and margins of the paper design's three loops."""
    from depth_design import Config
    from depth_design.analysis import continuous_loop, discrete_loop, estimator_loop
    from depth_design.analysis.margins import loop_margins

    cfg = Config()
    lines = [
        "| loop | stable | GM [dB] | PM [deg] | closed-loop poles outside the stable region |",
        "|---|---|---|---|---|",
    ]
    names = {
        "continuous `L(s) = C(s)·G(s)`": continuous_loop(cfg),
        "discrete, depth fed back (Euler, ts = 0.02 s)": discrete_loop(cfg),
        "discrete, with the Kalman filter inside": estimator_loop(cfg),
    }
    for name, L in names.items():
        m = loop_margins(L)
        if m.dt is None:
            bad = [p for p in m.poles if p.real >= 0]
        else:
            bad = [p for p in m.poles if abs(p) >= 1]
        where = ", ".join(_pole_text(p) for p in bad) or "none"
        lines.append(
            f"| {name} | {'yes' if m.stable else '**no**'} | {m.gm_db:.2f} | {m.pm_deg:.1f} "
            f"| {where} |"
        )
    return "\n".join(lines) + "\n"


def report_sections() -> str:
    """The sections of the design report.

    From :data:`depth_design.reporting.design_report.DESIGN_SECTIONS`.
    """
    from depth_design.reporting.design_report import DESIGN_SECTIONS, OPTIONAL_SECTIONS

    sections = {**DESIGN_SECTIONS, **OPTIONAL_SECTIONS}
    return (
        "\n".join(
            f"{i}. **{title}**: {what}." for i, (title, what) in enumerate(sections.items(), 1)
        )
        + "\n"
    )


def paper_gate() -> str:
    """The CI gate's verdict on the paper's design, as ``depth-design margins --check`` says it."""
    from depth_design import Config
    from depth_design.analysis import continuous_loop, discrete_loop, estimator_loop
    from depth_design.analysis.gate import check_margins
    from depth_design.analysis.margins import loop_margins

    cfg = Config()
    loops = {
        "continuous": continuous_loop(cfg),
        "discrete": discrete_loop(cfg),
        "estimator_loop": estimator_loop(cfg),
    }
    gate = check_margins({key: loop_margins(L) for key, L in loops.items()})
    return "```text\n" + gate.summary() + "\n```\n"


def _markers() -> dict[str, Callable[[], str]]:
    return {
        "loop-step-order": loop_step_order,
        "paper-run-measured": paper_run_measured,
        "paper-loop-analysis": paper_loop_analysis,
        "paper-gate": paper_gate,
        "paper-limit-cycle": paper_limit_cycle,
        "report-sections": report_sections,
    }


# ------------------------------------------------------------------ mkdocs events


def on_config(config: MkDocsConfig) -> MkDocsConfig:
    root = _root(config)
    nav = list(config.nav or [])
    notebooks = [{_notebook_title(s): f"notebooks/{s.stem}.ipynb"} for s in notebook_sources(root)]
    api = [{m: _api_path(m)} for m in api_modules()]
    nav += [{"Notebooks": notebooks}, {"API reference": api}]
    config.nav = nav
    return config


@event_priority(100)  # before mkdocs-jupyter's on_files, which claims the notebooks
def on_files(files: Files, config: MkDocsConfig) -> Files:
    root = _root(config)
    config_page = configuration_reference()
    files.append(File.generated(config, "reference/configuration.md", content=config_page))
    files.append(File.generated(config, "reference/cli.md", content=cli_reference()))
    for module in api_modules():
        files.append(File.generated(config, _api_path(module), content=_api_page(module)))
    # mkdocs-jupyter reads a notebook from its file's src_dir, so the executed notebooks are
    # laid out as a folder of their own rather than added as generated files
    src_dir = Path(tempfile.mkdtemp(prefix="depth-design-docs-notebooks-"))
    (src_dir / "notebooks").mkdir()
    for stem, path in _executed_notebooks(root).items():
        shutil.copyfile(path, src_dir / "notebooks" / f"{stem}.ipynb")
        uri = f"notebooks/{stem}.ipynb"
        files.append(File(uri, str(src_dir), config.site_dir, config.use_directory_urls))
    return files


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    if not MARKER.search(markdown):
        return markdown
    makers = _markers()

    def replace(m: re.Match[str]) -> str:
        name = m.group(1)
        if name not in makers:
            raise KeyError(f"{page.file.src_uri}: no generator for marker {name!r}")
        return makers[name]()

    return MARKER.sub(replace, markdown)
