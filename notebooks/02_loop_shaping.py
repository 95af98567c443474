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
# # 2 · Loop shaping of the depth PID
#
# The frequency-domain view of a design: Bode plots with the gain and phase margins marked,
# the Nyquist curve, the root locus against the overall loop gain with the design point, maps
# of the gain and phase margins against `kp` and `kd`, the sensitivity `S` and complementary
# sensitivity `T` (with the rest of the gang of four), and the closed-loop time response of
# the same design beside them. Two designs: the paper's published gains and
# `examples/passing_pid.toml`, a PID that passes the margin gate (GM ≥ 6 dB, PM ≥ 45° in
# every loop). Each is a `depth_design.Design`, whose methods give the margins, the gate and
# the figures; the margin maps use `depth_design.analysis.batch_margins` and the gang of four
# `depth_design.analysis.plots`.

# %%
# %matplotlib inline
import warnings
from pathlib import Path

import matplotlib as mpl
import numpy as np
from IPython.display import display
from matplotlib.figure import Figure

import depth_design as dd
from depth_design.analysis.batch_margins import config_margins
from depth_design.analysis.plots import bode_figure, gang_of_four_figure
from depth_design.system.warnings import DepthDesignWarning

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80

paper = dd.Design.paper()
design = dd.Design.from_toml(Path("..") / "examples" / "passing_pid.toml")
c = design.config.controller
print(f"passing design: kp = {c.kp:g} rad/m, ki = {c.ki:g} rad/(m·s), kd = {c.kd:g} rad·s/m")

# %% [markdown]
# ## Margins of every loop
#
# `continuous` is `L(s) = C(s)·G(s)` with the ideal PID; `discrete` the loop as the simulation
# runs it with the depth fed back (Euler, `ts = 0.02 s`); `estimator_loop` the loop broken at
# the plant input with the steady-state Kalman filter inside it. `margins()` computes them
# once per design; `check()` is the CI gate on them.

# %%
margins = {"paper": paper.margins(), "passing": design.margins()}
display(margins["paper"], margins["passing"])
gate = design.check()
display(gate)

# %% [markdown]
# ## Bode plot with the margins marked

# %%
display(design.bode())
display(bode_figure([margins["paper"].loops["continuous"], margins["passing"].loops["continuous"]],
                    title="Continuous loop: paper gains against the passing design"))  # fmt: skip

# %% [markdown]
# ## Nyquist

# %%
design.nyquist()

# %% [markdown]
# ## Root locus against the overall gain
#
# The closed-loop poles of `k·L(s)` as `k` runs from 10⁻³ to 30; the design is `k = 1`. For the
# paper's loop the design point lies past the crossing of the imaginary axis.

# %%
for name, d in (("Passing design", design), ("Paper gains", paper)):
    fig = d.root_locus("continuous")
    fig.axes[0].set_title(f"{name}: root locus of k·L(s)")
    display(fig)

# %% [markdown]
# ## Gain and phase margins against `kp` and `kd`
#
# With `ki` held at the passing design's value, the critical gain margin and the phase margin
# of the continuous loop on a grid of `kp` and `kd` (vectorised,
# `depth_design.analysis.batch_margins`); the white area is unstable.

# %%
kp_grid = np.geomspace(1e-3, 0.05, 60)
kd_grid = np.geomspace(1e-3, 0.15, 60)
KP, KD = np.meshgrid(kp_grid, kd_grid)
gains = np.column_stack([KP.ravel(), np.full(KP.size, c.ki), KD.ravel()])
sweep = config_margins(design.config, gains=gains)
gm_map = np.where(sweep.stable, sweep.gm_db, np.nan).reshape(KP.shape)
pm_map = np.where(sweep.stable, sweep.pm_deg, np.nan).reshape(KP.shape)
fig = Figure(figsize=(10, 4.2), layout="constrained")
for ax, data, label, levels in zip(
    fig.subplots(1, 2), (np.abs(gm_map), pm_map), ("|GM| [dB]", "PM [deg]"),
    ([3, 6, 10, 15], [30, 45, 60, 75]), strict=True,
):  # fmt: skip
    mesh = ax.pcolormesh(KP, KD, data, shading="auto", cmap="viridis")
    cs = ax.contour(KP, KD, data, levels=levels, colors="w", linewidths=0.8)
    ax.clabel(cs, fmt="%g", fontsize=8)
    fig.colorbar(mesh, ax=ax, label=label)
    ax.plot([c.kp], [c.kd], "r*", ms=12, label="passing design")
    ax.set(xscale="log", yscale="log", xlabel="kp [rad/m]", ylabel="kd [rad·s/m]", title=label)
    ax.legend(loc="lower right", fontsize=8)
display(fig)
meets = sweep.stable & (np.abs(sweep.gm_db) >= 6.0) & (sweep.pm_deg >= 45.0)
print(f"{sweep.stable.mean():.1%} of the {len(sweep)} (kp, kd) pairs are stable; "
      f"{meets.mean():.1%} meet GM ≥ 6 dB and PM ≥ 45°.")  # fmt: skip

# %% [markdown]
# ## Sensitivity and complementary sensitivity (the gang of four)

# %%
gang_of_four_figure(design.models)

# %% [markdown]
# ## The closed-loop time response of the same design
#
# The nonlinear loop (saturation, anti-windup, Kalman filter) over the paper's scenario.

# %%
result = design.simulate()
metrics = result.metrics()
paper_run = paper.with_(scenario=design.config.scenario).simulate()
fig = Figure(figsize=(9, 5), layout="constrained")
ax1, ax2 = fig.subplots(2, 1, sharex=True)
ax1.plot(result.t, result.z_ref, "k--", lw=1, label="z reference")
ax1.plot(result.t, result.x[:, 0], lw=1.2, label="z (passing design)")
ax1.plot(paper_run.t, paper_run.x[:, 0], lw=0.8, alpha=0.6, label="z (paper gains)")
ax1.set(ylabel="depth [m]", title="Depth over the paper's scenario")
ax2.plot(result.t, result.delta_cmd, lw=1, label="δ_cmd (passing design)")
ax2.axhline(c.u_limit, color="k", ls=":", lw=0.8)
ax2.axhline(-c.u_limit, color="k", ls=":", lw=0.8)
ax2.set(xlabel="time [s]", ylabel="command [rad]")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
display(fig, result)
step = metrics.steps[0]
tr = metrics.tracking

# %% [markdown]
# ## What it found

# %%
mp, mc = margins["passing"].loops, margins["paper"].loops["continuous"]
print(f"Paper gains: continuous loop unstable (GM {mc.gm_db:.2f} dB, PM {mc.pm_deg:.1f}°).")
print("Passing design: " + "; ".join(
    f"{k} GM {m.gm_db:.2f} dB, PM {m.pm_deg:.1f}° at {m.wgc_rad_s:.3f} rad/s, Ms {m.ms:.2f}"
    for k, m in mp.items()) + f"; gate {'PASSED' if gate.passed else 'FAILED'}.")  # fmt: skip
print(f"Of {len(sweep)} (kp, kd) pairs at ki = {c.ki:g}: {sweep.stable.mean():.1%} stable, "
      f"{meets.mean():.1%} meet GM ≥ 6 dB and PM ≥ 45°.")  # fmt: skip
settle = "never" if step.settling_time is None else f"{step.settling_time:.1f} s"
print(f"Time response of the passing design over the paper's scenario: the 10 m step settles "
      f"(±{step.band:.2g} m) in {settle} with {step.overshoot_pct:.1f} % overshoot; depth "
      f"RMSE {tr.z.rmse:.2f} m, max error {tr.z.max_abs:.2f} m; command saturated "
      f"{100 * metrics.control.saturated_fraction:.1f} % of the run.")  # fmt: skip
