"""The control structures ``[controller] structure`` selects, in one place.

Each entry is the :class:`~depth_design.control.base.ControlStructure` of one
module of this package. To add a structure, write its module and add its line
here: the configuration (its sections and the names ``structure`` accepts),
both engines, the loop analysis, the tuner and the report take it from here.

Examples
--------
>>> list(STRUCTURES)
['pid', 'cascade', 'lqi']
>>> structure("lqi").feeds_back_actuator
True
>>> sorted(structure_sections())
['cascade', 'lqi', 'reference']
"""

from __future__ import annotations

from ..core.errors import ConfigError
from .base import ControlStructure
from .cascade import CASCADE
from .lqi import LQI
from .pid import PID

__all__ = ["STRUCTURES", "structure", "structure_sections"]

#: The structures by name, in the order the documentation lists them.
STRUCTURES: dict[str, ControlStructure] = {
    PID.name: PID,
    CASCADE.name: CASCADE,
    LQI.name: LQI,
}


def structure(name: str, field: str = "controller.structure") -> ControlStructure:
    """The structure called ``name``.

    Raises
    ------
    ConfigError
        On a name the registry does not list (the message names ``field``, where the
        name came from).
    """
    try:
        return STRUCTURES[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"{field} must be one of {', '.join(map(repr, STRUCTURES))}; got {name!r}"
        ) from None


def structure_sections() -> dict[str, type]:
    """Every config section the structures own, by name, in registry order (a section two
    structures share, such as ``[reference]``, once)."""
    out: dict[str, type] = {}
    for s in STRUCTURES.values():
        for name, cls in s.sections.items():
            if out.setdefault(name, cls) is not cls:
                raise TypeError(f"structures disagree on the class of section [{name}]")
    return out
