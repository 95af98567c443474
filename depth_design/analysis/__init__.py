"""Loop analysis of a design, on python-control.

* :mod:`.frequency` — frequency responses and the grids they are evaluated on;
* :mod:`.margins` — gain, phase, delay and disk margins, peak sensitivity, closed-loop stability;
* :mod:`.batch_margins` — the same for thousands of sampled PID loops at once;
* :mod:`.stacked_margins` — stability and margins of a stack of state-space loops of one order
  (a tuner's population) at once;
* :mod:`.limitcycle` — describing-function prediction of the saturation limit cycle, and the
  oscillation measured in a simulation;
* :mod:`.discretization_study` — Euler, ZOH and Tustin side by side, the largest stable Euler ts;
* :mod:`.plots` — Bode, Nyquist, root locus, gang of four, describing-function figures;
* :mod:`.gate` — the CI gate on margin thresholds, with a JUnit XML report;
* :mod:`.uncertainty` — a box of uncertain plant and filter parameters, and a fixed design's
  loops on every plant in it;
* :mod:`.worst_case` — the worst-case margins over such a box (optimisation, checked against a
  sample) and its robust stability scale;
* :mod:`.summary` — all of it for one design (what ``depth-design margins`` prints).

The loops themselves are built with the design's models
(:mod:`depth_design.system.loops`) and re-exported here.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.analysis import continuous_loop, loop_margins
>>> m = loop_margins(continuous_loop(Config()))
>>> m.stable, round(m.gm_db, 2), round(m.pm_deg, 2)
(False, -31.61, -91.25)
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from ..estimation.kalman import steady_state_kalman_gain
    from ..system.loops import (
        LOOP_KEYS,
        MEASUREMENT_INPUTS,
        continuous_loop,
        controller_ss,
        design_loops,
        discrete_loop,
        estimator_loop,
        open_controller_ss,
    )
    from .discretization_study import (
        DiscretizationStudy,
        MethodComparison,
        StableSampling,
        closed_loop_spectral_radius,
        discretization_study,
        max_stable_ts,
    )
    from .frequency import frequency_grid, frequency_response
    from .gate import CriterionResult, GateResult, GateThresholds, check_margins
    from .limitcycle import (
        DescribingFunctionPrediction,
        LimitCycle,
        Oscillation,
        limit_cycle,
        measure_oscillation,
        predict_limit_cycle,
        saturation_linear_part,
    )
    from .margins import LoopMargins, loop_margins
    from .summary import DesignAnalysis, analyse_design, design_margins
    from .uncertainty import UncertainBox
    from .worst_case import WorstCaseMargins, robust_stability_scale, worst_case_margins

__all__ = [
    "LOOP_KEYS",
    "MEASUREMENT_INPUTS",
    "CriterionResult",
    "DescribingFunctionPrediction",
    "DesignAnalysis",
    "DiscretizationStudy",
    "GateResult",
    "GateThresholds",
    "LimitCycle",
    "LoopMargins",
    "MethodComparison",
    "Oscillation",
    "StableSampling",
    "UncertainBox",
    "WorstCaseMargins",
    "analyse_design",
    "check_margins",
    "closed_loop_spectral_radius",
    "continuous_loop",
    "controller_ss",
    "design_loops",
    "design_margins",
    "discrete_loop",
    "discretization_study",
    "estimator_loop",
    "frequency_grid",
    "frequency_response",
    "limit_cycle",
    "loop_margins",
    "max_stable_ts",
    "measure_oscillation",
    "open_controller_ss",
    "predict_limit_cycle",
    "robust_stability_scale",
    "saturation_linear_part",
    "steady_state_kalman_gain",
    "worst_case_margins",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "..estimation.kalman": ("steady_state_kalman_gain",),
        "..system.loops": (
            "LOOP_KEYS", "MEASUREMENT_INPUTS", "continuous_loop", "controller_ss", "design_loops",
            "discrete_loop", "estimator_loop", "open_controller_ss",
        ),
        ".discretization_study": (
            "DiscretizationStudy", "MethodComparison", "StableSampling",
            "closed_loop_spectral_radius", "discretization_study", "max_stable_ts",
        ),
        ".frequency": ("frequency_grid", "frequency_response"),
        ".gate": ("CriterionResult", "GateResult", "GateThresholds", "check_margins"),
        ".limitcycle": (
            "DescribingFunctionPrediction", "LimitCycle", "Oscillation", "limit_cycle",
            "measure_oscillation", "predict_limit_cycle", "saturation_linear_part",
        ),
        ".margins": ("LoopMargins", "loop_margins"),
        ".summary": ("DesignAnalysis", "analyse_design", "design_margins"),
        ".uncertainty": ("UncertainBox",),
        ".worst_case": ("WorstCaseMargins", "robust_stability_scale", "worst_case_margins"),
    },
)  # fmt: skip
