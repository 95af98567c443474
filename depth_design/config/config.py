"""A whole design as parameters: :class:`Config`, one frozen section per TOML table.

The defaults are the paper's values (``depth-control-pid-kalman.md`` §3) with
the readings of its ``NOTES.md``: ``+b1`` in the pitch-rate equation,
``b1 = 2.5 s^-2``, ``a2_est = a2``, reference levels 10 m from 2 s and 5 m
from 40 s with a 0.2 m, 0.05 Hz sine, and a 1.2 m/s vertical velocity added to
``dz/dt`` for 15 ≤ t < 17 s.

Each section is defined beside what it parametrises — ``[vehicle]`` in
:mod:`depth_design.model.vehicle`, ``[kalman]`` in
:mod:`depth_design.estimation.kalman`, ``[controller]`` in
:mod:`depth_design.control.settings` — and the sections of the control
structures (``[reference]``, ``[cascade]``, ``[lqi]``) come from the structures
themselves (:func:`depth_design.control.registry.structure_sections`), so a new
structure's section is a field of :class:`Config` without an edit here. Each
field of a section declares its constraint, which validates it at
construction (:mod:`depth_design.core.validation`). A TOML file maps onto
these classes one to one (:mod:`.toml`).

Examples
--------
>>> from dataclasses import replace
>>> cfg = Config()
>>> cfg.controller.kp, cfg.scenario.ts
(1.2, 0.02)
>>> replace(cfg.controller, kp=0.5).kp
0.5
>>> cfg.n_steps
4001
>>> list(SECTIONS)  # doctest: +NORMALIZE_WHITESPACE
['vehicle', 'controller', 'kalman', 'sensor', 'scenario', 'faults', 'plant', 'remus100',
 'schedule', 'reference', 'cascade', 'lqi']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, TypeVar

from ..control.registry import structure_sections
from ..control.settings import Controller
from ..core.errors import ConfigError
from ..core.validation import format_value, suggest
from ..estimation.kalman import Kalman
from ..model.faults import Faults
from ..model.remus100 import Remus100
from ..model.scenario import Scenario
from ..model.sensors import Sensor
from ..model.truth import PlantSettings
from ..model.vehicle import Vehicle
from .schedule import Schedule

if TYPE_CHECKING:  # pragma: no cover
    from ..control.cascade import Cascade
    from ..control.lqi import Lqi
    from ..control.reference import ReferenceModel

__all__ = ["CORE_SECTIONS", "SECTIONS", "Config", "check_keys", "section_class"]

#: The sections every design has, by their TOML names.
CORE_SECTIONS: dict[str, type] = {
    "vehicle": Vehicle,
    "controller": Controller,
    "kalman": Kalman,
    "sensor": Sensor,
    "scenario": Scenario,
    "faults": Faults,
    "plant": PlantSettings,
    "remus100": Remus100,
    "schedule": Schedule,
}

#: Every section, in the order of a written file: the core sections, then the structures'.
SECTIONS: dict[str, type] = {**CORE_SECTIONS, **structure_sections()}

_C = TypeVar("_C", bound=type)


def _label(name: Any) -> str:
    """A section or key name for a message: as written when plain, else quoted on one line."""
    text = str(name)
    plain = text.isidentifier() and len(text) <= 40
    return text if plain else format_value(text)


def section_class(name: Any) -> type:
    """The dataclass of the section called ``name``.

    Raises
    ------
    ConfigError
        On a name that is not a section (with a "did you mean").
    """
    if name not in SECTIONS:
        allowed = list(SECTIONS)
        raise ConfigError(
            f"unknown section [{_label(name)}]; allowed: {', '.join(allowed)}"
            + suggest(str(name), allowed, "[{}]")
        )
    return SECTIONS[name]


def check_keys(name: str, keys: Iterable[Any]) -> None:
    """Raise :class:`ConfigError` on the first of ``keys`` that is not a field of section
    ``name`` (with a "did you mean")."""
    allowed = [f.name for f in fields(SECTIONS[name])]
    for key in keys:
        if key not in allowed:
            raise ConfigError(
                f"unknown key {name}.{_label(key)}; allowed: {', '.join(allowed)}"
                + suggest(str(key), allowed, f"{name}.{{}}")
            )


def _with_structure_sections(cls: _C) -> _C:
    """Add a field (defaulting to the section's defaults) for every structure's section."""
    for name, section in SECTIONS.items():
        if name not in CORE_SECTIONS:
            cls.__annotations__[name] = section
            setattr(cls, name, field(default_factory=section))
    return cls


@dataclass(frozen=True)
@_with_structure_sections
class Config:
    """A whole design: vehicle (the design model), controller, filter, sensors, scenario,
    sensor faults, the truth plant flown (``plant``, and the nonlinear vehicle's
    coefficients ``remus100``), a gain schedule over speed (``schedule``, empty unless
    ``depth-design schedule`` wrote one: the other sections are then the design frozen at
    the configuration's speed), and the sections of the control structures
    (``reference``, ``cascade``, ``lqi``).

    Examples
    --------
    >>> Config().a2_est
    1.2
    >>> Config(kalman=Kalman(a2_est=1.0)).a2_est
    1.0
    >>> Config().section("cascade").kz
    0.05
    """

    vehicle: Vehicle = field(default_factory=Vehicle)
    controller: Controller = field(default_factory=Controller)
    kalman: Kalman = field(default_factory=Kalman)
    sensor: Sensor = field(default_factory=Sensor)
    scenario: Scenario = field(default_factory=Scenario)
    faults: Faults = field(default_factory=Faults)
    plant: PlantSettings = field(default_factory=PlantSettings)
    remus100: Remus100 = field(default_factory=Remus100)
    schedule: Schedule = field(default_factory=Schedule)
    # …and one field per section of the control structures, added from the registry
    if TYPE_CHECKING:  # what type checkers see of the built-in structures' sections
        reference: ReferenceModel = field(default_factory=ReferenceModel)
        cascade: Cascade = field(default_factory=Cascade)
        lqi: Lqi = field(default_factory=Lqi)

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(
                    f"Config.{name} must be a {cls.__name__}; got {type(value).__name__}"
                )
        self.faults.check_inside(self.scenario.duration)

    def section(self, name: str) -> Any:
        """The section called ``name`` (``"vehicle"``, …, or a structure's, e.g. ``"lqi"``).

        Raises
        ------
        ConfigError
            On a name that is not a section.
        """
        section_class(name)
        return getattr(self, name)

    def sections(self) -> dict[str, Any]:
        """Every section by name, in the order of :data:`SECTIONS`."""
        return {name: getattr(self, name) for name in SECTIONS}

    def with_(self, **sections: Any) -> Config:
        """This configuration with some sections replaced: each keyword names a section
        and gives either a whole section or a mapping of the keys to change.

        Raises
        ------
        ConfigError
            On an unknown section or key (with a "did you mean"), or a value its field
            does not allow.

        Examples
        --------
        >>> cfg = Config().with_(vehicle={"a2": 1.0}, controller={"kp": 0.5})
        >>> cfg.vehicle.a2, cfg.controller.kp, cfg.controller.ki
        (1.0, 0.5, 0.4)
        >>> Config().with_(vehicle={"tau_ac": 0.4})
        Traceback (most recent call last):
        ...
        depth_design.core.errors.ConfigError: unknown key vehicle.tau_ac; ... vehicle.tau_act?
        """
        changes: dict[str, Any] = {}
        for name, value in sections.items():
            cls = section_class(name)
            if isinstance(value, cls):
                changes[name] = value
                continue
            if not isinstance(value, Mapping):
                raise ConfigError(
                    f"{name} must be a {cls.__name__} or a mapping of its keys; got "
                    f"{type(value).__name__}"
                )
            check_keys(name, value)
            changes[name] = replace(getattr(self, name), **value)
        return replace(self, **changes)

    @property
    def a2_est(self) -> float:
        """``a2`` of the filter's model: ``kalman.a2_est``, or ``vehicle.a2`` when unset."""
        return self.vehicle.a2 if self.kalman.a2_est is None else self.kalman.a2_est

    @property
    def n_steps(self) -> int:
        """Number of samples of the run."""
        return self.scenario.n_steps
