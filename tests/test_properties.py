"""Property-based tests over random valid configurations, and a fuzz test of the loader.

Valid configurations are drawn from the same constraint declarations the
dataclasses validate with (:mod:`depth_design.core.validation`), section by section,
so a new key is drawn as soon as it is declared. Properties:

- load → save → load is the identity (TOML round trip);
- the batch engine equals the reference loop to 1e-9 on every trajectory (or
  1e-12 relative where a value is large: the NIS of a spike the gate rejects
  reaches 1e6, where 1e-9 is a few units in the last place), for random designs
  and scenarios with and without sensor faults;
- the filter's covariance stays symmetric positive definite along the run's
  own update pattern (faults included), and every metric is finite;
- the TOML loader, given random bytes, random text or random nested
  structures, returns a Config or raises ConfigError, and nothing else.

Every ``@settings`` has ``derandomize=True``: the examples are the same on every
run, and bounded in number.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from depth_design import Config, ConfigError, Faults, simulate
from depth_design.config import SECTIONS
from depth_design.config.toml import (
    config_from_dict,
    config_from_toml,
    config_to_toml,
    load_config,
)
from depth_design.core.validation import (
    Events,
    Interval,
    IntInterval,
    OneOf,
    Optional,
    OptionalInterval,
    Vector,
    Windows,
)
from depth_design.estimation.covariance import covariance_run
from depth_design.estimation.kalman import kalman_filter
from depth_design.model.faults import UPDATED
from depth_design.model.sensors import draw_noise
from depth_design.simulation.metrics import metrics_dict
from depth_design.system.models import filter_model

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

FLOAT_SPAN = 1e6  # finite stand-in for an unbounded side of an interval


def floats_in(c: Interval, span: float = FLOAT_SPAN) -> st.SearchStrategy[float]:
    lo = -span if c.lo is None else c.lo
    hi = span if c.hi is None else c.hi
    return st.floats(
        lo,
        hi,
        allow_nan=False,
        allow_infinity=False,
        exclude_min=c.lo is not None and c.closed in ("right", "neither"),
        exclude_max=c.hi is not None and c.closed in ("left", "neither"),
    )


def rows_in(duration: float, width: int) -> st.SearchStrategy[list[list[float]]]:
    """Ordered, non-overlapping rows whose times lie inside ``[0, duration]``."""

    @st.composite
    def build(draw: Any) -> list[list[float]]:
        cuts = sorted(draw(st.lists(st.floats(0.0, duration), max_size=6)))
        if width == 2:  # [t, level], to the millimetre: a step of 1e-308 m (drawn once) is
            # no step a depth sensor resolves, and its overshoot in percent of its size
            # overflows to inf or not as the last bits of the run's noise fall
            return [[t, round(draw(st.floats(-50.0, 50.0)), 3)] for t in cuts]
        rows = []
        for a, b in zip(cuts[::2], cuts[1::2], strict=False):
            if b > a:
                rows.append([a, b] + ([draw(st.floats(-5.0, 5.0))] if width == 3 else []))
        return rows

    return build()


def value_for(constraint: Any, duration: float) -> st.SearchStrategy[Any]:
    """A valid value of a declared constraint (times inside a run of ``duration``)."""
    if isinstance(constraint, Interval):
        return floats_in(constraint)
    if isinstance(constraint, OptionalInterval):
        return st.none() | floats_in(constraint.interval)
    if isinstance(constraint, IntInterval):
        return st.integers(constraint.lo or 0, constraint.hi or 2**63 - 1)
    if isinstance(constraint, OneOf):
        return st.sampled_from(constraint.options)
    if isinstance(constraint, Vector):
        return st.lists(
            floats_in(constraint.element), min_size=constraint.length, max_size=constraint.length
        )
    if isinstance(constraint, Events):
        return rows_in(duration, constraint.width)
    if isinstance(constraint, Windows):
        return rows_in(duration, 0)
    if isinstance(constraint, Optional):
        return st.none() | value_for(constraint.inner, duration)
    raise AssertionError(f"no strategy for {constraint!r}: add one")  # a new constraint kind


@st.composite
def any_valid_config(draw: Any) -> Config:
    """Any valid configuration: every key of every section drawn from its declaration."""
    ts = draw(st.floats(1e-4, 10.0))
    duration = ts * draw(st.floats(1.0, 1e4))
    sections = {}
    for name, cls in SECTIONS.items():
        kwargs = {}
        for f in dataclasses.fields(cls):
            if name == "scenario" and f.name in ("ts", "duration"):
                continue
            kwargs[f.name] = draw(value_for(f.metadata["constraint"], duration))
        if name == "scenario":
            kwargs.update(ts=ts, duration=duration)
        try:
            sections[name] = cls(**kwargs)
        except ConfigError:  # a cross-field rule of the section (rare): draw again
            assume(False)
    try:
        return Config(**sections)
    except ConfigError:
        assume(False)
        raise


@settings(max_examples=150, deadline=None, derandomize=True)
@given(any_valid_config())
def test_load_save_load_is_identity(cfg: Config) -> None:
    text = config_to_toml(cfg)
    again = config_from_toml(text)
    assert again == cfg
    assert config_to_toml(again) == text


@st.composite
def sane_config(draw: Any, faults: bool = False) -> Config:
    """A physically sensible design and a short scenario (the loop stays in float range)."""
    base = Config()
    u = st.floats
    ts = draw(st.sampled_from([0.01, 0.02, 0.05]))
    duration = draw(u(0.3, 2.0))
    cfg = dataclasses.replace(
        base,
        vehicle=dataclasses.replace(
            base.vehicle,
            u0=draw(u(1.0, 20.0)),
            a1=draw(u(0.0, 2.0)),
            a2=draw(u(0.1, 3.0)),
            b1=draw(u(-5.0, 5.0)),
            tau_act=draw(u(0.1, 2.0)),
        ),
        controller=dataclasses.replace(
            base.controller,
            kp=draw(u(0.0, 3.0)),
            ki=draw(u(0.0, 1.0)),
            kd=draw(u(0.0, 1.0)),
            u_limit_deg=draw(u(1.0, 60.0)),
            feedback=draw(st.sampled_from(["estimate", "measurement", "truth"])),
        ),
        kalman=dataclasses.replace(
            base.kalman,
            q_diag=tuple(draw(st.lists(u(1e-9, 1e-1), min_size=4, max_size=4))),
            r_diag=tuple(draw(st.lists(u(1e-8, 1e-1), min_size=3, max_size=3))),
            p0_diag=tuple(draw(st.lists(u(1e-6, 10.0), min_size=4, max_size=4))),
            a2_est=draw(st.none() | u(0.1, 3.0)),
        ),
        sensor=dataclasses.replace(
            base.sensor,
            noise_std=tuple(draw(st.lists(u(0.0, 0.05), min_size=3, max_size=3))),
            seed=draw(st.integers(0, 2**32)),
        ),
        scenario=dataclasses.replace(
            base.scenario,
            ts=ts,
            duration=duration,
            discretization=draw(st.sampled_from(["euler", "zoh"])),
            steps=tuple(tuple(r) for r in draw(rows_in(duration, 2))),
            disturbance=tuple(tuple(r) for r in draw(rows_in(duration, 3))),
            sine_amplitude=draw(u(0.0, 1.0)),
            sine_frequency_hz=draw(u(0.0, 1.0)),
        ),
    )
    if faults:
        cfg = dataclasses.replace(
            cfg,
            faults=Faults(
                dropout_probability=draw(u(0.0, 0.9)),
                dropout_windows=tuple(tuple(r) for r in draw(rows_in(duration, 0))),
                outlier_rate=draw(u(0.0, 0.5)),
                outlier_size=tuple(draw(st.lists(u(0.0, 10.0), min_size=3, max_size=3))),
                nis_gate=(gate := draw(st.none() | u(1.0, 100.0))),
                stuck_windows=tuple(tuple(r) for r in draw(rows_in(duration, 0))),
                gate_max_rejections=None if gate is None else draw(st.none() | st.integers(1, 20)),
            ),
        )
    return cfg


TRAJECTORIES = ("x", "y", "x_hat", "P_diag", "innovation", "nis", "delta_cmd", "u_unsat")


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(st.booleans().flatmap(lambda faults: sane_config(faults=faults)))
def test_batch_engine_equals_the_reference(cfg: Config) -> None:
    # with and without [faults]: dropouts, outliers, the NIS gate and a stuck sensor
    from depth_design.model.scenario import scenario_signals
    from depth_design.simulation.batch import simulate_batch
    from depth_design.simulation.streamed import flatten_metrics, metric_names

    noise = draw_noise(cfg.sensor, cfg.scenario)[0][None]
    out = simulate_batch([cfg], noise=noise, keep="trajectories")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the design warnings of a random design
        ref = simulate(cfg, noise=noise[0])
    assert out.trajectories is not None
    for key in TRAJECTORIES:
        np.testing.assert_allclose(
            getattr(out.trajectories, key)[0], getattr(ref, key), rtol=1e-12, atol=1e-9,
            err_msg=key,
        )  # fmt: skip
    assert ref.fault_log is not None
    np.testing.assert_array_equal(out.trajectories.status[0], ref.fault_log.status)
    flat = flatten_metrics(metrics_dict(ref))
    for key in metric_names(scenario_signals(cfg.scenario)):
        if key in flat:  # all but the NEES, which metrics.json does not hold
            np.testing.assert_allclose(
                out.metrics[key][0], flat[key], rtol=1e-9, atol=1e-12, err_msg=key
            )


def _finite_numbers(tree: Any) -> bool:
    if isinstance(tree, dict):
        return all(_finite_numbers(v) for v in tree.values())
    if isinstance(tree, list):
        return all(_finite_numbers(v) for v in tree)
    if isinstance(tree, float):
        return math.isfinite(tree)
    return True


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(sane_config(faults=True))
def test_covariance_stays_positive_definite_and_metrics_are_finite(cfg: Config) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(cfg)
    assert np.all(np.isfinite(r.x_hat)) and np.all(r.P_diag > 0)
    m = metrics_dict(r)
    assert _finite_numbers(m), m
    kf = kalman_filter(cfg.kalman, filter_model(cfg))
    run = covariance_run(kf.F, kf.Q, kf.R, kf.P, (r.fault_log.status == UPDATED)[:, None], 10)
    assert bool(run.positive_definite[0]) and run.max_asymmetry[0] < 1e-12


# --- fuzzing the loader --------------------------------------------------------------

toml_scalars = (
    st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20)
    | st.booleans()
    | st.datetimes()
    | st.dates()
)
toml_values = st.recursive(
    toml_scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=12,
)
section_names = st.sampled_from(sorted(SECTIONS)) | st.text(max_size=12)


@st.composite
def random_structure(draw: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in draw(st.lists(section_names, max_size=4, unique=True)):
        cls = SECTIONS.get(name)
        keys = [f.name for f in dataclasses.fields(cls)] if cls else []
        key_names = (
            (st.sampled_from(keys) | st.text(max_size=10)) if keys else st.text(max_size=10)
        )
        body = draw(st.dictionaries(key_names, toml_values, max_size=4))
        out[name] = body if draw(st.booleans()) or not body else draw(toml_values)
    return out


def loads_or_config_error(text: str) -> None:
    try:
        result = config_from_toml(text)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(result, Config)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(random_structure())
def test_fuzz_random_structures_only_raise_config_error(data: dict[str, Any]) -> None:
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # not representable in TOML: hand it over as a mapping
        text = None
    if text is not None:
        loads_or_config_error(text)
    try:
        config_from_dict(data)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=400))
def test_fuzz_random_bytes_only_raise_config_error(raw: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(raw)
        try:
            result = load_config(path)
        except ConfigError as exc:
            assert "\n" not in str(exc)
        else:
            assert isinstance(result, Config)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.text(
        alphabet=st.sampled_from(list("[]{}=\"'.,#\n 0123456789-+eEinftrua_zkpsv"))
        | st.characters(),
        max_size=200,
    )
)
def test_fuzz_random_text_only_raises_config_error(text: str) -> None:
    loads_or_config_error(text)


def test_fuzz_edge_cases() -> None:
    for text in [
        "a = " + "[" * 100_000,
        "[controller]\nkp = 1" + "0" * 400,
        "[controller]\nkp = 1e400\n",
        "[controller]\nkp = inf\n",
        "[scenario]\nsteps = [[1, 2, 3]]\n",
        "[scenario]\nsteps = 3\n",
        "[scenario]\nts = 1e-320\nduration = 1.0\n",
        "[scenario]\nts = 1e-9\n",
        "[sensor]\nseed = 18446744073709551616\n",
        "[faults]\ndropout_windows = [[1, 2], [1.5, 3]]\n",
        "\x00",
        "[kalman]\nq_diag = [1, 2, 3, -4]\n",
        "[controller.sub]\nx = 1\n",
    ]:
        with pytest.raises(ConfigError):
            config_from_toml(text)
