"""How a design was found, as named fields: :class:`SearchSettings`, :class:`AnalyticSettings`.

A :class:`~depth_design.tuning.result.TuningResult`'s ``settings`` say what produced it:
the differential evolution's options, bounds and outcome (:class:`SearchSettings`;
over a box of uncertain parameters also its robust rounds, plants and worst case,
:class:`RobustSearch`), or the closed-form PID's crossover and phase
(:class:`AnalyticSettings`). Each ``to_dict()`` is the ``settings`` object
``depth-design tune --json`` prints.

Examples
--------
>>> s = AnalyticSettings(0.2, 50.0, -150.0, 20.0)
>>> s.to_dict()["pid_phase_deg"], s.rule.startswith("ψ ≥ 0")
(20.0, True)
>>> r = RobustRound(1, 3, ("continuous: worst PM 40.00° at b1=1 (needs 45°)",))
>>> RobustRound.from_dict(r.to_dict()) == r
True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "AnalyticSettings",
    "RobustRound",
    "RobustSearch",
    "SearchSettings",
    "WorstCaseSummary",
    "WorstValues",
]


@dataclass(frozen=True)
class RobustRound:
    """What one robust round of a search over a box found.

    Attributes
    ----------
    round : int
        The round (from 1).
    plants : int
        The plants its constraints held on (the nominal, the box's vertices and the
        worst plants of the rounds before).
    worst_case_misses : tuple of str
        Each requirement the design's worst case over the box missed (none: the search
        ends).
    """

    round: int
    plants: int
    worst_case_misses: tuple[str, ...]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustRound:
        """The round of :meth:`to_dict` (as a checkpoint keeps it)."""
        return cls(int(data["round"]), int(data["plants"]), tuple(data["worst_case_misses"]))

    def to_dict(self) -> dict[str, Any]:
        return {
            "round": self.round,
            "plants": self.plants,
            "worst_case_misses": list(self.worst_case_misses),
        }


@dataclass(frozen=True)
class WorstValues:
    """One loop's worst value of each criterion over a box (None: unstable there, or an
    infinite margin;
    :class:`~depth_design.analysis.worst_case.WorstCase`'s ``value``).

    Attributes
    ----------
    gm_db, gm_lower_db : float or None
        Upper and lower gain margin [dB].
    pm_deg : float or None
        Phase margin [deg].
    disk_margin : float or None
        Disk margin α.
    stability_index : float or None
        Largest ``Re p`` (continuous) or ``|p|`` (discrete) of the closed loop.
    """

    gm_db: float | None
    gm_lower_db: float | None
    pm_deg: float | None
    disk_margin: float | None
    stability_index: float | None

    def to_dict(self) -> dict[str, float | None]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class WorstCaseSummary:
    """The worst value of each criterion over a box, loop by loop.

    Attributes
    ----------
    continuous, discrete, estimator_loop : WorstValues
        The loops of :data:`~depth_design.tuning.requirements.LOOPS`.
    """

    continuous: WorstValues
    discrete: WorstValues
    estimator_loop: WorstValues

    def to_dict(self) -> dict[str, dict[str, float | None]]:
        return {f.name: getattr(self, f.name).to_dict() for f in fields(self)}


@dataclass(frozen=True)
class RobustSearch:
    """A search over a box of uncertain parameters: the box, its rounds and plants, and the
    worst case of the design found.

    Attributes
    ----------
    uncertain : str
        The box (:meth:`~depth_design.analysis.uncertainty.UncertainBox.describe`).
    rounds : tuple of RobustRound
        What each round found.
    plants : tuple of dict
        The plants the last round's constraints held on, parameter by name (absolute
        values).
    worst_case : WorstCaseSummary
        The design's worst case over the box.
    """

    uncertain: str
    rounds: tuple[RobustRound, ...]
    plants: tuple[dict[str, float], ...]
    worst_case: WorstCaseSummary


@dataclass(frozen=True)
class SearchSettings:
    """The differential evolution's options, bounds and outcome.

    Attributes
    ----------
    maxiter, popsize : int
        Generations (per round) and population multiplier.
    parameters : tuple of str
        The search space's coordinates
        (:attr:`~depth_design.control.base.SearchSpace.names`).
    lower, upper : tuple of float
        Their bounds.
    best_x : tuple of float
        The design found, in those coordinates.
    message : str
        The optimiser's message.
    budget_s : float or None
        The wall-time budget [s] (None: none).
    stopped_by_budget : bool
        Whether the budget stopped the search.
    resumed_generations : int
        Generations taken from a checkpoint (0: none).
    robust : RobustSearch or None
        Over a box of uncertain parameters, its rounds and worst case (None: the
        nominal plant only).
    optimizer : str
        ``"scipy.optimize.differential_evolution"``.
    tol : float
        Its relative tolerance.
    polish : bool
        Whether it polished the result (never: the constraints are hard).
    """

    maxiter: int
    popsize: int
    parameters: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    best_x: tuple[float, ...]
    message: str
    budget_s: float | None
    stopped_by_budget: bool
    resumed_generations: int
    robust: RobustSearch | None = None
    optimizer: str = "scipy.optimize.differential_evolution"
    tol: float = 0.01
    polish: bool = False

    def to_dict(self) -> dict[str, Any]:
        """``tune --json``'s ``settings``."""
        out: dict[str, Any] = {
            "optimizer": self.optimizer, "maxiter": self.maxiter, "popsize": self.popsize,
            "tol": self.tol, "polish": self.polish, "parameters": list(self.parameters),
            "lower": list(self.lower), "upper": list(self.upper), "best_x": list(self.best_x),
            "message": self.message, "budget_s": self.budget_s,
            "stopped_by_budget": self.stopped_by_budget,
            "resumed_generations": self.resumed_generations,
        }  # fmt: skip
        r = self.robust
        if r is not None:
            out["uncertain"] = r.uncertain
            out["robust_rounds"] = [x.to_dict() for x in r.rounds]
            out["robust_plants"] = [dict(p) for p in r.plants]
            out["worst_case"] = r.worst_case.to_dict()
        return out


@dataclass(frozen=True)
class AnalyticSettings:
    """The closed-form PID's crossover and phase
    (:func:`~depth_design.tuning.analytic.pid_from_crossover`).

    Attributes
    ----------
    crossover_rad_s : float
        The crossover asked for [rad/s].
    target_pm_deg : float
        The phase margin asked for [deg].
    plant_phase_deg : float
        The plant's phase at the crossover [deg].
    pid_phase_deg : float
        The phase the PID supplies there [deg].
    rule : str
        How the integral and derivative gains follow from it.
    """

    crossover_rad_s: float
    target_pm_deg: float
    plant_phase_deg: float
    pid_phase_deg: float
    rule: str = "ψ ≥ 0: ki = kp·W/10, kd from the phase; ψ < 0: PI (kd = 0)"

    def to_dict(self) -> dict[str, Any]:
        """``tune --json``'s ``settings``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
