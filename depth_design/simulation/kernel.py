"""The compiled closed loop: a block of steps of B runs and their metrics, parallel over runs.

:func:`run_block` is the step loop of :func:`~depth_design.simulation.batch.simulate_batch`
compiled with numba: for each run, each step of the block, in the reference
loop's order —

1. measure: ``y = C x + v`` (``C = [I 0]``, eq. 6);
2. filter update: ``x̂ = x̂⁻ + K r`` with the shared gain sequence's ``K``, or,
   under sensor faults, the reading under the run's plan
   (:func:`~depth_design.estimation.fault_filter.fault_reading`) and, when it is
   finite and passes the NIS gate (:func:`~depth_design.estimation.filter_step.nis_gate`),
   the update of the run's own covariance (Joseph form);
3. the structure's law on the fed-back signals, with its saturation and
   anti-windup: the law's step as its
   :meth:`~depth_design.control.base.ControlLaw.export_step` writes it, rendered as a
   module of numba's subset of Python (:func:`law_kernel`) and registered for the
   class of the runs' parameters;
4. plant: the truth plant's sample step (:func:`~depth_design.core.compiled.plant_step`:
   for the linear model ``x⁺ = A_d x + B_d δ_cmd + G_d w_z (+ w)``), which returns its
   state in the design model's states;
5. filter predict: ``x̂⁻ = F x̂ + B_f δ_cmd`` (and, under faults, ``P⁻ = F P Fᵀ + Q``);

The filter's arithmetic (steps 2 and 5) is written once, for this loop and for the
exported controller (:mod:`depth_design.control.filter_program`): rendered as a module
of numba's subset of Python for the filter's sizes (:func:`filter_kernel`), whose
functions the loop calls on the filter's state in place. The sizes, its states and
outputs, are the design model's (:data:`FILTER_STATES`, :data:`FILTER_OUTPUTS`, of its
measurement matrix), which the loop is compiled with as constants; a filter of other
sizes (a :class:`~depth_design.estimation.filter_model.FilterModel` of more states) has
the loop compiled with its own (:func:`compiled`), cached apart. A run's NEES is over
the :data:`NEES_STATES` states the truth plant's step returns, the filter's first.

Between 3 and 4 come the step's NIS and NEES and its part of every streamed
metric (:func:`~depth_design.simulation.streamed.accumulate_step`: the error
statistics, saturation, the windowed NIS test, the step figures), and the
trajectories when they are kept. Nothing of a step is stored unless asked.

The runs are split into chunks of :data:`CHUNK_RUNS` run in parallel
(``numba.prange``, on :func:`threads` threads); within a chunk the loop takes
one run at a time through the block's steps, so that its noise (runs first, as
each run's generator draws it) is read in order and its state stays in cache.
The helpers are inlined into the loop. The loop releases the GIL, so the
engine draws the next block's noise in another thread meanwhile.

Compilation happens on first use, for each structure (the law's parameter
class is part of the compiled signature), and is cached on disk: in
``$NUMBA_CACHE_DIR`` when it is set, else in this package's ``__pycache__``
(or, when that is not writable, the user's cache folder). numba keys its cache
on the source file of the compiled function only; the functions the loop calls
live in other modules (the fault filter, the truth plants), so the cache folder
is named after a hash of every such source file and of those the laws' steps and the
filter are rendered from (:func:`cache_key`): editing a law compiles anew instead of
loading stale code. numba caches only functions defined in files, so the laws' step
modules are written into that folder, each named after the hash of its source (its
parameter class, in the compiled signature, then names the step it was compiled
with); the compiled loop imports every step module of the folder before it loads
its cache, whose index names their classes. The filter's module is written into the
folder of its sizes, named after the hash of its source, too.

Examples
--------
>>> CHUNK_RUNS, len(cache_key())
(16, 16)
>>> cache_dir().name == f"numba-{cache_key()}" or "NUMBA_CACHE_DIR" in os.environ
True
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import inspect
import os
import sys
import threading
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import prange
from numba.extending import overload, register_jitable

from ..control import emitter, filter_program, program
from ..control.base import (
    LAW_STEPS,
    STEP_MODULE_PREFIX,
    BatchLaw,
    LawStep,
    law_step,
)
from ..control.registry import STRUCTURES
from ..core.compiled import COMPILED_HELPERS, PLANT_STEPS, plant_step
from ..estimation.fault_filter import fault_reading
from ..estimation.filter_model import DESIGN_STATES
from ..estimation.filter_step import nis_gate, state_nees
from ..estimation.runaxis import nees_cholesky
from ..model.faults import MISSING, REJECTED, UPDATED
from ..model.vehicle import measurement_matrix
from .streamed import accumulate_step

__all__ = [
    "CHUNK_RUNS",
    "FEEDBACK_CODES",
    "FILTER_OUTPUTS",
    "FILTER_STATES",
    "NEES_STATES",
    "StepScratch",
    "Trajectories",
    "cache_dir",
    "cache_key",
    "compiled",
    "filter_kernel",
    "law_kernel",
    "run_block",
    "threads",
    "use_threads",
]

#: ``[controller] feedback`` as the compiled loop reads it.
FEEDBACK_CODES = {"estimate": 0, "measurement": 1, "truth": 2}


#: Runs per chunk of the parallel loop. Fixed, so that the per-step sums over the runs
#: (summed chunk by chunk) do not depend on the number of threads.
CHUNK_RUNS = 16


#: The filter's states and outputs, those of the design model's measurement matrix
#: (:func:`~depth_design.model.vehicle.measurement_matrix`): numba compiles them into the
#: loop as constants, so that the filter's loops are unrolled as if written out.
FILTER_OUTPUTS, FILTER_STATES = measurement_matrix().shape

#: The states a run's NEES compares: the design model's, those the truth plant's step
#: returns, which are a filter's first states (its others are the filter's own; the NEES
#: is over the marginal covariance of these).
NEES_STATES = DESIGN_STATES


def _rendered(*args: Any) -> Any:
    raise RuntimeError("the filter's functions are rendered for the loop's sizes: see compiled")


#: The filter's functions as :func:`run_block` calls them, and its scratch row's length:
#: those of :func:`filter_kernel`'s module of the loop's sizes, which :func:`compiled` puts
#: into the loop's globals (these names stand for them in this file).
kf_given_gain_update = kf_innovation = kf_nis = kf_correction = _rendered
kf_predict_mean = kf_predict_covariance = _rendered
KF_SCRATCH = 0


class StepScratch(NamedTuple):
    """What one step of a run hands from one stage to the next (runs last), for a filter
    of ``n`` states and ``m`` outputs: the measurement ``Y`` (1, m, B), prior ``XP`` and
    posterior ``XH`` (1, n, B), NIS (1, B), posterior covariance under faults ``PP``
    (1, n, n, B) and fed-back measurement ``YF`` (1, m, B); the filter's sizes are
    those of these arrays."""

    Y: np.ndarray
    XP: np.ndarray
    XH: np.ndarray
    NIS: np.ndarray
    PP: np.ndarray
    YF: np.ndarray

    @classmethod
    def empty(cls, B: int, n: int = 4, m: int = 3) -> StepScratch:
        return cls(
            Y=np.zeros((1, m, B)), XP=np.zeros((1, n, B)), XH=np.zeros((1, n, B)),
            NIS=np.zeros((1, B)), PP=np.zeros((1, n, n, B)), YF=np.zeros((1, m, B)),
        )  # fmt: skip


class Trajectories(NamedTuple):
    """Every run's trajectories, as the compiled loop writes them (``(B, n, …)``), or
    zero-sized arrays when they are not kept: the one list of the arrays of
    :class:`~depth_design.simulation.batch_result.BatchTrajectories` (which documents
    them), as a ``NamedTuple``, the form numba compiles. ``status`` is the fault filter's
    (the loop leaves it as allocated)."""

    x: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    P_diag: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    nees: np.ndarray
    delta_cmd: np.ndarray
    u_unsat: np.ndarray
    saturated: np.ndarray
    status: np.ndarray

    @classmethod
    def empty(cls, B: int, n: int, nx: int = 4, ny: int = 3) -> Trajectories:
        """Room for ``n`` steps of ``B`` runs, the filter's ``nx`` states and ``ny`` outputs
        (the true state ``x`` has the design model's 4)."""
        return cls(
            x=np.empty((B, n, 4)), y=np.empty((B, n, ny)), x_hat=np.empty((B, n, nx)),
            P_diag=np.empty((B, n, nx)), innovation=np.empty((B, n, ny)),
            nis=np.empty((B, n)), nees=np.empty((B, n)), delta_cmd=np.empty((B, n)),
            u_unsat=np.empty((B, n)), saturated=np.empty((B, n), dtype=np.bool_),
            status=np.zeros((B, n), dtype=np.int8),
        )  # fmt: skip


def run_block(
    k0: int, T: int, law: Any, S: np.ndarray, x: np.ndarray, xp: np.ndarray, V: np.ndarray,
    vs: np.ndarray, W: np.ndarray, ws: np.ndarray, zref: np.ndarray, wz: np.ndarray,
    plant: Any, X: np.ndarray, pidx: np.ndarray, UK: np.ndarray, SI: np.ndarray, Pinv: np.ndarray,
    Pdiag: np.ndarray, FB: np.ndarray, midx: np.ndarray, feedback: int, faulty: bool,
    fs: Any, sc: StepScratch, acc: Any, traj: Trajectories, samples: np.ndarray,
    sample_slot: np.ndarray,
) -> None:  # fmt: skip
    """Steps ``k0 … k0+T−1`` of B runs, with their metrics (the source of the compiled loop).

    Parameters
    ----------
    k0, T : int
        First step and length of the block.
    law : NamedTuple
        The laws' parameters (:class:`~depth_design.control.base.BatchLaw`).
    S : ndarray, shape (n_state, B)
        The laws' state, advanced in place.
    x, xp : ndarray, shape (4, B) and (nx, B)
        True state and filter prior at ``k0``; left at ``k0 + T`` (the filter's state,
        updated and predicted in place).
    V, vs, W, ws : ndarray
        Measurement normals ``(B, T, 3)`` and their scale ``(3, B)``, process normals
        ``(B, T, 4)`` (``(B, 0, 4)`` without process noise) and theirs ``(4, B)``
        (:meth:`BatchNoise.block <depth_design.simulation.noise.BatchNoise.block>`).
    zref, wz : ndarray, shape (T,)
        Reference and vertical disturbance of the block's steps.
    plant : NamedTuple
        The distinct truth plants' parameters (a class registered with
        :func:`~depth_design.core.compiled.compiled_plant_step`); ``pidx`` (B,) each
        run's plant.
    X : ndarray, shape (n_plant_states, B)
        The truth plants' own states, advanced in place (for the linear plant, ``x``
        itself).
    UK, SI, Pinv, Pdiag : ndarray
        The distinct filter models' ``[I − K H, K]`` ``(T, M, nx, nx + ny)``, ``S⁻¹``
        ``(T, M, ny, ny)``, the inverse of the :data:`NEES_STATES` states' block of
        ``P⁺`` ``(T, M, 4, 4)`` and ``diag P⁺`` ``(T, M, nx)`` at each step (unused
        under faults, where each run's ``P`` is ``fs.P``, its posterior copied into
        ``sc.PP``); ``midx`` (B,) each run's model. The filter's states ``nx`` and
        outputs ``ny`` are :data:`FILTER_STATES` and :data:`FILTER_OUTPUTS`, or the
        sizes the loop was compiled for (:func:`compiled`).
    FB : ndarray, shape (n_models, nx, nx + 1)
        The filter models ``[F B_f]``.
    feedback : int
        :data:`FEEDBACK_CODES` of ``[controller] feedback``.
    faulty : bool
        Whether the runs go through their fault plans (``fs``) with their own covariances.
    fs : FaultState
        The plans and filters under faults (:meth:`FaultyFilters.kernel_state
        <depth_design.estimation.fault_filter.FaultyFilters.kernel_state>`).
    sc : StepScratch
        One step's hand-over arrays.
    acc : Accumulators
        The streamed metrics (:class:`~depth_design.simulation.streamed.Accumulators`).
    traj : Trajectories
        Where the trajectories go, when kept (else zero-sized).
    samples, sample_slot : ndarray
        The true depth kept every few steps, ``(B, n_samples)``, and each step's column
        of it (−1: not kept).
    """
    B = x.shape[1]
    nchunks = (B + CHUNK_RUNS - 1) // CHUNK_RUNS
    has_w = W.shape[1] > 0
    keep = traj.x.shape[0] > 0
    # every array written, as a local: numba's parallel loop does not store through the
    # fields of a tuple (the helpers called in it take them apart, for the same reason)
    Y, XP, XH, NIS, PP, YF = sc.Y, sc.XP, sc.XH, sc.NIS, sc.PP, sc.YF
    rej, reacq, fstatus, nonfin, last, has_last, held, Pf = (
        fs.rejections, fs.reacquired, fs.status, fs.nonfinite, fs.last, fs.has_last, fs.held,
        fs.P,
    )  # fmt: skip
    aF, aI, parts, wtot, wcnt, sf, si = (
        acc.F, acc.I, acc.parts, acc.win_total, acc.win_counts, acc.step_f, acc.step_i,
    )  # fmt: skip
    nx, ny = FILTER_STATES, FILTER_OUTPUTS  # constants of the compiled loop
    work = np.empty((B, KF_SCRATCH))  # the filter's scratch, per run
    Rf, Qf, gate, max_rej = fs.r, fs.q, fs.gate, fs.max_rejections
    tx, ty, txh, tpd, tin = traj.x, traj.y, traj.x_hat, traj.P_diag, traj.innovation
    tnis, tnees, td, tu, tsat = traj.nis, traj.nees, traj.delta_cmd, traj.u_unsat, traj.saturated
    for c in prange(nchunks):
        b0 = c * CHUNK_RUNS
        b1 = min(B, b0 + CHUNK_RUNS)
        for b in range(b0, b1):
            p, mi = pidx[b], midx[b]
            for j in range(T):
                k = k0 + j
                x0, x1, x2, x3 = x[0, b], x[1, b], x[2, b], x[3, b]
                for i in range(nx):
                    XP[0, i, b] = xp[i, b]
                # 1. measure
                for i in range(ny):
                    Y[0, i, b] = x[i, b] + V[b, j, i] * vs[i, b]
                # 2. filter update: the filter's state xp, P in place
                if faulty:
                    finite = fault_reading(
                        fs, nonfin, last, has_last, held, k, 0, b, Y, YF, ny
                    )  # fmt: skip
                    nis = np.nan
                    if finite:
                        kf_innovation(xp, Y, Pf, Rf, work, b)
                        nis = kf_nis(work, b)
                    rejected = nis_gate(nis, finite, gate, max_rej, rej, reacq, k, b)
                    if finite and not rejected:
                        kf_correction(xp, Pf, Rf, work, b)
                    status = MISSING if not finite else (REJECTED if rejected else UPDATED)
                    fstatus[k, b] = status
                    NIS[0, b] = nis
                    for i in range(nx):
                        for i2 in range(nx):
                            PP[0, i, i2, b] = Pf[i, i2, b]
                else:
                    nis = kf_given_gain_update(xp, Y, UK, SI, j, mi, work, b)
                    status = UPDATED
                for i in range(nx):
                    XH[0, i, b] = xp[i, b]
                h0, h1, h2, h3 = XH[0, 0, b], XH[0, 1, b], XH[0, 2, b], XH[0, 3, b]
                # 3. the law on the fed-back signals
                if feedback == 0:
                    f0, f1, f2 = h0, h1, h2
                elif feedback == 1:
                    if faulty:
                        f0, f1, f2 = YF[0, 0, b], YF[0, 1, b], YF[0, 2, b]
                    else:
                        f0, f1, f2 = Y[0, 0, b], Y[0, 1, b], Y[0, 2, b]
                else:
                    f0, f1, f2 = x0, x1, x2
                f3 = x3 if feedback == 2 else h3
                u, d, sat = law_step(law, S, b, zref[j], f0, f1, f2, f3)
                # the step's NEES and metrics
                if faulty:  # over the first 4 states' block of the run's P⁺
                    nees = nees_cholesky(PP, 0, b, x0 - h0, x1 - h1, x2 - h2, x3 - h3)
                else:
                    nees = state_nees(Pinv, j, mi, x, XH, 0, b, NEES_STATES)
                accumulate_step(
                    aF, aI, parts, wtot, wcnt, sf, si, acc, k, b, c, zref[j], x0, x1, x2, h0,
                    h1, h2, d, sat, nis, status, nees,
                )  # fmt: skip
                slot = sample_slot[k]
                if slot >= 0:
                    samples[b, slot] = x0
                if keep:
                    for i in range(4):
                        tx[b, k, i] = x[i, b]
                    for i in range(nx):
                        txh[b, k, i] = XH[0, i, b]
                        if faulty:
                            tpd[b, k, i] = PP[0, i, i, b]
                        else:
                            tpd[b, k, i] = Pdiag[j, mi, i]
                    for i in range(ny):
                        ty[b, k, i] = Y[0, i, b]
                        if faulty and status == MISSING:
                            tin[b, k, i] = np.nan
                        else:
                            tin[b, k, i] = Y[0, i, b] - XP[0, i, b]
                    tnis[b, k] = nis
                    tnees[b, k] = nees
                    td[b, k] = d
                    tu[b, k] = u
                    tsat[b, k] = sat
                # 4. plant
                if has_w:
                    w0, w1 = W[b, j, 0] * ws[0, b], W[b, j, 1] * ws[1, b]
                    w2, w3 = W[b, j, 2] * ws[2, b], W[b, j, 3] * ws[3, b]
                else:
                    w0 = w1 = w2 = w3 = 0.0
                n0, n1, n2, n3 = plant_step(plant, X, b, p, d, wz[j], w0, w1, w2, w3)
                x[0, b], x[1, b], x[2, b], x[3, b] = n0, n1, n2, n3
                # 5. filter predict
                if faulty:
                    kf_predict_covariance(Pf, FB, Qf, mi, work, b)
                kf_predict_mean(xp, FB, mi, d, work, b)


def _sources() -> list[Path]:
    """The source files of the compiled loop and of everything it calls, and those the
    laws' steps are rendered from: the program and its renderer, and the modules of every
    registered structure and of its bases in this package."""
    fns: list[Callable[..., Any]] = [run_block, *COMPILED_HELPERS, *PLANT_STEPS.values()]
    files = {Path(inspect.getsourcefile(fn) or "") for fn in fns}
    files.add(Path(__file__))
    for module in (program, emitter, filter_program):  # the laws' and the filter's renderers
        files.add(Path(inspect.getsourcefile(module) or ""))
    for structure in STRUCTURES.values():
        for cls in type(structure).__mro__:
            if cls.__module__.split(".")[0] == __name__.split(".")[0] or cls is type(structure):
                files.add(Path(inspect.getsourcefile(cls) or ""))
    return sorted(f for f in files if f.is_file())


#: :func:`cache_key` of each set of source files, hashed once a process (the code a process
#: runs is the code it imported; only a structure registered since adds files).
_KEYS: dict[tuple[tuple[Path, ...], int, int], str] = {}


def cache_key(nx: int = FILTER_STATES, ny: int = FILTER_OUTPUTS) -> str:
    """A hash of the source files of the compiled loop and of every function it calls, and
    of the filter's sizes it is compiled for."""
    files = tuple(_sources())
    key = _KEYS.get((files, nx, ny))
    if key is None:
        h = hashlib.sha256()
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        h.update(f"filter {nx} x {ny}, NEES {NEES_STATES}".encode())  # compiled as constants
        key = _KEYS[files, nx, ny] = h.hexdigest()[:16]
    return key


def cache_dir(nx: int = FILTER_STATES, ny: int = FILTER_OUTPUTS) -> Path:
    """Where the compiled loop is cached (see the module's notes); the loop compiled for a
    filter of other sizes than the design model's, in a folder of its own inside it."""
    key = f"numba-{cache_key()}"
    env = os.environ.get("NUMBA_CACHE_DIR")
    sized = "" if (nx, ny) == (FILTER_STATES, FILTER_OUTPUTS) else f"filter-{cache_key(nx, ny)}"
    if env:
        return Path(env) / f"depth_design-{key}" / sized
    here = Path(__file__).resolve().parent / "__pycache__"
    try:
        here.mkdir(exist_ok=True)
        if os.access(here, os.W_OK):
            return here / key / sized
    except OSError:
        pass
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "depth_design" / key / sized


_lock = threading.Lock()
_compiled: dict[str, Callable[..., None]] = {}
_registered: set[int] = set()
_typed: set[type] = set()


def _law_step_typer(cls: type, step: Callable[..., Any]) -> Callable[..., Any]:
    """numba's typing of :func:`~depth_design.control.base.law_step` for laws of ``cls``."""

    def typer(
        law: Any, S: Any, b: Any, z_ref: Any, z: Any, theta: Any, q: Any, delta_act: Any
    ) -> Any:
        if getattr(law, "instance_class", None) is not cls:
            return None

        def impl(
            law: Any, S: Any, b: Any, z_ref: Any, z: Any, theta: Any, q: Any, delta_act: Any
        ) -> Any:
            return step(law, S, b, z_ref, z, theta, q, delta_act)

        return impl

    return typer


def _plant_step_typer(cls: type, step: Callable[..., Any]) -> Callable[..., Any]:
    """numba's typing of :func:`~depth_design.core.compiled.plant_step` for plants of
    ``cls``."""

    def typer(
        plant: Any, X: Any, b: Any, p: Any, d: Any, wz: Any, w0: Any, w1: Any, w2: Any,
        w3: Any,
    ) -> Any:  # fmt: skip
        if getattr(plant, "instance_class", None) is not cls:
            return None

        def impl(
            plant: Any, X: Any, b: Any, p: Any, d: Any, wz: Any, w0: Any, w1: Any, w2: Any,
            w3: Any,
        ) -> Any:  # fmt: skip
            return step(plant, X, b, p, d, wz, w0, w1, w2, w3)

        return impl

    return typer


def _register() -> None:
    """Make every marked helper, law step and plant step callable from compiled code
    (once each)."""
    for fn in [*COMPILED_HELPERS, *LAW_STEPS.values()]:
        if id(fn) not in _registered:
            register_jitable(inline="always")(fn)
            _registered.add(id(fn))
    for cls, step in LAW_STEPS.items():
        if cls not in _typed:
            overload(law_step)(_law_step_typer(cls, step))
            _typed.add(cls)
    for cls, pstep in PLANT_STEPS.items():
        if cls not in _typed:
            overload(plant_step)(_plant_step_typer(cls, pstep))
            _typed.add(cls)


class _StepModules(importlib.abc.MetaPathFinder):
    """Finds the step modules of :func:`cache_dir` by name: the cache's index names their
    parameter classes (those of every structure compiled into it, by any process), and
    reading it imports them."""

    def find_spec(
        self, fullname: str, path: Any = None, target: Any = None
    ) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith(STEP_MODULE_PREFIX) or "." in fullname:
            return None
        file = cache_dir() / f"{fullname}.py"
        if not file.is_file():
            return None
        return importlib.util.spec_from_file_location(fullname, file)


def law_kernel(law: BatchLaw) -> tuple[Any, LawStep]:
    """The runs' parameters and the step of ``law``, its step module written into
    :func:`cache_dir` (:meth:`BatchLaw.load <depth_design.control.base.BatchLaw.load>`).

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.config import Config
    >>> from depth_design.system import build_models
    >>> models = build_models(Config())
    >>> c = models.config.controller
    >>> gains = np.array([[c.kp, c.ki, c.kd, c.u_limit]])
    >>> law = models.structure.batch_law([models.law], gains, np.zeros((4, 4, 1)),
    ...                                  np.zeros((4, 1)))
    >>> params, step = law_kernel(law)
    >>> type(params).__module__.startswith("depth_design_step_"), params.KP.shape
    (True, (1,))
    >>> Path(step.__code__.co_filename).parent == cache_dir()
    True
    """
    with _lock:
        return law.load(cache_dir())


_filters: dict[tuple[int, int], types.ModuleType] = {}


def _filter_module(nx: int, ny: int) -> types.ModuleType:
    mod = _filters.get((nx, ny))
    if mod is not None:
        return mod
    source = filter_program.kernel_filter_source(nx, ny)
    name = f"depth_design_filter_{hashlib.sha256(source.encode()).hexdigest()[:16]}"
    path = cache_dir(nx, ny)
    path.mkdir(parents=True, exist_ok=True)
    file = path / f"{name}.py"
    if not file.is_file() or file.read_text(encoding="utf-8") != source:
        part = path / f"{name}.{os.getpid()}.{threading.get_ident()}.tmp"
        part.write_text(source, encoding="utf-8")
        os.replace(part, file)  # whole, for the processes that read it meanwhile
    spec = importlib.util.spec_from_file_location(name, file)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sys.modules[name] = mod
    for fn in filter_program.KERNEL_FILTER_FUNCTIONS:
        register_jitable(inline="always")(getattr(mod, fn))
    _filters[nx, ny] = mod
    return mod


def filter_kernel(nx: int = FILTER_STATES, ny: int = FILTER_OUTPUTS) -> types.ModuleType:
    """The batch engine's Kalman filter of ``nx`` states and ``ny`` readings: the module
    :func:`~depth_design.control.filter_program.kernel_filter_source` renders (the
    filter written once for the engine and the export), written into :func:`cache_dir` of
    those sizes and imported from there. Its functions are plain Python, which the
    compiled loop inlines.

    Examples
    --------
    >>> kf = filter_kernel()
    >>> kf.SCRATCH, Path(kf.__file__).parent == cache_dir()
    (97, True)
    """
    with _lock:
        return _filter_module(nx, ny)


def _sized(nx: int, ny: int) -> Callable[..., None]:
    """:func:`run_block` with the filter's sizes ``nx``, ``ny`` as its constants and the
    filter's functions of those sizes (its code, reading :data:`FILTER_STATES`,
    :data:`FILTER_OUTPUTS` and the ``kf_`` functions from other globals)."""
    kf = _filter_module(nx, ny)
    scope = {**run_block.__globals__, "FILTER_STATES": nx, "FILTER_OUTPUTS": ny,
             "KF_SCRATCH": kf.SCRATCH}  # fmt: skip
    scope.update({f"kf_{fn}": getattr(kf, fn) for fn in filter_program.KERNEL_FILTER_FUNCTIONS})
    fn = types.FunctionType(run_block.__code__, scope, run_block.__name__)
    fn.__qualname__, fn.__doc__ = run_block.__qualname__, run_block.__doc__
    return fn


def compiled(nx: int = FILTER_STATES, ny: int = FILTER_OUTPUTS) -> Callable[..., None]:
    """:func:`run_block` compiled (numba, parallel, cached on disk; built on first use) for
    a filter of ``nx`` states and ``ny`` outputs (default: the design model's, of its
    measurement matrix), which numba compiles in as constants: each size is a loop of its
    own, cached in :func:`cache_dir` of those sizes."""
    with _lock:
        if not any(isinstance(f, _StepModules) for f in sys.meta_path):
            sys.meta_path.append(_StepModules())
        _register()  # a structure registered since is typed too
        name = f"run_block {nx} x {ny}"
        fn = _compiled.get(name)
        if fn is not None:
            return fn
        path = cache_dir(nx, ny)
        path.mkdir(parents=True, exist_ok=True)
        config: Any = numba.config
        saved = config.CACHE_DIR
        config.CACHE_DIR = str(path)  # read once, when the dispatcher is made
        try:
            fn = numba.njit(cache=True, parallel=True, nogil=True)(_sized(nx, ny))
        finally:
            config.CACHE_DIR = saved
        _compiled[name] = fn
        return fn


def threads() -> int:
    """The threads the compiled loop may run on (numba's: the cores, or ``NUMBA_NUM_THREADS``)."""
    config: Any = numba.config
    return int(config.NUMBA_NUM_THREADS)


def use_threads(runs: int) -> None:
    """Run this thread's next calls of the compiled loop on as many threads as ``runs`` runs
    fill (one per chunk of :data:`CHUNK_RUNS`, at most :func:`threads`): a thread without
    runs would still have to join the loop's end, which on a busy machine waits for it
    to be scheduled."""
    chunks = max(1, -(-runs // CHUNK_RUNS))
    numba.set_num_threads(min(threads(), chunks))
