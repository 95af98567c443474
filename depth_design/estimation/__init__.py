"""The state estimator: the Kalman filter, its gain sequence, and the tests of its health.

* :mod:`.kalman` — the ``[kalman]`` section, the filterpy filter, one step's update
  under sensor faults, the steady-state gain;
* :mod:`.filter_model` — a filter's discrete model and settings of any size, for the
  batch engine;
* :mod:`.filter_step` — one step of the batch engine's filters, compiled;
* :mod:`.gains` — the gain and covariance sequence of many filter models at once;
* :mod:`.fault_filter` — the filters of many runs under sensor faults, each with its
  own covariance;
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
