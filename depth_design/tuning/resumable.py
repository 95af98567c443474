"""Differential evolution a generation at a time, with the state each generation leaves.

:func:`scipy.optimize.differential_evolution` keeps its search state — the
population, its energies and feasibility, the generator — inside its solver and
offers no way to keep it between two processes. :func:`evolve` runs the same
solver (scipy's ``DifferentialEvolutionSolver``, the class
``differential_evolution`` itself builds and runs) generation by generation, as
its ``solve`` does, and hands the caller a :class:`SearchState` after each
generation; given one back, it sets the solver's state to it and goes on from the
next generation. Without a state, the result is ``differential_evolution``'s
(``polish=False``), bit for bit (a test); resumed from the state of generation
``k``, the generations after ``k`` are those of the uninterrupted search, bit for
bit, because the state is the solver's whole state between two generations (its
generator's included) and the objective and constraints are pure functions of
the candidates.

The solver class is not in scipy's public namespace (``scipy.optimize`` exports
``differential_evolution`` only); the tests check, against the public function,
that it is driven as ``differential_evolution`` drives it, so a scipy that changes
it fails them rather than tuning differently.

Examples
--------
>>> import numpy as np
>>> from scipy.optimize import differential_evolution, rosen
>>> kept = []
>>> options = {"popsize": 6, "tol": 0.01}
>>> res = evolve(rosen, [(0, 2), (0, 2)], rng=1, maxiter=30, options=options,
...              on_generation=lambda state, _: kept.append(state) or False)
>>> ref = differential_evolution(rosen, [(0, 2), (0, 2)], rng=1, maxiter=30, popsize=6,
...                              tol=0.01, polish=False)
>>> bool(np.array_equal(res.x, ref.x)), res.nit == ref.nit == kept[-1].generation
(True, True)
>>> again = evolve(rosen, [(0, 2), (0, 2)], rng=1, maxiter=30, options=options,
...                state=kept[3])  # from the end of generation 4
>>> bool(np.array_equal(again.x, ref.x)), again.nit
(True, 30)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

__all__ = ["SOLVER_ARRAYS", "SearchState", "evolve"]

#: The solver's arrays that change from one generation to the next (the last: the order
#: its mutation draws the population in, shuffled in place each time).
SOLVER_ARRAYS = ("population", "population_energies", "feasible", "constraint_violation",
                 "_random_population_index")  # fmt: skip

# scipy.optimize._optimize._status_message's texts, which differential_evolution reports
_SUCCESS = "Optimization terminated successfully."
_MAXITER = "Maximum number of iterations has been exceeded."
_MAXFEV = "Maximum number of function evaluations has been exceeded."
_CALLBACK = "callback function requested stop early"


@dataclass(frozen=True)
class SearchState:
    """The solver's state at the end of a generation.

    Attributes
    ----------
    generation : int
        Generations done.
    arrays : dict of str to ndarray
        :data:`SOLVER_ARRAYS` (the population in the solver's unit cube).
    rng : dict
        The generator's ``bit_generator.state``.
    nfev : int
        Objective evaluations so far.
    """

    generation: int
    arrays: dict[str, np.ndarray]
    rng: dict[str, Any]
    nfev: int


def evolve(
    func: Callable[..., Any],
    bounds: Any,
    *,
    rng: int,
    maxiter: int,
    options: Mapping[str, Any] | None = None,
    state: SearchState | None = None,
    on_generation: Callable[[SearchState, OptimizeResult], bool] | None = None,
) -> OptimizeResult:
    """``differential_evolution(func, bounds, rng=rng, maxiter=maxiter, polish=False,
    **options)``, a generation at a time (see the module notes).

    Parameters
    ----------
    func, bounds
        As :func:`scipy.optimize.differential_evolution` takes them.
    rng : int
        Seed of the search's generator.
    maxiter : int
        Generations at most (those of ``state`` included).
    options : mapping, optional
        The other keyword arguments of ``differential_evolution`` (not ``callback``,
        nor ``polish``: ``on_generation`` is the callback, and there is no polishing).
    state : SearchState, optional
        Go on from this state (of the same search) rather than from the first generation.
    on_generation : callable, optional
        Called after each generation with its :class:`SearchState` and the intermediate
        result ``differential_evolution`` gives its callback; returns True to stop.

    Returns
    -------
    OptimizeResult
        As ``differential_evolution`` returns it.
    """
    generator = np.random.default_rng(rng)  # as differential_evolution makes it from a seed
    with DifferentialEvolutionSolver(
        func, bounds, rng=generator, maxiter=maxiter, polish=False, **dict(options or {})
    ) as solver:
        if state is None:
            # solve()'s first step: the initial population's feasibility and energies
            solver.feasible, solver.constraint_violation = (
                solver._calculate_population_feasibilities(solver.population)
            )
            solver.population_energies[solver.feasible] = solver._calculate_population_energies(
                solver.population[solver.feasible]
            )
            solver._promote_lowest_energy()
            done = 0
        else:
            for name in SOLVER_ARRAYS:
                setattr(solver, name, state.arrays[name].copy())
            generator.bit_generator.state = state.rng
            solver._nfev = state.nfev
            done = state.generation
        nit, stop, message = done, False, _MAXITER
        # a state kept just before the search found it had converged: the search ends here
        converged = state is not None and solver.converged()
        if converged:
            message = _SUCCESS
        for nit in range(done + 1, maxiter + 1 if not converged else done + 1):
            try:
                next(solver)
            except StopIteration:
                stop, message = True, _MAXFEV
                break
            kept = SearchState(
                generation=nit,
                arrays={name: np.array(getattr(solver, name)) for name in SOLVER_ARRAYS},
                rng=dict(generator.bit_generator.state),
                nfev=int(solver._nfev),
            )
            if on_generation is not None:
                res = solver._result(nit=nit, message="in progress")
                res.convergence = solver.tol / (solver.convergence + np.finfo(float).eps)
                if on_generation(kept, res):
                    stop, message = True, _CALLBACK
                    break
            if solver.converged():
                message = _SUCCESS
                break
        res = solver._result(nit=nit, message=message, warning_flag=stop or message != _SUCCESS)
        if solver._wrapped_constraints:  # as solve() ends
            res.constr = [c.violation(res.x) for c in solver._wrapped_constraints]
            res.constr_violation = res.maxcv = np.max(np.concatenate(res.constr))
            if res.maxcv > 0:
                res.success = False
                res.message = f"The solution does not satisfy the constraints, MAXCV = {res.maxcv}"
        return res
