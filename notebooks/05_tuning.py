# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 5 · Tuning: by hand, automatically, and beyond the PID
#
# First by hand: sliders for `kp`, `ki` and `kd` that redraw the Bode plot, the margins of
# every loop and the closed-loop response of a 10 m step as they move (run the notebook in
# Jupyter to use them; the rendered page shows the callback's output for the starting point
# and for a second point set programmatically, as the test suite runs it headless). Then the
# automatic tuners of `depth_design.tuning`: the closed-form crossover placement and the
# differential-evolution search under margin constraints (on a small budget here; the
# committed `examples/tuned_pid.toml` is the full search's result). Finally the tuned PID,
# the cascade and the LQI designs of `examples/` compared side by side with the paper's gains
# (`depth_design.compare`).

# %%
# %matplotlib inline
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import ipywidgets as widgets
import matplotlib as mpl
from IPython.display import Markdown, clear_output, display
from matplotlib.figure import Figure

from depth_design import Config, load_config, simulate
from depth_design.analysis.gate import check_margins
from depth_design.analysis.margins import LoopMargins
from depth_design.analysis.plots import bode_figure
from depth_design.compare import compare_designs, default_designs
from depth_design.diagnostics import DepthDesignWarning
from depth_design.step import step_config, step_report
from depth_design.tuning import design_margins, pid_from_crossover, tune_pid

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80
EXAMPLES = Path("..") / "examples"
start = load_config(EXAMPLES / "passing_pid.toml")

# %% [markdown]
# ## By hand: sliders for `kp`, `ki`, `kd`
#
# The callback `evaluate(kp, ki, kd)` computes the margins of the three loops
# (`depth_design.tuning.design_margins`, the analysis layer), checks them against the gate's
# thresholds and simulates the nonlinear loop over a 10 m step
# (`depth_design.step.step_config`, 60 s); `render` draws it. The sliders call both.


# %%
@dataclass(frozen=True)
class Evaluation:
    """What the sliders show for one set of gains."""

    config: Config
    margins: dict[str, LoopMargins]
    gate_passed: bool
    settling_s: float | None
    overshoot_pct: float
    saturated_pct: float
    run: object


def evaluate(kp: float, ki: float, kd: float) -> Evaluation:
    cfg = replace(start, controller=replace(start.controller, kp=kp, ki=ki, kd=kd))
    margins = design_margins(cfg)
    step_cfg = step_config(cfg)
    step_cfg = replace(step_cfg, scenario=replace(step_cfg.scenario, duration=60.0))
    run = simulate(step_cfg)
    rep = step_report(run)
    return Evaluation(cfg, margins, check_margins(margins).passed, rep.settling_time_s,
                      rep.overshoot_pct, 100 * rep.saturation_fraction, run)  # fmt: skip


def render(ev: Evaluation) -> Figure:
    c = ev.config.controller
    fig = bode_figure(list(ev.margins.values()),
                      title=f"kp = {c.kp:.4g}, ki = {c.ki:.4g}, kd = {c.kd:.4g}")  # fmt: skip
    display(fig)
    resp = Figure(figsize=(8, 3.2), layout="constrained")
    ax = resp.subplots()
    ax.plot(ev.run.t, ev.run.z_ref, "k--", lw=1, label="reference")
    ax.plot(ev.run.t, ev.run.x[:, 0], lw=1.2, label="depth")
    settle = "never" if ev.settling_s is None else f"{ev.settling_s:.1f} s"
    ax.set(
        xlabel="time [s]",
        ylabel="depth [m]",
        title=f"10 m step: settles in {settle}, overshoot {ev.overshoot_pct:.0f} %, "
        f"saturated {ev.saturated_pct:.0f} %; gate {'PASSED' if ev.gate_passed else 'FAILED'}",
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    display(resp)
    rows = ["| loop | stable | GM [dB] | PM [deg] | Ms |", "|---|---|---|---|---|"]
    rows += [f"| {k} | {m.stable} | {m.gm_db:.2f} | {m.pm_deg:.1f} | {m.ms:.2f} |"
             for k, m in ev.margins.items()]  # fmt: skip
    display(Markdown("\n".join(rows)))
    return fig


c0 = start.controller
sliders = {
    name: widgets.FloatLogSlider(value=value, base=10, min=lo, max=hi, step=0.01,
                                 description=name, readout_format=".4g",
                                 continuous_update=False)
    for name, value, lo, hi in (("kp", c0.kp, -3, 0), ("ki", c0.ki, -5, -1), ("kd", c0.kd, -3, 0))
}  # fmt: skip
out = widgets.Output()
evaluations: list[Evaluation] = []


def on_change(_change: object = None) -> None:
    ev = evaluate(*(s.value for s in sliders.values()))
    evaluations.append(ev)
    with out:
        clear_output(wait=True)
        render(ev)


for s in sliders.values():
    s.observe(on_change, names="value")
display(widgets.VBox([widgets.HBox(list(sliders.values())), out]))

# %% [markdown]
# Headless, the callback is exercised directly: once at the starting point, then with a
# slider moved programmatically (which fires the same observer a user's drag fires).

# %%
first = evaluate(c0.kp, c0.ki, c0.kd)
render(first)
sliders["kp"].value = 2.5 * c0.kp  # fires on_change, as a user's drag would
moved = evaluations[-1]
render(moved)
print(f"kp {c0.kp:g} → {moved.config.controller.kp:.4g}: continuous PM "
      f"{first.margins['continuous'].pm_deg:.1f}° → {moved.margins['continuous'].pm_deg:.1f}°, "
      f"gate {'PASSED' if first.gate_passed else 'FAILED'} → "
      f"{'PASSED' if moved.gate_passed else 'FAILED'}")  # fmt: skip

# %% [markdown]
# ## The automatic tuners
#
# `pid_from_crossover` places the gain crossover at `W` with phase margin `P` in closed form
# from the plant's frequency response there (integral zero a decade below `W`). `tune_pid`
# minimises a time-domain cost of the nonlinear loop (ITAE of a 10 m step and of the
# scenario, plus the saturated time) under hard margin constraints on every loop, with
# `scipy.optimize.differential_evolution`; here on a deliberately small budget.

# %%
analytic = pid_from_crossover(Config(), crossover_rad_s=0.3, target_pm_deg=60.0)
small = tune_pid(Config(), seed=0, maxiter=1, popsize=3)  # a demonstration budget
tuned_file = load_config(EXAMPLES / "tuned_pid.toml")
rows = ["| design | kp | ki | kd | GM [dB] (estimator loop) | PM [deg] | candidates |",
        "|---" * 7 + "|"]  # fmt: skip
for name, res in (("crossover 0.3 rad/s, PM 60°", analytic), ("DE, small budget", small)):
    g, m = res.gains(), res.margins["estimator_loop"]
    rows.append(f"| {name} | {g['kp']:.4g} | {g['ki']:.4g} | {g['kd']:.4g} | {m.gm_db:.2f} "
                f"| {m.pm_deg:.1f} | {res.n_candidates} |")  # fmt: skip
tc = tuned_file.controller
rows.append(f"| examples/tuned_pid.toml | {tc.kp:.4g} | {tc.ki:.4g} | {tc.kd:.4g} | — | — | — |")
display(Markdown("\n".join(rows)))

# %% [markdown]
# ## PID, cascade and LQI compared
#
# The designs committed in `examples/`, each measured by the analysis layer (margins of
# every loop) and the reference loop (a 10 m step and the paper's scenario).

# %%
comparison = compare_designs(default_designs(EXAMPLES))
display(Markdown(comparison.table()))
display(comparison.plot())

# %% [markdown]
# ## What it found

# %%
print(f"Sliders: at kp = {c0.kp:g}, ki = {c0.ki:g}, kd = {c0.kd:g} the gate "
      f"{'passes' if first.gate_passed else 'fails'} (continuous GM "
      f"{first.margins['continuous'].gm_db:.2f} dB, PM {first.margins['continuous'].pm_deg:.1f}°);"
      f" at kp = {moved.config.controller.kp:.4g} it "
      f"{'passes' if moved.gate_passed else 'fails'} (GM {moved.margins['continuous'].gm_db:.2f} "
      f"dB, PM {moved.margins['continuous'].pm_deg:.1f}°).")  # fmt: skip
ma = analytic.margins["continuous"]
print(f"Closed-form PID for W = 0.3 rad/s, PM 60°: kp {analytic.gains()['kp']:.4g}, ki "
      f"{analytic.gains()['ki']:.4g}, kd {analytic.gains()['kd']:.4g}; measured PM "
      f"{ma.pm_deg:.2f}° at {ma.wgc_rad_s:.4f} rad/s.")  # fmt: skip
print(
    f"Differential evolution on a small budget: {small.n_candidates} candidates "
    f"({small.n_simulated} simulated) in {small.wall_time_s:.1f} s, cost {small.cost:.1f}."
)
for name, r in comparison.results.items():
    est, settle = r.margins["estimator_loop"], r.step.settling_time_s
    settle_text = "never" if settle is None else f"{settle:.1f} s"
    print(f"{name}: estimator loop {'stable' if est.stable else 'UNSTABLE'}, GM "
          f"{est.gm_db:.2f} dB, PM {est.pm_deg:.1f}°; 10 m step settles in {settle_text} with "
          f"{r.step.overshoot_pct:.1f} % overshoot; rmse_z_30_40 "
          f"{r.scenario['rmse_z_30_40']:.4f} m.")  # fmt: skip
