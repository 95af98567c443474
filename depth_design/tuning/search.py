"""Tuning under margin constraints: the PID, the cascade and the LQI.

:func:`tune` (and :func:`tune_pid`, :func:`tune_cascade`, :func:`tune_lqi`, the
same with the structure given) searches a design with
:func:`scipy.optimize.differential_evolution` (seeded, ``workers=1``,
``polish=False``) over the structure's own search space
(:meth:`~depth_design.control.base.ControlStructure.search_space`) that
minimises the cost ``J`` of the **nonlinear** closed loop
(:func:`~depth_design.tuning.cost.design_cost`) subject to margin constraints.

Constraints (hard: a :class:`scipy.optimize.NonlinearConstraint`, so that an
infeasible candidate never beats a feasible one and is never simulated), on
**every loop** of :mod:`depth_design.system.loops` — ``continuous``, ``discrete``
and ``estimator_loop`` (broken at the plant input with the Kalman filter in
it): the :class:`~depth_design.tuning.requirements.MarginRequirements`, defined as
:func:`~depth_design.analysis.margins.loop_margins` defines them. scipy asks for
them for a whole generation at once, and they are computed so: every new
candidate's loops composed with numpy
(:func:`~depth_design.system.loop_matrices.loop_matrices`) and each loop's stack
analysed at once (:func:`~depth_design.analysis.stacked_margins.stack_margins`).

Inside the search the margins use a grid of 40 points a decade
(:func:`~depth_design.analysis.frequency.frequency_grid`'s; crossings are refined
to machine precision either way); the result's margins are recomputed on the
analysis layer's default grid by :func:`~depth_design.analysis.margins.loop_margins`.
Each candidate's models are built once, from
the base design's (only its law changes), for its margins and for its cost
runs. The search runs with healthy sensors (it leaves a design's ``[faults]``
out; the tuned design keeps them). The final design is run again through
:func:`~depth_design.simulation.loop.simulate` and its cost recomputed
(``cost_check`` in the result).

After each generation the search shows its progress (:mod:`.progress`) and,
given a wall-time budget (``budget_s``), stops once it is spent with the best
feasible design found so far.

An infeasible request — no candidate within the search bounds meets the
constraints (within the budget) — raises
:class:`~depth_design.tuning.requirements.InfeasibleTuningError` naming the
closest candidate's worst shortfall; ``depth-design tune`` prints it and exits 1.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from functools import partial
from typing import Any, TypeVar

import numpy as np
from scipy.optimize import NonlinearConstraint, OptimizeResult
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

from ..analysis.requirements import DEFAULT_MIN_GM_DB, DEFAULT_MIN_PM_DEG, worst_shortfalls
from ..analysis.stacked_margins import SEARCH_POINTS_PER_DECADE, stack_margins, stacked_margins
from ..analysis.summary import design_margins
from ..analysis.uncertainty import UncertainBox, box_loops
from ..analysis.worst_case import WorstCaseMargins, worst_case_margins
from ..config.config import Config
from ..control.base import ControlStructure, SearchSpace
from ..control.registry import STRUCTURES, structure
from ..core.errors import ConfigError
from ..core.validation import (
    InstanceOf,
    IntInterval,
    Optional,
    OptionalInterval,
    checked,
)
from ..model.faults import Faults
from ..model.truth import PlantSettings
from ..system.loop_matrices import LoopMatrices, loop_matrices
from ..system.models import LoopModels, build_models
from .checkpoint import KeptSearch, SearchCheckpoint, search_key
from .cost import ScenarioBatch, design_cost, scenario_batch
from .evaluation import STEP_SIZES_M, HoldBatch, SweepBatch, hold_batch, sweep_batch
from .progress import SearchProgress
from .requirements import (
    LOOPS,
    InfeasibleTuningError,
    MarginRequirements,
    StepRequirements,
    criteria_names,
    scenario_rmse,
    stacked_criteria,
    step_requirements,
)
from .result import TuningResult, finish
from .resumable import SearchState, evolve
from .settings import RobustRound, RobustSearch, SearchSettings, WorstCaseSummary, WorstValues

__all__ = [
    "SEARCH_POINTS_PER_DECADE",
    "search_space",
    "tune",
    "tune_cascade",
    "tune_lqi",
    "tune_pid",
]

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
        self, base: LoopModels, structure: ControlStructure, req: MarginRequirements,
        step_req: StepRequirements, box: UncertainBox | None = None,
    ) -> None:  # fmt: skip
        self.base, self.structure, self.req, self.step_req = base, structure, req, step_req
        #: the box the margins must hold over, and the plants of it (normalised) each
        #: candidate's margins are computed on: the nominal plant and the box's vertices,
        #: then the worst plants each round's worst-case search found (:func:`_robust_round`)
        self.box = box
        self.plants = (
            np.zeros((0, 0)) if box is None else np.vstack([np.zeros(box.dim), box.vertices()])
        )
        self.space = structure.search_space()
        self.n_candidates = 0
        self.n_simulated = 0
        self.cache: dict[tuple[float, ...], np.ndarray] = {}
        #: the candidates' models, built once for the constraints and reused by the cost
        self.built: dict[tuple[float, ...], LoopModels] = {}
        #: the sweep and hold runs (and the scenario's RMSE, when a bound needs it) of the
        #: candidates that met the margins, flown once for the time-domain constraints; the
        #: cost reuses the runs
        self.flown: dict[
            tuple[float, ...],
            tuple[SweepBatch, HoldBatch, ScenarioBatch | None, np.ndarray | None],
        ] = {}
        self.n_margin_constraints = len(LOOPS) * len(criteria_names(req))
        self.n_constraints = self.n_margin_constraints + len(step_req.names())

    def config(self, x: Sequence[float] | np.ndarray) -> Config:
        return self.structure.apply(self.base.config, self.space.values(x))

    def models(self, x: Sequence[float] | np.ndarray) -> LoopModels:
        key = tuple(float(v) for v in x)
        if key not in self.built:
            self.built[key] = self.base.with_config(self.config(x))
        return self.built[key]

    def violations(self, x: np.ndarray) -> np.ndarray:
        """The constraint values of one candidate (from the cache when evaluated)."""
        return self.constraint(np.asarray(x, dtype=float)[:, None])[:, 0]

    def constraint(self, x: np.ndarray) -> np.ndarray:
        """The constraint values of the candidates, ``x`` (d,) or (d, S) → (M,) or (M, S):
        those not yet evaluated all at once (:func:`_margin_rows`)."""
        x = np.asarray(x, dtype=float)
        X = x[:, None] if x.ndim == 1 else x
        keys = [tuple(float(v) for v in X[:, s]) for s in range(X.shape[1])]
        todo: dict[tuple[float, ...], dict[str, LoopMatrices] | None] = {}
        for key in keys:
            if key in self.cache or key in todo:
                continue
            try:  # a candidate whose models cannot be built or run is infeasible
                m = self.models(np.array(key))
                m.law.validate()
                todo[key] = loop_matrices(m)
            except (ConfigError, ValueError, np.linalg.LinAlgError):
                todo[key] = None
        self.n_candidates += len(todo)
        built = [key for key, mats in todo.items() if mats is not None]
        rows = _margin_rows([mats for mats in todo.values() if mats is not None], self.req)
        if self.box is not None:  # the worst over the box's plants of each constraint
            boxed = _box_rows([self.built[key] for key in built], self.box, self.plants, self.req)
            rows = [np.maximum(a, b) for a, b in zip(rows, boxed, strict=True)]
        for key in todo:
            self.cache[key] = np.full(self.n_constraints, 1e3)
        n_td = self.n_constraints - self.n_margin_constraints
        # the time-domain requirements of those that meet the margins (the others are not
        # flown: their time-domain rows stay at 1e3)
        good = [(key, row) for key, row in zip(built, rows, strict=True) if np.all(row <= 0)]
        td = self._time_domain([key for key, _ in good]) if good and n_td else None
        for key, row in zip(built, rows, strict=True):
            self.cache[key][: self.n_margin_constraints] = row
        for i, (key, _) in enumerate(good):
            self.cache[key][self.n_margin_constraints :] = td[:, i] if td is not None else 0.0
        out = np.stack([self.cache[key] for key in keys], axis=1)
        return out[:, 0] if x.ndim == 1 else out

    def _time_domain(self, keys: list[tuple[float, ...]]) -> np.ndarray:
        """Fly the sweep and the hold run of the candidates ``keys`` (kept for the cost) and
        give their time-domain constraint values, ``(n_rows, len(keys))``."""
        designs = [self.built[key] for key in keys]
        sweep, hold = sweep_batch(designs, STEP_SIZES_M), hold_batch(designs)
        scenario = scenario_batch(designs) if self.step_req.needs_scenario else None
        rmse = None if scenario is None else scenario_rmse(designs, scenario)
        self.n_simulated += len(designs)
        for i, key in enumerate(keys):
            self.flown[key] = (
                _rows(sweep, [i]), _rows(hold, [i]),
                None if scenario is None else _rows(scenario, [i]),
                None if rmse is None else rmse[i : i + 1],
            )  # fmt: skip
        return self.step_req.violations(sweep, hold, rmse)

    def objective(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        X = x[:, None] if x.ndim == 1 else x
        if X.shape[1] == 0:  # no feasible candidate in this generation
            return np.zeros(0)
        keys = [tuple(float(v) for v in X[:, s]) for s in range(X.shape[1])]
        designs = [self.models(np.array(key)) for key in keys]
        flown = [self.flown.get(key) for key in keys]
        if all(f is not None for f in flown):  # the constraints' runs, flown already
            done = [f for f in flown if f is not None]
            sweep, hold = _stacked([f[0] for f in done]), _stacked([f[1] for f in done])
            scenarios = [f[2] for f in done if f[2] is not None]
            scenario = _stacked(scenarios) if len(scenarios) == len(done) else None
            J = design_cost(designs, sweep=sweep, hold=hold, scenario=scenario)
        else:
            self.n_simulated += len(designs)
            J = design_cost(designs)
        return J if x.ndim == 2 else J[:1]


B_ = TypeVar("B_", SweepBatch, HoldBatch, ScenarioBatch)


def _rows(batch: B_, index: Sequence[int]) -> B_:
    """The designs ``index`` of a sweep, hold or scenario batch (arrays: designs first)."""
    arrays: dict[str, Any] = {
        f.name: getattr(batch, f.name)[list(index)]
        for f in fields(batch) if isinstance(getattr(batch, f.name), np.ndarray)
    }  # fmt: skip
    return replace(batch, **arrays)


def _stacked(batches: Sequence[B_]) -> B_:
    """One sweep, hold or scenario batch of the designs of ``batches``, in order."""
    first = batches[0]
    arrays: dict[str, Any] = {
        f.name: np.concatenate([getattr(b, f.name) for b in batches])
        for f in fields(first) if isinstance(getattr(first, f.name), np.ndarray)
    }  # fmt: skip
    return replace(first, **arrays)


def _margin_rows(
    mats: Sequence[dict[str, LoopMatrices]], req: MarginRequirements
) -> list[np.ndarray]:
    """The constraint values of each candidate of ``mats`` (one row of
    ``len(LOOPS) × len(criteria_names(req))``): the margins of every candidate's loops
    at once (:func:`~depth_design.analysis.stacked_margins.stack_margins`), on the
    search's grid. When the stack cannot be analysed whole, each candidate alone; one
    that cannot be analysed violates every constraint by 1e3."""
    if not mats:
        return []
    try:
        per_loop = [
            stacked_criteria(
                stack_margins([m[key] for m in mats], SEARCH_POINTS_PER_DECADE,
                              ms=req.max_ms is not None, disk=req.min_disk_margin is not None),
                req,
            )
            for key in LOOPS
        ]  # fmt: skip
    except (ConfigError, ValueError, np.linalg.LinAlgError):
        if len(mats) == 1:
            return [np.full(len(LOOPS) * len(criteria_names(req)), 1e3)]
        return [row for m in mats for row in _margin_rows([m], req)]
    return list(np.hstack(per_loop))


def _box_rows(
    designs: Sequence[LoopModels], box: UncertainBox, plants: np.ndarray, req: MarginRequirements
) -> list[np.ndarray]:
    """:func:`_margin_rows` over the plants ``plants`` of ``box`` (normalised): each
    candidate's constraint values, the worst over those plants, with its law and filter
    held (:func:`~depth_design.analysis.uncertainty.box_loops`); all candidates' loops in
    one stack per loop."""
    if not designs:
        return []
    P = plants.shape[0]
    try:
        stacks = [box_loops(d, box, plants) for d in designs]
        per_loop = []
        for key in LOOPS:
            parts = [s[key] for s in stacks]
            A, B, C, D = (np.concatenate([getattr(p, k) for p in parts]) for k in "ABCD")
            sm = stacked_margins(
                A, B, C, D, parts[0].dt, points_per_decade=SEARCH_POINTS_PER_DECADE,
                ms=req.max_ms is not None, disk=req.min_disk_margin is not None,
            )  # fmt: skip
            per_loop.append(stacked_criteria(sm, req).reshape(len(designs), P, -1).max(axis=1))
    except (ConfigError, ValueError, np.linalg.LinAlgError):
        if len(designs) == 1:
            return [np.full(len(LOOPS) * len(criteria_names(req)), 1e3)]
        return [row for d in designs for row in _box_rows([d], box, plants, req)]
    return list(np.hstack(per_loop))


#: Rounds of a search over a box: each adds the worst plants of the last design found.
ROBUST_ROUNDS = 3


def robust_shortfalls(
    wc: WorstCaseMargins, req: MarginRequirements
) -> list[tuple[float, str, np.ndarray]]:
    """``(amount, text, point)`` for every requirement the worst case misses, worst first
    (``point``: the plant's normalised coordinates in the box).

    The amounts are :func:`~depth_design.analysis.requirements.worst_shortfalls`' (each
    worst margin by its size); a plant whose closed loop is unstable counts 1e3 (plus
    its pole index past the bound, for the stability itself).
    """
    out: list[tuple[float, str, np.ndarray]] = []
    for loop, crits in wc.worst.items():
        bound = 0.0 if loop == "continuous" else 1.0
        short = worst_shortfalls(crits, req, discrete=loop != "continuous")
        s = crits["stability_index"]
        if not s.stable:
            out.append((1e3 + s.stability_index - bound,
                        f"{loop}: unstable at {_at(s.parameters)}", s.u))  # fmt: skip
        checks = [
            ("gm_db", short.gm_upper, req.min_gm_db, "upper GM", " dB"),
            ("gm_lower_db", short.gm_lower, req.min_gm_db, "lower GM", " dB"),
            ("pm_deg", short.pm, req.min_pm_deg, "PM", "°"),
        ]
        if req.min_disk_margin is not None:
            checks.append(("disk_margin", short.disk, req.min_disk_margin, "disk margin", ""))
        for c, amount, threshold, name, unit in checks:
            w = crits[c]
            if not w.stable:
                out.append((1e3, f"{loop}: {name} of an unstable loop at {_at(w.parameters)}",
                            w.u))  # fmt: skip
            elif w.value is not None and amount > 0:
                text = (f"{loop}: worst {name} {w.value:.2f}{unit} at {_at(w.parameters)} "
                        f"(needs {threshold:g}{unit})")  # fmt: skip
                out.append((float(amount), text, w.u))
    return sorted(out, key=lambda a: -a[0])


def _at(parameters: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.4g}" for k, v in parameters.items())


@dataclass(frozen=True)
class _Options:
    """How one search runs, as :func:`tune` takes it: the evolution's seed, generations
    and population multiplier, what is shown after each generation
    (:class:`~.progress.SearchProgress`), the wall-time budget [s] (None: no limit), the
    checkpoint its state is kept in after each generation (None: nowhere) and whether it
    goes on from it (``resume``)."""

    seed: int
    maxiter: int
    popsize: int
    progress: bool | Callable[[str], None] | None
    budget_s: float | None
    checkpoint: SearchCheckpoint | None
    resume: bool


@dataclass(frozen=True)
class _Searched:
    """What a search ended with: the last round's result and how it got there.

    ``rounds`` says what each robust round found (empty without a box) and ``worst_case``
    is the last worst case sought over the box (None when none was).
    """

    found: OptimizeResult
    generations: int
    resumed: int
    stopped_by_budget: bool
    rounds: list[RobustRound]
    worst_case: WorstCaseMargins | None


def _problem(
    config: Config, structure: str, req: MarginRequirements,
    time_domain: StepRequirements | None, uncertain: str | None,
) -> tuple[Config, _Problem]:  # fmt: skip
    """The design configuration a search tunes and its problem (:class:`_Problem`).

    The search runs on the design model: a nonlinear truth plant (``[plant]``) is what the
    design is checked on afterwards (:mod:`depth_design.reporting.vehicle_check`), not what
    it is tuned on, so the configuration returned has the default :class:`PlantSettings`.
    Its models are built without the design's ``[faults]`` (healthy sensors; the tuned
    design keeps them). The time-domain requirements are ``time_domain``, or the
    structure's (:func:`~depth_design.tuning.requirements.step_requirements`); the box
    ``uncertain`` is parsed against the design's models.
    """
    config = replace(config, plant=PlantSettings())
    base = build_models(replace(config, faults=Faults()))
    step_req = step_requirements(structure, config) if time_domain is None else time_domain
    box = None if uncertain is None else UncertainBox.parse(uncertain, base.config)
    return config, _Problem(base, STRUCTURES[structure], req, step_req, box)


def _kept(
    config: Config, problem: _Problem, options: _Options
) -> tuple[dict[str, Any], KeptSearch | None]:
    """The key a search of ``problem`` is kept under in the checkpoint of ``options``
    (empty without one: :func:`~.checkpoint.search_key` of ``config`` and the search's
    options), and, when it resumes, the search kept there (checked to be the same
    search), whose plants, counts and constraint values the problem takes.

    Raises
    ------
    ConfigError
        For a checkpoint with a wall-time budget, or a resume without a checkpoint.
    """
    checkpoint = options.checkpoint
    if checkpoint is None:
        if options.resume:
            raise ConfigError("resume needs a checkpoint (depth-design tune --write-config OUT)")
        return {}, None
    if options.budget_s is not None:
        raise ConfigError(
            "a search with a wall-time budget is not kept for --resume: the budget "
            "stops it at a time a resumed search cannot repeat (drop --budget)"
        )
    box = problem.box
    key = search_key(config, {
        "structure": problem.structure.name, "requirements": problem.req.describe(),
        "time_domain": problem.step_req.describe(), "seed": options.seed,
        "maxiter": options.maxiter, "popsize": options.popsize,
        "uncertain": None if box is None else box.describe(),
    })  # fmt: skip
    if not options.resume:
        return key, None
    kept = checkpoint.load(key)
    problem.plants = kept.plants
    problem.n_candidates, problem.n_simulated = kept.n_candidates, kept.n_simulated
    problem.cache = dict(kept.cache)
    return key, kept


class _Generations:
    """A search's generations as they end: each is kept in the checkpoint (when there is
    one) before anything else is done with it, then shown, and the wall-time budget
    (counted from ``t0``, a :func:`time.perf_counter` reading) checked.

    ``round`` is the robust round running and ``rounds`` what the finished ones found
    (both kept with the generations); a resumed search starts from ``kept``'s.
    """

    def __init__(
        self, problem: _Problem, options: _Options, key: dict[str, Any],
        kept: KeptSearch | None, t0: float,
    ) -> None:  # fmt: skip
        self.problem, self.options, self.key, self.t0 = problem, options, key, t0
        self.generations = 0 if kept is None else kept.generations
        self.resumed = self.generations
        self.rounds: list[RobustRound] = [] if kept is None else kept.rounds
        self.round = 1
        self.stopped_by_budget = False
        self.shown = SearchProgress(
            options.progress, options.maxiter, f"tune {problem.structure.name}"
        )

    def keep(self, state: SearchState | None) -> None:
        """Keep where the search stands (``state``: None when a round begins)."""
        p, checkpoint = self.problem, self.options.checkpoint
        if checkpoint is not None:
            checkpoint.save(self.key, KeptSearch(
                self.round, p.plants, self.rounds, self.generations, p.n_candidates,
                p.n_simulated, state, p.cache,
            ))  # fmt: skip

    def ended(self, state: SearchState, intermediate_result: Any) -> bool:
        """One generation ended (:func:`~.resumable.evolve`'s ``on_generation``): whether
        the budget stops the search (it then returns the best so far)."""
        self.generations += 1
        self.keep(state)
        fun = float(intermediate_result.fun)  # a feasible candidate's cost, else inf
        feasible = np.isfinite(fun) and float(getattr(intermediate_result, "maxcv", 0.0)) <= 0
        self.shown.update(self.generations, fun if feasible else None, self.problem.n_candidates)
        budget_s = self.options.budget_s
        if budget_s is not None and time.perf_counter() - self.t0 >= budget_s:
            self.stopped_by_budget = True
            return True
        return False


def _search(config: Config, problem: _Problem, options: _Options, t0: float) -> _Searched:
    """Search ``problem``: differential evolution, a generation at a time
    (:func:`~.resumable.evolve`, so that each generation's state can be kept), in up to
    :data:`ROBUST_ROUNDS` rounds when the problem has a box (:func:`_robust_round`).

    The search is kept in, or resumed from, the checkpoint of ``options`` under its key
    (:func:`_kept`); its generations are followed by :class:`_Generations` (``t0`` starts
    the budget). The BLAS is held to one thread while it runs.
    """
    key, kept = _kept(config, problem, options)
    run = _Generations(problem, options, key, kept, t0)
    con = NonlinearConstraint(problem.constraint, -np.inf, 0.0)
    box = problem.box
    wc: WorstCaseMargins | None = None
    last = ROBUST_ROUNDS if box is not None else 1
    # one BLAS thread: the search solves many small matrices (Riccati equations, loops of
    # a few states), where more threads only add their start-up (measured: a candidate's
    # margins 24 ms on one thread, 73 ms on two on a busy 2-core machine)
    blas = threadpool_limits(limits=1, user_api="blas")
    try:
        for run.round in range(1 if kept is None else kept.round, last + 1):
            state = kept.state if kept is not None and run.round == kept.round else None
            if state is None:
                run.keep(None)  # the round begins
            res = evolve(
                problem.objective, problem.space.bounds, rng=options.seed,
                maxiter=options.maxiter, options={
                    "constraints": con, "popsize": options.popsize, "tol": 0.01,
                    "updating": "deferred", "vectorized": True, "workers": 1,
                    "init": "latinhypercube",
                }, state=state, on_generation=run.ended,
            )  # fmt: skip
            if box is None or np.any(problem.violations(res.x) > 0):
                break
            wc, again = _robust_round(problem, box, res.x, seed=options.seed, round_=run.round,
                                      rounds=run.rounds)  # fmt: skip
            if not again:
                break
    finally:
        run.shown.close()
        blas.restore_original_limits()
    return _Searched(res, run.generations, run.resumed, run.stopped_by_budget, run.rounds, wc)


def _robust_round(
    problem: _Problem, box: UncertainBox, x: np.ndarray, *, seed: int, round_: int,
    rounds: list[RobustRound],
) -> tuple[WorstCaseMargins, bool]:  # fmt: skip
    """End robust round ``round_`` of the search of ``problem`` over ``box`` (the
    problem's), whose design ``x`` meets
    the margins on the plants searched so far: its worst case over the whole box
    (:func:`~depth_design.analysis.worst_case.worst_case_margins`, seeded with ``seed``),
    and whether another round is needed. What the round found joins ``rounds``; the
    worst plants of every requirement it misses join the problem's (whose cache is
    cleared: the constraints now hold over more plants).

    Raises
    ------
    InfeasibleTuningError
        When the worst case still misses after :data:`ROBUST_ROUNDS` rounds.
    """
    wc = worst_case_margins(problem.models(x), box, n_samples=0, scale=False, seed=seed)
    missed = robust_shortfalls(wc, problem.req)
    rounds.append(RobustRound(round_, int(problem.plants.shape[0]),
                              tuple(text for _, text, _ in missed)))  # fmt: skip
    if not missed:
        return wc, False
    if round_ == ROBUST_ROUNDS:
        raise InfeasibleTuningError(
            f"no {problem.structure.name} design found meets {problem.req.describe()} over "
            f"the box {box.describe()}: after {ROBUST_ROUNDS} rounds ({problem.n_candidates} "
            f"candidates, {problem.plants.shape[0]} plants) the worst case misses by "
            f"{missed[0][1]}"
        )
    new = np.vstack([u for _, _, u in missed])
    problem.plants = np.unique(np.vstack([problem.plants, new]), axis=0)
    problem.cache.clear()
    return wc, True


def _settings(problem: _Problem, searched: _Searched, options: _Options) -> SearchSettings:
    """The search's settings (``tune --json``'s ``settings``): the optimiser's, the design
    found, and over a box its rounds, plants and worst case."""
    space, res, box, wc = problem.space, searched.found, problem.box, searched.worst_case
    robust = None
    if box is not None and wc is not None:
        worst = {
            loop: WorstValues(**{c: w.value for c, w in crits.items()})
            for loop, crits in wc.worst.items()
        }
        robust = RobustSearch(
            uncertain=box.describe(), rounds=tuple(searched.rounds),
            plants=tuple(box.parameters(u) for u in problem.plants),
            worst_case=WorstCaseSummary(**worst),
        )  # fmt: skip
    return SearchSettings(
        maxiter=options.maxiter, popsize=options.popsize, parameters=tuple(space.names),
        lower=tuple(space.lower), upper=tuple(space.upper),
        best_x=tuple(float(v) for v in res.x), message=str(res.message),
        budget_s=options.budget_s, stopped_by_budget=searched.stopped_by_budget,
        resumed_generations=searched.resumed, robust=robust,
    )  # fmt: skip


def _infeasible(problem: _Problem, searched: _Searched, options: _Options) -> str:
    """Why the search's best candidate, which misses a constraint, is no design: the
    requirements and the candidate's worst shortfall (its margins on the search's grid,
    else its time-domain runs)."""
    req, step_req, x = problem.req, problem.step_req, searched.found.x
    worst = req.shortfalls(design_margins(problem.models(x), SEARCH_POINTS_PER_DECADE))
    key = tuple(float(v) for v in x)
    if not worst and key in problem.flown:
        sweep, hold, _, rmse = problem.flown[key]
        worst = step_req.shortfalls(sweep, hold, 0, rmse)
    what = worst[0][1] if worst else "the closed loop could not be analysed"
    spent = (
        f" (the budget of {options.budget_s:g} s stopped the search)"
        if searched.stopped_by_budget else ""
    )  # fmt: skip
    wanted = req.describe() + (f"; {step_req.describe()}" if step_req.names() else "")
    return (
        f"no {problem.structure.name} design within the search bounds meets {wanted}: "
        f"after {problem.n_candidates} candidates{spent} the closest misses by {what}"
    )


def _result(
    config: Config, problem: _Problem, searched: _Searched, options: _Options, t0: float
) -> TuningResult:
    """The design ``searched`` found in ``config`` (which keeps its faults: the search ran
    without), measured (:func:`~.result.finish`) with the search's settings
    (:func:`_settings`).

    Raises
    ------
    InfeasibleTuningError
        When the search's best candidate misses a constraint (:func:`_infeasible`), or
        when the design found misses the margins on the analysis layer's default grid.
    """
    req, res = problem.req, searched.found
    best = problem.structure.apply(config, problem.space.values(res.x))
    settings = _settings(problem, searched, options)
    if np.any(problem.violations(res.x) > 0):
        raise InfeasibleTuningError(_infeasible(problem, searched, options))
    out = finish(best, req, "differential_evolution", float(res.fun), problem.n_candidates,
                 problem.n_simulated, searched.generations, options.seed, t0, settings,
                 problem.step_req)  # fmt: skip
    shortfalls = req.shortfalls(out.margins)
    if shortfalls:  # the search's grid and the default grid disagree: say so, never hide it
        raise InfeasibleTuningError(
            f"the {problem.structure.name} design found misses {req.describe()} on the "
            f"analysis layer's default grid: {shortfalls[0][1]}"
        )
    return out


_TUNE_CHECKS = {
    "config": _CONFIG,
    # the requirements' own ranges (MarginRequirements validates the same)
    **{f.name: f.metadata["constraint"] for f in fields(MarginRequirements)},
    "seed": IntInterval(0, 2**32 - 1),
    "maxiter": IntInterval(1, 10_000),
    "budget_s": OptionalInterval(0.0, None, "neither"),
    "time_domain": Optional(InstanceOf(StepRequirements, "a StepRequirements")),
    "uncertain": Optional(InstanceOf(str, "a str")),
}


@checked(
    **_TUNE_CHECKS, structure=InstanceOf(str, "a str"), popsize=Optional(IntInterval(2, 1000))
)
def tune(
    config: Config,
    min_gm_db: float = DEFAULT_MIN_GM_DB,
    min_pm_deg: float = DEFAULT_MIN_PM_DEG,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
    seed: int = 0,
    *,
    structure: str = "pid",
    maxiter: int = 40,
    popsize: int | None = None,
    progress: bool | Callable[[str], None] | None = None,
    budget_s: float | None = None,
    time_domain: StepRequirements | None = None,
    uncertain: str | None = None,
    checkpoint: SearchCheckpoint | None = None,
    resume: bool = False,
) -> TuningResult:
    """Tune the design's structure ``structure`` under the margin constraints, minimising
    the cost ``J``.

    The problem is built (:func:`_problem`), searched (:func:`_search`, in robust rounds
    over a box: :func:`_robust_round`) and its design measured (:func:`_result`).

    Parameters
    ----------
    config : Config
        The vehicle, filter, sensors and scenario to tune for (its gains are ignored).
    min_gm_db, min_pm_deg, max_ms, min_disk_margin : float
        :class:`MarginRequirements` on every loop.
    seed : int
        Seed of the evolution (the same seed gives the same design).
    structure : str
        The structure to tune, any of the registry (``"pid"``: ``kp, ki, kd``;
        ``"cascade"``: ``[cascade]``, ``[reference]``, ``kalman.q_diag[3]``; ``"lqi"``:
        the ``[lqi]`` weights, ``[reference]``, ``kalman.q_diag[3]``).
    maxiter, popsize : int
        Generations and population multiplier of
        :func:`scipy.optimize.differential_evolution`; ``popsize`` defaults to the
        structure's own (:attr:`SearchSpace.popsize
        <depth_design.control.base.SearchSpace.popsize>`: 10 for the PID, 8 for the
        others).
    progress : bool or callable, optional
        After each generation, the generation, the best feasible cost so far and the
        candidates evaluated: on a tqdm bar on stderr (``True``; default ``None``: when
        stderr is a terminal), or as one line to a callable; ``False``: nothing.
    budget_s : float, optional
        Wall time [s] after which the search stops (checked after each generation) and
        returns the best feasible design found so far; ``settings.stopped_by_budget``
        of the result says whether it did. Default: no limit.
    time_domain : StepRequirements, optional
        The time-domain constraints (default the structure's,
        :func:`~depth_design.tuning.requirements.step_requirements`; ``StepRequirements()``
        for none).
    uncertain : str, optional
        A box of true-plant and filter parameters (``"a2=±20%,b1=±20%"``,
        :class:`~depth_design.analysis.uncertainty.UncertainBox`): the margin constraints
        then hold on the nominal plant and on the box's vertices, and after each search
        the design's worst case over the box is sought
        (:func:`~depth_design.analysis.worst_case.worst_case_margins`); the worst plants
        of any requirement it misses join the constraints and the search runs again, up
        to :data:`ROBUST_ROUNDS` rounds (``settings.robust.rounds`` says what each
        found). The time-domain requirements stay on the nominal plant.
    checkpoint : SearchCheckpoint, optional
        Where the search's state is kept after each generation (:mod:`.checkpoint`; not
        with ``budget_s``, which a resumed search cannot repeat); the caller removes it
        once the design is written.
    resume : bool
        Go on from ``checkpoint``, after checking it is the same search: the design is
        the uninterrupted search's, bit for bit (``settings.resumed_generations``
        says how many generations were taken from it).

    Returns
    -------
    TuningResult

    Raises
    ------
    InfeasibleTuningError
        When no candidate meets the constraints (within the budget, when there is one).

    See Also
    --------
    tune_pid, tune_cascade, tune_lqi : this function with the structure given.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from depth_design.config.config import Config
    >>> cfg = Config()
    >>> sc = replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),), disturbance=())
    >>> short = replace(cfg, scenario=sc)
    >>> from depth_design.tuning.requirements import StepRequirements
    >>> res = tune(short, structure="pid", maxiter=1, popsize=3,
    ...            time_domain=StepRequirements())  # coarse
    >>> res.structure, res.method, all(m.stable for m in res.margins.values())
    ('pid', 'differential_evolution', True)
    """
    t0 = time.perf_counter()
    space = search_space(structure)  # a one-line error for a name the registry does not list
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    pop = space.popsize if popsize is None else popsize
    options = _Options(seed, maxiter, pop, progress, budget_s, checkpoint, resume)
    design, problem = _problem(config, structure, req, time_domain, uncertain)
    searched = _search(design, problem, options, t0)
    out = _result(design, problem, searched, options, t0)
    # the design keeps the truth plant it was asked for (the search ran on the design model)
    return replace(out, config=replace(out.config, plant=config.plant), models=None)


def _alias(structure: str) -> partial[TuningResult]:
    """:func:`tune` with the structure ``structure`` given (its signature otherwise)."""
    alias = partial(tune, structure=structure)
    alias.__doc__ = (
        f":func:`tune` with ``structure={structure!r}``: the same arguments otherwise, the "
        f"same result."
    )
    return alias


tune_pid = _alias("pid")
"""Tune the PID, ``kp, ki, kd``: :func:`tune` with ``structure="pid"``."""
tune_cascade = _alias("cascade")
"""Tune the cascade, ``[cascade]``, ``[reference]`` and ``kalman.q_diag[3]``: :func:`tune`
with ``structure="cascade"``."""
tune_lqi = _alias("lqi")
"""Tune the LQI, the ``[lqi]`` weights, ``[reference]`` and ``kalman.q_diag[3]``:
:func:`tune` with ``structure="lqi"``."""
