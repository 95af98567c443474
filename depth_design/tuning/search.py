"""Tuning under margin constraints: the PID, the cascade and the LQI.

:func:`tune_pid`, :func:`tune_cascade` and :func:`tune_lqi` search a design
with :func:`scipy.optimize.differential_evolution` (seeded, ``workers=1``,
``polish=False``) over the structure's own search space
(:meth:`~depth_design.control.base.ControlStructure.search_space`) that
minimises the cost ``J`` of the **nonlinear** closed loop
(:func:`~depth_design.tuning.cost.design_cost`) subject to margin constraints.

Constraints (hard: a :class:`scipy.optimize.NonlinearConstraint`, so that an
infeasible candidate never beats a feasible one and is never simulated), on
**every loop** of :mod:`depth_design.system.loops` — ``continuous``, ``discrete``
and ``estimator_loop`` (broken at the plant input with the Kalman filter in
it) — computed by :func:`~depth_design.analysis.margins.loop_margins`: the
:class:`~depth_design.tuning.requirements.MarginRequirements`.

Inside the search the margins use a grid of 40 points a decade
(:func:`~depth_design.analysis.frequency.frequency_grid`; crossings are refined
to machine precision either way); the result's margins are recomputed on the
analysis layer's default grid. Each candidate's models are built once, from
the base design's (only its law changes), for its margins and for its cost
runs. The search runs with healthy sensors (it leaves a design's ``[faults]``
out; the tuned design keeps them). The final design is run again through
:func:`~depth_design.simulation.loop.simulate` and its cost recomputed
(``cost_check`` in the result).

An infeasible request — no candidate within the search bounds meets the
constraints — raises :class:`~depth_design.tuning.requirements.InfeasibleTuningError`
naming the closest candidate's worst shortfall; ``depth-design tune`` prints it
and exits 1.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from ..analysis.summary import design_margins
from ..config.config import Config
from ..control.base import ControlStructure, SearchSpace
from ..control.registry import STRUCTURES, structure
from ..core.errors import ConfigError
from ..core.validation import (
    InstanceOf,
    Interval,
    IntInterval,
    Optional,
    OptionalInterval,
    checked,
)
from ..model.faults import Faults
from ..system.models import LoopModels, build_models
from .cost import design_cost
from .requirements import (
    LOOPS,
    InfeasibleTuningError,
    MarginRequirements,
    criteria,
    criteria_names,
)
from .result import TuningResult, finish

__all__ = [
    "SEARCH_POINTS_PER_DECADE",
    "search_space",
    "tune",
    "tune_cascade",
    "tune_lqi",
    "tune_pid",
]

#: Grid density of the margins inside the search [points per decade].
SEARCH_POINTS_PER_DECADE = 40

_CONFIG = InstanceOf(Config, "a Config")


def search_space(name: str) -> SearchSpace:
    """The search space of the structure called ``name`` (from the registry).

    Examples
    --------
    >>> search_space("pid").names
    ('log10:controller.kp', 'log10:controller.ki', 'log10:controller.kd')
    """
    return structure(name, field="structure").search_space()


class _Problem:
    """Constraint and objective functions of one search, with their counts."""

    def __init__(
        self, base: LoopModels, structure: ControlStructure, req: MarginRequirements
    ) -> None:
        self.base, self.structure, self.req = base, structure, req
        self.space = structure.search_space()
        self.n_candidates = 0
        self.n_simulated = 0
        self.cache: dict[tuple[float, ...], np.ndarray] = {}
        #: the candidates' models, built once for the constraints and reused by the cost
        self.built: dict[tuple[float, ...], LoopModels] = {}
        self.n_constraints = len(LOOPS) * len(criteria_names(req))

    def config(self, x: Sequence[float] | np.ndarray) -> Config:
        return self.structure.apply(self.base.config, self.space.values(x))

    def models(self, x: Sequence[float] | np.ndarray) -> LoopModels:
        key = tuple(float(v) for v in x)
        if key not in self.built:
            self.built[key] = self.base.with_config(self.config(x))
        return self.built[key]

    def violations(self, x: np.ndarray) -> np.ndarray:
        key = tuple(float(v) for v in x)
        if key in self.cache:
            return self.cache[key]
        self.n_candidates += 1
        try:
            m = self.models(x)
            m.law.validate()
            margins = design_margins(m, SEARCH_POINTS_PER_DECADE)
            out = np.array([v for key_ in LOOPS for v, _ in criteria(margins[key_], self.req)])
        except (ConfigError, ValueError, np.linalg.LinAlgError):
            out = np.full(self.n_constraints, 1e3)
        self.cache[key] = out
        return out

    def constraint(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            return self.violations(x)
        return np.stack([self.violations(x[:, s]) for s in range(x.shape[1])], axis=1)

    def objective(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        X = x[:, None] if x.ndim == 1 else x
        if X.shape[1] == 0:  # no feasible candidate in this generation
            return np.zeros(0)
        designs = [self.models(X[:, s]) for s in range(X.shape[1])]
        self.n_simulated += len(designs)
        J = design_cost(designs)
        return J if x.ndim == 2 else J[:1]


def _tune(
    config: Config, structure: str, req: MarginRequirements, seed: int, maxiter: int,
    popsize: int, progress: Callable[[str], None] | None,
) -> TuningResult:  # fmt: skip
    t0 = time.perf_counter()
    base = build_models(replace(config, faults=Faults()))
    struct = STRUCTURES[structure]
    problem = _Problem(base, struct, req)
    space = problem.space
    con = NonlinearConstraint(problem.constraint, -np.inf, 0.0)
    generations = 0

    def callback(intermediate_result: Any) -> None:
        nonlocal generations
        generations += 1
        if progress is not None:
            progress(
                f"generation {generations}: best cost {intermediate_result.fun:.4g}, "
                f"{problem.n_candidates} candidates"
            )

    res = differential_evolution(
        problem.objective, space.bounds, constraints=con, rng=seed, maxiter=maxiter,
        popsize=popsize, tol=0.01, polish=False, updating="deferred", vectorized=True,
        workers=1, init="latinhypercube", callback=callback,
    )  # fmt: skip
    # the search ran without faults; the design keeps them
    best = struct.apply(config, space.values(res.x))
    settings = {
        "optimizer": "scipy.optimize.differential_evolution",
        "maxiter": maxiter, "popsize": popsize, "tol": 0.01, "polish": False,
        "parameters": list(space.names), "lower": list(space.lower), "upper": list(space.upper),
        "best_x": [float(v) for v in res.x], "message": str(res.message),
    }  # fmt: skip
    violation = problem.violations(res.x)
    if np.any(violation > 0):
        margins = design_margins(problem.models(res.x), SEARCH_POINTS_PER_DECADE)
        worst = req.shortfalls(margins)
        what = worst[0][1] if worst else "the closed loop could not be analysed"
        raise InfeasibleTuningError(
            f"no {structure} design within the search bounds meets {req.describe()}: "
            f"after {problem.n_candidates} candidates the closest misses by {what}"
        )
    cost_fast = float(res.fun)
    out = finish(best, req, "differential_evolution", cost_fast, problem.n_candidates,
                 problem.n_simulated, generations, seed, t0, settings)  # fmt: skip
    shortfalls = req.shortfalls(out.margins)
    if shortfalls:  # the search's grid and the default grid disagree: say so, never hide it
        raise InfeasibleTuningError(
            f"the {structure} design found misses {req.describe()} on the analysis "
            f"layer's default grid: {shortfalls[0][1]}"
        )
    return out


_TUNE_CHECKS = {
    "config": _CONFIG,
    "min_gm_db": Interval(0.0, None, "left"),
    "min_pm_deg": Interval(0.0, 180.0, "left"),
    "max_ms": OptionalInterval(1.0, None, "left"),
    "min_disk_margin": OptionalInterval(0.0, 2.0, "right"),
    "seed": IntInterval(0, 2**32 - 1),
    "maxiter": IntInterval(1, 10_000),
}
_POPSIZE = {"popsize": IntInterval(2, 1000)}


@checked(**_TUNE_CHECKS, **_POPSIZE)
def tune_pid(
    config: Config,
    min_gm_db: float = 6.0,
    min_pm_deg: float = 45.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
    seed: int = 0,
    *,
    maxiter: int = 40,
    popsize: int = 10,
    progress: Callable[[str], None] | None = None,
) -> TuningResult:
    """Tune ``kp, ki, kd`` under the margin constraints, minimising the cost ``J``.

    Parameters
    ----------
    config : Config
        The vehicle, filter, sensors and scenario to tune for (its gains are ignored).
    min_gm_db, min_pm_deg, max_ms, min_disk_margin : float
        :class:`MarginRequirements` on every loop.
    seed : int
        Seed of the evolution (the same seed gives the same design).
    maxiter, popsize : int
        Generations and population multiplier of
        :func:`scipy.optimize.differential_evolution`.
    progress : callable, optional
        Called with one line after each generation.

    Returns
    -------
    TuningResult

    Raises
    ------
    InfeasibleTuningError
        When no candidate meets the constraints.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from depth_design.config import Config
    >>> cfg = Config()
    >>> sc = replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),), disturbance=())
    >>> short = replace(cfg, scenario=sc)
    >>> res = tune_pid(short, maxiter=1, popsize=3)  # a quick, coarse search
    >>> res.structure, res.method, all(m.stable for m in res.margins.values())
    ('pid', 'differential_evolution', True)
    """
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    return _tune(config, "pid", req, seed, maxiter, popsize, progress)


@checked(**_TUNE_CHECKS, **_POPSIZE)
def tune_cascade(
    config: Config,
    min_gm_db: float = 6.0,
    min_pm_deg: float = 45.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
    seed: int = 0,
    *,
    maxiter: int = 40,
    popsize: int = 8,
    progress: Callable[[str], None] | None = None,
) -> TuningResult:
    """Tune the cascade: ``[cascade]``, ``[reference]``, ``kalman.q_diag[3]``.

    See :func:`tune_pid` for the parameters, the result and the errors.
    """
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    return _tune(config, "cascade", req, seed, maxiter, popsize, progress)


@checked(**_TUNE_CHECKS, **_POPSIZE)
def tune_lqi(
    config: Config,
    min_gm_db: float = 6.0,
    min_pm_deg: float = 45.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
    seed: int = 0,
    *,
    maxiter: int = 40,
    popsize: int = 8,
    progress: Callable[[str], None] | None = None,
) -> TuningResult:
    """Tune the LQI: the ``[lqi]`` weights, ``[reference]``, ``kalman.q_diag[3]``.

    See :func:`tune_pid` for the parameters, the result and the errors.
    """
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    return _tune(config, "lqi", req, seed, maxiter, popsize, progress)


@checked(
    **_TUNE_CHECKS, structure=InstanceOf(str, "a str"), popsize=Optional(IntInterval(2, 1000))
)
def tune(
    config: Config,
    min_gm_db: float = 6.0,
    min_pm_deg: float = 45.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
    seed: int = 0,
    *,
    structure: str = "pid",
    maxiter: int = 40,
    popsize: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> TuningResult:
    """Tune the design's structure ``structure`` (any structure of the registry).

    ``popsize`` defaults to the structure's own (:attr:`SearchSpace.popsize
    <depth_design.control.base.SearchSpace.popsize>`: 10 for the PID, 8 for the
    others, as :func:`tune_pid`, :func:`tune_cascade` and :func:`tune_lqi` take).
    See :func:`tune_pid` for the parameters, the result and the errors.
    """
    space = search_space(structure)  # a one-line error for a name the registry does not list
    pop = space.popsize if popsize is None else popsize
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    return _tune(config, structure, req, seed, maxiter, pop, progress)
