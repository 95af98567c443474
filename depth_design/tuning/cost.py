"""The time-domain cost a design is tuned on: :func:`design_cost`.

``J = Σ_runs ITAE_run + W_SAT·T_sat,run`` over the runs of :data:`COST_RUNS`:

* ``step``: the 10 m step of :func:`~depth_design.tuning.evaluation.step_config`;
* ``scenario``: the design's own scenario (the paper's: the steps, the 0.2 m
  sine and the 15–17 s disturbance), with healthy sensors;
* ``hold``: :func:`~depth_design.tuning.evaluation.hold_config`, the reference at
  rest and a persistent 0.1 m/s vertical velocity. Integral action is there to
  remove such an offset; without this run the paper's scenario (whose only
  disturbance is a 2 s pulse) gives the integral nothing to do;

with ``ITAE = Σ (t_k − t_event,k)·|z_ref,k − z_k|·ts`` [m·s²], the time counted
from the most recent event (a reference step or the start of a disturbance), so
that a slow recovery, a poorly tracked sine or a limit cycle costs as much late
in a run as early, and ``T_sat`` the time [s] the rudder command spends
clipped, weighted by :data:`W_SAT` = 1 m·s. The many runs go through the batch
engine; :func:`reference_cost` is the same from reference-loop runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ..config.config import Config
from ..model.faults import Faults
from ..model.scenario import event_index
from ..simulation.batch import simulate_batch
from ..simulation.result import SimulationResult
from ..system.models import LoopModels, as_models
from .evaluation import hold_config, step_config

__all__ = ["COST_RUNS", "W_SAT", "design_cost", "reference_cost"]

#: Weight of the saturated time in the cost [m·s per s].
W_SAT = 1.0


def _event_times(config: Config) -> np.ndarray:
    """For each sample, the time of the most recent reference step or disturbance start."""
    sc = config.scenario
    n, ts = config.n_steps, sc.ts
    t = np.arange(n) * ts
    last = np.zeros(n)
    events = sorted([s[0] for s in sc.steps] + [d[0] for d in sc.disturbance])
    for te in events:
        k = min(event_index(te, ts), n)
        last[k:] = te
    return np.minimum(last, t)


#: The runs of the cost, by name: each maps a design onto the configuration of its run.
COST_RUNS: dict[str, Callable[[Config], Config]] = {
    "step": step_config,
    "scenario": lambda c: replace(c, faults=Faults()),
    "hold": hold_config,
}


def _run_terms(
    config: Config, z: np.ndarray, z_ref: np.ndarray, saturated_steps: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """ITAE (time from the latest event) and saturated time of a run; ``z`` is (n,) or (n, S)."""
    ts = config.scenario.ts
    t = np.arange(config.n_steps) * ts
    age = t - _event_times(config)
    if z.ndim == 2:
        err, w = np.abs(z_ref[:, None] - z), age[:, None]
    else:
        err, w = np.abs(z_ref - z), age
    return np.sum(w * err, axis=0) * ts, np.asarray(saturated_steps, dtype=float) * ts


def _total(terms: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    J = sum(itae + W_SAT * sat for itae, sat in terms.values())
    J = np.asarray(J, dtype=float)
    return np.where(np.isfinite(J), J, np.inf)


def design_cost(designs: Sequence[Config | LoopModels]) -> np.ndarray:
    """The cost ``J`` of each design (one
    :func:`~depth_design.simulation.batch.simulate_batch` per run of :data:`COST_RUNS`;
    each run's models reuse the design's).

    Examples
    --------
    >>> from dataclasses import replace
    >>> from depth_design.config import Config
    >>> cfg = Config()
    >>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),),
    ...                                        disturbance=((5.0, 6.0, 1.2),)))
    >>> designs = [replace(cfg, controller=replace(cfg.controller, kp=k)) for k in (0.01, 0.02)]
    >>> J = design_cost(designs)
    >>> J.shape, bool(J[1] < J[0])
    ((2,), True)
    """
    models = [as_models(d) for d in designs]
    terms = {}
    for name, make in COST_RUNS.items():
        runs = [m.with_config(make(m.config)) for m in models]
        b = simulate_batch(runs, sample_every=1)
        assert b.depth_samples is not None
        first = runs[0].config
        sat_steps = b.metrics["control.saturated_fraction"] * first.n_steps
        terms[name] = _run_terms(first, b.depth_samples.T, b.signals.z_ref, sat_steps)
    return _total(terms)


def reference_cost(config: Config, runs: dict[str, SimulationResult]) -> dict[str, float]:
    """``J`` and its terms from reference-loop runs of :data:`COST_RUNS`."""
    terms = {
        name: _run_terms(COST_RUNS[name](config), r.x[:, 0], r.z_ref, np.sum(r.saturated))
        for name, r in runs.items()
    }
    out = {f"itae_{k}": float(v[0]) for k, v in terms.items()}
    out.update({f"saturated_s_{k}": float(v[1]) for k, v in terms.items()})
    out["J"] = float(_total(terms))
    return out
