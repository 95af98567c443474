"""Design: tuning under margin constraints, the figures a design is judged by, comparison.

* :mod:`.requirements` — what every loop of a tuned design must meet;
* :mod:`.evaluation` — the 10 m step, the hold run and the scenario a design is judged by;
* :mod:`.reports` — one run of a design measured: the hold run, the scenario;
* :mod:`.cost` — the time-domain cost the search minimises;
* :mod:`.search` — differential evolution over a structure's search space;
* :mod:`.resumable` — scipy's differential evolution a generation at a time, with its state;
* :mod:`.checkpoint` — an interrupted search's state kept on disk, to resume it;
* :mod:`.progress` — what a search shows while it runs (a progress bar, or lines);
* :mod:`.analytic` — the PID of a given crossover and phase margin, in closed form;
* :mod:`.result` — :class:`TuningResult`, a design measured;
* :mod:`.settings` — how a design was found: the search's settings, the closed form's;
* :mod:`.compare` — designs side by side (``depth-design compare``).
"""

from .analytic import pid_from_crossover
from .checkpoint import SearchCheckpoint
from .compare import Comparison, compare_designs, default_designs
from .cost import COST_RUNS, W_SAT, CostTerms, design_cost
from .evaluation import StepReport, StepResponse, step_config, step_report, step_response
from .reports import HoldReport, ScenarioReport
from .requirements import LOOPS, InfeasibleTuningError, MarginRequirements
from .result import TuningResult, design_gains, evaluate_design
from .search import SEARCH_POINTS_PER_DECADE, search_space, tune, tune_cascade, tune_lqi, tune_pid
from .settings import AnalyticSettings, SearchSettings

__all__ = [
    "COST_RUNS",
    "LOOPS",
    "SEARCH_POINTS_PER_DECADE",
    "W_SAT",
    "AnalyticSettings",
    "Comparison",
    "CostTerms",
    "HoldReport",
    "InfeasibleTuningError",
    "MarginRequirements",
    "ScenarioReport",
    "SearchCheckpoint",
    "SearchSettings",
    "StepReport",
    "StepResponse",
    "TuningResult",
    "compare_designs",
    "default_designs",
    "design_cost",
    "design_gains",
    "evaluate_design",
    "pid_from_crossover",
    "search_space",
    "step_config",
    "step_report",
    "step_response",
    "tune",
    "tune_cascade",
    "tune_lqi",
    "tune_pid",
]
