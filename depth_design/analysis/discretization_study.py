"""Euler, ZOH and Tustin side by side: plant poles against ``exp(s·ts)``, loop margins,
and the largest sampling time for which the Euler-discretised loop stays stable.

Zero-order hold maps every continuous pole ``s`` to ``exp(s·ts)`` exactly;
forward Euler maps it to ``1 + s·ts`` (error ``O(ts²)``) and Tustin to
``(1 + s·ts/2)/(1 − s·ts/2)`` (error ``O(ts³)``). Euler pushes lightly damped
poles outwards: ``|1 + s·ts| > 1`` once ``ts > −2·Re(s)/|s|²``, so a coarse
Euler model is unstable where the vehicle is not.

:func:`max_stable_ts` finds, for the given gains, the largest ``ts`` such that
the discrete loop is stable for every sampling time up to it: the spectral
radius of the closed loop is scanned on a logarithmic grid of ``ts`` and its
first crossing of 1 refined with :func:`scipy.optimize.brentq`.

Examples
--------
>>> from depth_design import Config
>>> study = discretization_study(Config())
>>> sorted(study.methods)
['euler', 'tustin', 'zoh']
>>> study.methods["zoh"].max_pole_error < 1e-12
True
>>> study.euler_stability is not None
True
>>> study.euler_stability.ts_max is None  # the paper's gains: unstable at every ts
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.records import Record
from ..model.discretization import METHODS
from ..system.loops import continuous_loop, discrete_loop, estimator_loop
from ..system.models import LoopModels, as_models
from . import tables
from .margins import LoopMargins, loop_margins
from .plots import discretization_figure

__all__ = [
    "DiscretizationStudy",
    "MethodComparison",
    "StableSampling",
    "closed_loop_spectral_radius",
    "discretization_study",
    "max_stable_ts",
]

LOOPS = ("discrete", "estimator")


@dataclass(frozen=True)
class MethodComparison:
    """One discretisation method against the exact pole map.

    Attributes
    ----------
    method : str
        ``"euler"``, ``"zoh"`` or ``"tustin"``.
    poles : tuple of complex
        Poles of the discrete plant, matched one to one with ``exact``.
    exact : tuple of complex
        ``exp(s·ts)`` of the continuous plant poles ``s``.
    max_pole_error : float
        ``max |p − exp(s·ts)|``.
    max_pole_modulus : float
        Largest ``|p|`` of the discrete plant.
    margins : LoopMargins
        Margins of the discrete depth loop with this plant.
    """

    method: str
    poles: tuple[complex, ...]
    exact: tuple[complex, ...]
    max_pole_error: float
    max_pole_modulus: float
    margins: LoopMargins

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "poles": [[p.real, p.imag] for p in self.poles],
            "exact": [[p.real, p.imag] for p in self.exact],
            "max_pole_error": self.max_pole_error,
            "max_pole_modulus": self.max_pole_modulus,
            "margins": self.margins.to_dict(),
        }


@dataclass(frozen=True)
class StableSampling(Record):
    """The largest sampling time with a stable discrete loop.

    Attributes
    ----------
    method : str
        Discretisation of the plant.
    loop : str
        ``"discrete"`` (law fed the outputs) or ``"estimator"`` (filter in the loop).
    ts_max : float or None
        Largest ``ts`` [s] with the loop stable for every ``ts`` in
        ``(ts_lo, ts_max]``; ``None`` when it is unstable at ``ts_lo`` already or
        stable over the whole scan.
    ts_lo, ts_hi : float
        The scanned range [s].
    spectral_radius_at_ts : float
        Spectral radius of the closed loop at the configuration's own ``ts``.
    note : str
        What ``ts_max`` means here.
    """

    method: str
    loop: str
    ts_max: float | None
    ts_lo: float
    ts_hi: float
    spectral_radius_at_ts: float
    note: str = ""


@dataclass(frozen=True)
class DiscretizationStudy:
    """Euler, ZOH and Tustin side by side for one design.

    Attributes
    ----------
    ts : float
        The configuration's sampling time [s].
    continuous_poles : tuple of complex
        Poles ``s`` of the continuous plant.
    methods : dict of str to MethodComparison
        By method name.
    continuous_margins : LoopMargins
        Margins of the continuous loop, for reference.
    euler_stability : StableSampling or None
        The largest ``ts`` for the Euler-discretised depth loop (``None`` when not scanned).
    """

    ts: float
    continuous_poles: tuple[complex, ...]
    methods: dict[str, MethodComparison]
    continuous_margins: LoopMargins
    euler_stability: StableSampling | None
    notes: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ts": self.ts,
            "continuous_poles": [[p.real, p.imag] for p in self.continuous_poles],
            "methods": {k: v.to_dict() for k, v in self.methods.items()},
            "continuous_margins": self.continuous_margins.to_dict(),
            "euler_stability": (
                None if self.euler_stability is None else self.euler_stability.to_dict()
            ),
            "notes": dict(self.notes),
        }

    def _repr_html_(self) -> str:
        return tables.discretization_html(self)

    def plot(self, **kwargs: Any) -> Any:
        """Pole map of the three discretisations (:func:`~.plots.discretization_figure`)."""
        return discretization_figure(self, **kwargs)


def _at_ts(m: LoopModels, ts: float) -> LoopModels:
    """The design's models at sampling time ``ts`` (the vehicle's continuous model reused)."""
    sc = m.config.scenario
    at = replace(sc, ts=float(ts), duration=max(sc.duration, ts))
    return m.with_config(replace(m.config, scenario=at))


def closed_loop_spectral_radius(
    design: Config | LoopModels,
    ts: float | None = None,
    method: str = "euler",
    loop: str = "discrete",
) -> float:
    """``max |p|`` of the closed discrete loop at sampling time ``ts`` (default the design's).

    Examples
    --------
    >>> from depth_design.config import Config
    >>> round(closed_loop_spectral_radius(Config()), 6)  # the paper's gains: > 1, unstable
    1.027093
    """
    if loop not in LOOPS:
        raise ConfigError(f"loop must be one of {', '.join(map(repr, LOOPS))}; got {loop!r}")
    m = as_models(design)
    m = m if ts is None else _at_ts(m, ts)
    if loop == "discrete":
        L = discrete_loop(m, method)
    else:
        sc = replace(m.config.scenario, discretization=method)
        L = estimator_loop(m.with_config(replace(m.config, scenario=sc)))
    A = np.asarray(L.A) - np.asarray(L.B) @ np.asarray(L.C) / (1.0 + float(L.D[0, 0]))
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def max_stable_ts(
    design: Config | LoopModels,
    method: str = "euler",
    *,
    loop: str = "discrete",
    ts_lo: float = 1e-3,
    ts_hi: float = 2.0,
    n_scan: int = 80,
) -> StableSampling:
    """The largest ``ts`` up to which the discretised loop stays stable, for the given gains.

    The law is re-discretised at each ``ts`` (the PID's ``ts`` enters ``C(z)``),
    so this is the loop the simulation would run at that sampling time.

    Parameters
    ----------
    design : Config or LoopModels
        The design (its ``scenario.ts`` is replaced during the scan).
    method : {"euler", "zoh", "tustin"}
        Discretisation of the plant.
    loop : {"discrete", "estimator"}
        The loop without or with the filter (the estimator loop accepts
        ``"euler"`` and ``"zoh"``, the scenario's choices).
    ts_lo, ts_hi : float
        Scanned range [s], ``0 < ts_lo < ts_hi``.
    n_scan : int
        Logarithmically spaced points of the scan.

    Returns
    -------
    StableSampling
    """
    if method not in METHODS:
        raise ConfigError(
            f"method must be one of {', '.join(repr(m) for m in METHODS)}; got {method!r}"
        )
    if not (0.0 < ts_lo < ts_hi and math.isfinite(ts_hi)):
        raise ConfigError(f"ts range must satisfy 0 < ts_lo < ts_hi; got [{ts_lo!r}, {ts_hi!r}]")
    if not isinstance(n_scan, int) or n_scan < 2:
        raise ConfigError(f"n_scan must be an integer ≥ 2; got {n_scan!r}")
    if loop == "estimator" and method == "tustin":
        raise ConfigError("loop 'estimator' needs method 'euler' or 'zoh' (the filter's model)")

    m = as_models(design)

    def excess(ts: float) -> float:
        return closed_loop_spectral_radius(m, ts, method, loop) - 1.0

    rho_ts = excess(m.ts) + 1.0
    grid = np.geomspace(ts_lo, ts_hi, n_scan)
    values = [excess(t) for t in grid]
    ts_max: float | None = None
    if values[0] >= 0.0:
        note = f"unstable already at ts = {ts_lo:g} s (spectral radius {values[0] + 1:.6f})"
    else:
        note = f"stable over the whole scan up to ts = {ts_hi:g} s"
        for i in range(1, n_scan):
            if values[i] >= 0.0:
                ts_max = float(brentq(excess, grid[i - 1], grid[i], xtol=1e-12, rtol=1e-12))
                note = f"stable for every scanned ts up to {ts_max:.6g} s; spectral radius 1 there"
                break
    return StableSampling(method, loop, ts_max, ts_lo, ts_hi, rho_ts, note)


def _match(poles: np.ndarray, exact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cost = np.abs(poles[:, None] - exact[None, :])
    rows, cols = linear_sum_assignment(cost)
    return poles[rows], exact[cols]


def discretization_study(
    design: Config | LoopModels,
    methods: tuple[str, ...] = ("euler", "zoh", "tustin"),
    *,
    scan_ts: bool = True,
) -> DiscretizationStudy:
    """Compare discretisations of the plant for ``config``.

    Parameters
    ----------
    design : Config or LoopModels
        The design, at its own ``scenario.ts``.
    methods : tuple of str
        Methods to compare, among ``"euler"``, ``"zoh"``, ``"tustin"``.
    scan_ts : bool
        Also find the largest stable Euler ``ts`` (:func:`max_stable_ts`).

    Returns
    -------
    DiscretizationStudy
    """
    m = as_models(design)
    ts = m.ts
    s = np.linalg.eigvals(np.asarray(m.plant_ss.A)).astype(complex)
    exact_all = np.exp(s * ts)
    out: dict[str, MethodComparison] = {}
    for method in methods:
        if method not in METHODS:
            raise ConfigError(
                f"methods must be among {', '.join(map(repr, METHODS))}; got {method!r}"
            )
        sysd = m.discrete_plant(method).sys
        p = np.linalg.eigvals(np.asarray(sysd.A)).astype(complex)
        pm, ex = _match(p, exact_all)
        out[method] = MethodComparison(
            method=method,
            poles=tuple(complex(v) for v in pm),
            exact=tuple(complex(v) for v in ex),
            max_pole_error=float(np.max(np.abs(pm - ex))),
            max_pole_modulus=float(np.max(np.abs(p))),
            margins=loop_margins(discrete_loop(m, method), name=f"L_discrete_{method}"),
        )
    cont = loop_margins(continuous_loop(m))
    notes = {}
    if scan_ts and not cont.stable:
        notes["euler_stability"] = (
            "the continuous loop is unstable, so no sampling time makes the Euler loop stable "
            "near ts → 0"
        )
    return DiscretizationStudy(
        ts=ts,
        continuous_poles=tuple(complex(v) for v in s),
        methods=out,
        continuous_margins=cont,
        euler_stability=max_stable_ts(m, "euler") if scan_ts else None,
        notes=notes,
    )
