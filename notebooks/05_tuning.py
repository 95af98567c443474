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
# Jupyter to use them; the rendered page shows what the tuner shows for the starting point
# and for a second point set programmatically, as the test suite runs it headless). Then the
# automatic tuners of `depth_design.tuning`: the closed-form crossover placement and the
# differential-evolution search under margin and time-domain constraints, run here with its
# default options (the committed `examples/tuned_pid.toml` is that search's result). Finally
# the tuned PID,
# the cascade and the LQI designs of `examples/` compared side by side with the paper's gains
# (`depth_design.tuning.compare`).

# %%
# %matplotlib inline
import warnings
from pathlib import Path

import matplotlib as mpl
from IPython.display import Markdown, display

import depth_design as dd
from depth_design.system.warnings import DepthDesignWarning
from depth_design.tuning.analytic import pid_from_crossover
from depth_design.tuning.compare import compare_designs, default_designs

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80
EXAMPLES = Path("..") / "examples"
start = dd.Design.from_toml(EXAMPLES / "passing_pid.toml")
c0 = start.config.controller

# %% [markdown]
# ## By hand: sliders for `kp`, `ki`, `kd`
#
# `start.sliders()` (`depth_design.interactive.sliders`) gives one logarithmic slider per gain,
# over the bounds the tuner searches. Each move builds the new design (its unchanged models
# reused), computes the margins of the three loops (`Design.margins`), checks them against
# the gate's thresholds (`Design.check`) and simulates the nonlinear loop over a 10 m step
# (`Design.step`, 60 s), and shows the verdict, the margins, the Bode plot and the step.

# %%
tuner = start.sliders()
display(tuner)

# %% [markdown]
# Headless, the tuner is driven from code: its first view is the starting point, and
# `tuner.set(kp=…)` moves a slider (which fires the same observer a user's drag fires) and
# returns the view it shows.

# %%
first = tuner.current
display(first, first.plot(), first.step.plot())
moved = tuner.set(kp=2.5 * c0.kp)
display(moved, moved.plot(), moved.step.plot())
pm0, pm1 = (v.margins.loops["continuous"].pm_deg for v in (first, moved))
print(f"kp {c0.kp:g} → {moved.design.config.controller.kp:.4g}: continuous PM "
      f"{pm0:.1f}° → {pm1:.1f}°, gate {'PASSED' if first.gate.passed else 'FAILED'} → "
      f"{'PASSED' if moved.gate.passed else 'FAILED'}")  # fmt: skip

# %% [markdown]
# ## The automatic tuners
#
# `pid_from_crossover` places the gain crossover at `W` with phase margin `P` in closed form
# from the plant's frequency response there (integral zero a decade below `W`).
# `Design.tune` minimises a time-domain cost of the nonlinear loop (the ITAE of noise-free
# steps from 0.2 m to 30 m, of the hold run with a persistent offset and of the scenario,
# plus the saturated time) under hard constraints: the margins of every loop, and the
# structure's time-domain requirements (for the PID, a hold run that ends within 0.03 m:
# real integral action), with `scipy.optimize.differential_evolution`. It runs here with its
# default options, the search of `depth-design tune`; each candidate's margins are computed
# with the whole population's at once and its runs go through the compiled batch engine.
# Each result shows its gains, the margins of every loop, its steps and what the search
# cost; `dd.Design(result.config)` is the tuned design.

# %%
paper = dd.Design.paper()
analytic = pid_from_crossover(paper.config, crossover_rad_s=0.3, target_pm_deg=60.0)
searched = paper.tune(structure="pid", seed=0)  # the default options of `depth-design tune`
tuned_file = dd.Design.from_toml(EXAMPLES / "tuned_pid.toml")
display(analytic, searched, tuned_file)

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
mf, mm = first.margins.loops["continuous"], moved.margins.loops["continuous"]
print(f"Sliders: at kp = {c0.kp:g}, ki = {c0.ki:g}, kd = {c0.kd:g} the gate "
      f"{'passes' if first.gate.passed else 'fails'} (continuous GM {mf.gm_db:.2f} dB, PM "
      f"{mf.pm_deg:.1f}°); at kp = {moved.design.config.controller.kp:.4g} it "
      f"{'passes' if moved.gate.passed else 'fails'} (GM {mm.gm_db:.2f} dB, PM "
      f"{mm.pm_deg:.1f}°).")  # fmt: skip
ma = analytic.margins["continuous"]
print(f"Closed-form PID for W = 0.3 rad/s, PM 60°: kp {analytic.gains()['kp']:.4g}, ki "
      f"{analytic.gains()['ki']:.4g}, kd {analytic.gains()['kd']:.4g}; measured PM "
      f"{ma.pm_deg:.2f}° at {ma.wgc_rad_s:.4f} rad/s.")  # fmt: skip
print(
    f"Differential evolution with its default options: {searched.n_candidates} candidates "
    f"({searched.n_simulated} simulated) in {searched.wall_time_s:.1f} s, cost "
    f"{searched.cost:.1f}; the hold run ends {searched.hold.end_error_m:.4f} m off."
)
for name, r in comparison.results.items():
    est, settle = r.margins["estimator_loop"], r.step.settling_time_s
    settle_text = "never" if settle is None else f"{settle:.1f} s"
    print(f"{name}: estimator loop {'stable' if est.stable else 'UNSTABLE'}, GM "
          f"{est.gm_db:.2f} dB, PM {est.pm_deg:.1f}°; 10 m step settles in {settle_text} with "
          f"{r.step.overshoot_pct:.1f} % overshoot; rmse_z_30_40 "
          f"{r.scenario.rmse_z_30_40:.4f} m.")  # fmt: skip
