"""The whole loop analysis of one design: margins of every loop, limit cycle, discretisation.

:func:`analyse_design` is what ``depth-design margins`` prints: the margins of
the continuous loop, the discrete loop and the loop with the filter in it, the
describing-function prediction against the simulated oscillation, and the
discretisation study. :class:`DesignAnalysis` renders it as a table, as JSON and
as figures.

Examples
--------
>>> from depth_design.config import Config
>>> a = analyse_design(Config(), simulate_run=False, discretization=False)
>>> sorted(a.loops)
['continuous', 'discrete', 'estimator_loop']
>>> a.loops["continuous"].stable
False
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..config.config import Config
from ..system.loops import LOOP_KEYS, design_loops
from ..system.models import LoopModels, as_models
from . import plots, tables
from .discretization_study import DiscretizationStudy, discretization_study
from .frequency import frequency_grid
from .gate import GateResult, check_margins
from .limitcycle import LimitCycle, limit_cycle
from .margins import LoopMargins, loop_margins
from .requirements import MarginRequirements

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["LOOP_KEYS", "DesignAnalysis", "analyse_design", "design_margins"]


@dataclass(frozen=True)
class DesignAnalysis:
    """Loop analysis of one configuration.

    Attributes
    ----------
    config : Config
        The design analysed.
    loops : dict of str to LoopMargins
        ``continuous``, ``discrete``, ``estimator_loop``.
    limit_cycle : LimitCycle or None
        Describing-function prediction and, when simulated, the measured oscillation.
    discretization : DiscretizationStudy or None
        Euler, ZOH and Tustin side by side.
    """

    config: Config
    loops: dict[str, LoopMargins]
    limit_cycle: LimitCycle | None = None
    discretization: DiscretizationStudy | None = None
    models: LoopModels | None = field(default=None, compare=False, repr=False)

    def gate(self, thresholds: MarginRequirements | None = None) -> GateResult:
        """:func:`~.gate.check_margins` on every loop."""
        return check_margins(self.loops, thresholds)

    def to_dict(self) -> dict[str, Any]:
        """One JSON object: the three loops, ``limit_cycle``, ``discretization``, ``design``."""
        c, sc = self.config.controller, self.config.scenario
        out: dict[str, Any] = {k: m.to_dict() for k, m in self.loops.items()}
        out["limit_cycle"] = None if self.limit_cycle is None else self.limit_cycle.to_dict()
        out["discretization"] = (
            None if self.discretization is None else self.discretization.to_dict()
        )
        out["design"] = {
            "structure": c.structure,  # kp, ki, kd are the PID's: used by structure "pid" only
            "kp": c.kp,
            "ki": c.ki,
            "kd": c.kd,
            "u_limit_deg": c.u_limit_deg,
            "feedback": c.feedback,
            "ts": sc.ts,
            "discretization": sc.discretization,
        }
        return out

    def _models(self) -> LoopModels:
        return self.models if self.models is not None else as_models(self.config)

    def _repr_html_(self) -> str:
        return tables.design_html(self)

    def plot(self) -> Figure:
        """The Bode plot of every loop with its margins marked."""
        return plots.bode_figure(list(self.loops.values()))

    def table(self) -> str:
        """A readable table of every loop's margins, then the limit cycle and discretisation
        (:func:`~.tables.design_table`)."""
        return tables.design_table(self)

    def figures(self) -> dict[str, Figure]:
        """The loop-shaping figures by file stem (a state-feedback design has the
        sensitivities at the plant input, ``input_sensitivity``, for the gang of four)."""
        m = self._models()
        ms = list(self.loops.values())
        loops = design_loops(m)
        figs: dict[str, Figure] = {
            "bode": plots.bode_figure(ms),
            "nyquist": plots.nyquist_figure(ms),
            "root_locus": plots.root_locus_figure(loops["continuous"]),
            "root_locus_discrete": plots.root_locus_figure(loops["discrete"]),
        }
        if m.law.error_law() is not None:
            figs["gang_of_four"] = plots.gang_of_four_figure(m)
        else:
            figs["input_sensitivity"] = plots.input_sensitivity_figure(ms)
        if self.limit_cycle is not None and self.limit_cycle.predicted:
            figs["describing_function"] = plots.describing_function_figure(
                self.limit_cycle.prediction
            )
        if self.discretization is not None:
            figs["discretization"] = plots.discretization_figure(self.discretization)
        return figs


def design_margins(
    design: Config | LoopModels, points_per_decade: float | None = None
) -> dict[str, LoopMargins]:
    """The margins of the design's three loops (:data:`LOOP_KEYS`), on the default grid or
    on ``points_per_decade``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> sorted(design_margins(Config()))
    ['continuous', 'discrete', 'estimator_loop']
    """
    out = {}
    for key, L in design_loops(design).items():
        w = None if points_per_decade is None else frequency_grid(L, int(points_per_decade))
        out[key] = loop_margins(L, w, name=key)
    return out


def analyse_design(
    design: Config | LoopModels,
    *,
    simulate_run: bool = True,
    discretization: bool = True,
    limit_cycle_prediction: bool = True,
) -> DesignAnalysis:
    """Analyse a design: margins of the three loops, limit cycle, discretisation.

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    simulate_run : bool
        Simulate the scenario to measure the oscillation (about a second for the
        paper's 80 s run).
    discretization : bool
        Include the Euler/ZOH/Tustin study.
    limit_cycle_prediction : bool
        Include the describing-function prediction (and, with ``simulate_run``, the
        measured oscillation); without it the analysis is the loops' margins alone.

    Returns
    -------
    DesignAnalysis
    """
    m = as_models(design)
    loops = {key: loop_margins(L) for key, L in design_loops(m).items()}
    lc = limit_cycle(m, simulate_run=simulate_run) if limit_cycle_prediction else None
    study = discretization_study(m) if discretization else None
    return DesignAnalysis(
        config=m.config, loops=loops, limit_cycle=lc, discretization=study, models=m
    )
