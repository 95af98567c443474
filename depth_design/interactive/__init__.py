"""Working with a design in Jupyter: the :class:`Design` object and the slider tuner.

* :mod:`.design` — :class:`Design`, a configuration with its models built once and
  every analysis one method away;
* :mod:`.sliders` — :class:`SliderTuner`, sliders for a structure's gains;
* :mod:`.notebooks` — executing the package's notebooks (the test suite and the
  documentation site run them).
"""

from .design import Design
from .sliders import SliderTuner, TunerView

__all__ = ["Design", "SliderTuner", "TunerView"]
