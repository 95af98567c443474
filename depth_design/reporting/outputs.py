"""Writing a simulation's outputs into a folder: trajectories, metrics, figures, config.

The folder is staged and renamed into place (:mod:`depth_design.core.files`), so it
holds either every file of the run or none of them.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from ..config.toml import config_to_toml
from ..core.files import staged_output_dir, write_bytes_atomic, write_text_atomic
from ..core.validation import ANY, Flag, InstanceOf, IntInterval, PathLike, checked
from ..simulation.figures import paper_figures
from ..simulation.result import SimulationResult

__all__ = ["figure_png", "write_json", "write_simulation"]


@checked(fig=InstanceOf(Figure, "a matplotlib Figure"), dpi=IntInterval(1, 2400))
def figure_png(fig: Any, dpi: int = 110) -> bytes:
    """Render a matplotlib figure to PNG bytes (no timestamp metadata, so runs compare equal)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


@checked(path=PathLike(), data=ANY)
def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON, whole."""
    write_text_atomic(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


@checked(result=InstanceOf(SimulationResult, "a SimulationResult"), out=PathLike(), force=Flag())
def write_simulation(
    result: SimulationResult, out: Path, *, force: bool = False
) -> dict[str, Any]:
    """Write ``trajectories.csv``, ``metrics.json``, the seven PNGs and ``config.toml``.

    Returns the metrics written.

    Raises
    ------
    OutputExistsError
        ``out`` is not empty and ``force`` is false.
    """
    metrics = result.metrics().to_dict()
    with staged_output_dir(Path(out), force=force) as stage:
        write_text_atomic(stage / "trajectories.csv", result.to_csv())
        write_json(stage / "metrics.json", metrics)
        for name, fig in paper_figures(result).items():
            write_bytes_atomic(stage / f"{name}.png", figure_png(fig))
        write_text_atomic(stage / "config.toml", config_to_toml(result.config))
    return metrics
