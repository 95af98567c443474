"""Reports and output files: the HTML report, the design report, a run's output folder.

* :mod:`.report` — :class:`Report`, a self-contained HTML document of sections;
* :mod:`.design_report` — :func:`design_report`, the loop-shaping report of a design;
* :mod:`.outputs` — a simulation's output folder (trajectories, metrics, figures, config).
"""

from .design_report import DESIGN_SECTIONS, design_report
from .outputs import figure_png, write_json, write_simulation
from .report import Cell, Report, Section

__all__ = [
    "DESIGN_SECTIONS",
    "Cell",
    "Report",
    "Section",
    "design_report",
    "figure_png",
    "write_json",
    "write_simulation",
]
