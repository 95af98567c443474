"""Designs side by side: margins of every loop, the step sweep, the hold run, the scenario.

:func:`compare_designs` measures each design with
:func:`~depth_design.tuning.evaluate_design` (the analysis layer's margins, the
reference loop's runs) and returns a :class:`Comparison` that renders tables
(:meth:`Comparison.table`; :meth:`Comparison.markdown`, the README's), a JSON
object and one figure of the depth responses on the scenario. The step sweep
is each design's noise-free step of every size of
:data:`~depth_design.tuning.evaluation.STEP_SIZES_M`, marked against its
structure's requirements
(:data:`~depth_design.tuning.requirements.STRUCTURE_STEP_REQUIREMENTS`).
:func:`default_designs` is what ``depth-design compare`` compares: the paper's
gains and the tuned designs committed in ``examples/``.

Examples
--------
>>> from depth_design import Config, Controller
>>> cmp = compare_designs({"slow PID": Config(controller=Controller(kp=0.015, ki=0.001,
...                                                              kd=0.03))})
>>> d = cmp.to_dict()["designs"]["slow PID"]
>>> list(cmp.results), "rmse_z_30_40" in d["scenario"], len(d["sweep"]["sizes_m"])
(['slow PID'], True, 13)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..config.toml import load_config
from ..core.drawable import off_scale_note, plot_drawable, with_note
from ..core.errors import ConfigError
from ..core.html import Mark, html_table
from .evaluation import STEP_SIZES_M, StepSweep
from .requirements import LOOPS, MarginRequirements, step_requirements
from .result import TuningResult, evaluate_design

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["EXAMPLE_DESIGNS", "Comparison", "compare_designs", "default_designs"]

#: The designs ``depth-design compare`` reads from ``examples/`` by default.
EXAMPLE_DESIGNS = {"tuned PID": "tuned_pid.toml", "cascade": "cascade.toml", "LQI": "lqi.toml"}


def _num(x: float | None, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}f}"


def _sweep_cell(sweep: StepSweep | None, size: float) -> str:
    """``settling s / overshoot %`` of one size; a figure that misses its limit in bold."""
    if sweep is None or size not in sweep.sizes_m:
        return "-"
    j = sweep.sizes_m.index(size)
    t, o = sweep.settling_time_s[j], sweep.overshoot_pct[j]
    settle = "never" if t is None else f"{t:.2f} s"
    over = f"{o:.1f} %"
    if sweep.settles[j] is False:
        settle = f"**{settle}**"
    if sweep.overshoot_within[j] is False:
        over = f"**{over}**"
    return f"{settle} / {over}"


def _label(name: str, r: TuningResult) -> str:
    c = r.config.controller
    if c.structure != "pid":
        return name
    return f"{name} (kp {c.kp:.3g}, ki {c.ki:.2g}, kd {c.kd:.2g})"


@dataclass(frozen=True)
class Comparison:
    """Measured designs, by name.

    Attributes
    ----------
    results : dict of str to TuningResult
        Each design measured by :func:`~depth_design.tuning.evaluate_design`.
    requirements : MarginRequirements
        The margins each loop is checked against in the table.
    """

    results: dict[str, TuningResult]
    requirements: MarginRequirements

    def to_dict(self) -> dict[str, Any]:
        """``{"requirements": …, "designs": {name: {gains, margins, step, scenario, meets}}}``."""
        designs = {}
        for name, r in self.results.items():
            designs[name] = {
                "gains": r.gains(),
                "margins": {k: m.to_dict() for k, m in r.margins.items()},
                "meets_requirements": not self.requirements.shortfalls(r.margins),
                "step": r.step.to_dict(),
                "sweep": None if r.sweep is None else r.sweep.to_dict(),
                "hold": r.hold.to_dict(),
                "scenario": r.scenario.to_dict(),
                "cost": r.cost,
            }
        return {"requirements": self.requirements.to_dict(), "designs": designs}

    def _repr_html_(self) -> str:
        rows: list[list[Any]] = []
        for name, r in self.results.items():
            est = r.margins["estimator_loop"]
            ok = not self.requirements.shortfalls(r.margins)
            settle = r.step.settling_time_s
            sweep_ok = None if r.sweep is None else r.sweep.meets
            rows.append([
                name, Mark("yes" if ok else "no", ok), est.gm_db, est.pm_deg,
                "never" if settle is None else f"{settle:.3g} s", r.step.overshoot_pct,
                Mark("yes" if sweep_ok else "no", sweep_ok), r.hold.end_error_m,
                r.scenario.rmse_z_30_40,
            ])  # fmt: skip
        return html_table(
            ["design", "meets margins", "GM dB (estimator loop)", "PM °", "10 m step settles",
             "overshoot %", "steps meet their limits", "hold: end error m", "rmse_z_30_40 m"],
            rows, caption=f"margins required: {self.requirements.describe()}",
        )  # fmt: skip

    def sweep_table(self) -> str:
        """The step sweep as a Markdown table: one row per size, one column per design
        (``settling s / overshoot %``), then the hold run's end error; bold where a design
        misses its requirement (:attr:`TuningResult.step_requirements`)."""
        names = list(self.results)
        lines = ["| step | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for size in STEP_SIZES_M:
            cells = [_sweep_cell(r.sweep, size) for r in self.results.values()]
            lines.append(f"| {size:g} m | " + " | ".join(cells) + " |")
        ends = []
        for r in self.results.values():
            end = f"{_num(r.hold.end_error_m, 3)} m"
            bound = None if r.step_requirements is None else r.step_requirements.max_hold_error_m
            ends.append(f"**{end}**" if bound is not None and r.hold.end_error_m > bound else end)
        lines.append("| hold run: error at its end | " + " | ".join(ends) + " |")
        return "\n".join(lines)

    def markdown(self) -> str:
        """The README's tables: a summary (estimator-loop margins, 10 m step, the worst of
        the sweep, the hold run, ``rmse_z_30_40``), then :meth:`sweep_table`."""
        lines = [
            "| design | GM dB | PM ° | disk α | 10 m step: settles (±0.2 m) | overshoot | "
            "slowest step (size) | hold: end error | rmse_z_30_40 |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for name, r in self.results.items():
            est = r.margins["estimator_loop"]
            gm = _num(est.gm_db) if est.stable else "unstable"
            settle = r.step.settling_time_s
            slowest = "-"
            if r.sweep is not None:
                t = [math.inf if v is None else v for v in r.sweep.settling_time_s]
                j = max(range(len(t)), key=t.__getitem__)
                when = "never" if math.isinf(t[j]) else f"{t[j]:.1f} s"
                slowest = f"{when} ({r.sweep.sizes_m[j]:g} m)"
            lines.append(
                f"| {_label(name, r)} | {gm} | {_num(est.pm_deg, 1)} | "
                f"{_num(est.disk_margin) if est.stable else '-'} | "
                f"{'never' if settle is None else f'{settle:.1f} s'} | "
                f"{r.step.overshoot_pct:.1f} % | {slowest} | {r.hold.end_error_m:.3f} m | "
                f"{_num(r.scenario.rmse_z_30_40, 3)} m |"
            )
        return "\n".join([*lines, "", self.sweep_table()])

    def table(self) -> str:
        """Three markdown tables: the margins of every loop, the 10 m step, hold and scenario
        figures, and the step sweep (:meth:`sweep_table`)."""
        lines = [
            "| design | loop | stable | GM up dB | GM down dB | PM deg | disk α | Ms |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, r in self.results.items():
            for key in LOOPS:
                m = r.margins[key]
                lines.append(
                    f"| {name} | {key} | {'yes' if m.stable else 'NO'} | "
                    f"{_num(m.gm_upper_db)} | {_num(m.gm_lower_db)} | {_num(m.pm_deg)} | "
                    f"{_num(m.disk_margin, 3)} | {_num(m.ms, 3)} |"
                )
        lines += [
            "",
            "| design | meets margins | 10 m step: settling s (±0.2 m) | overshoot % | "
            "saturated % | hold: end error m | scenario: rmse_z_30_40 m | depth RMSE m | "
            "max abs e_z m | sat. % |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, r in self.results.items():
            sc = r.scenario
            ok = "yes" if not self.requirements.shortfalls(r.margins) else "no"
            settle = r.step.settling_time_s
            lines.append(
                f"| {name} | {ok} | {'never' if settle is None else _num(settle)} | "
                f"{_num(r.step.overshoot_pct, 1)} | {_num(100 * r.step.saturation_fraction, 1)} | "
                f"{_num(r.hold.end_error_m, 4)} | "
                f"{_num(sc.rmse_z_30_40, 4)} | {_num(sc.tracking.z.rmse, 3)} | "
                f"{_num(sc.tracking.z.max_abs, 2)} | "
                f"{_num(100 * sc.control.saturated_fraction, 1)} |"
            )
        lines += [
            "",
            "Noise-free steps of every size: settling time (±2 % of the size) / "
            "overshoot (bold: misses the structure's requirement)",
            "",
            self.sweep_table(),
        ]
        lines.append("")
        lines.append(f"margins required: {self.requirements.describe()}")
        for structure in sorted({r.structure for r in self.results.values()}):
            lines.append(f"{structure}: {step_requirements(structure).describe()}")
        return "\n".join(lines)

    def plot(self) -> Figure:
        """One figure: each design's depth on the scenario, whole run and 25–40 s (the
        title counts the samples of a diverging run not drawn)."""

        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 7), layout="constrained")
        ax_all, ax_zoom = fig.subplots(2, 1)
        first = next(iter(self.results.values()), None)
        if first is not None and first.scenario_run is not None:
            r0 = first.scenario_run
            for ax in (ax_all, ax_zoom):
                ax.plot(r0.t, r0.z_ref, "k--", lw=1.2, label="z_ref")
        off = []
        for name, r in self.results.items():
            if r.scenario_run is None:
                continue
            run = r.scenario_run
            for ax in (ax_all, ax_zoom):
                off.append(plot_drawable(ax, run.t, run.x[:, 0], lw=1.1, label=name))
        note = off_scale_note(np.concatenate(off[::2]), "samples") if off else ""
        ax_all.set(xlabel="t [s]", ylabel="depth z [m]",
                   title=with_note("Depth on the paper scenario (true depth)", note))  # fmt: skip
        ax_zoom.set(xlabel="t [s]", ylabel="depth z [m]", xlim=(25.0, 40.0), ylim=(9.0, 11.0),
                    title="25–40 s: the 0.2 m sine after the disturbance")  # fmt: skip
        for ax in (ax_all, ax_zoom):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
        return fig


def compare_designs(
    designs: Mapping[str, Config], requirements: MarginRequirements | None = None
) -> Comparison:
    """Measure every design (margins, step sweep, hold run, scenario) for a side-by-side
    comparison.

    Raises
    ------
    ConfigError
        When ``designs`` is empty or holds something that is not a Config.
    """
    if not designs:
        raise ConfigError("designs must name at least one design; got none")
    req = requirements or MarginRequirements()
    results = {}
    for name, cfg in designs.items():
        if not isinstance(cfg, Config):
            raise ConfigError(f"designs[{name!r}] must be a Config; got {type(cfg).__name__}")
        results[name] = evaluate_design(cfg, req)
    return Comparison(results=results, requirements=req)


def default_designs(examples: Path | None = None) -> dict[str, Config]:
    """The paper's gains and the tuned designs of ``examples/`` (:data:`EXAMPLE_DESIGNS`).

    ``examples`` defaults to the ``examples`` folder of the source tree this
    package was installed from, else ``./examples``.

    Raises
    ------
    ConfigError
        When a tuned design's file is missing.
    """
    if examples is None:
        # depth_design/tuning/compare.py → the source tree's root, beside the package
        here = Path(__file__).resolve().parents[2] / "examples"
        examples = here if here.is_dir() else Path("examples")
    out = {"paper gains": Config()}
    for name, filename in EXAMPLE_DESIGNS.items():
        path = Path(examples) / filename
        if not path.is_file():
            raise ConfigError(
                f"the {name} design {str(path)!r} is missing; write it with "
                f"'depth-design tune --write-config' or pass --design NAME=FILE"
            )
        out[name] = load_config(path)
    return out
