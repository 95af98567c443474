"""The computing packages import no matplotlib of their own; figures import it when drawn.

A fresh interpreter imports :mod:`depth_design.analysis`, :mod:`depth_design.tuning`,
:mod:`depth_design.campaigns`, the packages whose results draw themselves
(:mod:`~depth_design.simulation`, :mod:`~depth_design.scheduling`,
:mod:`~depth_design.identification`) and every submodule
of them (:func:`pkgutil.walk_packages`, checked against the modules' files so that none
is left out), with :func:`builtins.__import__` wrapped to record every import of matplotlib that a
module of ``depth_design`` makes: there must be none. The modules that draw import
:class:`matplotlib.figure.Figure` inside the functions that draw, and name it for type
checkers under ``if TYPE_CHECKING:``.

python-control, which the models are built with, imports ``matplotlib.pyplot`` itself
when it is imported (its ``freqplot`` module, python-control 0.10), so matplotlib is in
``sys.modules`` after these imports whatever depth_design does; what the test checks is
that none of the imports is depth_design's. A second check asks the same of a module
that imports neither python-control nor matplotlib through its own imports, the
campaign's table of runs, and there ``sys.modules`` holds no matplotlib at all.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import builtins, importlib, json, pkgutil, sys

real_import = builtins.__import__
made = set()


def recording_import(name, globals=None, locals=None, fromlist=(), level=0):
    importer = (globals or {}).get("__name__") or ""
    if level == 0 and name.partition(".")[0] == "matplotlib" and importer.startswith(
        "depth_design"
    ):
        made.add(importer)
    return real_import(name, globals, locals, fromlist, level)


builtins.__import__ = recording_import
first = sys.argv[1]
importlib.import_module(first)
alone = "matplotlib" in sys.modules
imported = []
for package in json.loads(sys.argv[2]):
    pkg = importlib.import_module(package)
    imported.append(package)


    def refuse(name):
        raise ImportError(f"{name} does not import")


    for info in pkgutil.walk_packages(pkg.__path__, package + ".", onerror=refuse):
        importlib.import_module(info.name)
        imported.append(info.name)
print(json.dumps({"made": sorted(made), "imported": imported, "alone": alone}))
"""


#: The packages whose every module must import without matplotlib: the computing ones,
#: and those whose results draw themselves (their figures modules import it when drawing).
PACKAGES = ("analysis", "tuning", "campaigns", "simulation", "scheduling", "identification")


def _modules_on_disk(package: str) -> set[str]:
    """Every module of ``depth_design.<package>`` by its file (a package by its ``__init__``)."""
    base = ROOT / "depth_design"
    out = set()
    for path in (base / package).rglob("*.py"):
        if not (path.parent / "__init__.py").exists():  # generated code in __pycache__
            continue
        parts = list(path.relative_to(base.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out.add(".".join(parts))
    return out


def _run(first: str) -> dict[str, object]:
    packages = json.dumps([f"depth_design.{p}" for p in PACKAGES])
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, first, packages],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out: dict[str, object] = json.loads(proc.stdout.splitlines()[-1])
    return out


def test_analysis_tuning_and_campaigns_import_no_matplotlib_of_their_own() -> None:
    out = _run("depth_design.campaigns.runs")
    imported = out["imported"]
    assert isinstance(imported, list)
    # every module of the packages was imported: none left out of the walk
    on_disk = set().union(*(_modules_on_disk(p) for p in PACKAGES))
    assert set(imported) == on_disk, sorted(on_disk ^ set(imported))
    assert {"depth_design.analysis.plots", "depth_design.analysis.worst_case_figure",
            "depth_design.tuning.figures", "depth_design.campaigns.figures",
            "depth_design.simulation.figures",
            "depth_design.scheduling.figures"} <= set(imported)  # fmt: skip
    assert out["made"] == [], out["made"]
    assert out["alone"] is False
