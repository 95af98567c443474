"""TOML files ↔ :class:`~depth_design.config.config.Config`, one to one.

Sections are ``[vehicle]``, ``[controller]``, ``[kalman]``, ``[sensor]``,
``[scenario]`` and ``[faults]`` (among others); their keys are the fields of
the dataclasses of the same name. Every key is optional; unknown sections and
keys are errors with a "did you mean" suggestion. Loading parses data only
(``tomllib``), it never executes code.

Examples
--------
>>> cfg = config_from_toml('[controller]\\nkp = 0.5\\n')
>>> cfg.controller.kp
0.5
>>> config_from_toml(config_to_toml(cfg)) == cfg
True
>>> config_from_toml('[controler]\\nkp = 0.5\\n')
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: unknown section [controler]; ... did you mean [controller]?
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w

from ..core.errors import ConfigError
from ..core.files import read_text, write_text_atomic
from ..core.validation import InstanceOf, PathLike, checked, format_value
from ..model.truth import TRUTH_MODELS
from .config import SECTIONS, Config, check_keys, section_class
from .schedule import schedule_columns

__all__ = [
    "config_from_dict",
    "config_from_toml",
    "config_sha256",
    "config_to_dict",
    "config_to_toml",
    "load_config",
    "save_config",
]

_CONFIG = InstanceOf(Config, "a Config")

#: Each section holding a nonlinear truth plant's coefficients, and that plant: written when
#: the plant is flown or when they differ from their defaults.
_PLANT_SECTIONS = {
    name: model.name for model in TRUTH_MODELS.values() if not model.linear
    for name in model.sections
}  # fmt: skip


@checked(data=InstanceOf(Mapping, "a table (mapping) of sections"))
def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Build a :class:`Config` from nested mappings (the parsed TOML).

    Raises
    ------
    ConfigError
        On an unknown section or key, or a value its field does not allow.
    """
    sections: dict[str, Any] = {}
    for name, body in data.items():
        cls = section_class(name)
        if not isinstance(body, Mapping):
            raise ConfigError(f"[{name}] must be a table of keys; got {format_value(body)}")
        check_keys(name, body)
        sections[name] = cls(**body)
    return Config(**sections)


@checked(text=InstanceOf(str, "a str (TOML text)"))
def config_from_toml(text: str) -> Config:
    """Parse TOML text into a :class:`Config`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"the configuration is not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nesting level of arrays and tables
        raise ConfigError(
            "the configuration is not valid TOML: arrays or tables nested too deeply"
        ) from None
    return config_from_dict(data)


@checked(path=PathLike())
def load_config(path: str | Path) -> Config:
    """Read a TOML file into a :class:`Config`.

    Raises
    ------
    ConfigError
        When the file cannot be read, is not TOML, or holds a value that is not allowed.
    """
    p = Path(path)
    text = read_text(p, f"config file {str(p)!r}")
    return config_from_toml(text)


@checked(config=_CONFIG)
def config_to_dict(config: Config) -> dict[str, dict[str, Any]]:
    """Every field of every section as plain TOML-able values (unset ``a2_est`` omitted, a
    truth plant's coefficients left out when that plant is not flown and they are at their
    defaults, and ``[schedule]`` left out when it is at its defaults: no schedule)."""
    out: dict[str, dict[str, Any]] = {}
    for name in SECTIONS:
        section = getattr(config, name)
        if name == "schedule" and section == type(section)():
            continue  # no schedule: not written, as before there was one
        if name in _PLANT_SECTIONS and _PLANT_SECTIONS[name] != config.plant.model:
            if section == type(section)():
                continue  # another plant's coefficients, at their defaults: not written
        body: dict[str, Any] = {}
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if value is None:
                continue
            if isinstance(value, tuple):
                value = [list(v) if isinstance(v, tuple) else v for v in value]
            body[f.name] = value
        out[name] = body
    return out


@checked(config=_CONFIG)
def config_to_toml(config: Config) -> str:
    """The whole configuration as TOML text that :func:`config_from_toml` reads back equal."""
    header = "# depth_design configuration (every key; SI units, radians unless _deg)\n"
    if config.kalman.a2_est is None:
        header += (
            f"# kalman.a2_est unset: the filter's model uses vehicle.a2 = {config.vehicle.a2!r}\n"
        )
    if config.schedule.active:
        columns = schedule_columns(config.controller.structure)
        header += f"# schedule.points columns: speed [m/s], {', '.join(columns)}\n"
    return header + tomli_w.dumps(config_to_dict(config))


@checked(config=_CONFIG)
def config_sha256(config: Config) -> str:
    """The SHA-256 of :func:`config_to_toml`'s text: every key, the seed included (what
    makes two runs of a resumable command the same configuration)."""
    return hashlib.sha256(config_to_toml(config).encode("utf-8")).hexdigest()


@checked(config=_CONFIG, path=PathLike())
def save_config(config: Config, path: str | Path) -> None:
    """Write :func:`config_to_toml` to ``path`` whole (temporary file, then rename)."""
    write_text_atomic(Path(path), config_to_toml(config))
