"""Export a design's controller as C, Python or JSON, equal to the simulation.

* :mod:`.program` — a law's step as a small program (:class:`~.program.LawProgram`, the
  :class:`~depth_design.control.base.StepWriter` each structure writes its step with),
  and how C and Python write its expressions;
* :mod:`.controller` — the controller a design exports: its filter's numbers and its law's
  step (:func:`exported_controller`);
* :mod:`.code` and :mod:`.step` — statements in C and Python, and the exported ``init``
  and ``step`` written once with them (the Kalman filter in filterpy's order, the law,
  the prediction);
* :mod:`.c_code`, :mod:`.python_code`, :mod:`.json_data` — the three formats' files;
* :mod:`.writer` — the files written whole or not at all (:func:`write_export`);
* :mod:`.check` — the export compiled (or imported), replayed against ``simulate`` and
  flown against the plant.

Examples
--------
>>> import tempfile, pathlib
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> written = write_export(build_models(Config()), "python",
...                        pathlib.Path(tempfile.mkdtemp()) / "py")
>>> [p.name for p in written.files]
['depth_controller.py']
"""

from typing import TYPE_CHECKING

from ..core.lazy import lazy_exports

if TYPE_CHECKING:
    from .c_code import C_FLAGS, c_files
    from .check import (
        ExportCheck,
        ExportMismatchError,
        check_export,
        closed_loop,
        compile_c,
        load_python,
        replay,
        tolerance,
        verify_export,
    )
    from .controller import ControllerExport, exported_controller
    from .json_data import json_document
    from .python_code import python_module
    from .writer import FORMATS, WrittenExport, export_files, write_export

__all__ = [
    "C_FLAGS",
    "FORMATS",
    "ControllerExport",
    "ExportCheck",
    "ExportMismatchError",
    "WrittenExport",
    "c_files",
    "check_export",
    "closed_loop",
    "compile_c",
    "export_files",
    "exported_controller",
    "json_document",
    "load_python",
    "python_module",
    "replay",
    "tolerance",
    "verify_export",
    "write_export",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".c_code": ("C_FLAGS", "c_files"),
        ".check": (
            "ExportCheck",
            "ExportMismatchError",
            "check_export",
            "closed_loop",
            "compile_c",
            "load_python",
            "replay",
            "tolerance",
            "verify_export",
        ),
        ".controller": ("ControllerExport", "exported_controller"),
        ".json_data": ("json_document",),
        ".python_code": ("python_module",),
        ".writer": ("FORMATS", "WrittenExport", "export_files", "write_export"),
    },
)
