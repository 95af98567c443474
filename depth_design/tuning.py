"""Tuning under margin constraints: the PID, the cascade and the LQI.

:func:`tune_pid`, :func:`tune_cascade` and :func:`tune_lqi` search a design
with :func:`scipy.optimize.differential_evolution` (seeded, ``workers=1``,
``polish=False``) that minimises a time-domain cost of the **nonlinear**
closed loop subject to margin constraints, and :func:`pid_from_crossover` is
the analytic, pidtune-like alternative for the PID.

Constraints (hard: a :class:`scipy.optimize.NonlinearConstraint`, so that an
infeasible candidate never beats a feasible one and is never simulated), on
**every loop** of :mod:`depth_design.analysis` — ``continuous``, ``discrete``
and ``estimator_loop`` (broken at the plant input with the Kalman filter in
it) — computed by :func:`~depth_design.analysis.loop_margins`:

* the closed loop is stable;
* the nearest upper gain margin ≥ ``min_gm_db`` and, where the loop has a
  lower one, the nearest lower gain margin ≤ ``−min_gm_db``;
* the phase margin (the crossover with the smallest ``|PM|``) ≥ ``min_pm_deg``;
* optionally ``Ms ≤ max_ms`` and disk margin ≥ ``min_disk_margin``.

Inside the search the margins use a grid of 40 points a decade
(:func:`~depth_design.analysis.frequency_grid`; crossings are refined to
machine precision either way); the result's margins are recomputed on the
analysis layer's default grid.

Cost (:func:`design_cost`), on three runs of the nonlinear loop — saturation,
anti-windup, filter and noise included, the seed of ``[sensor]``, healthy
sensors (the search leaves a design's ``[faults]`` out; the tuned design keeps
them):

``J = Σ_runs ITAE_run + W_SAT·T_sat,run`` over the runs of :data:`COST_RUNS`:

* ``step``: the 10 m step of :func:`~depth_design.step.step_config`;
* ``scenario``: the design's own scenario (the paper's: the steps, the 0.2 m
  sine and the 15–17 s disturbance);
* ``hold``: :func:`~depth_design.step.hold_config`, the reference at rest and a
  persistent 0.1 m/s vertical velocity. Integral action is there to remove such
  an offset; without this run the paper's scenario (whose only disturbance is a
  2 s pulse) gives the integral nothing to do, and the search drove the integral
  gains to the bottom of their ranges;

with ``ITAE = Σ (t_k − t_event,k)·|z_ref,k − z_k|·ts`` [m·s²], the time counted
from the most recent event (a reference step or the start of a disturbance), so
that a slow recovery, a poorly tracked sine or a limit cycle costs as much late
in a run as early, and ``T_sat`` the time [s] the rudder command spends
clipped, weighted by :data:`W_SAT` = 1 m·s.

The many runs go through the batch engine, :func:`~depth_design.batch.simulate_batch`
(one batch per run of the cost and generation, the true depth kept at every
step); the final design
is run again through :func:`~depth_design.loop.simulate` and its cost
recomputed (``cost_check`` in the result).

An infeasible request — no candidate within the search bounds meets the
constraints — raises :class:`InfeasibleTuningError` naming the closest
candidate's worst shortfall; ``depth-design tune`` prints it and exits 1.

Examples
--------
>>> from depth_design import Config
>>> res = pid_from_crossover(Config(), crossover_rad_s=0.2, target_pm_deg=50.0)
>>> round(res.margins["continuous"].pm_deg, 6), round(res.margins["continuous"].wgc_rad_s, 6)
(50.0, 0.2)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy.optimize import NonlinearConstraint, differential_evolution

from .analysis.loops import continuous_loop, controller_ss, discrete_loop, estimator_loop
from .analysis.margins import LoopMargins, frequency_grid, loop_margins
from .batch import simulate_batch
from .config import Config
from .errors import ConfigError
from .faults import Faults
from .loop import SimulationResult, simulate
from .scenario import event_index
from .step import (
    StepReport,
    hold_config,
    hold_report,
    scenario_report,
    step_config,
    step_report,
)
from .validation import InstanceOf, Interval, IntInterval, OptionalInterval, checked

__all__ = [
    "COST_RUNS",
    "LOOPS",
    "W_SAT",
    "InfeasibleTuningError",
    "MarginRequirements",
    "SearchSpace",
    "TuningResult",
    "design_cost",
    "design_margins",
    "evaluate_design",
    "pid_from_crossover",
    "search_space",
    "tune_cascade",
    "tune_lqi",
    "tune_pid",
]

#: The loops every design is constrained and reported on.
LOOPS = ("continuous", "discrete", "estimator_loop")
#: Weight of the saturated time in the cost [m·s per s].
W_SAT = 1.0
#: Grid density of the margins inside the search [points per decade].
SEARCH_POINTS_PER_DECADE = 40
#: Ratio of the crossover to the PID's integral zero in the analytic mode (ki = kp·W/10).
INTEGRAL_ZERO_RATIO = 10.0
_BIG = 1e6

_CONFIG = InstanceOf(Config, "a Config")


class InfeasibleTuningError(ValueError):
    """No design within the search bounds meets the margin constraints.

    The message is one line naming the requirement and the closest candidate's
    worst shortfall; ``depth-design tune`` prints it and exits 1.
    """


@dataclass(frozen=True)
class MarginRequirements:
    """What every loop must meet.

    Attributes
    ----------
    min_gm_db : float
        Smallest gain margin both ways [dB]: upper ≥ ``min_gm_db``, lower (where
        the loop has one) ≤ ``−min_gm_db``.
    min_pm_deg : float
        Smallest phase margin [deg], in [0, 180).
    max_ms : float or None
        Largest peak sensitivity ``Ms``, ≥ 1 (``None``: not constrained).
    min_disk_margin : float or None
        Smallest balanced disk margin ``α``, in (0, 2] (``None``: not constrained).

    Examples
    --------
    >>> MarginRequirements(min_pm_deg=190.0)
    Traceback (most recent call last):
    ...
    depth_design.errors.ConfigError: tune: min_pm_deg must be a float in the range [0, 180); ...
    """

    min_gm_db: float = 6.0
    min_pm_deg: float = 45.0
    max_ms: float | None = None
    min_disk_margin: float | None = None

    def __post_init__(self) -> None:
        checks = {
            "min_gm_db": Interval(0.0, None, "left"),
            "min_pm_deg": Interval(0.0, 180.0, "left"),
            "max_ms": OptionalInterval(1.0, None, "left"),
            "min_disk_margin": OptionalInterval(0.0, 2.0, "right"),
        }
        for name, constraint in checks.items():
            object.__setattr__(self, name, constraint.check(f"tune: {name}", getattr(self, name)))

    def describe(self) -> str:
        """One line: ``GM ≥ 6 dB both ways, PM ≥ 45°`` and the optional bounds."""
        parts = [f"GM ≥ {self.min_gm_db:g} dB both ways", f"PM ≥ {self.min_pm_deg:g}°"]
        if self.max_ms is not None:
            parts.append(f"Ms ≤ {self.max_ms:g}")
        if self.min_disk_margin is not None:
            parts.append(f"disk margin ≥ {self.min_disk_margin:g}")
        return ", ".join(parts) + " on every loop (" + ", ".join(LOOPS) + ")"

    def to_dict(self) -> dict[str, Any]:
        return {
            "min_gm_db": self.min_gm_db,
            "min_pm_deg": self.min_pm_deg,
            "max_ms": self.max_ms,
            "min_disk_margin": self.min_disk_margin,
            "loops": list(LOOPS),
        }

    def shortfalls(self, margins: dict[str, LoopMargins]) -> list[tuple[float, str]]:
        """``(amount, text)`` for every criterion a loop misses (amount > 0), worst first."""
        out: list[tuple[float, str]] = []
        for key in LOOPS:
            for amount, text in _criteria(margins[key], self):
                if amount > 0:
                    out.append((amount, f"{key}: {text}"))
        return sorted(out, key=lambda a: -a[0])


def _criteria(m: LoopMargins, req: MarginRequirements) -> list[tuple[float, str]]:
    """Each criterion as ``(violation, text)``; violation ≤ 0 when met (finite, clipped)."""
    idx = m.stability_index
    stab = (idx - 1.0) if m.dt is not None else idx
    rows = [
        (stab + 1e-9, f"closed loop unstable (pole index {idx:.4g})"),
        (req.min_gm_db - m.gm_upper_db, f"upper GM {m.gm_upper_db:.2f} dB < {req.min_gm_db:g} dB"),
        (
            m.gm_lower_db + req.min_gm_db,
            f"lower GM {m.gm_lower_db:.2f} dB > −{req.min_gm_db:g} dB",
        ),
        (req.min_pm_deg - m.pm_deg, f"PM {m.pm_deg:.2f}° < {req.min_pm_deg:g}°"),
    ]
    if req.max_ms is not None:
        rows.append((m.ms - req.max_ms, f"Ms {m.ms:.3f} > {req.max_ms:g}"))
    if req.min_disk_margin is not None:
        rows.append(
            (req.min_disk_margin - m.disk_margin, f"disk margin {m.disk_margin:.3f} < "
             f"{req.min_disk_margin:g}")
        )  # fmt: skip
    out = []
    for v, text in rows:
        v = float(v)
        v = _BIG if math.isnan(v) else min(max(v, -_BIG), _BIG)
        out.append((v, text))
    return out


@checked(config=_CONFIG, points_per_decade=OptionalInterval(1.0, None))
def design_margins(
    config: Config, points_per_decade: float | None = None
) -> dict[str, LoopMargins]:
    """The margins of :data:`LOOPS` for ``config`` (the analysis layer's default grid, or
    ``points_per_decade``).

    Examples
    --------
    >>> from depth_design import Config
    >>> sorted(design_margins(Config()))
    ['continuous', 'discrete', 'estimator_loop']
    """
    builders = {"continuous": continuous_loop, "discrete": discrete_loop,
                "estimator_loop": estimator_loop}  # fmt: skip
    out = {}
    for key, build in builders.items():
        L = build(config)
        w = None if points_per_decade is None else frequency_grid(L, int(points_per_decade))
        out[key] = loop_margins(L, w, name=key)
    return out


# ---------------------------------------------------------------------------------------
# search spaces


@dataclass(frozen=True)
class SearchSpace:
    """The parameters a tuner searches, their bounds and how they map onto a config.

    Attributes
    ----------
    structure : str
        ``"pid"``, ``"cascade"`` or ``"lqi"``.
    names : tuple of str
        ``section.key`` of each parameter (``log10:`` prefixed when searched on a log scale).
    lower, upper : tuple of float
        Bounds in the search coordinates (log10 for the log-scaled ones).
    """

    structure: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.lower, self.upper, strict=True))

    def values(self, x: Sequence[float] | np.ndarray) -> dict[str, float]:
        """``section.key → value`` of a search vector (log-scaled ones exponentiated)."""
        out = {}
        for name, v in zip(self.names, x, strict=True):
            if name.startswith("log10:"):
                out[name[6:]] = float(10.0 ** float(v))
            else:
                out[name] = float(v)
        return out

    def to_config(self, base: Config, x: Sequence[float] | np.ndarray) -> Config:
        """``base`` with the structure selected and the parameters of ``x`` written in."""
        v = self.values(x)
        c = replace(base.controller, structure=self.structure)
        if self.structure == "pid":
            c = replace(c, kp=v["controller.kp"], ki=v["controller.ki"], kd=v["controller.kd"])
            return replace(base, controller=c)
        ref = replace(
            base.reference,
            bandwidth_rad_s=v["reference.bandwidth_rad_s"],
            theta_limit_deg=v["reference.theta_limit_deg"],
            u_fraction=v["reference.u_fraction"],
        )
        q = list(base.kalman.q_diag)
        q[3] = v["kalman.q_diag[3]"]
        kal = replace(base.kalman, q_diag=tuple(q))
        out = replace(base, controller=c, reference=ref, kalman=kal)
        if self.structure == "cascade":
            cas = replace(
                base.cascade, kz=v["cascade.kz"], kiz=v["cascade.kiz"],
                ktheta=v["cascade.ktheta"], kq=v["cascade.kq"],
                theta_limit_deg=min(ref.theta_limit_deg + CASCADE_THETA_HEADROOM_DEG, 89.0),
            )  # fmt: skip
            return replace(out, cascade=cas)
        w = (v["lqi.q_diag[0]"], v["lqi.q_diag[1]"], v["lqi.q_diag[2]"], v["lqi.q_diag[3]"],
             v["lqi.q_diag[4]"])  # fmt: skip
        return replace(out, lqi=replace(base.lqi, q_diag=w, r=1.0))


#: The cascade's pitch-command limit is the reference model's plus this [deg].
CASCADE_THETA_HEADROOM_DEG = 5.0

_REFERENCE_SPACE = (
    ("reference.bandwidth_rad_s", 1.0, 5.0),
    ("reference.theta_limit_deg", 5.0, 30.0),
    ("reference.u_fraction", 0.3, 0.9),
    ("log10:kalman.q_diag[3]", -6.0, -1.0),
)
_SPACES: dict[str, tuple[tuple[str, float, float], ...]] = {
    "pid": (
        ("log10:controller.kp", -3.0, 0.0),
        ("log10:controller.ki", -5.0, -1.0),
        ("log10:controller.kd", -4.0, 0.3),
    ),
    "cascade": (
        ("log10:cascade.kz", -3.0, 0.0),
        ("log10:cascade.kiz", -5.0, -1.0),
        ("log10:cascade.ktheta", -1.3, 1.3),
        ("log10:cascade.kq", -1.3, 1.3),
        *_REFERENCE_SPACE,
    ),
    "lqi": (
        ("log10:lqi.q_diag[0]", -3.0, 3.0),
        ("log10:lqi.q_diag[1]", -3.0, 3.0),
        ("log10:lqi.q_diag[2]", -3.0, 3.0),
        ("log10:lqi.q_diag[3]", -4.0, 2.0),
        ("log10:lqi.q_diag[4]", -3.0, 3.0),
        *_REFERENCE_SPACE,
    ),
}


def search_space(structure: str) -> SearchSpace:
    """The search space of a structure.

    PID: ``kp``, ``ki``, ``kd`` on log scales. Cascade: ``kz``, ``kiz``,
    ``ktheta``, ``kq`` (log), with the cascade's pitch-command limit
    :data:`CASCADE_THETA_HEADROOM_DEG` above the reference model's. LQI: the five
    state weights (log; ``r = 1``: only the ratios matter). Both also search the
    reference model (``bandwidth_rad_s``, ``theta_limit_deg``, ``u_fraction``) and
    the filter's actuator process noise ``kalman.q_diag[3]`` (log): raising it
    is loop transfer recovery at the plant input (``Q + q²·B Bᵀ``; with Euler,
    ``B_d`` has only the ``δ_act`` entry), which trades smoothness of the
    estimates for margins.

    Examples
    --------
    >>> search_space("pid").names
    ('log10:controller.kp', 'log10:controller.ki', 'log10:controller.kd')
    """
    if structure not in _SPACES:
        raise ConfigError(
            f"structure must be one of {', '.join(map(repr, _SPACES))}; got {structure!r}"
        )
    rows = _SPACES[structure]
    return SearchSpace(
        structure=structure,
        names=tuple(r[0] for r in rows),
        lower=tuple(r[1] for r in rows),
        upper=tuple(r[2] for r in rows),
    )


# ---------------------------------------------------------------------------------------
# cost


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


def design_cost(configs: Sequence[Config]) -> np.ndarray:
    """The cost ``J`` of each design (one :func:`~depth_design.batch.simulate_batch` per run).

    Examples
    --------
    >>> from dataclasses import replace
    >>> from depth_design import Config
    >>> cfg = Config()
    >>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=10.0, steps=((2.0, 10.0),),
    ...                                        disturbance=((5.0, 6.0, 1.2),)))
    >>> designs = [replace(cfg, controller=replace(cfg.controller, kp=k)) for k in (0.01, 0.02)]
    >>> J = design_cost(designs)
    >>> J.shape, bool(J[1] < J[0])
    ((2,), True)
    """
    terms = {}
    for name, make in COST_RUNS.items():
        runs = [make(c) for c in configs]
        b = simulate_batch(runs, sample_every=1)
        assert b.depth_samples is not None
        sat_steps = b.metrics["control.saturated_fraction"] * runs[0].n_steps
        terms[name] = _run_terms(runs[0], b.depth_samples.T, b.signals.z_ref, sat_steps)
    return _total(terms)


def _reference_cost(config: Config, runs: dict[str, SimulationResult]) -> dict[str, float]:
    """``J`` and its terms from reference-loop runs of :data:`COST_RUNS`."""
    terms = {
        name: _run_terms(COST_RUNS[name](config), r.x[:, 0], r.z_ref, np.sum(r.saturated))
        for name, r in runs.items()
    }
    out = {f"itae_{k}": float(v[0]) for k, v in terms.items()}
    out.update({f"saturated_s_{k}": float(v[1]) for k, v in terms.items()})
    out["J"] = float(_total(terms))
    return out


# ---------------------------------------------------------------------------------------
# result


@dataclass(frozen=True)
class TuningResult:
    """A tuned design, measured.

    Attributes
    ----------
    structure : str
        ``"pid"``, ``"cascade"`` or ``"lqi"``.
    method : str
        ``"differential_evolution"`` or ``"analytic"``.
    config : Config
        The design (a complete configuration: ``--write-config`` writes it).
    requirements : MarginRequirements
        The constraints.
    margins : dict of str to LoopMargins
        Every loop's margins, recomputed on the final design (default grid).
    step : StepReport
        The 10 m step run through the reference loop.
    scenario : dict
        :func:`~depth_design.step.scenario_report` of the design's scenario
        through the reference loop.
    hold : dict
        :func:`~depth_design.step.hold_report` of the hold run (the persistent offset).
    cost : float
        ``J`` of the final design from the reference loop.
    cost_terms : dict
        Its ITAE and saturated-time terms, by run.
    cost_fast : float or None
        ``J`` the search computed with the batch loop (None for the analytic mode).
    n_candidates : int
        Parameter vectors evaluated (every one had its margins computed).
    n_simulated : int
        Of those, the feasible ones whose cost was simulated.
    n_generations : int
        Generations of the evolution (0 for the analytic mode).
    seed : int or None
        Seed of the search.
    wall_time_s : float
        Time the whole tuning took [s].
    settings : dict
        The search's bounds and options.
    """

    structure: str
    method: str
    config: Config
    requirements: MarginRequirements
    margins: dict[str, LoopMargins]
    step: StepReport
    scenario: dict[str, Any]
    hold: dict[str, float]
    cost: float
    cost_terms: dict[str, float]
    cost_fast: float | None
    n_candidates: int
    n_simulated: int
    n_generations: int
    seed: int | None
    wall_time_s: float
    settings: dict[str, Any] = field(default_factory=dict)
    step_run: SimulationResult | None = field(default=None, compare=False, repr=False)
    scenario_run: SimulationResult | None = field(default=None, compare=False, repr=False)

    def gains(self) -> dict[str, Any]:
        """The design's parameters (and, for the LQI, the ``dlqr`` gain)."""
        return design_gains(self.config)

    def controller_ss(self) -> dict[str, Any]:
        """The linear controller from ``[z_ref, z_meas, theta_meas, q_meas]`` to ``delta_cmd``
        before saturation (:func:`~depth_design.analysis.controller_ss`), as plain lists."""
        return controller_ss_dict(self.config)

    def to_dict(self) -> dict[str, Any]:
        """Everything ``depth-design tune --json`` prints."""
        return {
            "structure": self.structure,
            "method": self.method,
            "gains": self.gains(),
            "requirements": self.requirements.to_dict(),
            "margins": {k: m.to_dict() for k, m in self.margins.items()},
            "step": self.step.to_dict(),
            "scenario": self.scenario,
            "hold": self.hold,
            "cost": self.cost,
            "cost_terms": self.cost_terms,
            "cost_check": {"fast": self.cost_fast, "reference": self.cost},
            "candidates_evaluated": self.n_candidates,
            "candidates_simulated": self.n_simulated,
            "generations": self.n_generations,
            "seed": self.seed,
            "wall_time_s": self.wall_time_s,
            "settings": self.settings,
            "controller_ss": self.controller_ss(),
        }

    def plot(self) -> Figure:
        """The 10 m step and the scenario's depth, reference and band."""
        fig = Figure(figsize=(9, 6), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1)
        if self.step_run is not None:
            r = self.step_run
            ax1.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
            ax1.plot(r.t, r.x[:, 0], label="z")
            lvl = r.signals.z_base[-1]
            ax1.axhspan(lvl - self.step.band_m, lvl + self.step.band_m, color="C2", alpha=0.2,
                        label="±0.2 m")  # fmt: skip
        ax1.set(xlabel="t [s]", ylabel="depth [m]", title=f"{self.structure}: 10 m step")
        if self.scenario_run is not None:
            r = self.scenario_run
            ax2.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
            ax2.plot(r.t, r.x[:, 0], label="z")
        ax2.set(xlabel="t [s]", ylabel="depth [m]", title="paper scenario")
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="lower right")
        return fig


def design_gains(config: Config) -> dict[str, Any]:
    """The parameters of ``config``'s structure, by name (LQI: weights and ``dlqr`` gain).

    Examples
    --------
    >>> from depth_design import Config
    >>> design_gains(Config())
    {'structure': 'pid', 'kp': 1.2, 'ki': 0.4, 'kd': 0.35, 'u_limit_deg': 20.0}
    """
    c = config.controller
    out: dict[str, Any] = {"structure": c.structure}
    if c.structure == "pid":
        out.update(kp=c.kp, ki=c.ki, kd=c.kd, u_limit_deg=c.u_limit_deg)
        return out
    ref = config.reference
    if c.structure == "cascade":
        g = config.cascade
        out.update(kz=g.kz, kiz=g.kiz, ktheta=g.ktheta, kq=g.kq,
                   theta_limit_deg=g.theta_limit_deg)  # fmt: skip
    else:
        from .lqi import lqi_gain

        out.update(q_diag=list(config.lqi.q_diag), r=config.lqi.r,
                   K=[float(k) for k in lqi_gain(config)])  # fmt: skip
    from .reference import reference_gain

    out["reference"] = {
        "bandwidth_rad_s": ref.bandwidth_rad_s, "theta_limit_deg": ref.theta_limit_deg,
        "u_fraction": ref.u_fraction, "K": [float(k) for k in reference_gain(config)],
    }  # fmt: skip
    out["kalman_q_diag"] = list(config.kalman.q_diag)
    out["u_limit_deg"] = c.u_limit_deg
    return out


def controller_ss_dict(config: Config) -> dict[str, Any]:
    """:func:`~depth_design.analysis.controller_ss` as ``{"A", "B", "C", "D", "dt", …}`` lists.

    Its output ``u`` is the command before saturation (``delta_cmd`` when no limit is active).
    """
    K = controller_ss(config)
    return {
        "A": np.asarray(K.A).tolist(), "B": np.asarray(K.B).tolist(),
        "C": np.asarray(K.C).tolist(), "D": np.asarray(K.D).tolist(),
        "dt": float(K.dt), "inputs": list(K.input_labels),
        "outputs": ["delta_cmd (before saturation)"], "states": list(K.state_labels),
    }  # fmt: skip


@checked(config=_CONFIG)
def evaluate_design(
    config: Config,
    requirements: MarginRequirements | None = None,
    *,
    structure: str | None = None,
    method: str = "given",
) -> TuningResult:
    """Measure a design as the tuners do: margins, the 10 m step and the scenario, reference loop.

    Examples
    --------
    >>> from depth_design import Config, Controller
    >>> res = evaluate_design(Config(controller=Controller(kp=0.015, ki=0.001, kd=0.03)))
    >>> res.margins["continuous"].stable, res.step.size_m
    (True, 10.0)
    """
    t0 = time.perf_counter()
    req = requirements or MarginRequirements()
    return _finish(config, req, method, None, 0, 0, 0, None, t0, {})


def _finish(
    config: Config, req: MarginRequirements, method: str, cost_fast: float | None,
    n_candidates: int, n_simulated: int, n_generations: int, seed: int | None, t0: float,
    settings: dict[str, Any],
) -> TuningResult:  # fmt: skip
    margins = design_margins(config)
    runs = {name: simulate(make(config)) for name, make in COST_RUNS.items()}
    cost = _reference_cost(config, runs)
    return TuningResult(
        structure=config.controller.structure,
        method=method,
        config=config,
        requirements=req,
        margins=margins,
        step=step_report(runs["step"]),
        scenario=scenario_report(runs["scenario"]),
        hold=hold_report(runs["hold"]),
        cost=cost["J"],
        cost_terms=cost,
        cost_fast=cost_fast,
        n_candidates=n_candidates,
        n_simulated=n_simulated,
        n_generations=n_generations,
        seed=seed,
        wall_time_s=time.perf_counter() - t0,
        settings=settings,
        step_run=runs["step"],
        scenario_run=runs["scenario"],
    )


# ---------------------------------------------------------------------------------------
# the search


class _Problem:
    """Constraint and objective functions of one search, with their counts."""

    def __init__(self, base: Config, space: SearchSpace, req: MarginRequirements) -> None:
        self.base, self.space, self.req = base, space, req
        self.n_candidates = 0
        self.n_simulated = 0
        self.cache: dict[tuple[float, ...], np.ndarray] = {}
        self.n_constraints = len(LOOPS) * len(_criteria_names(req))

    def config(self, x: Sequence[float] | np.ndarray) -> Config:
        return self.space.to_config(self.base, x)

    def violations(self, x: np.ndarray) -> np.ndarray:
        key = tuple(float(v) for v in x)
        if key in self.cache:
            return self.cache[key]
        self.n_candidates += 1
        try:
            cfg = self.config(x)
            if cfg.controller.structure != "pid":
                from .reference import pitch_form_gain

                pitch_form_gain(cfg)
            margins = design_margins(cfg, SEARCH_POINTS_PER_DECADE)
            out = np.array([v for key_ in LOOPS for v, _ in _criteria(margins[key_], self.req)])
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
        configs = [self.config(X[:, s]) for s in range(X.shape[1])]
        self.n_simulated += len(configs)
        J = design_cost(configs)
        return J if x.ndim == 2 else J[:1]


def _criteria_names(req: MarginRequirements) -> list[str]:
    names = ["stable", "gm_upper", "gm_lower", "pm"]
    if req.max_ms is not None:
        names.append("ms")
    if req.min_disk_margin is not None:
        names.append("disk")
    return names


def _tune(
    config: Config, structure: str, req: MarginRequirements, seed: int, maxiter: int,
    popsize: int, progress: Callable[[str], None] | None,
) -> TuningResult:  # fmt: skip
    t0 = time.perf_counter()
    base = replace(config, faults=Faults())
    space = search_space(structure)
    problem = _Problem(base, space, req)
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
    best = space.to_config(config, res.x)  # the search ran without faults; the design keeps them
    settings = {
        "optimizer": "scipy.optimize.differential_evolution",
        "maxiter": maxiter, "popsize": popsize, "tol": 0.01, "polish": False,
        "parameters": list(space.names), "lower": list(space.lower), "upper": list(space.upper),
        "best_x": [float(v) for v in res.x], "message": str(res.message),
    }  # fmt: skip
    violation = problem.violations(res.x)
    if np.any(violation > 0):
        margins = design_margins(best, SEARCH_POINTS_PER_DECADE)
        worst = req.shortfalls(margins)
        what = worst[0][1] if worst else "the closed loop could not be analysed"
        raise InfeasibleTuningError(
            f"no {structure} design within the search bounds meets {req.describe()}: "
            f"after {problem.n_candidates} candidates the closest misses by {what}"
        )
    cost_fast = float(res.fun)
    out = _finish(best, req, "differential_evolution", cost_fast, problem.n_candidates,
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
    "popsize": IntInterval(2, 1000),
}


@checked(**_TUNE_CHECKS)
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
    """
    req = MarginRequirements(min_gm_db, min_pm_deg, max_ms, min_disk_margin)
    return _tune(config, "pid", req, seed, maxiter, popsize, progress)


@checked(**_TUNE_CHECKS)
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


@checked(**_TUNE_CHECKS)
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


# ---------------------------------------------------------------------------------------
# analytic PID


@checked(
    config=_CONFIG,
    crossover_rad_s=Interval(0.0, None, "neither"),
    target_pm_deg=Interval(0.0, 180.0, "neither"),
    min_gm_db=Interval(0.0, None, "left"),
    max_ms=OptionalInterval(1.0, None, "left"),
    min_disk_margin=OptionalInterval(0.0, 2.0, "right"),
)
def pid_from_crossover(
    config: Config,
    crossover_rad_s: float,
    target_pm_deg: float,
    min_gm_db: float = 0.0,
    max_ms: float | None = None,
    min_disk_margin: float | None = None,
) -> TuningResult:
    """A PID whose continuous loop crosses 0 dB at ``W`` with phase margin ``P`` (closed form).

    From the plant's frequency response ``G(jW) = |G|·e^{jφ}`` the PID must
    supply ``C(jW) = e^{jψ}/|G|`` with ``ψ = −180° + P − φ``, and
    ``C(jW) = kp + j(kd·W − ki/W)``:

    * ``kp = cos ψ/|G|`` (so ``|ψ| < 90°`` is needed);
    * ``ψ ≥ 0`` (lead): the derivative supplies it and the integral zero sits a
      decade below the crossover, ``ki = kp·W/10``, ``kd = (sin ψ/|G| + ki/W)/W``;
    * ``ψ < 0`` (lag): a PI, ``kd = 0``, ``ki = −W·sin ψ/|G|``.

    The result is then analysed like any design (every loop, the 10 m step, the
    scenario); ``min_gm_db``, ``max_ms`` and ``min_disk_margin`` (default: none)
    and closed-loop stability are checked on every loop.

    Raises
    ------
    InfeasibleTuningError
        When ``|ψ| ≥ 90°`` (no PID with ``kp > 0`` gives that phase), or the
        design misses a requirement (an unstable loop, a gain margin short of
        ``min_gm_db``, …).
    """
    from .plant import depth_tf

    t0 = time.perf_counter()
    G = complex(np.asarray(depth_tf(config.vehicle)(1j * crossover_rad_s)).reshape(()))
    mag, phi = abs(G), math.degrees(math.atan2(G.imag, G.real))
    psi = -180.0 + target_pm_deg - phi
    psi = (psi + 180.0) % 360.0 - 180.0
    if abs(psi) >= 90.0:
        raise InfeasibleTuningError(
            f"no PID with kp > 0 gives PM {target_pm_deg:g}° at {crossover_rad_s:g} rad/s: the "
            f"plant's phase there is {phi:.1f}°, so the PID would need {psi:.1f}° (|ψ| < 90°)"
        )
    M = 1.0 / mag
    kp = M * math.cos(math.radians(psi))
    if psi >= 0:
        ki = kp * crossover_rad_s / INTEGRAL_ZERO_RATIO
        kd = (M * math.sin(math.radians(psi)) + ki / crossover_rad_s) / crossover_rad_s
    else:
        ki = -crossover_rad_s * M * math.sin(math.radians(psi))
        kd = 0.0
    c = replace(config.controller, structure="pid", kp=kp, ki=ki, kd=kd)
    design = replace(config, controller=c)
    req = MarginRequirements(min_gm_db, 0.0, max_ms, min_disk_margin)
    settings = {"crossover_rad_s": crossover_rad_s, "target_pm_deg": target_pm_deg,
                "plant_phase_deg": phi, "pid_phase_deg": psi,
                "rule": "ψ ≥ 0: ki = kp·W/10, kd from the phase; ψ < 0: PI (kd = 0)"}  # fmt: skip
    result = _finish(design, req, "analytic", None, 1, 0, 0, None, t0, settings)
    shortfalls = req.shortfalls(result.margins)
    if shortfalls:
        raise InfeasibleTuningError(
            f"the PID placing PM {target_pm_deg:g}° at {crossover_rad_s:g} rad/s (kp {kp:.4g}, "
            f"ki {ki:.4g}, kd {kd:.4g}) misses the requirements: {shortfalls[0][1]}"
        )
    return result
