"""What every control structure provides, and the blocks they share.

A control structure — the paper's PID, the cascade, the LQI — is one module of
:mod:`depth_design.control` holding a :class:`ControlStructure`, listed in
:mod:`.registry`. The structure provides everything about itself:

* its parameters: the config sections it owns (:attr:`ControlStructure.sections`,
  frozen dataclasses validated at construction, one TOML section each);
* its **law**, built once per design from those parameters and the design's
  models (:meth:`ControlStructure.build` → :class:`ControlLaw`): the saturated
  controller as a python-control block for the reference loop, its linear part
  as a state space for the loop analysis, and the continuous law it samples;
* its **step**, written once (:meth:`ControlLaw.export_step`, with a
  :class:`StepWriter`): the exported controller renders it as C and Python, and the
  batch engine as its compiled step (:meth:`ControlStructure.batch_law` →
  :class:`BatchLaw`, whose constants are each run's), the same arithmetic run by run,
  compiled with numba by the engine;
* its **tuner search space** (:meth:`ControlStructure.search_space`) and how a
  searched vector is written into a design (:meth:`ControlStructure.apply`).

Adding a structure is one new module with a subclass of :class:`ControlStructure`
and one line in :mod:`.registry`; the configuration, both engines, the loop
analysis, the tuner and the report find it there.

Every law's linear part takes :data:`CONTROL_LAW_INPUTS` (or
:data:`STATE_LAW_INPUTS` when it also feeds back the actuator angle, which no
sensor measures) and gives the command ``u`` before saturation.

Examples
--------
>>> sat = saturation_block(0.3, 0.1)
>>> float(sat.output(0.0, [], [1.0])[0]), float(sat.output(0.0, [], [-0.1])[0])
(0.3, -0.1)
>>> space = SearchSpace("pid", ("log10:controller.kp",), (-3.0,), (0.0,))
>>> space.values([-1.0])
{'controller.kp': 0.1}
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from ..core.errors import ConfigError
from ..core.validation import InstanceOf, Interval, checked
from ..model.discretization import DiscreteModel
from ..model.vehicle import Vehicle
from .program import KERNEL_INPUTS, Expr, LawProgram, kernel_source, lift

if TYPE_CHECKING:
    import control as ct

__all__ = [
    "CONTROL_LAW_INPUTS",
    "FEEDBACKS",
    "LAW_STEPS",
    "STATE_LAW_INPUTS",
    "STEP_MODULE_PREFIX",
    "BatchLaw",
    "ControlLaw",
    "ControlStructure",
    "LawContext",
    "LawSignals",
    "SearchSpace",
    "StepWriter",
    "batch_law_of",
    "compiled_step",
    "initial_state",
    "law_step",
    "laws_of",
    "relabel",
    "saturation_block",
    "written_step",
]

#: Inputs of every control law's linear part: the reference and the fed-back signals.
CONTROL_LAW_INPUTS = ["z_ref", "z", "theta", "q"]
#: Inputs of a law that also feeds back the actuator angle (the LQI): the filter's estimate.
STATE_LAW_INPUTS = [*CONTROL_LAW_INPUTS, "delta_act"]
#: What the law is fed (``[controller] feedback``).
FEEDBACKS = ("estimate", "measurement", "truth")

_POSITIVE = Interval(0.0, None, "neither")


@checked(u_limit=_POSITIVE, ts=_POSITIVE, name=InstanceOf(str, "a str"))
def saturation_block(u_limit: float, ts: float, name: str = "saturation") -> ct.NonlinearIOSystem:
    """Static saturation ``clip(u, −u_limit, u_limit)`` as a discrete nonlinear I/O system."""
    import control as ct

    def out(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
        return np.clip(u, -u_limit, u_limit)

    return ct.nlsys(None, out, inputs=["u"], outputs=["delta_cmd"], dt=ts, name=name)


@checked(controller=InstanceOf("control.InputOutputSystem", "a control.InputOutputSystem"))
def initial_state(controller: ct.InputOutputSystem) -> np.ndarray:
    """A controller's state at k = 0: all zero (for the PID: ``I_{−1} = 0``, not yet primed)."""
    return np.zeros(controller.nstates)


def relabel(
    sys: ct.StateSpace,
    *,
    inputs: list[str],
    outputs: list[str],
    states: list[str] | None = None,
    name: str,
    dt: float | None = None,
) -> ct.StateSpace:
    """``sys``'s matrices as a new state space with these signal names (python-control's
    ``interconnect`` and ``series`` name their results' signals after the blocks)."""
    import control as ct

    return ct.ss(
        sys.A, sys.B, sys.C, sys.D, dt=sys.dt if dt is None else dt, inputs=inputs,
        outputs=outputs, states=list(sys.state_labels) if states is None else states, name=name,
    )  # fmt: skip


@dataclass(frozen=True)
class LawContext:
    """What a design's control law is built from (by :func:`depth_design.system.build_models`).

    Attributes
    ----------
    ts : float
        Sampling time [s].
    u_limit : float
        The rudder command's limit [rad].
    vehicle : Vehicle
        The design's vehicle coefficients (the reference model's speed).
    filter_model : DiscreteModel
        The filter's discrete model: the model-based laws are designed on it and
        the shaped reference flies a copy of it.
    sections : mapping of str to parameter section
        The design's parameter sections by name (``"controller"``, and the
        structure's own, e.g. ``"cascade"``, ``"reference"``).
    previous : ControlLaw or None
        The law of a design built just before (a tuner's other candidate): a
        structure may take from it the parts whose inputs are the same, instead of
        computing them again.
    """

    ts: float
    u_limit: float
    vehicle: Vehicle
    filter_model: DiscreteModel
    sections: Mapping[str, Any]
    previous: ControlLaw | None = None


class StepWriter(Protocol):
    """What a law writes its step with, for the exported controller (:mod:`depth_design.export`).

    A law's :meth:`ControlLaw.export_step` is written once, with these calls, and the
    exporter renders it in each target language (C, Python). The values it handles are
    expressions: they support ``+ − * /`` and unary minus with one another and with
    Python floats, in Python's order of evaluation (left to right), which the
    renderings keep with full parentheses, so that the exported step does the
    reference loop's floating-point operations in the same order.
    """

    def const(self, name: str, value: float, unit: str, doc: str) -> Any:
        """A named constant of the design (upper case); the same name twice must be the same
        value."""

    def matrix(self, name: str, value: np.ndarray, unit: str, doc: str) -> Any:
        """A named constant vector or matrix; ``m[i]`` / ``m[i][j]`` are its elements."""

    def state(self, name: str, unit: str, doc: str) -> Any:
        """A state of the law (lower case, zero at ``init``): its value at the step's start."""

    def let(self, name: str, value: Any) -> Any:
        """A named intermediate value of the step (computed once, in this order)."""

    def update(self, name: str, value: Any) -> None:
        """The state ``name``'s value at the next step (every update is applied after the
        step's values are computed, as a python-control ``dynamics`` call is)."""

    def clip(self, value: Any, limit: Any) -> Any:
        """``min(max(value, −limit), limit)``."""

    def select(self, condition: Any, if_true: Any, if_false: Any) -> Any:
        """``if_true`` where ``condition`` holds, else ``if_false``."""

    def ne(self, a: Any, b: Any) -> Any:
        """The condition ``a ≠ b``."""

    def or_(self, a: Any, b: Any) -> Any:
        """The condition ``a or b``."""


@dataclass(frozen=True)
class LawSignals:
    """The inputs of a law's exported step: the reference and the fed-back signals
    (expressions of a :class:`StepWriter`; ``delta_act`` is the filter's estimate)."""

    z_ref: Any
    z: Any
    theta: Any
    q: Any
    delta_act: Any


class ControlLaw(ABC):
    """One design's control law, built once (:meth:`ControlStructure.build`).

    Attributes
    ----------
    structure : str
        The structure's name.
    inputs : list of str
        Inputs of :meth:`law_ss`: :data:`CONTROL_LAW_INPUTS` or :data:`STATE_LAW_INPUTS`.
    ts : float
        Sampling time [s].
    u_limit : float
        The command limit [rad].
    """

    structure: str
    inputs: list[str]
    ts: float
    u_limit: float

    @abstractmethod
    def controller(self) -> ct.InputOutputSystem:
        """The saturated controller as the reference loop runs it: inputs among
        :data:`STATE_LAW_INPUTS`, outputs ``delta_cmd`` (saturated) and ``u`` (before),
        all states zero at k = 0."""

    @abstractmethod
    def law_ss(self) -> ct.StateSpace:
        """The linear part (no limit active) as a discrete state space from :attr:`inputs`
        to ``u``."""

    @abstractmethod
    def continuous_loop(self, plant: ct.StateSpace, depth: ct.TransferFunction) -> ct.LTI:
        """The continuous loop ``L(s)`` of the law the discrete one samples, on the
        continuous ``plant`` (:func:`~depth_design.model.vehicle.vehicle_ss`) or its depth
        transfer function ``depth`` (:func:`~depth_design.model.vehicle.depth_tf`)."""

    def validate(self) -> None:  # noqa: B027 - an optional hook: most laws always run
        """Raise :class:`~depth_design.core.errors.ConfigError` when the law cannot run as
        the reference loop runs it (checked before a candidate is analysed or flown)."""

    def error_law(self) -> tuple[ct.TransferFunction, ct.StateSpace] | None:
        """For a law on the depth error alone: ``C(s)`` as a transfer function and ``C(z)``
        (from ``z_ref`` to ``u``) as it runs; ``None`` for any other law."""
        return None

    def held_integral_ss(self) -> ct.StateSpace | None:
        """The linear part with the integral held, the loop the saturation sees in a limit
        cycle under conditional integration (the describing-function analysis); ``None``
        when the law has no such form (its linear part is then taken as it is)."""
        return None

    def export_step(self, w: StepWriter, signals: LawSignals) -> tuple[Any, Any]:
        """Write the law's step, as its :meth:`controller` runs it, with the writer ``w``
        (:class:`StepWriter`): the one definition of the step, from which the exported
        controller (C, Python, JSON) and the batch engine's compiled step are rendered.

        Returns the command before saturation ``u`` and the saturated ``delta_cmd``; the
        step declares its constants and states and gives every state's next value.
        A structure that does not write one can be neither exported nor flown by the
        batch engine (this default says so).
        """
        raise ConfigError(
            f"controller.structure {self.structure!r} has no exported step; the structures "
            "that can be exported write ControlLaw.export_step"
        )

    @abstractmethod
    def summary(self) -> str:
        """One line naming the design's parameters, for tables and warnings."""

    @abstractmethod
    def sentence(self) -> str:
        """The parameters as a warning states them."""

    @abstractmethod
    def heading(self) -> str:
        """The design in a few words, as a report's subtitle shows it."""

    @abstractmethod
    def parameters(self) -> dict[str, Any]:
        """The design's parameters by name (what ``tune --json`` prints under ``gains``)."""


@dataclass(frozen=True)
class BatchLaw:
    """The laws of B runs as the compiled batch engine steps them: one step, written by
    the laws' :meth:`ControlLaw.export_step`, and its constants for every run.

    The engine (:mod:`depth_design.simulation.kernel`) renders ``program`` as a step in
    numba's subset of Python (:func:`~.program.kernel_source`, loaded by :meth:`load`)
    and calls it for run ``b`` at every step: it reads the run's constants and reads
    and writes the run's column of ``state``.

    Attributes
    ----------
    structure : str
        The structure's name (the name of the step's parameter class).
    program : LawProgram
        The step, as the first run's law wrote it (every run's law writes the same
        operations; only the constants differ).
    u, delta_cmd : Expr
        The command before saturation and the saturated one, as the step computes them.
    constants : dict of str to ndarray
        Each of ``program``'s constants for every run, the runs on the last axis
        (``(B,)``, ``(n, B)``, ``(n, m, B)``), in the order they were declared.
    state : ndarray, shape (n_state, B)
        The laws' state at step 0 (float64 zeros, a row per state of ``program``; the
        engine steps a copy of it).
    """

    structure: str
    program: LawProgram
    u: Expr
    delta_cmd: Expr
    constants: dict[str, np.ndarray]
    state: np.ndarray

    @property
    def source(self) -> str:
        """The Python source of the step's module (:func:`~.program.kernel_source`)."""
        return kernel_source(self.program, self.u, self.delta_cmd, self.class_name)

    @property
    def class_name(self) -> str:
        """The name of the step's parameter class: ``PidKernelParams`` for ``"pid"``."""
        words = re.split(r"[^A-Za-z0-9]+", self.structure)
        return "".join(w[:1].upper() + w[1:] for w in words if w) + "KernelParams"

    def load(self, folder: Path) -> tuple[Any, LawStep]:
        """The runs' parameters and the step function, from the step's module.

        The module (:attr:`source`) is written into ``folder`` as
        ``depth_design_step_<hash>.py``, the hash that of its source, and imported once
        per process; its step is registered for its parameter class with
        :func:`compiled_step`. Its parameters are :attr:`constants` as an instance of
        that class.

        Examples
        --------
        >>> import tempfile
        >>> from depth_design.config import Config
        >>> from depth_design.system import build_models
        >>> models = build_models(Config())
        >>> law = models.structure.batch_law([models.law], np.array([[1.0, 0.5, 0.0, 0.3]]),
        ...                                  np.zeros((4, 4, 1)), np.zeros((4, 1)))
        >>> params, step = law.load(Path(tempfile.mkdtemp()))
        >>> type(params).__name__, params._fields
        ('PidKernelParams', ('KP', 'KI', 'KD', 'TS', 'U_LIMIT'))
        >>> u, d, sat = step(params, law.state, 0, 1.0, 0.0, 0.0, 0.0, 0.0)
        >>> float(u), float(d), bool(sat)  # u = 1·1 + 0.5·(0 + 1·ts): clipped at 0.3
        (1.01, 0.3, True)
        """
        module = _load_step_module(self.source, folder)
        cls = getattr(module, self.class_name)
        return cls(**self.constants), LAW_STEPS[cls]


#: A compiled law step: ``(params, state, b, z_ref, z, theta, q, delta_act) -> (u, d, sat)``.
LawStep = Callable[..., tuple[float, float, bool]]
#: Step function of each law parameter class (:func:`compiled_step`).
LAW_STEPS: dict[type, LawStep] = {}
#: The prefix of the step modules' names (and files) :meth:`BatchLaw.load` writes.
STEP_MODULE_PREFIX = "depth_design_step_"


def law_step(
    law: Any, S: np.ndarray, b: int, z_ref: float, z: float, theta: float, q: float,
    delta_act: float,
) -> tuple[float, float, bool]:  # fmt: skip
    """The compiled engine's call of a law's step: the step registered for ``type(law)``.

    In compiled code numba resolves the call by the class of ``law``; called from
    Python it looks the step up in :data:`LAW_STEPS`, where :func:`compiled_step`
    registered it (:meth:`BatchLaw.load` shows a design's step called).

    Examples
    --------
    A proportional law on the depth error, its step registered for its parameters:

    >>> from typing import NamedTuple
    >>> class GainParams(NamedTuple):
    ...     K: float
    >>> @compiled_step(GainParams)
    ... def gain_step(law, S, b, z_ref, z, theta, q, delta_act):
    ...     u = law.K * (z_ref - z)
    ...     return u, u, False
    >>> law_step(GainParams(2.0), np.zeros((0, 1)), 0, 1.0, 0.25, 0.0, 0.0, 0.0)
    (1.5, 1.5, False)
    >>> del LAW_STEPS[GainParams]  # the registry as it was: the engine compiles what it holds
    """
    return LAW_STEPS[type(law)](law, S, b, z_ref, z, theta, q, delta_act)


def compiled_step(params_class: type) -> Callable[[LawStep], LawStep]:
    """Register the decorated function as the compiled step of the laws whose parameters
    are ``params_class`` instances.

    The function, ``step(params, state, b, z_ref, z, theta, q, delta_act) -> (u, d,
    sat)``, is written in the subset of Python that numba compiles (the modules
    :func:`~.program.kernel_source` renders are): for run ``b`` it takes the reference
    and the fed-back signals (``delta_act`` is the estimate's actuator angle, or the
    true one with ``feedback = "truth"``), advances ``state[:, b]`` and returns the
    command before saturation ``u``, the saturated command ``d`` and whether it clipped
    ``sat``. It stays a plain function here (this module does not import numba); the
    batch engine compiles it when it first runs a batch of that structure.
    """

    def register(fn: LawStep) -> LawStep:
        LAW_STEPS[params_class] = fn
        return fn

    return register


def _load_step_module(source: str, folder: Path) -> ModuleType:
    """The module of a law's step (``source``, from :func:`~.program.kernel_source`),
    written into ``folder`` (unless it is there already) and imported once per process
    under the name ``depth_design_step_<hash of source>``; its step registered for its
    parameter class (:func:`compiled_step`).

    The file is written whole or not at all (a temporary file renamed), so that
    processes sharing the folder never read half of it.
    """
    name = STEP_MODULE_PREFIX + hashlib.sha256(source.encode()).hexdigest()[:16]
    module = sys.modules.get(name)
    if module is None:
        path = Path(folder) / f"{name}.py"
        if not (path.is_file() and path.read_text() == source):
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{name}.{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot import the law step module {str(path)!r}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    # its parameter class: registered here too when the module was imported by name
    # (the batch engine's cache names the classes of the steps compiled into it)
    for value in vars(module).values():
        if isinstance(value, type) and value.__module__ == name:
            compiled_step(value)(module.step)
    return module


@checked(law=InstanceOf(ControlLaw, "a ControlLaw"))
def written_step(law: ControlLaw) -> tuple[LawProgram, Expr, Expr]:
    """``law``'s step as its :meth:`ControlLaw.export_step` writes it, on the inputs the
    batch engine passes (:data:`~.program.KERNEL_INPUTS`): the program, ``u`` and
    ``delta_cmd``.

    Examples
    --------
    >>> from depth_design.config import Config
    >>> from depth_design.system import build_models
    >>> program, u, d = written_step(build_models(Config()).law)
    >>> list(program.states), list(program.constants)
    (['pid_I', 'pid_e_prev', 'pid_primed'], ['KP', 'KI', 'KD', 'TS', 'U_LIMIT'])
    """
    w = LawProgram()
    signals = LawSignals(*(w.input(name) for name in KERNEL_INPUTS))
    u, d = law.export_step(w, signals)
    w.check_complete()
    return w, lift(u), lift(d)


def batch_law_of(
    structure: str, laws: Sequence[ControlLaw], per_run: Mapping[str, np.ndarray]
) -> BatchLaw:
    """The :class:`BatchLaw` of runs flying ``laws`` (one per run; one object may serve
    many runs, its step written once): each constant taken from the run's law, but those
    of ``per_run`` (name → ``(…, B)`` array), which the batch gives for each run.

    Raises
    ------
    ConfigError
        When two runs' laws write different steps (not only different constants), or a
        constant of ``per_run`` does not have the shape the step's constant has, for B
        runs.
    """
    if not laws:
        raise ConfigError("a batch law needs at least one run's law; got none")
    index: dict[int, int] = {}
    written: list[tuple[LawProgram, Expr, Expr]] = []
    rows = np.empty(len(laws), dtype=np.int64)
    for r, law in enumerate(laws):
        k = index.get(id(law))
        if k is None:
            k = index[id(law)] = len(written)
            written.append(written_step(law))
        rows[r] = k
    program, u, d = written[0]
    first = kernel_source(program, u, d, "Step")
    for i, (p, pu, pd) in enumerate(written[1:], 1):
        shapes = [c.value.shape for c in p.constants.values()]
        if kernel_source(p, pu, pd, "Step") != first or shapes != [
            c.value.shape for c in program.constants.values()
        ]:
            raise ConfigError(
                f"the laws of one batch must write the same step; run {int(np.argmax(rows == i))}"
                f"'s {structure} law differs from run 0's in more than its constants"
            )
    B = len(laws)
    constants: dict[str, np.ndarray] = {}
    for name, c in program.constants.items():
        if name in per_run:
            value = np.asarray(per_run[name], dtype=float)
            if value.shape != (*c.value.shape, B):
                raise ConfigError(
                    f"the batch's {name} must have shape {(*c.value.shape, B)} (the step's "
                    f"constant for {B} runs); got {value.shape}"
                )
        else:
            value = np.stack([p.constants[name].value for p, _, _ in written], axis=-1)[..., rows]
        constants[name] = np.ascontiguousarray(value, dtype=float)
    state = np.zeros((len(program.states), B))
    return BatchLaw(structure, program, u, d, constants, state)


@dataclass(frozen=True)
class SearchSpace:
    """The parameters a tuner searches, and their bounds.

    Attributes
    ----------
    structure : str
        The structure's name.
    names : tuple of str
        ``section.key`` of each parameter (``log10:`` prefixed when searched on a log
        scale; ``key[i]`` for an element of a vector).
    lower, upper : tuple of float
        Bounds in the search coordinates (log10 for the log-scaled ones).
    popsize : int
        The population size the tuner uses unless told otherwise
        (:func:`scipy.optimize.differential_evolution`'s ``popsize``, a multiple of
        the number of parameters).
    """

    structure: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    popsize: int = 8

    @classmethod
    def of(
        cls, structure: str, rows: Sequence[tuple[str, float, float]], popsize: int = 8
    ) -> SearchSpace:
        """A space from ``(name, lower, upper)`` rows."""
        return cls(
            structure=structure,
            names=tuple(r[0] for r in rows),
            lower=tuple(r[1] for r in rows),
            upper=tuple(r[2] for r in rows),
            popsize=popsize,
        )

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.lower, self.upper, strict=True))

    def values(self, x: Sequence[float] | np.ndarray) -> dict[str, float]:
        """``section.key → value`` of a search vector (log-scaled ones exponentiated)."""
        out = {}
        for name, v in zip(self.names, x, strict=True):
            if name.startswith("log10:"):
                out[name[6:]] = float(10.0 ** float(v))
            else:
                out[name] = float(v)
        return out


class ControlStructure(ABC):
    """A control structure: its parameters, its law, its vectorised step, its search space.

    Attributes
    ----------
    name : str
        Its name in ``[controller] structure``.
    title : str
        A few words for tables and reports.
    sections : dict of str to type
        The config sections it owns, by name, with their dataclasses (the PID's gains
        are in ``[controller]``, which every structure shares).
    feeds_back_actuator : bool
        Whether its law feeds back the actuator angle (which no sensor measures: it
        needs ``feedback`` ``"estimate"`` or ``"truth"``).
    error_feedback : bool
        Whether its law acts on the depth error alone, a one-degree-of-freedom loop
        ``C(s)·G(s)`` (its law's :meth:`ControlLaw.error_law`): then the gang of four
        describes it and its continuous loop has closed-loop poles of its own.
    pid_gains : bool
        Whether its gains are ``[controller] kp, ki, kd`` (the paper's PID): a campaign
        may sample them per run, and the vectorised margins of
        :mod:`depth_design.analysis.batch_margins` are those of its loop.
    """

    name: ClassVar[str]
    title: ClassVar[str]
    sections: ClassVar[dict[str, type]] = {}
    feeds_back_actuator: ClassVar[bool] = False
    error_feedback: ClassVar[bool] = False
    pid_gains: ClassVar[bool] = False

    @property
    def feedbacks(self) -> tuple[str, ...]:
        """The ``[controller] feedback`` values the structure can run with."""
        if self.feeds_back_actuator:
            return tuple(f for f in FEEDBACKS if f != "measurement")
        return FEEDBACKS

    @abstractmethod
    def build(self, ctx: LawContext) -> ControlLaw:
        """The design's law from its parameters and models."""

    def batch_law(
        self,
        laws: Sequence[ControlLaw],
        gains: np.ndarray,
        A: np.ndarray,
        B: np.ndarray,
    ) -> BatchLaw:
        """The laws of B runs, for the compiled batch engine: their step as their
        :meth:`ControlLaw.export_step` writes it, each run's constants from its law but
        those the batch gives per run (:meth:`run_constants`).

        Parameters
        ----------
        laws : sequence of ControlLaw
            Each run's law (built by :meth:`build`).
        gains : ndarray, shape (B, 4)
            Each run's ``[kp, ki, kd, u_limit]`` (the limit in radians; the PID's gains
            may be sampled per run, a campaign's ``--vary``).
        A, B : ndarray, shapes (4, 4, B) and (4, B)
            Each run's filter model (the shaped reference flies it).

        Returns
        -------
        BatchLaw
            The step and every run's constants and initial state.
        """
        laws = list(laws)
        return batch_law_of(self.name, laws, self.run_constants(laws, gains, A, B))

    def run_constants(
        self, laws: Sequence[ControlLaw], gains: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The constants of the step the batch gives for each run (runs last) instead of
        taking them from the run's law (the arguments of :meth:`batch_law`): here the
        command limit ``U_LIMIT``, a campaign's ``u_limit_deg``."""
        return {"U_LIMIT": np.asarray(gains, dtype=float)[:, 3]}

    @abstractmethod
    def search_space(self) -> SearchSpace:
        """The parameters the tuner searches for this structure."""

    @abstractmethod
    def apply(self, config: Any, values: Mapping[str, float]) -> Any:
        """``config`` with this structure selected and the searched ``values``
        (``section.key → value``, :meth:`SearchSpace.values`) written in."""

    def __repr__(self) -> str:
        return f"<control structure {self.name!r}: {self.title}>"


def laws_of(laws: Sequence[ControlLaw], cls: type[Any]) -> list[Any]:
    """``laws``, checked to be of one structure's law class ``cls`` (for its batch law)."""
    for law in laws:
        if not isinstance(law, cls):
            raise TypeError(f"a batch of one structure needs {cls.__name__} laws; got {law!r}")
    return list(laws)
