"""The state estimator: the Kalman filter, its gain sequence, and the tests of its health.

* :mod:`.kalman` — the ``[kalman]`` section, the filterpy filter, one step's update
  under sensor faults, the steady-state gain;
* :mod:`.filter_model` — a filter's discrete model and settings of any size, for the
  batch engine;
* :mod:`.filter_step` — the batch engine's NIS gate and NEES, compiled (its filter is
  written once with the export's, :mod:`depth_design.control.filter_program`);
* :mod:`.gains` — the gain and covariance sequence of many filter models at once;
* :mod:`.fault_filter` — the filters of many runs under sensor faults, each with its
  own covariance and fault plan;
* :mod:`.runaxis` — the small matrix algebra of those over the run axis;
* :mod:`.nis` — the windowed NIS test of one run (is the filter diverging?);
* :mod:`.consistency` — NEES and NIS over Monte Carlo runs (is the covariance honest?);
* :mod:`.covariance` — the covariance recursion of long runs and its health.
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .consistency import ConsistencyTest, chi2_bounds, ensemble_test
    from .filter_model import FilterModel
    from .kalman import Kalman, kalman_filter, steady_state_kalman_gain, update_filter
    from .nis import FilterHealth, filter_divergence

__all__ = [
    "ConsistencyTest",
    "FilterHealth",
    "FilterModel",
    "Kalman",
    "chi2_bounds",
    "ensemble_test",
    "filter_divergence",
    "kalman_filter",
    "steady_state_kalman_gain",
    "update_filter",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".consistency": ("ConsistencyTest", "chi2_bounds", "ensemble_test"),
        ".filter_model": ("FilterModel",),
        ".kalman": ("Kalman", "kalman_filter", "steady_state_kalman_gain", "update_filter"),
        ".nis": ("FilterHealth", "filter_divergence"),
    },
)
