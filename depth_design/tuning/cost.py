"""The time-domain cost a design is tuned on: :func:`design_cost`.

``J = Σ_runs w_run·ITAE_run + W_SAT·v_run·T_sat,run`` over the runs of :data:`COST_RUNS`,
with the weights ``(w_run, v_run)`` of :data:`COST_WEIGHTS`:

* ``step_<size>m`` for every size of
  :data:`~depth_design.tuning.evaluation.STEP_SIZES_M` (0.2 m to 30 m): the
  noise-free step of :func:`~depth_design.tuning.evaluation.sweep_config`, with
  ``w = (STEP_SIZE_M/size)/n_sizes`` and ``v = 1/n_sizes``;
* ``scenario``: the design's own scenario (the paper's: the steps, the 0.2 m
  sine and the 15–17 s disturbance), with healthy sensors and their noise,
  ``w = v = 1``;
* ``hold``: :func:`~depth_design.tuning.evaluation.hold_config` without noise,
  the reference at rest and a persistent 0.1 m/s vertical velocity. Integral
  action is there to remove such an offset; without this run the paper's
  scenario (whose only disturbance is a 2 s pulse) gives the integral nothing
  to do. ``w = v = 1``;

with ``ITAE = Σ (t_k − t_event,k)·|z_ref,k − z_k|·ts`` [m·s²]
(:func:`~depth_design.tuning.evaluation.run_itae`), the time counted from the
most recent event (a reference step or the start of a disturbance), so that a
slow recovery, a poorly tracked sine or a limit cycle costs as much late in a
run as early, and ``T_sat`` the time [s] the rudder command spends clipped,
weighted by :data:`W_SAT` = 1 m·s.

**Why each step's ITAE is divided by its size.** The ITAE of a linear loop's
step grows in proportion to the step, so summed as it is the 30 m step would
weigh 150 times the 0.2 m one and the small steps, where the linear part of the
loop shows, would not count at all. Divided by the size, every step of a loop
that does not saturate costs the same, and a step costs more only by flying
worse than a small one (a saturated step flown at a pitch limit still costs
more, ``ITAE/size`` growing with the square of its travel time: that part no
design can remove, and it does not move the optimum). Scaled by
``STEP_SIZE_M`` = 10 m and averaged over the sizes, the sweep weighs in ``J`` as
the single 10 m step it replaces did, against the scenario and the hold run;
the saturated time is averaged over the sizes too.

**Why the step and hold runs are noise-free.** They measure how a design flies
a step and removes an offset; with the sensors' noise, a 0.2 m step's ITAE
divided by its size would be mostly the noise floor's, counted 50 times a
10 m step's. The noise is in the cost through the scenario run. The same
noise-free runs are what the time-domain constraints
(:func:`~depth_design.tuning.requirements.time_domain_violations`) measure, so
:func:`design_cost` takes them when they are already flown.

The many runs go through the batch engine; :func:`reference_cost` is the same
from reference-loop runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from ..config.config import Config
from ..core.errors import ConfigError
from ..model.faults import Faults
from ..simulation.batch import simulate_batch
from ..simulation.result import SimulationResult
from ..simulation.streamed import SATURATED_FRACTION
from ..system.models import LoopModels, as_models
from .evaluation import (
    STEP_SIZE_M,
    STEP_SIZES_M,
    HoldBatch,
    SweepBatch,
    hold_batch,
    hold_config,
    noise_free,
    run_itae,
    sweep_batch,
    sweep_config,
)

__all__ = [
    "COST_RUNS",
    "COST_WEIGHTS",
    "W_SAT",
    "CostTerms",
    "RunCost",
    "ScenarioBatch",
    "design_cost",
    "reference_cost",
    "scenario_batch",
    "step_run_name",
]

#: Weight of the saturated time in the cost [m·s per s].
W_SAT = 1.0


def step_run_name(size: float) -> str:
    """The name of the sweep's ``size`` step run in :data:`COST_RUNS` (``"step_0.2m"``).

    Examples
    --------
    >>> step_run_name(0.2), step_run_name(10.0)
    ('step_0.2m', 'step_10m')
    """
    return f"step_{size:g}m"


def _hold_run(config: Config) -> Config:
    return noise_free(hold_config(config))


def _scenario_run(config: Config) -> Config:
    return replace(config, faults=Faults())


_N = len(STEP_SIZES_M)

#: The runs of the cost, by name: each maps a design onto the configuration of its run.
COST_RUNS: dict[str, Callable[[Config], Config]] = {
    **{step_run_name(s): partial(sweep_config, size=s) for s in STEP_SIZES_M},
    "scenario": _scenario_run,
    "hold": _hold_run,
}

#: ``(weight of the ITAE, weight of the saturated time)`` of each run of :data:`COST_RUNS`.
COST_WEIGHTS: dict[str, tuple[float, float]] = {
    **{step_run_name(s): (STEP_SIZE_M / s / _N, 1.0 / _N) for s in STEP_SIZES_M},
    "scenario": (1.0, 1.0),
    "hold": (1.0, 1.0),
}


def _terms(name: str, itae: np.ndarray, saturated_s: np.ndarray) -> np.ndarray:
    w_itae, w_sat = COST_WEIGHTS[name]
    return np.asarray(w_itae * itae + W_SAT * w_sat * saturated_s, dtype=float)


def _total(terms: Sequence[np.ndarray]) -> np.ndarray:
    J = np.asarray(sum(terms), dtype=float)
    return np.where(np.isfinite(J), J, np.inf)


@dataclass(frozen=True)
class ScenarioBatch:
    """The cost's scenario run (the design's own scenario, healthy sensors) of D designs.

    Attributes
    ----------
    depth : ndarray, shape (D, n)
        The true depth at every step [m].
    saturated_s : ndarray, shape (D,)
        Time the rudder command spent clipped [s].
    diverged : ndarray of bool, shape (D,)
        Runs whose state left the floating-point range.
    """

    depth: np.ndarray
    saturated_s: np.ndarray
    diverged: np.ndarray

    def __len__(self) -> int:
        return int(self.depth.shape[0])


def scenario_batch(designs: Sequence[Config | LoopModels]) -> ScenarioBatch:
    """Fly the cost's scenario run of every design through the batch engine (one batch;
    each run's models reuse its design's)."""
    runs = [m.with_config(_scenario_run(m.config)) for m in (as_models(d) for d in designs)]
    b = simulate_batch(runs, sample_every=1)
    assert b.depth_samples is not None
    first = runs[0].config
    sat_s = b.metrics[SATURATED_FRACTION] * first.n_steps * first.scenario.ts
    return ScenarioBatch(b.depth_samples, sat_s, b.diverged)


def design_cost(
    designs: Sequence[Config | LoopModels],
    *,
    sweep: SweepBatch | None = None,
    hold: HoldBatch | None = None,
    scenario: ScenarioBatch | None = None,
) -> np.ndarray:
    """The cost ``J`` of each design.

    The step sweep and the hold run go through
    :func:`~depth_design.tuning.evaluation.sweep_batch` and
    :func:`~depth_design.tuning.evaluation.hold_batch`, the scenario through one
    :func:`~depth_design.simulation.batch.simulate_batch`; each run's models reuse the
    design's.

    Parameters
    ----------
    designs : sequence of Config or LoopModels
        The D designs (they share one scenario and one structure, as a batch does).
    sweep : SweepBatch, optional
        Their sweep over :data:`~depth_design.tuning.evaluation.STEP_SIZES_M`, when it
        has been flown already (for the time-domain constraints); flown here otherwise.
    hold : HoldBatch, optional
        Their hold run, likewise.
    scenario : ScenarioBatch, optional
        Their scenario run (:func:`scenario_batch`), likewise.

    Returns
    -------
    ndarray, shape (D,)
        ``J``; ``inf`` for a design whose runs diverged.

    Raises
    ------
    ConfigError
        When ``sweep``, ``hold`` or ``scenario`` is not of these designs (another count,
        other sizes).

    Examples
    --------
    >>> from dataclasses import dataclass, replace
    >>> from depth_design.config import Config
    >>> cfg = Config()
    >>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),),
    ...                                        disturbance=((5.0, 6.0, 1.2),)))
    >>> designs = [replace(cfg, controller=replace(cfg.controller, kp=k, ki=1e-3, kd=0.015))
    ...            for k in (0.008, 0.016)]
    >>> J = design_cost(designs)
    >>> J.shape, bool(J[1] < J[0])
    ((2,), True)
    """
    models = [as_models(d) for d in designs]
    if sweep is None:
        sweep = sweep_batch(models, STEP_SIZES_M)
    elif sweep.sizes_m != STEP_SIZES_M or len(sweep) != len(models):
        raise ConfigError(
            f"sweep must be the sweep of these {len(models)} designs over STEP_SIZES_M; got "
            f"{len(sweep)} designs over {list(sweep.sizes_m)} m"
        )
    if hold is None:
        hold = hold_batch(models)
    elif len(hold) != len(models):
        raise ConfigError(
            f"hold must be the hold run of these {len(models)} designs; got {len(hold)}"
        )
    terms = [
        _terms(step_run_name(s), sweep.itae[:, j], sweep.saturated_s[:, j])
        for j, s in enumerate(sweep.sizes_m)
    ]
    terms.append(_terms("hold", hold.itae, hold.saturated_s))
    if scenario is None:
        scenario = scenario_batch(models)
    elif len(scenario) != len(models):
        raise ConfigError(
            f"scenario must be the scenario run of these {len(models)} designs; got "
            f"{len(scenario)}"
        )
    # the scenario run is the design's own scenario: the same signals, the same events
    first = _scenario_run(models[0].config)
    itae = run_itae(first, scenario.depth.T, models[0].signals.z_ref)
    terms.append(_terms("scenario", itae, scenario.saturated_s))
    return _total(terms)


@dataclass(frozen=True)
class RunCost:
    """One run's share of ``J`` (:func:`reference_cost`).

    Attributes
    ----------
    itae : float
        Its ITAE as measured [m·s²].
    saturated_s : float
        The time its rudder command spent clipped [s].
    term : float
        Its weighted share of ``J`` (:data:`COST_WEIGHTS`).
    """

    itae: float
    saturated_s: float
    term: float


@dataclass(frozen=True)
class CostTerms:
    """``J`` and its terms, run by run (:func:`reference_cost`).

    Attributes
    ----------
    runs : dict of str to RunCost
        Every run of :data:`COST_RUNS`, by its name (``"step_10m"``, ``"hold"``,
        ``"scenario"``: :func:`step_run_name`), in that order.
    J : float
        Their sum (``inf`` when a run diverged).
    """

    runs: dict[str, RunCost]
    J: float

    def step(self, size: float) -> RunCost:
        """The ``size`` m step run's terms."""
        return self.runs[step_run_name(size)]

    @property
    def hold(self) -> RunCost:
        """The hold run's terms."""
        return self.runs["hold"]

    @property
    def scenario(self) -> RunCost:
        """The scenario run's terms."""
        return self.runs["scenario"]

    def to_dict(self) -> dict[str, float]:
        """``itae_<run>``, ``saturated_s_<run>`` and ``term_<run>`` of every run, then
        ``J`` (``tune --json``'s ``cost_terms``)."""
        out: dict[str, float] = {}
        for name, r in self.runs.items():
            out[f"itae_{name}"], out[f"saturated_s_{name}"] = r.itae, r.saturated_s
            out[f"term_{name}"] = r.term
        out["J"] = self.J
        return out


def reference_cost(config: Config, runs: dict[str, SimulationResult]) -> CostTerms:
    """``J`` and its terms from reference-loop runs of every run of :data:`COST_RUNS`.

    Each run's ITAE [m·s²] and saturated time [s] as measured, and its weighted share of
    ``J`` (:data:`COST_WEIGHTS`), in the order of ``runs``.

    Raises
    ------
    ConfigError
        When ``runs`` does not hold exactly the runs of :data:`COST_RUNS`.
    """
    if set(runs) != set(COST_RUNS):
        missing = sorted(set(COST_RUNS) - set(runs))
        extra = sorted(set(runs) - set(COST_RUNS))
        raise ConfigError(f"runs must hold every run of COST_RUNS; missing {missing}, "
                          f"unknown {extra}")  # fmt: skip
    out: dict[str, RunCost] = {}
    for name, r in runs.items():
        itae = float(run_itae(COST_RUNS[name](config), r.x[:, 0], r.z_ref))
        sat = float(np.sum(r.saturated)) * r.config.scenario.ts
        out[name] = RunCost(itae, sat, float(_terms(name, np.asarray(itae), np.asarray(sat))))
    return CostTerms(out, float(_total([np.asarray(c.term) for c in out.values()])))
