"""The control structures, each a plug-in, and the shaped reference two of them share.

* :mod:`.base` — the protocol every structure provides (:class:`ControlStructure`,
  :class:`ControlLaw`, :class:`BatchLaw`, :class:`SearchSpace`) and the saturation block;
* :mod:`.pid` — the paper's depth PID (gains in ``[controller]``);
* :mod:`.cascade` — outer depth PI, limited pitch command, inner pitch PD (``[cascade]``);
* :mod:`.lqi` — state feedback with the depth-error integral, from ``dlqr`` (``[lqi]``);
* :mod:`.reference` — the shaped state reference of the model-following designs
  (``[reference]``);
* :mod:`.registry` — the structures ``[controller] structure`` selects;
* :mod:`.settings` — the ``[controller]`` section;
* :mod:`.program`, :mod:`.emitter` — a law's step and the statements of the exported
  controller, written once and rendered in C, Python and the batch engine's Python;
* :mod:`.filter_program` — the Kalman filter's update and prediction, written once for
  the export and the batch engine.
"""

from .base import (
    CONTROL_LAW_INPUTS,
    FEEDBACKS,
    STATE_LAW_INPUTS,
    BatchLaw,
    ControlLaw,
    ControlStructure,
    LawContext,
    SearchSpace,
    initial_state,
    saturation_block,
)
from .cascade import Cascade
from .lqi import Lqi
from .reference import ReferenceModel
from .registry import STRUCTURES, structure
from .settings import Controller

__all__ = [
    "CONTROL_LAW_INPUTS",
    "FEEDBACKS",
    "STATE_LAW_INPUTS",
    "STRUCTURES",
    "BatchLaw",
    "Cascade",
    "ControlLaw",
    "ControlStructure",
    "Controller",
    "LawContext",
    "Lqi",
    "ReferenceModel",
    "SearchSpace",
    "initial_state",
    "saturation_block",
    "structure",
]
