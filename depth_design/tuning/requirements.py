"""What a tuned design must meet: margins on every loop (:class:`MarginRequirements`) and
figures of its noise-free steps and hold run (:class:`StepRequirements`).

The margin requirements are the analysis layer's
(:class:`~depth_design.analysis.requirements.MarginRequirements`, which the CI gate and
the worst case take too, with its one evaluator
:func:`~depth_design.analysis.requirements.margin_shortfalls`), found here beside the
time-domain ones: each loop of :data:`LOOPS` must be stable, have its nearest upper
gain margin ≥ ``min_gm_db`` and, where it has a lower one, its nearest lower gain
margin ≤ ``−min_gm_db``, a phase margin ≥ ``min_pm_deg`` and, optionally,
``Ms ≤ max_ms`` and a disk margin ≥ ``min_disk_margin``. :func:`criteria` gives each
as a violation (≤ 0 when met), the form the tuner's constraints take;
:func:`stacked_criteria` gives the same for a whole population's loops at once.

:class:`StepRequirements` bounds the settling time and the overshoot of the
noise-free step of every size of a sweep
(:func:`~depth_design.tuning.evaluation.sweep_batch`) and the end error of the
noise-free hold run (:func:`~depth_design.tuning.evaluation.hold_batch`);
:meth:`StepRequirements.violations` turns a population's runs into one row
per requirement (≤ 0 when met, the same form), and :func:`time_domain_violations`
flies the runs and does so. :data:`STRUCTURE_STEP_REQUIREMENTS` says which
apply to which structure by default. It is kept here, not beside the
structures' search spaces in :mod:`depth_design.control`: a search space says
what a structure *can* vary, these say what the project *asks* of a tuned
design, and the control layer knows nothing of tuning.

Examples
--------
>>> req = MarginRequirements(min_gm_db=6.0, min_pm_deg=45.0)
>>> req.describe()
'GM ≥ 6 dB both ways, PM ≥ 45° on every loop (continuous, discrete, estimator_loop)'
>>> step_requirements("pid").describe()
'hold-run error ≤ 0.03 m at its end (noise-free)'
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from ..analysis.requirements import (
    DEFAULT_MIN_GM_DB,
    DEFAULT_MIN_PM_DEG,
    MarginRequirements,
    clipped,
    criteria,
    criteria_names,
    stacked_criteria,
)
from ..config.config import Config
from ..core.errors import ConfigError
from ..core.validation import Interval, OptionalInterval
from ..system.loops import LOOP_KEYS
from ..system.models import LoopModels, as_models
from .cost import ScenarioBatch, scenario_batch
from .evaluation import (
    HOLD_END_S,
    STEP_SIZES_M,
    HoldBatch,
    SweepBatch,
    hold_batch,
    rmse_window,
    sweep_batch,
)
from .time_scale import rmse_window_s, time_scale

__all__ = [
    "DEFAULT_MIN_GM_DB",
    "DEFAULT_MIN_PM_DEG",
    "DEFAULT_SETTLED_UP_TO_M",
    "LOOPS",
    "STRUCTURE_STEP_REQUIREMENTS",
    "InfeasibleTuningError",
    "MarginRequirements",
    "StepRequirements",
    "criteria",
    "criteria_names",
    "scenario_rmse",
    "stacked_criteria",
    "step_requirements",
    "time_domain_violations",
]

#: The loops every design is constrained and reported on.
LOOPS = LOOP_KEYS


class InfeasibleTuningError(ValueError):
    """No design within the search bounds meets the margin constraints.

    The message is one line naming the requirement and the closest candidate's
    worst shortfall; ``depth-design tune`` prints it and exits 1.
    """


# --------------------------------------------------------------------------- time domain

_SETTLING = OptionalInterval(0.0, None, "neither")
_OVERSHOOT = OptionalInterval(0.0, None, "left")
_HOLD = OptionalInterval(0.0, None, "neither")
_SIZE = Interval(0.0, None, "neither")


@dataclass(frozen=True)
class StepRequirements:
    """What a design's noise-free steps and hold run must meet (each bound optional).

    Attributes
    ----------
    max_settling_s : float or None
        Largest settling time to the 2 % band of each size [s], > 0.
    max_overshoot_pct : float or None
        Largest overshoot of each size [% of the size], ≥ 0.
    max_hold_error_m : float or None
        Largest end error of the hold run (the largest ``|z_ref − z|`` over its last
        :data:`~depth_design.tuning.evaluation.HOLD_END_S`) [m], > 0.
    sizes : tuple of float
        The step sizes the settling and overshoot bounds apply to [m], each > 0
        (default :data:`~depth_design.tuning.evaluation.STEP_SIZES_M`).
    max_rmse_30_40_m : float or None
        Largest ``rmse_z_30_40`` of the design's own scenario (with its sensor noise,
        :func:`~depth_design.tuning.evaluation.scenario_report`) [m], > 0.

    Examples
    --------
    >>> StepRequirements(max_settling_s=6.0, max_overshoot_pct=5.0, sizes=(1.0, 10.0)).names()
    ['settling_1m', 'settling_10m', 'overshoot_1m', 'overshoot_10m']
    >>> StepRequirements(max_overshoot_pct=-1.0)
    Traceback (most recent call last):
    ...
    depth_design.core.errors.ConfigError: StepRequirements: max_overshoot_pct must be unset ...
    """

    max_settling_s: float | None = None
    max_overshoot_pct: float | None = None
    max_hold_error_m: float | None = None
    sizes: tuple[float, ...] = STEP_SIZES_M
    max_rmse_30_40_m: float | None = None

    def __post_init__(self) -> None:
        checks = {
            "max_settling_s": _SETTLING,
            "max_overshoot_pct": _OVERSHOOT,
            "max_hold_error_m": _HOLD,
            "max_rmse_30_40_m": _HOLD,
        }
        for name, constraint in checks.items():
            value = constraint.check(f"StepRequirements: {name}", getattr(self, name))
            object.__setattr__(self, name, value)
        sizes = self.sizes
        if isinstance(sizes, str) or not isinstance(sizes, Sequence) or len(sizes) == 0:
            raise ConfigError(
                f"StepRequirements: sizes must be a non-empty list of step sizes [m]; "
                f"got {sizes!r:.80}"
            )
        out = tuple(_SIZE.check(f"StepRequirements: sizes[{i}]", v) for i, v in enumerate(sizes))
        if len(set(out)) != len(out):
            raise ConfigError(f"StepRequirements: sizes must not repeat a size; got {list(out)}")
        object.__setattr__(self, "sizes", out)

    @property
    def needs_sweep(self) -> bool:
        """A settling or an overshoot bound is set (the sweep must be flown)."""
        return self.max_settling_s is not None or self.max_overshoot_pct is not None

    @property
    def needs_hold(self) -> bool:
        """The hold-run bound is set (the hold run must be flown)."""
        return self.max_hold_error_m is not None

    @property
    def needs_scenario(self) -> bool:
        """The scenario's RMSE bound is set (the scenario must be flown)."""
        return self.max_rmse_30_40_m is not None

    def _keys(self) -> list[tuple[str, float | None]]:
        """``(kind, size)`` of each row of :meth:`violations`, in its order."""
        out: list[tuple[str, float | None]] = []
        if self.max_settling_s is not None:
            out += [("settling", s) for s in self.sizes]
        if self.max_overshoot_pct is not None:
            out += [("overshoot", s) for s in self.sizes]
        if self.max_hold_error_m is not None:
            out.append(("hold_error", None))
        if self.max_rmse_30_40_m is not None:
            out.append(("rmse_z_30_40", None))
        return out

    def names(self) -> list[str]:
        """The names of the rows of :meth:`violations`, in its order."""
        return [kind if s is None else f"{kind}_{s:g}m" for kind, s in self._keys()]

    def describe(self) -> str:
        """One line: the bounds and the sizes they apply to."""
        step = []
        if self.max_settling_s is not None:
            step.append(f"settling (±2 %) ≤ {self.max_settling_s:g} s")
        if self.max_overshoot_pct is not None:
            step.append(f"overshoot ≤ {self.max_overshoot_pct:g} %")
        parts = []
        if step:
            lo, hi = min(self.sizes), max(self.sizes)
            parts.append(" and ".join(step) + f" on every step of {lo:g}–{hi:g} m "
                         f"({len(self.sizes)} sizes, noise-free)")  # fmt: skip
        if self.max_hold_error_m is not None:
            parts.append(f"hold-run error ≤ {self.max_hold_error_m:g} m at its end (noise-free)")
        if self.max_rmse_30_40_m is not None:
            parts.append(f"rmse_z_30_40 ≤ {self.max_rmse_30_40_m:g} m on the scenario")
        return "; ".join(parts) if parts else "no time-domain requirement"

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_settling_s": self.max_settling_s,
            "max_overshoot_pct": self.max_overshoot_pct,
            "max_hold_error_m": self.max_hold_error_m,
            "sizes_m": list(self.sizes),
            "hold_end_s": HOLD_END_S,
            "max_rmse_30_40_m": self.max_rmse_30_40_m,
        }

    def violations(
        self, sweep: SweepBatch | None, hold: HoldBatch | None, rmse: np.ndarray | None = None
    ) -> np.ndarray:
        """One row per requirement (:meth:`names`), one column per design: ≤ 0 when met.

        Each is relative to its bound, ``(value − bound)/bound``, so that seconds, per
        cent and metres weigh alike in a search's sum of violations; a run that never
        settles counts as settling at the end of the run; finite, clipped to ±1e6.

        Parameters
        ----------
        sweep : SweepBatch or None
            The designs' sweep; it must hold every size of :attr:`sizes` (it may hold
            more). Needed when a settling or overshoot bound is set.
        hold : HoldBatch or None
            The designs' hold run. Needed when :attr:`max_hold_error_m` is set.

        Raises
        ------
        ConfigError
            When a run that is needed is missing or does not hold a size.
        """
        rows: list[np.ndarray] = []
        if self.needs_sweep:
            if sweep is None:
                raise ConfigError("violations: sweep must be given (a settling or overshoot "
                                  "bound is set); got None")  # fmt: skip
            cols = [sweep.column(s) for s in self.sizes]
            if self.max_settling_s is not None:
                t = np.where(np.isnan(sweep.settling_time_s[:, cols]), sweep.run_after_step_s,
                             sweep.settling_time_s[:, cols])  # fmt: skip
                rows += list(((t - self.max_settling_s) / self.max_settling_s).T)
            if self.max_overshoot_pct is not None:
                o = sweep.overshoot_pct[:, cols]
                rows += list(((o - self.max_overshoot_pct) / max(self.max_overshoot_pct, 1e-9)).T)
        if self.max_hold_error_m is not None:
            if hold is None:
                raise ConfigError("violations: hold must be given (max_hold_error_m is set); "
                                  "got None")  # fmt: skip
            rows.append((hold.end_error_m - self.max_hold_error_m) / self.max_hold_error_m)
        if self.max_rmse_30_40_m is not None:
            if rmse is None:
                raise ConfigError("violations: rmse must be given (max_rmse_30_40_m is set); "
                                  "got None")  # fmt: skip
            r = np.asarray(rmse, dtype=float)
            bound = self.max_rmse_30_40_m
            # NaN: a scenario that ends before the window has nothing to hold to the bound
            rows.append(
                np.where(np.isnan(r), 0.0, np.where(np.isinf(r), 1e6, (r - bound) / bound))
            )
        n = (len(sweep) if sweep is not None else len(hold) if hold is not None
             else 0 if rmse is None else len(rmse))  # fmt: skip
        return clipped(np.array(rows)) if rows else np.zeros((0, n))

    def shortfalls(
        self, sweep: SweepBatch | None, hold: HoldBatch | None, index: int = 0,
        rmse: np.ndarray | None = None,
    ) -> list[tuple[float, str]]:  # fmt: skip
        """``(amount, text)`` for every requirement design ``index`` misses (amount > 0),
        worst first; ``amount`` is the relative violation of :meth:`violations`."""
        v = self.violations(sweep, hold, rmse)[:, index]
        out: list[tuple[float, str]] = []
        for amount, (kind, size) in zip(v, self._keys(), strict=True):
            if amount <= 0:
                continue
            if kind == "rmse_z_30_40":
                assert rmse is not None
                text = (f"rmse_z_30_40 is {float(rmse[index]):.4f} m > "
                        f"{self.max_rmse_30_40_m:g} m")  # fmt: skip
            elif kind == "hold_error":
                assert hold is not None
                text = (f"the hold run ends {float(hold.end_error_m[index]):.4f} m off > "
                        f"{self.max_hold_error_m:g} m")  # fmt: skip
            else:
                assert sweep is not None and size is not None
                j = sweep.column(size)
                if kind == "settling":
                    t = sweep.settling_time_s[index, j]
                    got = "never settles" if math.isnan(t) else f"settles in {t:.2f} s"
                    text = f"the {size:g} m step {got} > {self.max_settling_s:g} s"
                else:
                    o = sweep.overshoot_pct[index, j]
                    text = (f"the {size:g} m step overshoots {o:.2f} % > "
                            f"{self.max_overshoot_pct:g} %")  # fmt: skip
            out.append((float(amount), text))
        return sorted(out, key=lambda a: -a[0])


#: The sizes the cascade's and the LQI's settling and overshoot bounds apply to by default:
#: up to 20 m. Larger steps are flown at the shaped reference's pitch limit: even
#: time-optimal use of the rudder with the pitch held within 30° needs 7.00 s to bring a
#: 30 m step into its ±0.6 m band (6.32 s within 35°, 5.24 s without a pitch limit, which
#: takes 38.2° of pitch; a linear programme on the sampled plant, Euler at 20 ms), and the
#: shaped reference, which is not time-optimal, needs 6.3 s or more at 30 m even with a 45°
#: pitch limit. The 30 m step stays in the cost and in the tables.
DEFAULT_SETTLED_UP_TO_M = 20.0

_MODEL_FOLLOWING = StepRequirements(
    max_settling_s=6.0,
    max_overshoot_pct=5.0,
    sizes=tuple(s for s in STEP_SIZES_M if s <= DEFAULT_SETTLED_UP_TO_M),
    max_rmse_30_40_m=0.05,
)

#: The time-domain requirements of each registered structure by default: real integral
#: action for the PID (its hold run ends within 0.03 m), and for the cascade and the LQI
#: every step of 0.2–20 m settled within 6 s with at most 5 % overshoot
#: (:data:`DEFAULT_SETTLED_UP_TO_M`) and ``rmse_z_30_40`` ≤ 0.05 m on the scenario. A
#: structure not listed has none.
STRUCTURE_STEP_REQUIREMENTS: Mapping[str, StepRequirements] = MappingProxyType({
    "pid": StepRequirements(max_hold_error_m=0.03),
    "cascade": _MODEL_FOLLOWING,
    "lqi": _MODEL_FOLLOWING,
})  # fmt: skip


def step_requirements(structure: str, config: Config | None = None) -> StepRequirements:
    """The time-domain requirements of ``structure`` by default
    (:data:`STRUCTURE_STEP_REQUIREMENTS`; none for a structure it does not list), with
    the settling bound multiplied by the design's
    :func:`~depth_design.tuning.evaluation.time_scale` when ``config`` is given (a
    slower vehicle takes longer to change depth).

    Examples
    --------
    >>> step_requirements("cascade").describe()  # doctest: +NORMALIZE_WHITESPACE
    'settling (±2 %) ≤ 6 s and overshoot ≤ 5 % on every step of 0.2–20 m (12 sizes,
    noise-free); rmse_z_30_40 ≤ 0.05 m on the scenario'
    """
    if not isinstance(structure, str):
        raise ConfigError(f"step_requirements: structure must be a str; got {structure!r:.80}")
    req = STRUCTURE_STEP_REQUIREMENTS.get(structure, StepRequirements())
    scale = 1.0 if config is None else time_scale(config)
    if scale == 1.0 or req.max_settling_s is None:
        return req
    return replace(req, max_settling_s=req.max_settling_s * scale)


def time_domain_violations(
    designs: Sequence[Config | LoopModels], requirements: StepRequirements
) -> np.ndarray:
    """Fly the runs ``requirements`` need (the sweep over its sizes, the hold run; noise-free,
    batch engine) for every design and give :meth:`StepRequirements.violations`.

    Parameters
    ----------
    designs : sequence of Config or LoopModels
        The S designs (a population: one structure and one scenario, as a batch shares).
    requirements : StepRequirements
        The bounds.

    Returns
    -------
    ndarray, shape (len(requirements.names()), S)
        ≤ 0 where met, in the order of :meth:`StepRequirements.names` (``(0, S)`` when no
        bound is set: nothing is flown).

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> pds = [Config(controller=Controller(kp=0.016, ki=ki, kd=0.015)) for ki in (0.0, 0.001)]
    >>> v = time_domain_violations(pds, StepRequirements(max_hold_error_m=0.03))
    >>> v.shape, (v[0] <= 0).tolist()  # only the PID with an integral meets it
    ((1, 2), [False, True])
    """
    if not isinstance(requirements, StepRequirements):
        raise ConfigError(f"time_domain_violations: requirements must be a StepRequirements; "
                          f"got {type(requirements).__name__}")  # fmt: skip
    designs = list(designs)
    sweep = sweep_batch(designs, requirements.sizes) if requirements.needs_sweep else None
    hold = hold_batch(designs) if requirements.needs_hold else None
    rmse = scenario_rmse(designs) if requirements.needs_scenario else None
    if sweep is None and hold is None and rmse is None:
        return np.zeros((0, len(designs)))
    return requirements.violations(sweep, hold, rmse)


def scenario_rmse(
    designs: Sequence[Config | LoopModels], scenario: ScenarioBatch | None = None
) -> np.ndarray:
    """``rmse_z_30_40`` of every design's own scenario with healthy sensors (the cost's
    scenario run, :func:`~depth_design.tuning.cost.scenario_batch`, flown here unless
    given), through the batch engine: ``(D,)`` [m]; inf for a run that diverged, NaN when
    the scenario ends before the window.

    Examples
    --------
    >>> from depth_design.config import load_config
    >>> r = scenario_rmse([load_config("examples/cascade.toml")])
    >>> r.shape, round(float(r[0]), 4)  # scenario_report of a simulate run: the same
    ((1,), 0.0428)
    """
    models = [as_models(d) for d in designs]
    b = scenario_batch(models) if scenario is None else scenario
    signals = models[0].signals  # the scenario run's: the design's own scenario
    err = signals.z_ref[None, :] - b.depth
    t = signals.t
    window = rmse_window_s(models[0].config)
    if not np.any((t >= window[0]) & (t < window[1])):
        return np.full(len(models), np.nan)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.array([rmse_window(t, e, window) for e in err])
    return np.where(b.diverged | ~np.isfinite(out), np.inf, out)
