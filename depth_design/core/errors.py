"""Exceptions raised by depth_design.

Every error the toolkit raises for bad input is a :class:`ConfigError`, a
subclass of :class:`ValueError`, whose message is one line naming the field,
the value received and what is allowed.
"""

from __future__ import annotations

__all__ = ["ConfigError", "OutputExistsError", "SimulationDivergedError"]


class ConfigError(ValueError):
    """A configuration value or function argument is not allowed.

    The message names the key (as ``section.key``), the value received and what
    is allowed, on one line.

    Examples
    --------
    >>> from depth_design import Scenario
    >>> Scenario(ts=-1.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: scenario.ts must be a float in the range (0, inf); ...
    """


class OutputExistsError(FileExistsError):
    """An output folder already holds files and overwriting was not allowed."""


class SimulationDivergedError(ArithmeticError):
    """A simulated state left the floating-point range (the closed loop diverged).

    The message says when, on one line; the command line prints it and exits 2.
    """
