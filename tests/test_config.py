"""Configuration: defaults, TOML mapping and rejection of every invalid value.

The invalid values are generated from the same constraint declarations the
dataclasses validate with (``Constraint.invalid_examples``), so every key is covered.
"""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from depth_design import Config, ConfigError, Controller, Kalman, Scenario, Sensor, Vehicle
from depth_design.config import SECTIONS
from depth_design.config.toml import config_from_dict, config_from_toml, config_to_toml


def test_defaults_are_the_papers_values() -> None:
    cfg = Config()
    v, c, k, s = cfg.vehicle, cfg.controller, cfg.kalman, cfg.scenario
    assert (v.u0, v.a1, v.a2, v.b1, v.tau_act) == (10.0, 0.8, 1.2, 2.5, 0.5)
    assert (c.kp, c.ki, c.kd, c.u_limit_deg, c.feedback) == (1.2, 0.4, 0.35, 20.0, "estimate")
    assert k.q_diag == (1e-4, 1e-5, 1e-5, 1e-6)
    assert k.r_diag == pytest.approx((0.02**2, (0.5 * math.pi / 180) ** 2, 0.01**2))
    assert cfg.sensor.noise_std == pytest.approx((0.02, 0.5 * math.pi / 180, 0.01))
    assert (s.ts, s.duration, s.discretization) == (0.02, 80.0, "euler")
    assert s.steps == ((2.0, 10.0), (40.0, 5.0))
    assert s.disturbance == ((15.0, 17.0, 1.2),)
    assert cfg.a2_est == v.a2


def _cases() -> list[tuple[str, str, object]]:
    cases = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            for bad in f.metadata["constraint"].invalid_examples():
                cases.append((section, f.name, bad))
    return cases


CASES = _cases()


def test_every_key_has_invalid_cases() -> None:
    keys = {(s, k) for s, k, _ in CASES}
    every = {(s, f.name) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)}
    assert keys == every


@pytest.mark.parametrize(("section", "key", "bad"), CASES, ids=lambda v: repr(v)[:30])
def test_invalid_value_is_rejected_naming_key_and_value(
    section: str, key: str, bad: object
) -> None:
    with pytest.raises(ConfigError, match=rf"^{section}\.{key} must be .*; got ") as info:
        config_from_dict({section: {key: bad}})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("make", "pattern"),
    [
        (lambda: Scenario(ts=0.1, duration=0.05), r"scenario.duration must be ≥ scenario.ts"),
        (lambda: Scenario(duration=10.0, steps=((20.0, 1.0),)), r"times inside the run \[0, 10\]"),
        (
            lambda: Scenario(duration=10.0, steps=(), disturbance=((11.0, 12.0, 1.0),)),
            r"start inside the run",
        ),
        (lambda: Scenario(steps=((5.0, 1.0), (2.0, 2.0))), r"scenario.steps must be .*ordered"),
        (
            lambda: Scenario(disturbance=((1.0, 3.0, 1.0), (2.0, 4.0, 1.0))),
            r"scenario.disturbance",
        ),
        (
            lambda: Controller(u_limit_deg=90.0),
            r"controller.u_limit_deg must be a float in the range \(0, 90\); got 90.0",
        ),
        (lambda: Vehicle(tau_act=0.0), r"vehicle.tau_act .*\(0, inf\); got 0.0"),
        (lambda: Kalman(q_diag=(1.0, 1.0, 1.0)), r"kalman.q_diag must be a list of 4 floats"),
        (lambda: Sensor(seed=-1), r"sensor.seed must be an integer"),
        (
            lambda: Controller(feedback="truthy"),
            r"controller.feedback must be one of 'estimate', 'measurement', 'truth'; got 'truthy'",
        ),
    ],
)
def test_cross_field_and_named_errors(make: object, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        make()  # type: ignore[operator]


def test_unknown_section_and_key_suggest_the_right_name() -> None:
    with pytest.raises(ConfigError, match=re.escape("did you mean [scenario]?")):
        config_from_toml("[scenaro]\nts = 0.1\n")
    with pytest.raises(
        ConfigError, match=re.escape("unknown key controller.kpp; allowed: kp, ki, kd")
    ):
        config_from_toml("[controller]\nkpp = 0.1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        config_from_toml("[controller\n")
    with pytest.raises(ConfigError, match=r"\[vehicle\] must be a table"):
        config_from_toml("vehicle = 3\n")


def test_toml_round_trip_is_identity() -> None:
    cfg = config_from_toml(
        "[vehicle]\na2 = 0.9\n[kalman]\na2_est = 1.1\n[scenario]\n"
        "discretization = 'zoh'\nsteps = [[1, 3.0]]\ndisturbance = []\n"
    )
    assert cfg.scenario.steps == ((1.0, 3.0),)
    assert config_from_toml(config_to_toml(cfg)) == cfg
    assert config_from_toml(config_to_toml(Config())) == Config()


def test_ints_are_accepted_for_floats() -> None:
    assert config_from_toml("[controller]\nkp = 1\n").controller.kp == 1.0
