"""A design as a system: every model built once, its linear loops, its stated warnings.

* :mod:`.models` — :func:`build_models` turns a configuration into the
  :class:`LoopModels` every engine and analysis takes;
* :mod:`.loops` — the linear loops of the design as python-control systems
  (continuous, discrete, with the Kalman filter inside);
* :mod:`.loop_matrices` — the same loops as plain state-space arrays, composed with numpy
  (what a tuner analyses for every candidate);
* :mod:`.warnings` — what is legal but probably not meant (coarse Euler
  sampling, an unstable loop, a filter that does not match the plant).
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .loops import (
        LOOP_KEYS,
        MEASUREMENT_INPUTS,
        continuous_loop,
        controller_ss,
        design_loop,
        design_loops,
        discrete_loop,
        estimator_loop,
        open_controller_ss,
    )
    from .models import LoopModels, as_models, build_models, filter_model, plant_model
    from .warnings import (
        DepthDesignWarning,
        DesignWarning,
        closed_loop_poles,
        design_warnings,
        warn_design,
    )

__all__ = [
    "LOOP_KEYS",
    "MEASUREMENT_INPUTS",
    "DepthDesignWarning",
    "DesignWarning",
    "LoopModels",
    "as_models",
    "build_models",
    "closed_loop_poles",
    "continuous_loop",
    "controller_ss",
    "design_loop",
    "design_loops",
    "design_warnings",
    "discrete_loop",
    "estimator_loop",
    "filter_model",
    "open_controller_ss",
    "plant_model",
    "warn_design",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".loops": (
            "LOOP_KEYS", "MEASUREMENT_INPUTS", "continuous_loop", "controller_ss", "design_loop",
            "design_loops", "discrete_loop", "estimator_loop", "open_controller_ss",
        ),
        ".models": ("LoopModels", "as_models", "build_models", "filter_model", "plant_model"),
        ".warnings": (
            "DepthDesignWarning", "DesignWarning", "closed_loop_poles", "design_warnings",
            "warn_design",
        ),
    },
)  # fmt: skip
