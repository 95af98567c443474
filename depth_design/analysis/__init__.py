"""Loop analysis of the depth loop, on python-control.

* :mod:`.loops` — loop transfer functions: continuous, discrete, and with the filter in the loop;
* :mod:`.margins` — gain, phase, delay and disk margins, peak sensitivity, closed-loop stability;
* :mod:`.limitcycle` — describing-function prediction of the saturation limit cycle, and the
  oscillation measured in a simulation;
* :mod:`.discretization_study` — Euler, ZOH and Tustin side by side, the largest stable Euler ts;
* :mod:`.plots` — Bode, Nyquist, root locus, gang of four, describing-function figures;
* :mod:`.gate` — the CI gate on margin thresholds, with a JUnit XML report;
* :mod:`.summary` — all of it for one design (what ``depth-design margins`` prints).

Examples
--------
>>> from depth_design import Config
>>> from depth_design.analysis import continuous_loop, loop_margins
>>> m = loop_margins(continuous_loop(Config()))
>>> m.stable, round(m.gm_db, 2), round(m.pm_deg, 2)
(False, -31.61, -91.25)
"""

from .discretization_study import (
    DiscretizationStudy,
    MethodComparison,
    StableSampling,
    closed_loop_spectral_radius,
    discretization_study,
    max_stable_ts,
)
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
from .loops import (
    MEASUREMENT_INPUTS,
    continuous_loop,
    controller_ss,
    discrete_loop,
    estimator_loop,
    open_controller_ss,
    steady_state_kalman_gain,
)
from .margins import LoopMargins, frequency_grid, frequency_response, loop_margins
from .summary import LOOP_KEYS, DesignAnalysis, analyse_design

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
    "analyse_design",
    "check_margins",
    "closed_loop_spectral_radius",
    "continuous_loop",
    "controller_ss",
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
    "saturation_linear_part",
    "steady_state_kalman_gain",
]
