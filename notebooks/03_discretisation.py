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
# # 3 · Discretisation: continuous against Euler, ZOH and Tustin
#
# The paper discretises the vehicle with forward Euler (eq. 8). This notebook compares that
# choice with the zero-order hold (exact for a piecewise-constant command) and Tustin at
# several sampling times `ts`: where the discrete plant poles land against the exact
# `exp(s·ts)`, the closed-loop step responses against the continuous loop, the margins of
# each discrete loop, and the sampling time at which the Euler-discretised loop loses
# stability. The design is `examples/passing_pid.toml` (the paper's gains are unstable at
# every `ts`, so they have no such threshold), as a `depth_design.Design` whose
# `with_(scenario={"ts": …})` gives the same design at another sampling time (its vehicle
# model reused); everything comes from `depth_design.analysis.discretization_study` and
# python-control.

# %%
# %matplotlib inline
import warnings
from pathlib import Path

import control as ct
import matplotlib as mpl
import numpy as np
from IPython.display import Markdown, display
from matplotlib.figure import Figure

import depth_design as dd
from depth_design.analysis.discretization_study import (
    closed_loop_spectral_radius,
    discretization_study,
    max_stable_ts,
)
from depth_design.system.loops import continuous_loop, discrete_loop
from depth_design.system.warnings import DepthDesignWarning

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80

design = dd.Design.from_toml(Path("..") / "examples" / "passing_pid.toml")
METHODS = ("euler", "zoh", "tustin")
TS = (0.02, 0.1, 0.2, 0.3)

# %% [markdown]
# ## Plant poles against `exp(s·ts)`
#
# ZOH maps each continuous pole `s` to `exp(s·ts)` exactly; Euler to `1 + s·ts` (error
# `O(ts²)`), which for the lightly damped pitch mode lies *outside* the exact point and
# eventually outside the unit circle; Tustin to `(1 + s·ts/2)/(1 − s·ts/2)` (error `O(ts³)`).

# %%
studies = {ts: discretization_study(design.with_(scenario={"ts": ts}).models) for ts in TS}
display(studies[0.1].plot())
display(studies[0.3].plot())

# %%
lines = ["| ts [s] | method | max pole error | plant max \\|p\\| | closed-loop max \\|p\\| "
         "| GM [dB] | PM [deg] |", "|---" * 7 + "|"]  # fmt: skip
for ts, study in studies.items():
    for method, comp in study.methods.items():
        rho = closed_loop_spectral_radius(design.models, ts, method)
        m = comp.margins
        lines.append(f"| {ts:g} | {method} | {comp.max_pole_error:.2e} | "
                     f"{comp.max_pole_modulus:.4f} | {rho:.4f} | {m.gm_db:.2f} | "
                     f"{m.pm_deg:.1f} |")  # fmt: skip
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## Closed-loop step responses
#
# The linear loop closed around a 1 m depth step (no saturation), continuous against each
# discretisation, at two sampling times.

# %%
T_END = 60.0
fig = Figure(figsize=(10, 4), layout="constrained")
axes = fig.subplots(1, 2, sharey=True)
cont = ct.step_response(
    ct.feedback(continuous_loop(design.models), 1), T=np.linspace(0, T_END, 1500)
)
for ax, ts in zip(axes, (0.1, 0.25), strict=True):
    ax.plot(cont.time, np.squeeze(cont.outputs), "k", lw=1.5, label="continuous")
    at_ts = design.with_(scenario={"ts": ts}).models
    for method in METHODS:
        resp = ct.step_response(
            ct.feedback(discrete_loop(at_ts, method), 1), T=np.arange(0, T_END + ts / 2, ts)
        )
        ax.step(resp.time, np.squeeze(resp.outputs), where="post", lw=1, label=method)
    ax.set(title=f"ts = {ts:g} s", xlabel="time [s]", ylim=(-0.5, 2.5))
    ax.grid(True, alpha=0.3)
    ax.legend()
axes[0].set_ylabel("depth [m] (1 m step)")
display(fig)

# %% [markdown]
# ## The sampling time at which Euler loses stability
#
# For the given gains, the largest `ts` for which the closed discrete loop is stable at every
# sampling time up to it (spectral radius scanned, its crossing of 1 refined with `brentq`);
# the law is rediscretised at each `ts`, as the simulation would run it.

# %%
thresholds = {method: max_stable_ts(design.models, method) for method in METHODS}
thresholds["euler, with the filter"] = max_stable_ts(design.models, "euler", loop="estimator")
for name, s in thresholds.items():
    print(f"{name:>24}: {s.note}")
ts_euler = thresholds["euler"].ts_max
grid = np.linspace(0.01, 0.4, 40)
rho = {m: [closed_loop_spectral_radius(design.models, t, m) for t in grid] for m in METHODS}
fig = Figure(figsize=(7, 3.8), layout="constrained")
ax = fig.subplots()
for m in METHODS:
    ax.plot(grid, rho[m], label=m)
ax.axhline(1.0, color="k", lw=0.8)
ax.axvline(ts_euler, color="C0", ls=":", label=f"Euler limit {ts_euler:.3f} s")
ax.set(xlabel="ts [s]", ylabel="closed-loop spectral radius", title="Closed-loop max |p|")
ax.grid(True, alpha=0.3)
ax.legend()
display(fig)

# %% [markdown]
# ## The nonlinear loop just past the Euler limit
#
# The simulation (saturation, anti-windup, filter) at `ts = 0.3 s` with each of the scenario's
# two discretisations of the plant, over a 10 m step.

# %%
runs = {
    method: design.with_(
        scenario={"ts": 0.3, "discretization": method, "duration": 120.0,
                  "steps": ((3.0, 10.0),), "disturbance": ()}
    ).simulate()
    for method in ("euler", "zoh")
}  # fmt: skip
fig = Figure(figsize=(9, 3.8), layout="constrained")
ax = fig.subplots()
for method, r in runs.items():
    ax.plot(r.t, r.x[:, 0], lw=1, label=f"{method}, ts = 0.3 s")
ax.plot(runs["zoh"].t, runs["zoh"].z_ref, "k--", lw=0.8, label="reference")
ax.set(xlabel="time [s]", ylabel="depth [m]", title="Depth, simulated at ts = 0.3 s")
ax.grid(True, alpha=0.3)
ax.legend()
display(fig)
tail = {m: r.x[r.t >= 80.0, 0] for m, r in runs.items()}

# %% [markdown]
# ## What it found

# %%
s02 = studies[0.02].methods
errors = ", ".join(f"{k} {v.max_pole_error:.1e}" for k, v in s02.items())
gm_pm = ", ".join(
    f"{k} GM {v.margins.gm_db:.2f} dB / PM {v.margins.pm_deg:.1f}°" for k, v in s02.items()
)
print(f"At ts = 0.02 s the three discretisations agree: plant pole errors {errors}; {gm_pm}.")
print(f"The Euler-discretised loop loses stability at ts = {ts_euler:.4f} s "
      f"(with the filter inside: {thresholds['euler, with the filter'].ts_max:.4f} s); "
      f"ZOH: {thresholds['zoh'].note}; Tustin: {thresholds['tustin'].note}.")  # fmt: skip
s03 = studies[0.3].methods
rho03 = {m: closed_loop_spectral_radius(design.models, 0.3, m) for m in ("euler", "zoh")}
print(
    f"At ts = 0.3 s: plant pole error Euler {s03['euler'].max_pole_error:.3f}, ZOH "
    f"{s03['zoh'].max_pole_error:.1e}, Tustin {s03['tustin'].max_pole_error:.4f}; "
    f"closed-loop spectral radius Euler {rho03['euler']:.4f}, ZOH {rho03['zoh']:.4f}."
)
print(f"Simulated at ts = 0.3 s after 80 s: Euler depth swings over "
      f"{np.ptp(tail['euler']):.2f} m, ZOH over {np.ptp(tail['zoh']):.3f} m.")  # fmt: skip
