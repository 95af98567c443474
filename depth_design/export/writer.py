"""The exported files, written whole or not at all: :func:`write_export`.

:func:`export_files` renders the controller of a design's models
(:func:`~.controller.exported_controller`) in one format, :data:`FORMATS` names the files
of each, and :func:`write_export` writes them to a folder through a staging folder
(:func:`~depth_design.core.files.staged_output_dir`), checked against ``simulate`` first
when asked (:func:`~.check.verify_export`).

Examples
--------
>>> import tempfile, pathlib
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> out = pathlib.Path(tempfile.mkdtemp()) / "c"
>>> sorted(p.name for p in write_export(build_models(Config()), "c", out).files)
['depth_controller.c', 'depth_controller.h']
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.errors import ConfigError
from ..core.files import staged_output_dir
from ..system.models import LoopModels
from .c_code import c_files
from .controller import exported_controller
from .json_data import json_document
from .python_code import python_module

if TYPE_CHECKING:
    from .check import ExportCheck

__all__ = ["FORMATS", "WrittenExport", "export_files", "write_export"]

#: The export formats and the files each writes.
FORMATS = {
    "c": ("depth_controller.h", "depth_controller.c"),
    "python": ("depth_controller.py",),
    "json": ("depth_controller.json",),
}


def export_files(
    models: LoopModels,
    fmt: str,
    *,
    single: bool = False,
    steady_state_gain: bool = False,
    source: Path | None = None,
) -> dict[str, str]:
    """The exported files' names and texts (nothing is written).

    Raises
    ------
    ConfigError
        An unknown format, ``single`` for a format other than ``"c"``, or a design
        that cannot be exported (:func:`~.controller.exported_controller`).
    """
    if fmt not in FORMATS:
        raise ConfigError(f"--format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    if single and fmt != "c":
        raise ConfigError(
            f"--float applies to --format c only (Python and JSON numbers are doubles); "
            f"got --format {fmt}"
        )
    ex = exported_controller(models, source=source, steady_state_gain=steady_state_gain)
    if fmt == "c":
        texts: tuple[str, ...] = c_files(ex, single=single)
    elif fmt == "python":
        texts = (python_module(ex),)
    else:
        texts = (json.dumps(json_document(ex), indent=2, ensure_ascii=False) + "\n",)
    return dict(zip(FORMATS[fmt], texts, strict=True))


@dataclass(frozen=True)
class WrittenExport:
    """What :func:`write_export` wrote.

    Attributes
    ----------
    files : list of Path
        The files, in the folder.
    lines, sizes : list of int
        Their lengths in lines and in bytes.
    check : ExportCheck or None
        With ``check``: the written controller's commands against ``simulate``'s.
    """

    files: list[Path]
    lines: list[int]
    sizes: list[int]
    check: ExportCheck | None = None

    def _repr_html_(self) -> str:
        from ..core.html import html_table

        rows: list[list[object]] = [
            [p.name, n, b] for p, n, b in zip(self.files, self.lines, self.sizes, strict=True)
        ]
        caption = "Exported controller"
        if self.check is not None:
            c = self.check
            caption += (
                f": {c.label}, max |Δδ_cmd| = {c.max_abs_diff:.3g} rad against simulate over "
                f"{c.n_steps} steps"
            )
        return html_table(["file", "lines", "bytes"], rows, caption=caption)

    def __repr__(self) -> str:
        parts = [f"{p.name} ({n} lines, {b} bytes)" for p, n, b in
                 zip(self.files, self.lines, self.sizes, strict=True)]  # fmt: skip
        text = "wrote " + ", ".join(parts)
        return text if self.check is None else f"{text}\n{self.check!r}"


def write_export(
    models: LoopModels,
    fmt: str,
    out: Path,
    *,
    force: bool = False,
    single: bool = False,
    steady_state_gain: bool = False,
    source: Path | None = None,
    check: bool = False,
) -> WrittenExport:
    """Write the controller of ``models`` as ``fmt`` into the folder ``out``, whole or not at
    all (an existing non-empty ``out`` is replaced only with ``force``).

    With ``check`` the written controller (C compiled with the system compiler, Python
    imported) replays ``simulate``'s run of the design before the folder is put in place
    (:func:`~.check.check_export`); an export that differs from it by more than
    :func:`~.check.tolerance` (its steady-state gain aside, which is reported) is a
    :class:`~.check.ExportMismatchError` and nothing is written.
    """
    if check and fmt == "json":
        raise ConfigError("--check applies to --format c or python (JSON does not run); got json")
    files = export_files(
        models, fmt, single=single, steady_state_gain=steady_state_gain, source=source
    )
    out = Path(out)
    result = None
    with staged_output_dir(out, force) as stage:
        for name, text in files.items():
            (stage / name).write_text(text, encoding="utf-8")
        if check:
            from .check import verify_export

            result = verify_export(stage, fmt, models, single=single,
                                   steady_state_gain=steady_state_gain)  # fmt: skip
    texts = list(files.values())
    return WrittenExport(
        files=[out / name for name in files],
        lines=[t.count("\n") for t in texts],
        sizes=[len(t.encode("utf-8")) for t in texts],
        check=result,
    )
