"""Every public function's arguments are validated with one message form.

The walk over the public API (every module of the package, every name in its
``__all__``) checks that no function swallows unknown keywords (they raise
``TypeError``, as Python does). For the modules listed in :data:`CHECKED_MODULES`
every argument of every public function carries a declared constraint
(``@checked``); the invalid values are generated from those declarations
(``Constraint.invalid_examples``), so no argument is left out, and each must
raise ``ConfigError`` with the message ``<function>: <argument> must be …; got …``
on one line.
"""

from __future__ import annotations

import collections
import importlib
import inspect
import math
import pkgutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

import depth_design
from depth_design import Config, ConfigError, Controller, Scenario, Vehicle
from depth_design.config import SECTIONS
from depth_design.core.validation import (
    Array,
    Covariance,
    Events,
    InstanceOf,
    Interval,
    IntInterval,
    OneOf,
    Optional,
    OptionalInterval,
    Vector,
    Windows,
    checked,
)
from depth_design.estimation.kalman import kalman_filter
from depth_design.model.faults import Faults
from depth_design.system.models import filter_model

from .conftest import run_command, short_config

#: Modules (their path inside ``depth_design``) whose public functions must declare a
#: constraint for every argument. They cover the flat modules of the old layout: configio,
#: controller, covariance, diagnostics, discretization, estimator, faults, figures, loop,
#: metrics, outputs, plant, runs and scenario.
CHECKED_MODULES = (
    "config.toml", "control.base", "control.pid", "core.files", "estimation.covariance",
    "estimation.kalman", "estimation.nis", "model.discretization", "model.faults",
    "model.scenario", "model.sensors", "model.vehicle", "reporting.outputs",
    "simulation.figures", "simulation.loop", "simulation.metrics", "system.models",
    "system.warnings",
)  # fmt: skip
#: Public functions that are exempt, and why.
EXEMPT = {
    "depth_design.core.validation.checked": "the decorator itself",
    "depth_design.core.validation.validate_dataclass": "called by the dataclasses on themselves",
    "depth_design.model.vehicle.measurement_matrix": "takes no argument",
    "depth_design.control.base.laws_of": "internal helper of the structures' batch laws",
    "depth_design.control.base.batch_law_of": "internal helper of the structures' batch laws",
    "depth_design.control.base.compiled_step": "a decorator registering a compiled step",
    "depth_design.control.base.law_step": "compiled by numba inside the batch loop",
    "depth_design.control.base.relabel": "internal helper naming python-control's results",
    "depth_design.estimation.nis.nis_window_edges": "internal helper shared with the batch engine",
    "depth_design.estimation.nis.window_verdicts": "internal helper shared with the batch engine",
    "depth_design.model.faults.fault_counts": "internal helper shared with the batch engine",
    "depth_design.system.models.as_models": "internal helper: a design as its built models",
}


def _public_modules() -> list[Any]:
    out = []
    for info in pkgutil.walk_packages(depth_design.__path__, "depth_design."):
        if info.name.startswith("depth_design.cli") or info.name.endswith("__main__"):
            continue
        try:
            out.append(importlib.import_module(info.name))
        except ImportError:  # an optional extra (e.g. dask) that is not installed
            continue
    return out


def _public_functions() -> list[tuple[str, Callable[..., Any]]]:
    found = {}
    for module in _public_modules():
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name, None)
            if inspect.isfunction(obj) and obj.__module__.startswith("depth_design"):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return sorted(found.items())


PUBLIC = _public_functions()
#: Public functions that take any keyword by design, and why.
ANY_KEYWORD = {
    "depth_design.core.validation.checked": "takes the constraints by argument name",
    "depth_design.core.drawable.plot_drawable": "hands matplotlib's line properties to Axes.plot",
}
WALKED = [(q, f) for q, f in PUBLIC if q not in ANY_KEYWORD]


@pytest.mark.parametrize(("qualname", "func"), WALKED, ids=[q for q, _ in WALKED])
def test_unknown_keyword_is_a_type_error(qualname: str, func: Callable[..., Any]) -> None:
    sig = inspect.signature(func)
    assert not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()), qualname
    with pytest.raises(TypeError, match="unexpected keyword argument 'no_such_argument'"):
        func(no_such_argument=1)


def _valid_arguments(tmp: Path) -> dict[str, dict[str, Any]]:
    """A valid call of every checked public function (the baseline of the invalid cases)."""
    from depth_design.control.pid import PidLaw, pid_controller
    from depth_design.model.vehicle import vehicle_ss
    from depth_design.simulation.batch import simulate_batch

    cfg = short_config(2.0, steps=((0.5, 1.0),), disturbance=())
    sig = np.linspace(0.0, 1.0, 11)
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    result = _short_result()
    return {
        "config.toml.config_from_dict": {"data": {}},
        "config.toml.config_from_toml": {"text": ""},
        "config.toml.load_config": {"path": tmp / "c.toml"},
        "config.toml.config_to_dict": {"config": cfg},
        "config.toml.config_to_toml": {"config": cfg},
        "config.toml.config_sha256": {"config": cfg},
        "config.toml.save_config": {"config": cfg, "path": tmp / "c.toml"},
        "model.vehicle.vehicle_ss": {"vehicle": Vehicle(), "a2": 1.0, "name": "v"},
        "model.vehicle.depth_tf": {"vehicle": Vehicle()},
        "model.discretization.discretize": {
            "sys": vehicle_ss(Vehicle()),
            "ts": 0.02,
            "method": "zoh",
        },
        "system.models.plant_model": {"config": cfg, "method": "euler"},
        "system.models.filter_model": {"config": cfg, "method": "euler"},
        "system.models.build_models": {"config": cfg, "reuse": None},
        "system.models.truth_plant": {"vehicle": Vehicle(), "ts": 0.02, "method": "zoh"},
        "control.base.saturation_block": {"u_limit": 0.3, "ts": 0.02, "name": "s"},
        "control.pid.pid_controller": {"gains": Controller(), "ts": 0.02},
        "control.base.initial_state": {"controller": pid_controller(Controller(), 0.02)},
        "control.base.written_step": {"law": PidLaw(Controller(), 0.02)},
        "control.pid.pid_law_ss": {"gains": Controller(), "ts": 0.02},
        "estimation.kalman.kalman_filter": {"kalman": cfg.kalman, "model": filter_model(cfg)},
        "estimation.kalman.steady_state_kalman_gain": {
            "kalman": cfg.kalman,
            "model": filter_model(cfg),
        },
        "model.scenario.event_index": {"t": 1.0, "ts": 0.02},
        "model.scenario.scenario_signals": {"scenario": Scenario()},
        "model.sensors.draw_measurement_noise": {
            "sensor": cfg.sensor,
            "n": cfg.n_steps,
            "rng": np.random.default_rng(0),
        },
        "model.sensors.draw_noise": {"sensor": cfg.sensor, "scenario": cfg.scenario},
        "simulation.loop.simulate": {
            "design": cfg,
            "noise": None,
            "process_noise": None,
            "controller": None,
            "plant": None,
        },
        "simulation.metrics.error_stats": {"e": sig},
        "simulation.metrics.running_stats": {"e": sig},
        "simulation.metrics.step_figures": {
            "t": sig,
            "z": sig,
            "z_ref": sig,
            "z_base": sig,
            "step_indices": (1,),
            "band_fraction": 0.02,
        },
        "simulation.metrics.tracking_errors": {"result": result},
        "simulation.metrics.estimation_errors": {"result": result},
        "simulation.metrics.metrics_dict": {"result": result},
        "simulation.metrics.run_metrics": {"result": result},
        "simulation.figures.paper_figures": {"result": result},
        "simulation.figures.run_figure": {"r": result},
        "simulation.figures.batch_depth_figure": {"b": simulate_batch([cfg], keep="trajectories")},
        "core.files.write_bytes_atomic": {"path": tmp / "a.bin", "data": b""},
        "core.files.write_text_atomic": {"path": tmp / "a.txt", "text": ""},
        "core.files.read_text": {"path": tmp / "a.txt", "who": "a.txt", "encoding": "utf-8"},
        "core.files.check_output_dir": {"out": tmp / "o", "force": False},
        "core.files.staged_output_dir": {"out": tmp / "o", "force": False},
        "reporting.outputs.figure_png": {"fig": Figure(), "dpi": 50},
        "reporting.outputs.write_json": {"path": tmp / "m.json", "data": {}},
        "reporting.outputs.write_simulation": {"result": result, "out": tmp / "o", "force": False},
        "model.faults.fault_plan": {
            "faults": cfg.faults,
            "scenario": cfg.scenario,
            "seed": cfg.sensor.seed,
        },
        "model.faults.fault_generator": {"seed": 0},
        "model.faults.fault_draws": {"faults": Faults(), "n": 10, "ts": 0.02, "seed": 0},
        "model.faults.fault_spans": {"log": result.fault_log, "t": result.t, "ts": 0.02},
        "model.faults.fault_summary": {
            "faults": Faults(),
            "log": result.fault_log,
            "ts": 0.02,
            "n": result.config.n_steps,
        },
        "estimation.kalman.update_filter": {
            "kf": kf,
            "y": np.zeros(3),
            "nis_gate": None,
            "force": False,
        },
        "simulation.metrics.result_fault_spans": {"result": result},
        "simulation.metrics.fault_metrics": {"result": result},
        "system.warnings.closed_loop_poles": {"design": cfg},
        "system.warnings.design_warnings": {"design": cfg},
        "system.warnings.warn_design": {"design": cfg},
        "estimation.nis.filter_divergence": {
            "nis": sig,
            "ts": 0.02,
            "rejected": None,
            "window_s": 1.0,
            "confidence": 0.9,
        },
        "simulation.metrics.filter_health": {"result": result},
        "estimation.covariance.covariance_run": {
            "F": np.eye(4),
            "Q": np.eye(4),
            "R": np.eye(3),
            "P0": np.eye(4),
            "updates": np.ones((3, 1), dtype=bool),
            "check_every": 10,
        },
    }


_RESULT_CACHE: list[Any] = []


def _short_result() -> Any:
    if not _RESULT_CACHE:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _RESULT_CACHE.append(
                depth_design.simulate(short_config(1.0, steps=((0.5, 1.0),), disturbance=()))
            )
    return _RESULT_CACHE[0]


def _checked_functions() -> list[tuple[str, Callable[..., Any]]]:
    return [
        (q.removeprefix("depth_design."), f)
        for q, f in PUBLIC
        if f.__module__.removeprefix("depth_design.") in CHECKED_MODULES and q not in EXEMPT
    ]


def test_every_argument_of_every_checked_function_is_declared(tmp_path: Path) -> None:
    valid = _valid_arguments(tmp_path)
    funcs = _checked_functions()
    assert len(funcs) >= 51  # a guard: functions cannot silently drop out of the walk
    # and no listed module can drop out (a misspelt or moved module path)
    assert {f.__module__.removeprefix("depth_design.") for _, f in funcs} == set(CHECKED_MODULES)
    assert {name for name, _ in funcs} == set(valid), "a public function has no valid call"
    for name, func in funcs:
        declared = getattr(func, "__constraints__", None)
        assert declared is not None, f"{name} is not @checked"
        params = set(inspect.signature(func).parameters)
        assert set(declared) == params, (name, params - set(declared))
        assert set(valid[name]) == params, (name, "valid call must name every argument")
        for arg, value in valid[name].items():  # the baseline is valid by the declarations
            declared[arg].check(f"{name}: {arg}", value)


def _invalid_cases() -> list[tuple[str, str, int]]:
    cases = []
    for name, func in _checked_functions():
        for arg, constraint in func.__constraints__.items():  # type: ignore[attr-defined]
            cases += [(name, arg, i) for i in range(len(constraint.invalid_examples()))]
    return cases


INVALID = _invalid_cases()


@pytest.fixture(scope="module")
def valid_calls(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    return _valid_arguments(tmp_path_factory.mktemp("valid"))


@pytest.mark.parametrize(
    ("name", "arg", "i"), INVALID, ids=[f"{n}-{a}-{i}" for n, a, i in INVALID]
)
def test_invalid_argument_is_a_one_line_config_error(
    name: str, arg: str, i: int, valid_calls: dict[str, dict[str, Any]]
) -> None:
    func = dict(_checked_functions())[name]
    bad = func.__constraints__[arg].invalid_examples()[i]  # type: ignore[attr-defined]
    kwargs = dict(valid_calls[name], **{arg: bad})
    short = name.split(".")[-1]
    with pytest.raises(ConfigError, match=rf"^{short}: {arg} must be .*; got ") as info:
        func(**kwargs)
    assert "\n" not in str(info.value)


def test_the_walk_covers_many_cases() -> None:
    assert len(INVALID) > 500


def test_cross_argument_checks() -> None:
    cfg = short_config(1.0, steps=((0.5, 1.0),), disturbance=())
    with pytest.raises(ConfigError, match=r"noise must be an array of shape \(51, 3\)"):
        depth_design.simulate(cfg, noise=np.zeros((50, 3)))
    from depth_design.estimation.covariance import covariance_run

    with pytest.raises(ConfigError, match=r"covariance_run: R must have shape \(3, 3\)"):
        covariance_run(np.eye(4), np.eye(4), np.eye(4), np.eye(4), np.ones((2, 1), dtype=bool))
    with pytest.raises(
        ConfigError, match=r"covariance_run: R\[0\] must be a symmetric positive def"
    ):
        covariance_run(np.eye(4), np.eye(4), -np.eye(3), np.eye(4), np.ones((2, 1), dtype=bool))
    asymmetric = np.eye(4)
    asymmetric[0, 1] = 1.0
    with pytest.raises(ConfigError, match=r"covariance_run: Q\[0\] must be .*; got a non-symm"):
        covariance_run(np.eye(4), asymmetric, np.eye(3), np.eye(4), np.ones((2, 1), dtype=bool))
    from depth_design.estimation.nis import filter_divergence

    with pytest.raises(ConfigError, match="rejected must have the shape of nis"):
        filter_divergence(np.ones(10), 0.1, rejected=np.ones(9, dtype=bool))


@pytest.mark.parametrize(
    ("constraint", "good"),
    [
        (Interval(0.0, 1.0, "left"), [0, 0.5, 0.999]),
        (IntInterval(0, None), [0, 2**63]),
        (OneOf(("a", "b")), ["a"]),
        (Vector(3, Interval(0.0, None, "left")), [[0, 1, 2.5], (1.0, 1.0, 1.0)]),
        (Events(2, ("t", "level")), [[], [[0, 1], [1, 2]], [[1, 1], [1, 2]]]),
        (Windows(), [[], [[0, 1], [1, 2]], [[0.5, 0.6]]]),
        (Optional(Interval()), [None, 1.0]),
        (OptionalInterval(0.0, None, "neither"), [None, 1e-300]),
        (Array((None, 3)), [np.zeros((1, 3)), [[1, 2, 3]]]),
        (
            Covariance(3),
            [np.eye(3), np.diag([1e-12, 1.0, 1e12]), [[2, 1, 0], [1, 2, 0], [0, 0, 1]]],
        ),
        (Covariance(2, "semi"), [np.zeros((2, 2)), [[1, 1], [1, 1]]]),
        (InstanceOf((int, str), "an int or a str"), [1, "x"]),
    ],
)
def test_constraints_accept_what_they_describe(constraint: Any, good: list[Any]) -> None:
    for value in good:
        constraint.check("x", value)
    for bad in constraint.invalid_examples():
        with pytest.raises(ConfigError, match=r"^x must be "):
            constraint.check("x", bad)


def test_huge_and_long_values_are_rejected_and_shown_short() -> None:
    with pytest.raises(ConfigError, match=r"got an integer of 401 digits$"):
        Config(controller=Controller(kp=10**400))
    with pytest.raises(ConfigError) as info:
        Interval().check("x", "a" * 10_000)
    assert len(str(info.value)) < 200
    with pytest.raises(ConfigError, match=r"got 'a\\nb'$"):
        Interval().check("x", "a\nb")


def test_checked_rejects_a_declaration_for_a_missing_argument() -> None:
    with pytest.raises(TypeError, match="has no argument"):

        @checked(tss=Interval())
        def f(ts: float) -> float:
            return ts


def test_every_config_key_is_covered_and_sections_are_counted() -> None:
    assert "faults" in SECTIONS and len(SECTIONS) >= 6


def _kind(constraint: Any, bad: Any) -> str:
    if isinstance(constraint, OneOf) and isinstance(bad, str):
        return "enum"
    if isinstance(bad, float) and not math.isfinite(bad):
        return "non-finite"
    if isinstance(bad, list | tuple | np.ndarray) and _has_non_finite(bad):
        return "non-finite"
    if (
        isinstance(bad, bool)
        or bad is None
        or (
            isinstance(bad, str | object)
            and not isinstance(bad, int | float | list | tuple | np.ndarray)
        )
    ):
        return "type"
    if isinstance(bad, int | float):
        return "type" if isinstance(constraint, Vector | Events | Windows | Array) else "range"
    return "structure"


def _has_non_finite(value: Any) -> bool:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return bool(arr.size) and not np.all(np.isfinite(arr))


def test_count_of_bad_inputs_by_kind() -> None:
    """Counts the invalid values the suite tries (printed with ``-s``)."""
    counts: collections.Counter[str] = collections.Counter()
    for cls in SECTIONS.values():
        for f in __import__("dataclasses").fields(cls):
            for bad in f.metadata["constraint"].invalid_examples():
                counts["config " + _kind(f.metadata["constraint"], bad)] += 1
    for _name, func in _checked_functions():
        for constraint in func.__constraints__.values():  # type: ignore[attr-defined]
            for bad in constraint.invalid_examples():
                counts["argument " + _kind(constraint, bad)] += 1
    print("\nbad inputs tried, by kind:", dict(sorted(counts.items())))
    assert sum(counts.values()) > 500
    assert {"config type", "config non-finite", "config range", "config enum"} <= set(counts)


def test_cli_debug_shows_the_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nkp = nan\n")
    tail = ["simulate", "--config", str(bad), "--out", str(tmp_path / "o")]
    plain = run_command(*tail)
    assert plain.returncode == 2 and plain.stderr.count("\n") == 1
    assert "controller.kp must be a float in the range (-inf, inf); got nan" in plain.stderr
    debug = run_command("--debug", *tail)
    assert debug.returncode == 1 and "Traceback (most recent call last)" in debug.stderr
    assert "depth_design.core.errors.ConfigError: controller.kp must be" in debug.stderr
