"""A tuned design, measured: :class:`TuningResult`, and :func:`evaluate_design`.

Every design the tuners return — and any design :func:`evaluate_design` is
given — is measured the same way: the margins of its three loops on the
analysis layer's default grid, and every run of the cost through the
reference loop: the noise-free step of every size of
:data:`~depth_design.tuning.evaluation.STEP_SIZES_M` (the step sweep, marked
against the structure's :class:`~depth_design.tuning.requirements.StepRequirements`),
its scenario and its noise-free hold run, and its cost ``J`` recomputed from
those runs.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.margins import LoopMargins
from ..analysis.summary import design_margins
from ..config.config import Config
from ..core.drawable import off_scale_note, plot_drawable, with_note
from ..core.html import html_table
from ..core.validation import InstanceOf, Optional, checked
from ..simulation.batch import simulate_batch
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from ..system.loops import controller_ss
from ..system.models import LoopModels, as_models, build_models
from ..system.warnings import DepthDesignWarning
from .cost import COST_RUNS, CostTerms, reference_cost, step_run_name
from .evaluation import STEP_SIZE_M, STEP_SIZES_M, StepReport, StepSweep, step_report
from .reports import HoldReport, ScenarioReport, hold_report, scenario_report
from .requirements import MarginRequirements, StepRequirements, step_requirements
from .settings import AnalyticSettings, SearchSettings

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "REFERENCE_RUNS",
    "TuningResult",
    "controller_ss_dict",
    "design_gains",
    "evaluate_design",
    "finish",
]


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
        The noise-free 10 m step of the sweep, through the reference loop.
    scenario : ScenarioReport
        :func:`~depth_design.tuning.reports.scenario_report` of the design's scenario
        through the reference loop.
    hold : HoldReport
        :func:`~depth_design.tuning.reports.hold_report` of the noise-free hold run (the
        persistent offset), its end error ``end_error_m`` included.
    cost : float
        ``J`` of the final design from the reference loop.
    cost_terms : CostTerms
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
    settings : SearchSettings, AnalyticSettings or None
        The search's bounds, options and outcome (:class:`~.settings.SearchSettings`), or
        the closed form's crossover and phase (:class:`~.settings.AnalyticSettings`);
        None for a design measured as given (:func:`evaluate_design`).
    sweep : StepSweep or None
        The noise-free step of every size, through the reference loop, marked against
        :attr:`step_requirements`.
    step_requirements : StepRequirements or None
        The time-domain requirements the design was measured against.
    """

    structure: str
    method: str
    config: Config
    requirements: MarginRequirements
    margins: dict[str, LoopMargins]
    step: StepReport
    scenario: ScenarioReport
    hold: HoldReport
    cost: float
    cost_terms: CostTerms
    cost_fast: float | None
    n_candidates: int
    n_simulated: int
    n_generations: int
    seed: int | None
    wall_time_s: float
    settings: SearchSettings | AnalyticSettings | None = None
    sweep: StepSweep | None = None
    step_requirements: StepRequirements | None = None
    step_run: SimulationResult | None = field(default=None, compare=False, repr=False)
    scenario_run: SimulationResult | None = field(default=None, compare=False, repr=False)
    models: LoopModels | None = field(default=None, compare=False, repr=False)

    def gains(self) -> dict[str, Any]:
        """The design's parameters (and, for the LQI, the ``dlqr`` gain)."""
        return design_gains(self._models())

    def controller_ss(self) -> dict[str, Any]:
        """The linear controller from ``[z_ref, z_meas, theta_meas, q_meas]`` to ``delta_cmd``
        before saturation (:func:`~depth_design.system.loops.controller_ss`), as plain lists."""
        return controller_ss_dict(self._models())

    def _models(self) -> LoopModels:
        return self.models if self.models is not None else build_models(self.config)

    def _repr_html_(self) -> str:
        rows: list[list[Any]] = [[k, v] for k, v in self.gains().items() if k != "structure"
                                 and not isinstance(v, dict | list)]  # fmt: skip
        rows += [
            [f"{key}: GM / PM", f"{m.gm_db:.3g} dB / {m.pm_deg:.3g}°"]
            for key, m in self.margins.items()
        ]
        st = self.step
        settle = "never" if st.settling_time_s is None else f"{st.settling_time_s:.3g} s"
        rows += [["10 m step: settling, overshoot", f"{settle}, {st.overshoot_pct:.3g} %"]]
        if self.sweep is not None:
            sw = self.sweep
            times = [t for t in sw.settling_time_s if t is not None]
            slowest = "never" if len(times) < len(sw.sizes_m) else f"{max(times):.3g} s"
            rows.append(
                [
                    f"steps {min(sw.sizes_m):g}–{max(sw.sizes_m):g} m: slowest settling, "
                    "largest overshoot",
                    f"{slowest}, {max(sw.overshoot_pct):.3g} %",
                ]
            )
        rows += [
            ["hold run: error at its end", f"{self.hold.end_error_m:.3g} m"],
            ["cost J (reference loop)", self.cost],
            ["candidates evaluated / simulated", f"{self.n_candidates} / {self.n_simulated}"],
            ["wall time", f"{self.wall_time_s:.1f} s"],
        ]
        return html_table(
            ["", "value"], rows,
            caption=f"{self.structure} by {self.method} ({self.requirements.describe()})",
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """Everything ``depth-design tune --json`` prints."""
        return {
            "structure": self.structure,
            "method": self.method,
            "gains": self.gains(),
            "requirements": self.requirements.to_dict(),
            "margins": {k: m.to_dict() for k, m in self.margins.items()},
            "step": self.step.to_dict(),
            "scenario": self.scenario.to_dict(),
            "hold": self.hold.to_dict(),
            "sweep": None if self.sweep is None else self.sweep.to_dict(),
            "step_requirements": (
                None if self.step_requirements is None else self.step_requirements.to_dict()
            ),
            "cost": self.cost,
            "cost_terms": self.cost_terms.to_dict(),
            "cost_check": {"fast": self.cost_fast, "reference": self.cost},
            "candidates_evaluated": self.n_candidates,
            "candidates_simulated": self.n_simulated,
            "generations": self.n_generations,
            "seed": self.seed,
            "wall_time_s": self.wall_time_s,
            "settings": {} if self.settings is None else self.settings.to_dict(),
            "controller_ss": self.controller_ss(),
        }

    def plot(self) -> Figure:
        """The 10 m step and the scenario's depth, reference and band (each title counts
        the samples of a diverging run not drawn)."""

        from matplotlib.figure import Figure

        fig = Figure(figsize=(9, 6), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1)
        note1 = note2 = ""
        if self.step_run is not None:
            r = self.step_run
            ax1.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
            note1 = off_scale_note(plot_drawable(ax1, r.t, r.x[:, 0], label="z"), "samples")
            lvl = r.signals.z_base[-1]
            ax1.axhspan(lvl - self.step.band_m, lvl + self.step.band_m, color="C2", alpha=0.2,
                        label="±0.2 m")  # fmt: skip
        title1 = with_note(f"{self.structure}: 10 m step", note1)
        ax1.set(xlabel="t [s]", ylabel="depth [m]", title=title1)
        if self.scenario_run is not None:
            r = self.scenario_run
            ax2.plot(r.t, r.z_ref, "k--", lw=1, label="z_ref")
            note2 = off_scale_note(plot_drawable(ax2, r.t, r.x[:, 0], label="z"), "samples")
        ax2.set(xlabel="t [s]", ylabel="depth [m]", title=with_note("paper scenario", note2))
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="lower right")
        return fig


def design_gains(design: Config | LoopModels) -> dict[str, Any]:
    """The parameters of the design's structure, by name (LQI: weights and ``dlqr`` gain;
    :meth:`~depth_design.control.base.ControlLaw.parameters`).

    Examples
    --------
    >>> from depth_design.config import Config
    >>> design_gains(Config())
    {'structure': 'pid', 'kp': 1.2, 'ki': 0.4, 'kd': 0.35, 'u_limit_deg': 20.0}
    """
    return as_models(design).law.parameters()


def controller_ss_dict(design: Config | LoopModels) -> dict[str, Any]:
    """:func:`~depth_design.system.loops.controller_ss` as ``{"A", "B", "C", "D", "dt", …}``
    lists.

    Its output ``u`` is the command before saturation (``delta_cmd`` when no limit is active).
    """
    K = controller_ss(design)
    return {
        "A": np.asarray(K.A).tolist(), "B": np.asarray(K.B).tolist(),
        "C": np.asarray(K.C).tolist(), "D": np.asarray(K.D).tolist(),
        "dt": float(K.dt), "inputs": list(K.input_labels),
        "outputs": ["delta_cmd (before saturation)"], "states": list(K.state_labels),
    }  # fmt: skip


@checked(
    design=InstanceOf((Config, LoopModels), "a Config or LoopModels"),
    requirements=Optional(InstanceOf(MarginRequirements, "a MarginRequirements")),
    structure=Optional(InstanceOf(str, "a str")),
    method=InstanceOf(str, "a str"),
)
def evaluate_design(
    design: Config | LoopModels,
    requirements: MarginRequirements | None = None,
    *,
    structure: str | None = None,
    method: str = "given",
) -> TuningResult:
    """Measure a design as the tuners do: margins, the step sweep, the scenario and the hold run,
    reference loop.

    Examples
    --------
    >>> from depth_design.config import Config, Controller
    >>> res = evaluate_design(Config(controller=Controller(kp=0.015, ki=0.001, kd=0.03)))
    >>> res.margins["continuous"].stable, res.step.size_m
    (True, 10.0)
    """
    t0 = time.perf_counter()
    req = requirements or MarginRequirements()
    return finish(design, req, method, None, 0, 0, 0, None, t0, None)


#: The cost runs :func:`finish` flies through the reference loop: the 10 m step, the hold
#: run and the scenario (the other step sizes go through the batch engine, equal to it to
#: 1e-9, so that the check of the search's cost stays one of engines).
REFERENCE_RUNS = (step_run_name(STEP_SIZE_M), "hold", "scenario")


def _fly(models: LoopModels, reference: bool = True) -> SimulationResult:
    """:func:`~depth_design.simulation.loop.simulate` (or, with ``reference=False``, the
    same run through the batch engine); a run made noise-free on purpose (the sweep, the
    hold run) does not warn that the filter's ``R`` is not the sensors' noise."""
    if not reference:
        return simulate_batch([models], keep="trajectories").run(0)
    with warnings.catch_warnings():
        if not any(models.config.sensor.noise_std):
            warnings.filterwarnings(
                "ignore", message="measurement_noise_mismatch", category=DepthDesignWarning
            )
        return simulate(models)


def finish(
    design: Config | LoopModels, req: MarginRequirements, method: str, cost_fast: float | None,
    n_candidates: int, n_simulated: int, n_generations: int, seed: int | None, t0: float,
    settings: SearchSettings | AnalyticSettings | None,
    step_req: StepRequirements | None = None,
) -> TuningResult:  # fmt: skip
    """A :class:`TuningResult` of the design: its margins and its cost runs (the runs of
    :data:`REFERENCE_RUNS` through the reference loop, the other step sizes through the
    batch engine).

    The sweep is marked against ``step_req`` (default: the structure's,
    :func:`~depth_design.tuning.requirements.step_requirements`) on the sizes it covers.
    """
    m = as_models(design)
    config = m.config
    margins = design_margins(m)
    runs = {
        name: _fly(m.with_config(make(config)), reference=name in REFERENCE_RUNS)
        for name, make in COST_RUNS.items()
    }
    cost = reference_cost(config, runs)
    sreq = step_requirements(config.controller.structure, config) if step_req is None else step_req
    steps = [step_report(runs[step_run_name(s)]) for s in STEP_SIZES_M]
    sweep = StepSweep(
        STEP_SIZES_M, tuple(r.settling_time_s for r in steps),
        tuple(r.overshoot_pct for r in steps), sreq.max_settling_s, sreq.max_overshoot_pct,
        checked_sizes=sreq.sizes,
    )  # fmt: skip
    step_run = runs[step_run_name(STEP_SIZE_M)]
    return TuningResult(
        structure=config.controller.structure,
        method=method,
        config=config,
        requirements=req,
        margins=margins,
        step=step_report(step_run),
        scenario=scenario_report(runs["scenario"]),
        hold=hold_report(runs["hold"]),
        cost=cost.J,
        cost_terms=cost,
        cost_fast=cost_fast,
        n_candidates=n_candidates,
        n_simulated=n_simulated,
        n_generations=n_generations,
        seed=seed,
        wall_time_s=time.perf_counter() - t0,
        settings=settings,
        sweep=sweep,
        step_requirements=sreq,
        step_run=step_run,
        scenario_run=runs["scenario"],
        models=m,
    )
