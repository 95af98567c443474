"""The object a control engineer holds in a notebook: :class:`Design`.

A :class:`Design` is a configuration with its models built once (on first
use) and every question the toolkit answers about it one method away: its
margins, a simulation, a step, the CI gate, the loop-shaping figures, a tuning,
a Monte Carlo campaign, the report. Changing a gain or a section gives a new
design whose unchanged models are reused, so that a notebook cell that moves
one gain and looks again costs the analysis, not the set-up. Results display
themselves as tables when a cell ends with them, and have ``.plot()``.

Examples
--------
>>> import depth_design as dd
>>> d = dd.Design.paper()
>>> d.structure, d.config.controller.kp
('pid', 1.2)
>>> m = d.margins()
>>> m.loops["continuous"].stable  # the paper's gains: unstable
False
>>> slow = d.with_gains(kp=0.016, ki=0.001, kd=0.015)
>>> slow.check().passed, slow.models.plant is d.models.plant
(True, True)
>>> slow.with_(vehicle={"a2": 1.0}).config.vehicle.a2
1.0
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from ..analysis.gate import GateResult, GateThresholds, check_margins
from ..analysis.plots import bode_figure, nyquist_figure, root_locus_figure
from ..analysis.requirements import DEFAULT_MIN_GM_DB, DEFAULT_MIN_PM_DEG, MarginRequirements
from ..analysis.summary import DesignAnalysis, analyse_design
from ..analysis.worst_case import WorstCaseMargins, worst_case_margins
from ..campaigns.montecarlo import run_montecarlo
from ..campaigns.results import MonteCarloResult
from ..config.config import Config
from ..config.toml import load_config, save_config
from ..core.errors import ConfigError
from ..core.files import check_output_dir
from ..core.html import html_table
from ..core.validation import suggest
from ..export.writer import WrittenExport, write_export
from ..reporting.design_report import design_report, write_design_report
from ..reporting.report import Report
from ..reporting.vehicle_check import VehicleCheck, check_on_vehicle
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from ..system.loops import LOOP_KEYS, design_loop
from ..system.models import LoopModels, build_models
from ..system.warnings import DesignWarning, design_warnings
from ..tuning.evaluation import StepResponse, step_response
from ..tuning.result import TuningResult
from ..tuning.search import tune
from .sliders import SliderTuner

__all__ = ["Design"]


class Design:
    """A design: a configuration, its models built once, and what can be asked of it.

    Parameters
    ----------
    config : Config or LoopModels, optional
        The design (default: the paper's, :meth:`paper`).

    Attributes
    ----------
    config : Config
        The configuration.
    """

    def __init__(self, config: Config | LoopModels | None = None) -> None:
        if config is None:
            config = Config()
        if isinstance(config, LoopModels):
            self._models: LoopModels | None = config
            self.config = config.config
        elif isinstance(config, Config):
            self._models = None
            self.config = config
        else:
            raise ConfigError(
                f"Design: config must be a Config or LoopModels; got {type(config).__name__}"
            )
        self._parent: LoopModels | None = None
        #: :meth:`margins`, once computed (a derived design computes its own: it is of its
        #: own configuration, even where it shares the loop's models)
        self._margins: DesignAnalysis | None = None

    # ------------------------------------------------------------------ construction

    @classmethod
    def paper(cls) -> Design:
        """The paper's design: its vehicle, its PID gains, its filter and its scenario."""
        return cls(Config())

    @classmethod
    def from_toml(cls, path: str | Path) -> Design:
        """The design of a TOML configuration file (:func:`~depth_design.config.load_config`)."""
        return cls(load_config(path))

    def to_toml(self, path: str | Path) -> Path:
        """Write the configuration to ``path`` (whole: temporary file, then rename)."""
        save_config(self.config, path)
        return Path(path)

    @property
    def models(self) -> LoopModels:
        """The design's models, built on first use (reusing those of the design it came from)."""
        if self._models is None:
            self._models = build_models(self.config, reuse=self._parent)
            self._parent = None
        return self._models

    @property
    def structure(self) -> str:
        """The control structure's name."""
        return self.config.controller.structure

    def _derived(self, config: Config) -> Design:
        out = Design(config)
        out._parent = self._models if self._models is not None else self._parent
        return out

    def with_(self, **sections: Any) -> Design:
        """A new design with sections replaced: ``with_(vehicle={"a2": 1.0})`` changes
        keys of a section, ``with_(faults=Faults(...))`` replaces it whole
        (:meth:`~depth_design.config.config.Config.with_`)."""
        return self._derived(self.config.with_(**sections))

    def with_structure(self, structure: str, **gains: float) -> Design:
        """A new design running ``structure`` (its sections as they are), with ``gains``."""
        out = self.with_(controller={"structure": structure})
        return out.with_gains(**gains) if gains else out

    def gain_sections(self) -> list[str]:
        """Where the structure's gains are: ``[controller]`` for the PID, else its sections."""
        s = self.models.structure
        own = [name for name in s.sections if name != "reference"]
        return own or ["controller"]

    def with_gains(self, **gains: Any) -> Design:
        """A new design with gains of its structure changed.

        The PID's are ``kp``, ``ki``, ``kd`` (``[controller]``); the cascade's and the
        LQI's the keys of ``[cascade]`` and ``[lqi]``. ``u_limit_deg`` is accepted for
        every structure.

        Raises
        ------
        ConfigError
            On a name that is not one of the structure's gains.
        """
        changes: dict[str, dict[str, Any]] = {}
        sections = self.gain_sections()
        allowed: dict[str, str] = {"u_limit_deg": "controller"}
        for name in sections:
            for f in fields(self.config.section(name)):
                if name == "controller" and f.name in ("structure", "feedback"):
                    continue
                allowed.setdefault(f.name, name)
        for key, value in gains.items():
            if key not in allowed:
                raise ConfigError(
                    f"with_gains: {key!r} is not a gain of structure {self.structure!r}; "
                    f"allowed: {', '.join(allowed)}" + suggest(key, list(allowed))
                )
            changes.setdefault(allowed[key], {})[key] = value
        return self.with_(**changes)

    # ------------------------------------------------------------------ analysis

    def margins(self) -> DesignAnalysis:
        """The margins of the three loops (no limit cycle, no discretisation study), computed
        once per design (kept on the design)."""
        if self._margins is None:
            self._margins = analyse_design(
                self.models, simulate_run=False, discretization=False,
                limit_cycle_prediction=False,
            )  # fmt: skip
        return self._margins

    def analyse(self, *, simulate_run: bool = True, discretization: bool = True) -> DesignAnalysis:
        """Everything ``depth-design margins`` reports: margins, limit cycle, discretisation."""
        return analyse_design(
            self.models, simulate_run=simulate_run, discretization=discretization
        )

    def check(
        self,
        min_gm_db: float = DEFAULT_MIN_GM_DB,
        min_pm_deg: float = DEFAULT_MIN_PM_DEG,
        min_disk_margin: float | None = None,
        max_ms: float | None = None,
    ) -> GateResult:
        """The CI gate on every loop (``depth-design margins --check``).

        Parameters
        ----------
        min_gm_db, min_pm_deg, min_disk_margin, max_ms : float
            The :class:`~depth_design.analysis.requirements.MarginRequirements`.

        Returns
        -------
        GateResult
            True when every loop passes (``assert design.check()`` in a test suite fails
            for a design that does not); ``print`` shows the verdict and each failure.

        Examples
        --------
        >>> d = Design.paper()
        >>> bool(d.check())  # the paper's gains destabilise the loop
        False
        >>> str(d.check()).splitlines()[0]
        'gate: FAILED (9 checks, 9 failed)'
        """
        thresholds = GateThresholds(
            min_gm_db=min_gm_db, min_pm_deg=min_pm_deg, max_ms=max_ms,
            min_disk_margin=min_disk_margin,
        )  # fmt: skip
        return check_margins(self.margins().loops, thresholds)

    def warnings(self) -> list[DesignWarning]:
        """What is legal but probably not meant (:func:`~depth_design.system.design_warnings`)."""
        return design_warnings(self.models)

    def bode(self) -> Figure:
        """The Bode plot of every loop with its margins marked."""
        return bode_figure(list(self.margins().loops.values()))

    def nyquist(self) -> Figure:
        """The Nyquist plot of every loop with the −1 point and the 1/Ms circles."""
        return nyquist_figure(list(self.margins().loops.values()))

    def root_locus(self, loop: str = "continuous") -> Figure:
        """The root locus of one loop (``"continuous"``, ``"discrete"``, ``"estimator_loop"``)."""
        if loop not in LOOP_KEYS:
            raise ConfigError(
                f"root_locus: loop must be one of {', '.join(map(repr, LOOP_KEYS))}; got {loop!r}"
            )
        return root_locus_figure(design_loop(self.models, loop))

    # ------------------------------------------------------------------ time domain

    def simulate(self, **options: Any) -> SimulationResult:
        """The closed loop over the scenario (:func:`~depth_design.simulation.simulate`)."""
        return simulate(self.models, **options)

    def step(self, size: float = 10.0, duration: float | None = None) -> StepResponse:
        """A ``size`` m reference step (no sine, no disturbance, no sensor faults), ``duration``
        long (default 40 s, longer for a vehicle slower than the paper's:
        :func:`~depth_design.tuning.time_scale.step_duration`)."""
        return step_response(self.models, size, duration)

    def montecarlo(self, n: int, **options: Any) -> MonteCarloResult:
        """A Monte Carlo campaign of ``n`` runs (:func:`~depth_design.campaigns.run_montecarlo`;
        ``vary="a2=±20%"``, …)."""
        options.setdefault("progress", False)
        return run_montecarlo(self.models, n, **options)

    def worst_case(self, box: str, **options: Any) -> WorstCaseMargins:
        """Every loop's worst-case margins over the parameter box ``box``
        (``"a2=±20%,b1=±20%"``), checked against a uniform sample, and the box's robust
        stability scale (:func:`~depth_design.analysis.worst_case.worst_case_margins`;
        ``options`` are its keywords). Shown as a table; ``.plot()`` draws each margin
        against each parameter.

        Examples
        --------
        >>> import depth_design as dd
        >>> d = dd.Design.paper().with_gains(kp=0.016, ki=0.001, kd=0.015)
        >>> wc = d.worst_case("b1=±20%", n_samples=0, scale=False)
        >>> round(wc.worst["continuous"]["gm_db"].value, 2)  # 7.75 − 20·log10(1.2) dB
        6.17
        """
        return worst_case_margins(self.models, box, **options)

    def check_on_vehicle(self, **options: Any) -> VehicleCheck:
        """The design flown on its nonlinear truth plant beside its design model
        (:func:`~depth_design.reporting.vehicle_check.check_on_vehicle`): margins, the
        steps, the profile with and without a current, a Monte Carlo campaign."""
        return check_on_vehicle(self.models, **options)

    # ------------------------------------------------------------------ design

    def tune(self, structure: str | None = None, **options: Any) -> TuningResult:
        """Tune ``structure`` (default the design's own) under margin constraints
        (:func:`~depth_design.tuning.tune`); ``Design(result.config)`` is the tuned design."""
        return tune(self.config, structure=structure or self.structure, **options)

    def sliders(self, **options: Any) -> SliderTuner:
        """The slider tuner of the structure's gains (:class:`~.sliders.SliderTuner`): each
        move shows the margins of every loop, the gate's verdict, the Bode plot and a step."""
        return SliderTuner(self, **options)

    def report(
        self,
        path: str | Path | None = None,
        *,
        thresholds: MarginRequirements | None = None,
        force: bool = False,
    ) -> Report:
        """The loop-shaping report; with ``path``, written there as ``report.html`` beside the
        resolved ``config.toml`` (the folder whole or not at all, as ``depth-design report``)."""
        if path is not None:
            check_output_dir(Path(path), force)  # fail before the analysis, not after it
        report = design_report(self.models, thresholds=thresholds)
        if path is not None:
            write_design_report(report, self.config, Path(path), force=force)
        return report

    def export(
        self,
        path: str | Path,
        fmt: str = "c",
        *,
        check: bool = False,
        force: bool = False,
        single: bool = False,
        steady_state_gain: bool = False,
    ) -> WrittenExport:
        """The design's controller as ``fmt`` (``"c"``, ``"python"``, ``"json"``) in the folder
        ``path``, whole or not at all (:func:`~depth_design.export.write_export`, as
        ``depth-design export``); with ``check``, replayed against ``simulate`` first.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> import depth_design as dd
        >>> d = dd.Design.paper().with_gains(kp=0.016, ki=0.001, kd=0.015)
        >>> out = d.export(pathlib.Path(tempfile.mkdtemp()) / "py", "python", check=True)
        >>> [p.name for p in out.files], out.check.max_abs_diff < 1e-12
        (['depth_controller.py'], True)
        """
        return write_export(
            self.models, fmt, Path(path), force=force, single=single,
            steady_state_gain=steady_state_gain, check=check,
        )  # fmt: skip

    # ------------------------------------------------------------------ display

    def parameters(self) -> dict[str, Any]:
        """The structure's parameters by name (what ``tune --json`` prints as ``gains``)."""
        return self.models.law.parameters()

    def _repr_html_(self) -> str:
        c, sc, v = self.config.controller, self.config.scenario, self.config.vehicle
        rows: list[list[Any]] = [
            ["structure", f"{self.structure}: {self.models.structure.title}"],
            ["law", self.models.law.summary()],
            ["command limit", f"±{c.u_limit_deg:g}°, feedback {c.feedback}"],
            ["vehicle", f"u0 {v.u0:g} m/s, a1 {v.a1:g}, a2 {v.a2:g}, b1 {v.b1:g}, "
                        f"tau_act {v.tau_act:g} s"],
            ["filter", f"a2_est {self.config.a2_est:g}, Q {tuple(self.config.kalman.q_diag)}"],
            ["scenario", f"{sc.duration:g} s at ts = {sc.ts:g} s ({sc.discretization}), "
                         f"seed {self.config.sensor.seed}"],
        ]  # fmt: skip
        return html_table(["", ""], rows, caption="Design")

    def __repr__(self) -> str:
        return f"Design({self.structure}: {self.models.law.summary()})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Design) and other.config == self.config

    def __hash__(self) -> int:
        return hash(self.config)
