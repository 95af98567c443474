"""The design checked on the vehicle: :func:`check_on_vehicle` and its :class:`VehicleCheck`.

A design is built on its linear design model (``[vehicle]``); with a nonlinear truth
(``[plant] model``, e.g. ``"remus100"``) the engines fly the vehicle itself. This module
flies the design on the vehicle and, beside each result, on its own design model (the
same design with ``plant.model = "linear"``):

1. the margins of every loop on the design model (:func:`~depth_design.analysis.design_margins`:
   gain margins up and down, phase margin, disk margin, closed-loop stability) — the
   analysis a design is tuned by, which the vehicle's flights below test;
2. the noise-free step of every size (:func:`~depth_design.tuning.evaluation.sweep_batch`):
   settling time to ±2 % of the size and overshoot, a size the loop does not bring within
   the band by the end of its run shown as ``never`` (each run lasts
   :func:`~depth_design.tuning.time_scale.step_duration`, which scales with the design
   model's speed);
3. the design's own scenario (:func:`~depth_design.simulation.loop.simulate`) on the vehicle
   in still water, in a constant vertical current (``plant.current_w``) and on the design
   model: RMSE and largest depth error, largest pitch, time the fin command spent clipped;
4. a Monte Carlo campaign (:func:`~depth_design.campaigns.montecarlo.run_montecarlo`) of
   noise seeds with the vehicle's hydrodynamic coefficients sampled within ±20 %
   (:data:`DEFAULT_COEFFICIENT_ERRORS`), beside the same number of noise seeds on the design
   model: the fraction of runs whose depth error is bounded at the end, and the
   distribution of the depth RMSE.

:meth:`VehicleCheck.add_to_report` adds all of it to a
:class:`~depth_design.reporting.report.Report` as the section :data:`SECTION_TITLE`
(the design report does, for a design whose truth is nonlinear).

Examples
--------
>>> [item.split("=")[0] for item in DEFAULT_COEFFICIENT_ERRORS.split(",")][:4]
['Z_wdot', 'M_qdot', 'Z_ww', 'M_qq']
>>> check_on_vehicle(Config())
Traceback (most recent call last):
...
depth_design.core.errors.ConfigError: check_on_vehicle: the design's truth is its linear ...
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..analysis.margins import LoopMargins
from ..analysis.summary import design_margins
from ..campaigns.montecarlo import run_montecarlo
from ..campaigns.results import MonteCarloResult
from ..campaigns.sampling import VaryItem, parse_vary
from ..config.config import Config
from ..core.errors import ConfigError, SimulationDivergedError
from ..core.html import Mark, fmt_number, html_table
from ..core.records import Verdict, json_number
from ..core.validation import InstanceOf, Interval, IntInterval, checked
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from ..system.models import LoopModels, as_models
from ..system.warnings import DepthDesignWarning, warn_design
from ..tuning.evaluation import STEP_SIZES_M, SweepBatch, sweep_batch
from .report import Cell, Report

__all__ = [
    "DEFAULT_COEFFICIENT_ERRORS",
    "DEFAULT_CURRENT_W",
    "DEFAULT_MC_RUNS",
    "PROFILE_RUNS",
    "SECTION_TITLE",
    "ProfileRun",
    "VehicleCheck",
    "check_on_vehicle",
]

#: The title of the report section :meth:`VehicleCheck.add_to_report` adds.
SECTION_TITLE = "On the vehicle"

#: The coefficient errors of the Monte Carlo campaign: the added masses, the cross-flow
#: drag, the body and fin lift and the stern plane of ``[remus100]``, each within ±20 %.
DEFAULT_COEFFICIENT_ERRORS = (
    "Z_wdot=±20%,M_qdot=±20%,Z_ww=±20%,M_qq=±20%,Z_uwl=±20%,M_uwl=±20%,Z_uwf=±20%,"
    "M_uwf=±20%,Z_uqf=±20%,M_uqf=±20%,Z_uuds=±20%,M_uuds=±20%"
)
#: The vertical current of the profile's current run [m/s], positive down.
DEFAULT_CURRENT_W = 0.1
#: Runs of the Monte Carlo campaign.
DEFAULT_MC_RUNS = 200

#: The profile's runs, by key: the vehicle in still water, in the current, the design model.
PROFILE_RUNS = {
    "vehicle": "vehicle, still water",
    "current": "vehicle in the current",
    "design_model": "design model",
}

_DESIGN = InstanceOf((Config, LoopModels), "a Config or LoopModels")
_STYLE = {"vehicle": ("C0", "-"), "current": ("C1", "-"), "design_model": ("C2", "--")}


def _f(x: float | None, unit: str = "", digits: int = 3) -> str:
    if x is None or math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}{unit}"


@dataclass(frozen=True)
class ProfileRun:
    """One flight of the design's scenario, measured.

    Attributes
    ----------
    key : str
        Which run (a key of :data:`PROFILE_RUNS`).
    current_w : float
        The vertical current [m/s] (0 on the design model, which has none).
    rmse_m, max_abs_m : float
        RMS and largest magnitude of the true depth error ``z_ref − z`` over the run [m].
    max_pitch_deg : float
        Largest ``|θ|`` over the run [deg], θ the pitch in the design model's states
        (:attr:`SimulationResult.x <depth_design.simulation.result.SimulationResult>`, as the
        loop sees it: on the vehicle, about the operating point the controller's signals
        are referred to, ``docs/vehicle.md``).
    saturated_s : float
        Time the fin command spent clipped at ``±u_limit`` [s].
    result : SimulationResult or None
        The run itself; None when it diverged beyond the floating-point range (every
        number is then ``inf``).
    """

    key: str
    current_w: float
    rmse_m: float
    max_abs_m: float
    max_pitch_deg: float
    saturated_s: float
    result: SimulationResult | None = field(default=None, compare=False, repr=False)

    @classmethod
    def fly(cls, key: str, models: LoopModels) -> ProfileRun:
        """Simulate ``models`` over their scenario and measure the run."""
        current = 0.0 if models.config.plant.linear else models.config.plant.current_w
        try:
            r = simulate(models)
        except SimulationDivergedError:
            return cls(key, current, math.inf, math.inf, math.inf, math.inf, None)
        e = r.z_ref - r.x[:, 0]
        return cls(
            key, current, float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e))),
            float(np.degrees(np.max(np.abs(r.x[:, 1])))),
            float(np.sum(r.saturated) * r.config.scenario.ts), r,
        )  # fmt: skip

    @property
    def diverged(self) -> bool:
        """Whether the run left the floating-point range."""
        return self.result is None

    def to_dict(self) -> dict[str, Any]:
        return {
            "current_w_m_s": self.current_w,
            "rmse_m": json_number(self.rmse_m),
            "max_abs_m": json_number(self.max_abs_m),
            "max_pitch_deg": json_number(self.max_pitch_deg),
            "saturated_s": json_number(self.saturated_s),
            "diverged": self.diverged,
        }


def _rmse(mc: MonteCarloResult) -> dict[str, Any]:
    """Mean, p95 and max of the runs' depth RMSE over the finite ones, and how many are not."""
    v = np.asarray(mc.per_run["tracking.z.rmse"], dtype=float)
    finite = v[np.isfinite(v)]
    if not finite.size:
        return {"mean": math.nan, "p95": math.nan, "max": math.nan, "not_finite": v.size}
    return {
        "mean": float(np.mean(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(np.max(finite)),
        "not_finite": int(v.size - finite.size),
    }


def _margin_dict(m: LoopMargins) -> dict[str, Any]:
    return {
        "stable": bool(m.stable),
        "gm_upper_db": json_number(m.gm_upper_db),
        "gm_lower_db": json_number(m.gm_lower_db),
        "pm_deg": json_number(m.pm_deg),
        "disk_margin": json_number(m.disk_margin),
    }


Table = tuple[list[str], list[list[Any]], str]


@dataclass(frozen=True)
class VehicleCheck(Verdict):
    """A design flown on its nonlinear vehicle, each result beside its design model's
    (:func:`check_on_vehicle`).

    Attributes
    ----------
    config : Config
        The design as checked (its truth the vehicle).
    margins : dict of str to LoopMargins
        Every loop's margins on the design model (the loop analysis has no other).
    sweep_vehicle, sweep_design : SweepBatch
        The noise-free step of every size on the vehicle and on the design model (one
        design: row 0).
    profile : dict of str to ProfileRun
        The design's scenario, by the keys of :data:`PROFILE_RUNS`.
    montecarlo, montecarlo_design : MonteCarloResult
        The campaign on the vehicle (noise seeds and coefficient errors) and the same
        noise seeds on the design model.
    """

    config: Config
    margins: dict[str, LoopMargins]
    sweep_vehicle: SweepBatch
    sweep_design: SweepBatch
    profile: dict[str, ProfileRun]
    montecarlo: MonteCarloResult
    montecarlo_design: MonteCarloResult

    @property
    def sizes_m(self) -> tuple[float, ...]:
        """The step sizes of the sweep [m]."""
        return self.sweep_vehicle.sizes_m

    @property
    def current_w(self) -> float:
        """The vertical current of the profile's current run [m/s]."""
        return self.profile["current"].current_w

    @property
    def stable(self) -> bool:
        """Every loop stable on the design model."""
        return all(m.stable for m in self.margins.values())

    @property
    def bounded_fraction(self) -> float:
        """Fraction of the vehicle's Monte Carlo runs whose depth error stayed bounded."""
        return self.montecarlo.bounded_fraction

    @property
    def passed(self) -> bool:
        """Every loop stable on the design model, and every Monte Carlo run on the vehicle
        bounded at its end."""
        return self.stable and self.bounded_fraction == 1.0

    def __str__(self) -> str:
        """The verdict and :meth:`tables` as text."""
        out = [f"vehicle check: {'PASSED' if self.passed else 'FAILED'}"]
        for header, rows, caption in self.tables():
            cells = [header] + [[_text_cell(v) for v in row] for row in rows]
            widths = [max(len(r[j]) for r in cells) for j in range(len(header))]
            out += ["", caption]
            out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                    for r in cells]  # fmt: skip
        return "\n".join(out)

    def _sweep_dict(self, s: SweepBatch) -> dict[str, Any]:
        return {
            "settling_time_s": [json_number(v) for v in s.settling_time_s[0]],
            "overshoot_pct": [json_number(v) for v in s.overshoot_pct[0]],
            "saturated_s": [json_number(v) for v in s.saturated_s[0]],
            "settled": [bool(math.isfinite(v)) for v in s.settling_time_s[0]],
        }

    def _mc_dict(self, mc: MonteCarloResult) -> dict[str, Any]:
        return {
            "runs": mc.n,
            "bounded_fraction": mc.bounded_fraction,
            "tail_bound_m": mc.tail_bound_m,
            "rmse_m": {
                k: v if k == "not_finite" else json_number(v) for k, v in _rmse(mc).items()
            },
            "coefficient_errors": {i.name: i.half_width for i in mc.vary},
        }

    def to_dict(self) -> dict[str, Any]:
        """Every number of the check, JSON-ready (non-finite numbers as None)."""
        return {
            "speed_m_s": self.config.plant.speed,
            "margins": {k: _margin_dict(m) for k, m in self.margins.items()},
            "steps": {
                "sizes_m": list(self.sizes_m),
                "run_after_step_s": self.sweep_vehicle.run_after_step_s,
                "vehicle": self._sweep_dict(self.sweep_vehicle),
                "design_model": self._sweep_dict(self.sweep_design),
            },
            "profile": {k: p.to_dict() for k, p in self.profile.items()},
            "montecarlo": {
                "vehicle": self._mc_dict(self.montecarlo),
                "design_model": self._mc_dict(self.montecarlo_design),
            },
            "stable": self.stable,
            "passed": self.passed,
        }

    def __repr__(self) -> str:
        n_stable = sum(m.stable for m in self.margins.values())
        settled = [int(np.sum(np.isfinite(s.settling_time_s))) for s in
                   (self.sweep_vehicle, self.sweep_design)]  # fmt: skip
        p, mc = self.profile, self.montecarlo
        return (
            f"VehicleCheck({self.config.controller.structure} on {self.config.plant.model} at "
            f"{self.config.plant.speed:g} m/s: {n_stable}/{len(self.margins)} loops stable on "
            f"the design model; steps settled {settled[0]}/{len(self.sizes_m)} (design model "
            f"{settled[1]}); profile depth RMSE {_f(p['vehicle'].rmse_m, ' m')}, in "
            f"{self.current_w:g} m/s current {_f(p['current'].rmse_m, ' m')}, design model "
            f"{_f(p['design_model'].rmse_m, ' m')}; Monte Carlo {mc.n} runs, bounded "
            f"{100 * mc.bounded_fraction:.1f} %, RMSE mean {_f(_rmse(mc)['mean'], ' m')})"
        )

    # ------------------------------------------------------------------ tables

    def _intro(self) -> str:
        c = self.config
        return (
            f"The {c.controller.structure} design flown on the nonlinear {c.plant.model} "
            f"vehicle at {c.plant.speed:g} m/s through the water ([{c.plant.model}]), each "
            "result beside the same design flown on its own linear design model ([vehicle], "
            "plant.model = 'linear'), which the margins, the tuning and the filter are built on."
        )

    def _margins_table(self) -> Table:
        rows: list[list[Any]] = [
            [key, Mark("yes" if m.stable else "NO", m.stable), _f(m.gm_upper_db, " dB"),
             _f(m.gm_lower_db, " dB"), _f(m.pm_deg, "°"), _f(m.disk_margin)]
            for key, m in self.margins.items()
        ]  # fmt: skip
        return (
            ["loop", "stable", "GM up", "GM down", "PM", "disk margin α"], rows,
            "Margins of every loop on the design model (the vehicle's own are not defined: "
            "it is nonlinear); the flights below test them.",
        )  # fmt: skip

    def _sweep_table(self) -> Table:
        def cells(s: SweepBatch, j: int) -> list[Any]:
            t, o = float(s.settling_time_s[0, j]), float(s.overshoot_pct[0, j])
            settle = Mark("never", False) if math.isnan(t) else Mark(f"{t:.3g} s", True)
            return [settle, _f(o, " %")]

        rows = [[f"{size:g} m", *cells(self.sweep_vehicle, j), *cells(self.sweep_design, j)]
                for j, size in enumerate(self.sizes_m)]  # fmt: skip
        after = self.sweep_vehicle.run_after_step_s
        return (
            ["step", "vehicle: settling (±2 %)", "vehicle: overshoot",
             "design model: settling", "design model: overshoot"], rows,
            f"Noise-free steps of every size, each run {after:.4g} s past its step (the run "
            "scales with the design model's speed); never: not within ±2 % of the size by the "
            "end of the run (a size the loop cannot reach, or does not hold, in that time).",
        )  # fmt: skip

    def _profile_table(self) -> Table:
        rows = []
        for key, p in self.profile.items():
            label = PROFILE_RUNS[key] + (" (diverged)" if p.diverged else "")
            rows.append([label, _f(p.current_w, " m/s"), _f(p.rmse_m, " m"),
                         _f(p.max_abs_m, " m"), _f(p.max_pitch_deg, "°"),
                         _f(p.saturated_s, " s")])  # fmt: skip
        sc = self.config.scenario
        return (
            ["run", "current w_c (down)", "depth RMSE", "max |z_ref − z|", "max |θ|",
             "fin command clipped"], rows,
            f"The design's scenario ({sc.duration:g} s at ts = {sc.ts:g} s, seed "
            f"{self.config.sensor.seed}); the pitch θ and the fin command are the design "
            "model's state and command, as the loop sees them (on the vehicle, about the "
            "operating point its signals are referred to).",
        )  # fmt: skip

    def _mc_table(self) -> Table:
        rows: list[list[Any]] = []
        mcs = (self.montecarlo, self.montecarlo_design)
        stats = [_rmse(mc) for mc in mcs]
        rows.append(["runs", *(str(mc.n) for mc in mcs)])
        rows.append(["varied", f"{len(self.montecarlo.vary)} coefficients ±20 %"
                     if all(i.relative and i.half_width == 0.2 for i in self.montecarlo.vary)
                     else ", ".join(i.describe() for i in self.montecarlo.vary) or "seeds",
                     "noise seeds only"])  # fmt: skip
        rows.append(["bounded at the end", *(
            Mark(f"{100 * mc.bounded_fraction:.1f} %", mc.bounded_fraction == 1.0) for mc in mcs
        )])  # fmt: skip
        for key, label in (("mean", "depth RMSE, mean"), ("p95", "depth RMSE, p95"),
                           ("max", "depth RMSE, max")):  # fmt: skip
            rows.append([label, *(_f(s[key], " m") for s in stats)])
        if any(s["not_finite"] for s in stats):
            rows.append(["runs diverged", *(str(s["not_finite"]) for s in stats)])
        return (
            ["", "vehicle", "design model"], rows,
            f"Monte Carlo over the design's scenario: {self.montecarlo.n} noise seeds, on the "
            "vehicle each with its coefficients sampled uniformly within their errors; bounded: "
            f"|z_ref − z| ≤ {self.montecarlo.tail_bound_m:g} m over the last quarter of the run.",
        )  # fmt: skip

    def tables(self) -> list[Table]:
        """The check as ``(header, rows, caption)`` tables: margins, steps, profile, Monte
        Carlo (a verdict cell is a :class:`~depth_design.core.html.Mark`)."""
        return [self._margins_table(), self._sweep_table(), self._profile_table(),
                self._mc_table()]  # fmt: skip

    def _repr_html_(self) -> str:
        return "".join(html_table(h, r, c) for h, r, c in self.tables())

    # ------------------------------------------------------------------ figures

    def figures(self) -> dict[str, Figure]:
        """``"steps"`` (settling and overshoot against the size), ``"profile"`` (depth,
        pitch and fin command of the three runs overlaid) and ``"montecarlo"`` (the fan of
        the vehicle's Monte Carlo depth responses)."""
        return {
            "steps": self._steps_figure(),
            "profile": self._profile_figure(),
            "montecarlo": self.montecarlo.plot()["fan"],
        }

    def _steps_figure(self) -> Figure:
        fig = Figure(figsize=(10, 3.8), layout="constrained")
        ax_t, ax_o = fig.subplots(1, 2)
        sizes = np.array(self.sizes_m)
        top = self.sweep_vehicle.run_after_step_s
        for s, key in ((self.sweep_vehicle, "vehicle"), (self.sweep_design, "design_model")):
            color, ls = _STYLE[key]
            label = "vehicle" if key == "vehicle" else "design model"
            t = s.settling_time_s[0]
            ax_t.plot(sizes, t, "o" + ls, color=color, label=label)
            never = ~np.isfinite(t)
            if np.any(never):
                ax_t.plot(sizes[never], np.full(int(never.sum()), top), "x", color=color, ms=9,
                          label=f"{label}: never")  # fmt: skip
            ax_o.plot(sizes, np.clip(s.overshoot_pct[0], 0.0, 1e3), "o" + ls, color=color,
                      label=label)  # fmt: skip
        ax_t.axhline(top, color="0.5", lw=0.8, ls=":")
        ax_t.set(xscale="log", xlabel="step [m]", ylabel="settling time (±2 %) [s]",
                 title="Settling (x: never, at the run's end)")  # fmt: skip
        ax_o.set(xscale="log", xlabel="step [m]", ylabel="overshoot [%] (≤ 1000 shown)",
                 title="Overshoot")  # fmt: skip
        for a in (ax_t, ax_o):
            a.grid(True, which="both", alpha=0.3)
            a.legend(fontsize="small")
        return fig

    def _profile_figure(self) -> Figure:
        fig = Figure(figsize=(10, 7.5), layout="constrained")
        ax_z, ax_p, ax_u = fig.subplots(3, 1, sharex=True)
        runs = [p.result for p in self.profile.values() if p.result is not None]
        if runs:
            ax_z.plot(runs[0].t, runs[0].z_ref, "k--", lw=1.0, label="z_ref")
        lim_z, lim_p = [0.0, 0.0], [0.0, 0.0]
        for key, p in self.profile.items():
            r = p.result
            if r is None:
                continue
            color, ls = _STYLE[key]
            label = PROFILE_RUNS[key] + (f" ({p.current_w:g} m/s)" if key == "current" else "")
            pitch = -np.degrees(r.x[:, 1])  # nose up, as the vehicle's θ
            ax_z.plot(r.t, r.x[:, 0], ls, color=color, lw=1.0, label=label)
            ax_p.plot(r.t, pitch, ls, color=color, lw=1.0, label=label)
            ax_u.plot(r.t, np.degrees(r.delta_cmd), ls, color=color, lw=1.0, label=label)
            if key != "design_model":  # the axes fit the vehicle (the model may diverge)
                lim_z = [min(lim_z[0], r.x[:, 0].min(), r.z_ref.min()),
                         max(lim_z[1], r.x[:, 0].max(), r.z_ref.max())]  # fmt: skip
                lim_p = [min(lim_p[0], pitch.min()), max(lim_p[1], pitch.max())]
        for ax, (lo, hi) in ((ax_z, lim_z), (ax_p, lim_p)):
            pad = 0.1 * (hi - lo) or 1.0
            if math.isfinite(lo) and math.isfinite(hi):
                ax.set_ylim(lo - pad, hi + pad)
        ax_z.invert_yaxis()
        lim = math.degrees(self.config.controller.u_limit)
        for s in (-lim, lim):
            ax_u.axhline(s, color="C3", ls=":", lw=1)
        ax_z.set(ylabel="depth [m]", title="The design's scenario on the vehicle and on its model")
        ax_p.set(ylabel="pitch θ, nose up [deg]")
        ax_u.set(xlabel="time [s]", ylabel="fin command [deg]", ylim=(-1.15 * lim, 1.15 * lim))
        for a in (ax_z, ax_p, ax_u):
            a.grid(True, alpha=0.3)
            a.legend(fontsize="small", loc="best")
        return fig

    # ------------------------------------------------------------------ the report

    def add_to_report(self, report: Report) -> None:
        """Add the section :data:`SECTION_TITLE` (tables and figures) to ``report``; its
        status is ``"pass"`` when :attr:`passed`."""
        s = report.add_section(SECTION_TITLE, status="pass" if self.passed else "fail")
        s.add_text(self._intro())
        figs = self.figures()
        captions = {
            1: ("steps", "Settling time and overshoot against the step size, vehicle and design "
                "model."),
            2: ("profile", "Depth against the reference, pitch and fin command of the three "
                "runs; the axes fit the vehicle's runs."),
            3: ("montecarlo", f"The vehicle's depth over its {self.montecarlo.n} Monte Carlo "
                "runs (percentile bands)."),
        }  # fmt: skip
        for i, (header, rows, caption) in enumerate(self.tables()):
            s.add_table(header, [[_report_cell(v) for v in row] for row in rows], caption)
            if i in captions:
                name, text = captions[i]
                s.add_figure(figs[name], text)
        verdict = (
            "Every loop is stable on the design model and every Monte Carlo run on the vehicle "
            "stayed bounded."
            if self.passed
            else f"{'Every loop is stable' if self.stable else 'Not every loop is stable'} on "
            f"the design model; {100 * self.bounded_fraction:.1f} % of the Monte Carlo runs on "
            "the vehicle stayed bounded."
        )
        s.add_text(verdict)


def _text_cell(value: Any) -> str:
    if isinstance(value, Mark):
        return value.text
    return value if isinstance(value, str) else fmt_number(value)


def _report_cell(value: Any) -> Any:
    if isinstance(value, Mark):
        return Cell(value.text, {True: "pass", False: "fail", None: ""}[value.passed])
    return value


def _variants(models: LoopModels, current_w: float) -> dict[str, LoopModels]:
    c = models.config
    return {
        "vehicle": models.with_config(c.with_(plant={"current_w": 0.0})),
        "current": models.with_config(c.with_(plant={"current_w": current_w})),
        "design_model": models.with_config(c.with_(plant={"model": "linear"})),
    }


@checked(design=_DESIGN, current_w=Interval(-5.0, 5.0), mc_runs=IntInterval(2, None),
         mc_vary=InstanceOf(str, "a string of name=±X% items"))  # fmt: skip
def check_on_vehicle(
    design: Config | LoopModels,
    *,
    sizes: Sequence[float] = STEP_SIZES_M,
    current_w: float = DEFAULT_CURRENT_W,
    mc_runs: int = DEFAULT_MC_RUNS,
    mc_vary: str = DEFAULT_COEFFICIENT_ERRORS,
) -> VehicleCheck:
    """Fly a design on its nonlinear vehicle, each result beside its design model's.

    The step sweep and the Monte Carlo campaign fly the design's truth as configured
    (``[plant]``, its current included); the profile flies the design's scenario with
    ``plant.current_w`` set to 0 and to ``current_w``. The design model's runs are the
    same design with ``plant.model = "linear"``. The seeds are the design's
    (``sensor.seed``). The design's warnings are issued once; its runs' are not repeated.

    Parameters
    ----------
    design : Config or LoopModels
        A design whose truth is nonlinear (``plant.model`` other than ``"linear"``).
    sizes : sequence of float
        The steps of the sweep [m] (default
        :data:`~depth_design.tuning.evaluation.STEP_SIZES_M`, 0.2–30 m).
    current_w : float
        The vertical current of the profile's current run [m/s], positive down.
    mc_runs : int
        Runs of the Monte Carlo campaign, ≥ 2 (on the vehicle, and as many on the model).
    mc_vary : str
        The coefficients sampled in the vehicle's runs (``"name=±X%,…"``, the keys of the
        truth's section; :func:`~depth_design.campaigns.sampling.parse_vary`).

    Returns
    -------
    VehicleCheck

    Raises
    ------
    ConfigError
        When the design's truth is linear, on a bad argument, or on a ``mc_vary`` item
        that does not name a coefficient of the truth or leaves its range.

    Examples
    --------
    >>> from depth_design.model.design_reduction import reduce_to_design
    >>> from depth_design.model.remus100 import Remus100, linearize
    >>> model = reduce_to_design(linearize(Remus100(), 1.5)).to_vehicle()
    >>> cfg = Config().with_(
    ...     vehicle=model, plant={"model": "remus100", "speed": 1.5},
    ...     controller={"structure": "lqi", "u_limit_deg": 13.6},
    ...     reference={"bandwidth_rad_s": 1.0},
    ...     scenario={"ts": 0.1, "duration": 30.0, "steps": ((2.0, 2.0),), "disturbance": (),
    ...               "sine_amplitude": 0.0})
    >>> check = check_on_vehicle(cfg, sizes=(1.0, 30.0), mc_runs=4)
    >>> check.sizes_m, check.stable, check.montecarlo.n
    ((1.0, 30.0), True, 4)
    >>> p = check.profile
    >>> p["current"].current_w, bool(p["current"].rmse_m != p["vehicle"].rmse_m)
    (0.1, True)
    >>> sorted(check.figures())
    ['montecarlo', 'profile', 'steps']
    """
    models = as_models(design)
    config = models.config
    if config.plant.linear:
        raise ConfigError(
            "check_on_vehicle: the design's truth is its linear design model (plant.model = "
            "'linear'); set [plant] model = 'remus100' to check it on a vehicle"
        )
    items: tuple[VaryItem, ...] = parse_vary(mc_vary, config)
    variants = _variants(models, current_w)
    linear = variants["design_model"]
    warn_design(models)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)  # issued once, just above
        margins = design_margins(linear)
        sweeps = [sweep_batch([m], sizes) for m in (models, linear)]
        profile = {key: ProfileRun.fly(key, m) for key, m in variants.items()}
        mc = run_montecarlo(models, mc_runs, vary=items, progress=False)
        mc_design = run_montecarlo(linear, mc_runs, progress=False)
    return VehicleCheck(config, margins, sweeps[0], sweeps[1], profile, mc, mc_design)
