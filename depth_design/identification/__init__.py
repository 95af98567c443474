"""Identification of the 4-state design model from trial logs, and the experiment.

* :mod:`.log` — the CSV trial log: :func:`read_log` (checked), :func:`write_log`,
  :class:`TrialLog`;
* :mod:`.model` — the design model's exact zero-order-hold simulation that the fit uses,
  whole or in segments (multiple shooting);
* :mod:`.fit` — :func:`identify`, the output-error fit with its weights, intervals and
  checks, by single or multiple shooting;
* :mod:`.statistics` — the NRMSE fit and the whiteness test of the residuals;
* :mod:`.result` — :class:`Identification`, what the fit found, its JSON and configuration;
* :mod:`.figures` — the measured and simulated outputs, the residuals, their autocorrelation;
* :mod:`.signals` — the PRBS and the doublets;
* :mod:`.experiment` — :func:`run_experiment`, the truth plant flown with a PRBS or
  doublets, logged as a trial would be: open loop, or
* :mod:`.closed_loop` — closed loop by the configuration's own controller, with a PRBS
  of depth-reference levels, for a plant unstable open loop (:func:`open_loop_unstable`).

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.identification import identify, run_experiment
>>> cfg = Config().with_(scenario={"discretization": "zoh"})
>>> ident = identify(run_experiment(cfg, seed=0).to_log())
>>> round(ident.vehicle.a2, 2), ident.parameters["a2"].contains(cfg.vehicle.a2)
(1.2, True)
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .closed_loop import open_loop_unstable
    from .experiment import ExperimentLog, run_experiment
    from .figures import identification_figures
    from .fit import identify, initial_guess
    from .log import TrialLog, read_log, write_log
    from .model import NAMES, NUISANCE, PARAMETERS
    from .result import Estimate, Identification
    from .statistics import WhitenessTest, nrmse_fit, whiteness_test

__all__ = [
    "NAMES",
    "NUISANCE",
    "PARAMETERS",
    "Estimate",
    "ExperimentLog",
    "Identification",
    "TrialLog",
    "WhitenessTest",
    "identification_figures",
    "identify",
    "initial_guess",
    "nrmse_fit",
    "open_loop_unstable",
    "read_log",
    "run_experiment",
    "whiteness_test",
    "write_log",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".closed_loop": ("open_loop_unstable",),
        ".experiment": ("ExperimentLog", "run_experiment"),
        ".figures": ("identification_figures",),
        ".fit": ("identify", "initial_guess"),
        ".log": ("TrialLog", "read_log", "write_log"),
        ".model": ("NAMES", "NUISANCE", "PARAMETERS"),
        ".result": ("Estimate", "Identification"),
        ".statistics": ("WhitenessTest", "nrmse_fit", "whiteness_test"),
    },
)
