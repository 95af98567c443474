"""One call builds each model once: the continuous plant, its discretisation, the filter's
model, the control law and its shaped reference.

Counted by wrapping the constructors while one call runs — every name in the
package's modules that refers to :func:`~depth_design.model.vehicle.vehicle_ss`
(the continuous plant, and the filter's model when ``a2_est ≠ a2``),
:func:`control.c2d` (each discretisation), each structure's ``build`` (its law),
:class:`~depth_design.control.reference.ShapedReference` and
:func:`~depth_design.control.lqi.lqi_gain` (``dlqr``). Before the package was
built around :func:`~depth_design.system.build_models`, one ``simulate`` of
``examples/lqi.toml`` built the continuous plant 11 times and discretised 9
times; the counts asserted here are the design's own models and nothing more.
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import control as ct
import pytest

import depth_design as dd
from depth_design.analysis import analyse_design
from depth_design.control import lqi as lqi_mod
from depth_design.control import reference as reference_mod
from depth_design.control.registry import STRUCTURES
from depth_design.model import vehicle as vehicle_mod
from depth_design.reporting import design_report
from depth_design.tuning import evaluate_design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@contextmanager
def counting(monkeypatch: pytest.MonkeyPatch) -> Iterator[Counter[str]]:
    counts: Counter[str] = Counter()

    def wrap(key: str, f: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(f)
        def counted(*args: Any, **kwargs: Any) -> Any:
            counts[key] += 1
            return f(*args, **kwargs)

        return counted

    vss = vehicle_mod.vehicle_ss
    counted_vss = wrap("vehicle_ss", vss)
    for module in [m for n, m in sys.modules.items() if n.startswith("depth_design")]:
        if getattr(module, "vehicle_ss", None) is vss:
            monkeypatch.setattr(module, "vehicle_ss", counted_vss)
    monkeypatch.setattr(ct, "c2d", wrap("c2d", ct.c2d))
    monkeypatch.setattr(lqi_mod, "lqi_gain", wrap("lqi_gain", lqi_mod.lqi_gain))
    init = reference_mod.ShapedReference.__init__
    monkeypatch.setattr(reference_mod.ShapedReference, "__init__", wrap("reference", init))
    for s in STRUCTURES.values():
        monkeypatch.setattr(s, "build", wrap(f"build:{s.name}", s.build))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield counts


DESIGNS = {
    "paper": (dd.Config(), {"vehicle_ss": 1, "c2d": 1, "build:pid": 1}),
    "mismatched filter": (
        dd.Config().with_(kalman={"a2_est": 1.0}),
        {"vehicle_ss": 2, "c2d": 2, "build:pid": 1},  # the filter's own model
    ),
    "cascade": (
        dd.load_config(EXAMPLES / "cascade.toml"),
        {"vehicle_ss": 1, "c2d": 1, "build:cascade": 1, "reference": 1},
    ),
    "lqi": (
        dd.load_config(EXAMPLES / "lqi.toml"),
        {"vehicle_ss": 1, "c2d": 1, "build:lqi": 1, "reference": 1, "lqi_gain": 1},
    ),
}


@pytest.mark.parametrize("name", list(DESIGNS))
def test_simulate_builds_each_model_once(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, expected = DESIGNS[name]
    with counting(monkeypatch) as counts:
        dd.simulate(cfg)
    assert dict(counts) == expected


@pytest.mark.parametrize("name", ["paper", "lqi"])
def test_analysis_report_and_evaluation_build_each_model_once(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg, expected = DESIGNS[name]
    short = cfg.with_(scenario={"duration": 12.0, "steps": ((2.0, 10.0),), "disturbance": ()})
    calls = {
        "analysis": lambda: analyse_design(short, discretization=False),  # + its simulation
        "report": lambda: design_report(short, consistency_runs=4),  # + a Monte Carlo
        "evaluation": lambda: evaluate_design(short),  # + three runs of other scenarios
    }
    for what, call in calls.items():
        with counting(monkeypatch) as counts:
            call()
        assert dict(counts) == expected, what
        monkeypatch.undo()


def test_a_changed_gain_rebuilds_the_law_only(monkeypatch: pytest.MonkeyPatch) -> None:
    d = dd.Design.from_toml(EXAMPLES / "passing_pid.toml")
    d.margins()
    with counting(monkeypatch) as counts:
        d2 = d.with_gains(kp=0.02)
        d2.margins()
        d2.step(5.0)
    assert dict(counts) == {"build:pid": 1}
    assert d2.models.plant is d.models.plant and d2.models.law is not d.models.law
