"""The exported controller run against the simulation: compiled, replayed, closed on the plant.

:func:`compile_c` builds the exported C with the system compiler (under
:data:`~.c_code.C_FLAGS`) into a shared library and loads it with :mod:`ctypes`;
:func:`load_python` imports the exported Python module. Either is an
:class:`ExportedStep`. :func:`replay` drives one with the references and the
readings of a :func:`~depth_design.simulation.loop.simulate` run (a reading that
is not finite is not valid) and :func:`check_export` compares its commands with
the run's ``delta_cmd``; :func:`closed_loop` flies it against the design's truth
plant instead of replaying.

Examples
--------
>>> import tempfile, pathlib
>>> from depth_design.config import Config
>>> from depth_design.system import build_models
>>> from depth_design.export import write_export
>>> cfg = Config().with_(scenario={"duration": 2.0, "steps": [[0.5, 1.0]], "disturbance": []})
>>> models = build_models(cfg)
>>> out = pathlib.Path(tempfile.mkdtemp()) / "py"
>>> _ = write_export(models, "python", out)
>>> check = check_export(load_python(out / "depth_controller.py"), models)
>>> check.max_abs_diff < 1e-12
True
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from ..core.errors import ConfigError
from ..model.faults import fault_plan
from ..model.sensors import draw_noise
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from ..system.models import LoopModels
from .c_code import C_FLAGS

__all__ = [
    "DOUBLE_TOLERANCE",
    "FLOAT_TOLERANCE",
    "ClosedLoop",
    "ExportCheck",
    "ExportMismatchError",
    "ExportedStep",
    "c_compiler",
    "check_export",
    "closed_loop",
    "compile_c",
    "load_python",
    "python_module",
    "replay",
    "tolerance",
    "verify_export",
]

#: The largest difference from ``simulate``'s commands a double export may have [rad]: the
#: same operations as the reference loop's in the same order but for numpy's own summation
#: order and LAPACK's inverse, so round-off (measured below 1e-14 on every structure with
#: sensor faults).
DOUBLE_TOLERANCE = 1e-12
#: The same for a float export, as a share of the command limit: single precision's 6e-8
#: through the covariance recursion and, growing with the run, the integrals, whose
#: increments lose digits as they grow (measured: up to 4.5e-5 rad, 1.3e-4 of the limit, on
#: the paper's 80 s scenario; 1.4e-4 rad, 5.9e-4 of the limit, after 350 s of REMUS 100's).
FLOAT_TOLERANCE = 1e-3


def tolerance(models: LoopModels, single: bool) -> float:
    """The bound [rad] on an export's difference from ``simulate``: :data:`DOUBLE_TOLERANCE`,
    or :data:`FLOAT_TOLERANCE` of the design's command limit in float."""
    if not single:
        return DOUBLE_TOLERANCE
    return FLOAT_TOLERANCE * math.radians(models.config.controller.u_limit_deg)


_SHIM = """#include "depth_controller.h"
unsigned long depth_controller_state_size(void);
unsigned long depth_controller_state_size(void)
{
    return (unsigned long)sizeof(depth_controller_state);
}
"""


class ExportedStep(Protocol):
    """An exported controller, loaded: ``init()`` resets it, ``step`` runs one sample."""

    label: str

    def init(self) -> None: ...

    def step(self, z_ref: float, y: np.ndarray, valid: np.ndarray) -> float: ...


def c_compiler() -> str | None:
    """The system's C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the ``PATH``."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and (path := shutil.which(name)):
            return path
    return None


class _CStep:
    def __init__(self, lib: ctypes.CDLL, single: bool) -> None:
        real = ctypes.c_float if single else ctypes.c_double
        self._lib, self._real = lib, real
        self.label = f"C ({'float' if single else 'double'})"
        lib.depth_controller_state_size.restype = ctypes.c_ulong
        self._state = ctypes.create_string_buffer(int(lib.depth_controller_state_size()))
        lib.depth_controller_init.argtypes = [ctypes.c_void_p]
        lib.depth_controller_init.restype = None
        lib.depth_controller_step.argtypes = [
            ctypes.c_void_p, real, ctypes.POINTER(real), ctypes.POINTER(ctypes.c_int)
        ]  # fmt: skip
        lib.depth_controller_step.restype = real
        self._y = (real * 3)()
        self._valid = (ctypes.c_int * 3)()
        self.init()

    def init(self) -> None:
        self._lib.depth_controller_init(self._state)

    def step(self, z_ref: float, y: np.ndarray, valid: np.ndarray) -> float:
        for i in range(3):
            self._y[i] = float(y[i])
            self._valid[i] = int(bool(valid[i]))
        return float(self._lib.depth_controller_step(self._state, z_ref, self._y, self._valid))


def compile_c(source_dir: Path, single: bool = False, build_dir: Path | None = None) -> _CStep:
    """Compile ``source_dir``'s ``depth_controller.c`` under :data:`~.c_code.C_FLAGS` and
    load it.

    Raises
    ------
    ConfigError
        When the system has no C compiler, or the compiler rejects the code (its
        first error line is given).
    """
    cc = c_compiler()
    if cc is None:
        raise ConfigError(
            "no C compiler found ($CC, cc, gcc or clang on the PATH): install one to compile "
            "the exported C (make setup installs gcc where it can)"
        )
    src = Path(source_dir)
    build = Path(tempfile.mkdtemp(prefix="depth_controller-")) if build_dir is None else build_dir
    (build / "shim.c").write_text(_SHIM)
    lib = build / ("depth_controller" + (".dylib" if sys.platform == "darwin" else ".so"))
    cmd = [
        cc, *C_FLAGS, "-O2", "-fPIC", "-shared", f"-I{src}", str(src / "depth_controller.c"),
        str(build / "shim.c"), "-o", str(lib), "-lm",
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or ["(no message)"]
        first = next((line for line in lines if "error" in line), lines[0])
        raise ConfigError(f"the C compiler rejected the exported code: {first}")
    return _CStep(ctypes.CDLL(str(lib)), single)


class _PythonStep:
    def __init__(self, module: Any) -> None:
        self._module = module
        self.label = "Python"
        self.init()

    def init(self) -> None:
        self._state = self._module.init()

    def step(self, z_ref: float, y: np.ndarray, valid: np.ndarray) -> float:
        return float(self._module.step(self._state, z_ref, y, valid))


def python_module(path: Path) -> ModuleType:
    """The exported Python module at ``path``, imported under a name of its own: its
    constants (``KF_F``, ``KF_M``, …), ``init()`` and ``step(state, …)``."""
    path = Path(path)
    name = f"_depth_controller_{abs(hash(str(path.resolve())))}_{time.monotonic_ns()}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"cannot import the exported module {str(path)!r}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_python(path: Path) -> _PythonStep:
    """Import the exported module at ``path`` (:func:`python_module`) and load it."""
    return _PythonStep(python_module(path))


def replay(controller: ExportedStep, result: SimulationResult) -> np.ndarray:
    """The commands ``controller`` gives, from its initial state, for the references and the
    readings of ``result`` (a reading that is not finite is not valid)."""
    controller.init()
    z_ref = result.signals.z_ref
    y = np.asarray(result.y, dtype=float)
    valid = np.isfinite(y)
    return np.array([controller.step(float(z_ref[k]), y[k], valid[k]) for k in range(len(y))])


@dataclass(frozen=True)
class ExportCheck:
    """An exported controller's commands against ``simulate``'s, on the same readings.

    Attributes
    ----------
    label : str
        Which export (``"C (double)"``, ``"Python"`` …).
    max_abs_diff : float
        ``max |δ_export − δ_simulate|`` over the run [rad].
    at_s : float
        When it happened [s].
    max_after_1s : float
        The largest difference from t = 1 s on (the steady-state gain's differs most
        while the covariance converges) [rad].
    n_steps : int
        Samples compared.
    missing : int
        Samples with a reading not valid (predicted only).
    saturated : int
        Samples at which ``simulate``'s command was clipped.
    """

    label: str
    max_abs_diff: float
    at_s: float
    max_after_1s: float
    n_steps: int
    missing: int
    saturated: int

    def __repr__(self) -> str:
        return (
            f"<ExportCheck {self.label}: max |Δδ_cmd| = {self.max_abs_diff:.3g} rad (at "
            f"{self.at_s:g} s; {self.max_after_1s:.3g} rad from 1 s on) over {self.n_steps} "
            f"steps ({self.missing} with a reading missing, {self.saturated} saturated)>"
        )


def check_export(
    controller: ExportedStep, models: LoopModels, result: SimulationResult | None = None
) -> ExportCheck:
    """Replay ``simulate``'s run of ``models`` (or ``result``) through ``controller``."""
    res = simulate(models) if result is None else result
    cmd = replay(controller, res)
    diff = np.abs(cmd - res.delta_cmd)
    t = res.signals.t
    late = diff[t >= 1.0]
    return ExportCheck(
        label=controller.label,
        max_abs_diff=float(np.max(diff)),
        at_s=float(t[int(np.argmax(diff))]),
        max_after_1s=float(np.max(late)) if late.size else 0.0,
        n_steps=len(cmd),
        missing=int(np.sum(~np.all(np.isfinite(res.y), axis=1))),
        saturated=int(np.sum(res.saturated)),
    )


class ExportMismatchError(ArithmeticError):
    """The exported controller's commands differ from ``simulate``'s beyond :func:`tolerance`."""


def verify_export(
    folder: Path, fmt: str, models: LoopModels, *, single: bool = False,
    steady_state_gain: bool = False,
) -> ExportCheck:  # fmt: skip
    """Load the export in ``folder`` (C compiled, Python imported) and replay ``simulate``'s
    run of ``models`` through it.

    Raises
    ------
    ExportMismatchError
        When its commands differ by more than :func:`tolerance` (not checked with the
        steady-state gain, which differs from the covariance recursion by design).
    """
    folder = Path(folder)
    if fmt == "c":
        with tempfile.TemporaryDirectory(prefix="depth_controller-") as build:
            step: ExportedStep = compile_c(folder, single=single, build_dir=Path(build))
            result = check_export(step, models)
    else:
        result = check_export(load_python(folder / "depth_controller.py"), models)
    bound = tolerance(models, single)
    if not steady_state_gain and not result.max_abs_diff <= bound:
        raise ExportMismatchError(
            f"the exported {result.label} controller differs from simulate by "
            f"{result.max_abs_diff:.3g} rad (allowed: {bound:g} rad)"
        )
    return result


@dataclass(frozen=True)
class ClosedLoop:
    """The exported controller flown against the design's truth plant.

    Attributes
    ----------
    x : ndarray, shape (n, 4)
        The true state [z, θ, q, δ_act] at each sample.
    delta_cmd : ndarray, shape (n,)
        The exported controller's commands.
    """

    x: np.ndarray
    delta_cmd: np.ndarray


def closed_loop(controller: ExportedStep, models: LoopModels) -> ClosedLoop:
    """Fly ``controller`` against ``models``'s truth plant over its scenario.

    The plant, its noise (the seed's draws) and the sensor faults are those of
    :func:`~depth_design.simulation.loop.simulate`, steps 1 and 4; the exported
    controller stands for its steps 2, 3 and 5 (written again here because
    ``simulate`` runs filterpy's filter, which the exported controller replaces).
    """
    config = models.config
    truth, signals, n = models.plant, models.signals, config.n_steps
    v, w = draw_noise(config.sensor, config.scenario)
    plan = fault_plan(config.faults, config.scenario, config.sensor.seed)
    x = truth.initial_state(np.array(config.scenario.x0, dtype=float))
    last: np.ndarray | None = None
    X = np.empty((n, 4))
    CMD = np.empty(n)
    controller.init()
    for k in range(n):
        X[k] = truth.design_state(x)
        y = plan.measure(k, truth.measure(x) + v[k], last)
        valid = np.isfinite(y)
        if np.all(valid):
            last = y
        CMD[k] = d = controller.step(float(signals.z_ref[k]), y, valid)
        if not math.isfinite(d):
            raise ConfigError(f"the exported controller's command is not finite at step {k}")
        x = truth.perturb(truth.step(signals.t[k], x, d, signals.w_z[k]), w[k])
    return ClosedLoop(x=X, delta_cmd=CMD)
