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
# # 6 · The limit cycle: describing function against simulation
#
# With the paper's gains the linear depth loop is unstable (notebook 1), yet the simulated
# vehicle does not run away: the ±20° rudder limit holds it in a sustained oscillation. This
# notebook predicts that oscillation with the describing function of the saturation
# (`depth_design.analysis.limitcycle`, built on `control.describing_function_response`, which
# `Design.analyse` runs with the margins) and sets the prediction beside the oscillation
# measured in the simulation: its frequency and its amplitudes at the saturation input, in
# depth, pitch and pitch rate. It then changes the command limit, where the describing
# function says the amplitude scales with the limit and the frequency does not move.

# %%
# %matplotlib inline
import math
import warnings

import matplotlib as mpl
import numpy as np
from IPython.display import Markdown, display
from matplotlib.figure import Figure

import depth_design as dd
from depth_design.analysis.limitcycle import measure_oscillation, predict_limit_cycle
from depth_design.system.warnings import DepthDesignWarning

warnings.simplefilter("ignore", DepthDesignWarning)  # the unstable loop is the subject here
mpl.rcParams["figure.dpi"] = 80

# a 60 s run with one reference step: the tail (last 40 %) holds several whole cycles
design = dd.Design.paper().with_(
    scenario={"duration": 60.0, "steps": ((2.0, 10.0),), "disturbance": ()}
)

# %% [markdown]
# ## The loop the saturation sees
#
# Cutting the loop at the saturation leaves a linear part `H` from the saturated command back
# to minus the controller's output (plant, Kalman filter and PID). A limit cycle of amplitude
# `a` and frequency `ω` needs `H(e^{jω·ts})·N(a) = −1`, with `N(a)` the saturation's describing
# function (real, in (0, 1]). With the anti-windup the integral is held while the command is
# clipped, which is nearly all the time at these amplitudes, so `H` is analysed with the
# integral held; the textbook model with the integrator running is shown beside it.
# `design.analyse(discretization=False)` gives the margins of the three loops (all unstable) and
# the limit cycle: both predictions and the oscillation measured in a simulated run.

# %%
analysis = design.analyse(discretization=False)
lc = analysis.limit_cycle
held, running, measured = lc.prediction, lc.alternative, lc.measured
display(analysis, lc.plot())

# %%
rows = [("model", "predicted", "ω [rad/s]", "period [s]", "a at the saturation input [rad]")]
for p in (held, running):
    period = 2 * math.pi / p.frequency_rad_s if p.predicted else math.nan
    rows.append((p.model, str(p.predicted), f"{p.frequency_rad_s:.4g}", f"{period:.4g}",
                 f"{p.amplitude:.4g}"))  # fmt: skip
rows.append(("simulation (first harmonic over the tail)", str(measured.is_limit_cycle),
             f"{measured.frequency_rad_s:.4g}", f"{measured.period_s:.4g}",
             f"{measured.first_harmonic['u']:.4g}"))  # fmt: skip
head, *body = rows
table = "| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n"
table += "\n".join("| " + " | ".join(r) + " |" for r in body)
display(Markdown(table))

# %% [markdown]
# ## The simulated oscillation against the prediction

# %%
result = design.simulate()
t = result.t
fig = Figure(figsize=(9, 6), layout="constrained")
axes = fig.subplots(3, 1, sharex=True)
quantities = (("z", 0, "m"), ("theta", 1, "rad"), ("q", 2, "rad/s"))
for ax, (name, i, unit) in zip(axes, quantities, strict=True):
    signal = result.x[:, i] - (result.z_ref if name == "z" else 0.0)
    ax.plot(t, signal, lw=1.0, label=f"{name} − reference (simulated)")
    amp = held.amplitudes[name]
    ax.axhspan(-amp, amp, color="C3", alpha=0.12, label=f"± predicted amplitude {amp:.3g} {unit}")
    ax.axvline(measured.t_from, color="k", ls=":", lw=0.8)
    ax.set_ylabel(f"{name} [{unit}]")
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(True, alpha=0.3)
axes[0].set_title("Simulated oscillation; shaded: the describing function's amplitude; "
                  "dotted: start of the measured tail")  # fmt: skip
axes[-1].set_xlabel("time [s]")
display(fig)

# %%
diff = lc.comparison()
compared = [
    ("frequency [rad/s]", held.frequency_rad_s, measured.frequency_rad_s, diff["frequency"]),
    ("u, saturation input [rad]", held.amplitude, measured.first_harmonic["u"], diff["u"]),
    *((k, held.amplitudes[k], measured.first_harmonic[k], diff[k]) for k in ("z", "theta", "q")),
]
lines = ["| quantity | predicted | simulated | simulated / predicted − 1 |", "|---|---|---|---|"]
lines += [f"| {a} | {p:.4g} | {m:.4g} | {100 * r:+.2f} % |" for a, p, m, r in compared]
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## Changing the command limit
#
# The describing function of a saturation depends only on `a/d` (amplitude over limit), so
# with the same linear part the predicted cycle has the same frequency and an amplitude
# proportional to the limit `d`. Three limits (`design.with_gains(u_limit_deg=…)`), each predicted
# and simulated:

# %%
limits_deg = (10.0, 20.0, 30.0)
scaling = []
for limit in limits_deg:
    at_limit = design.with_gains(u_limit_deg=limit)
    scaling.append(
        (limit, predict_limit_cycle(at_limit.models), measure_oscillation(at_limit.simulate()))
    )

fig = Figure(figsize=(8, 3.6), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
lims = np.array([s[0] for s in scaling])
ax1.plot(lims, [s[1].amplitudes["z"] for s in scaling], "o-", label="predicted")
ax1.plot(lims, [s[2].first_harmonic["z"] for s in scaling], "s--", label="simulated")
ax1.set(xlabel="command limit [deg]", ylabel="depth amplitude [m]", title="Amplitude")
ax2.plot(lims, [s[1].frequency_rad_s for s in scaling], "o-", label="predicted")
ax2.plot(lims, [s[2].frequency_rad_s for s in scaling], "s--", label="simulated")
ax2.set(xlabel="command limit [deg]", ylabel="ω [rad/s]", title="Frequency")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
    ax.legend()
display(fig)

# %% [markdown]
# ## What it found

# %%
print(f"Predicted (integral held while saturated): a limit cycle at "
      f"{held.frequency_rad_s:.3f} rad/s (period {2 * math.pi / held.frequency_rad_s:.2f} s), "
      f"amplitude {held.amplitude:.2f} rad at the saturation input, depth ±"
      f"{held.amplitudes['z']:.2f} m, pitch ±{held.amplitudes['theta']:.3f} rad, rate ±"
      f"{held.amplitudes['q']:.3f} rad/s.")  # fmt: skip
print(
    f"Simulated: {measured.frequency_rad_s:.3f} rad/s (period {measured.period_s:.2f} s), "
    f"depth ±{measured.first_harmonic['z']:.2f} m, pitch ±"
    f"{measured.first_harmonic['theta']:.3f} rad, rate ±{measured.first_harmonic['q']:.3f} "
    f"rad/s; the command is saturated {100 * measured.saturated_fraction:.0f} % of the tail."
)
worst = max(abs(v) for v in diff.values() if v is not None)
print(
    f"Largest difference between prediction and simulation: {100 * worst:.1f} % "
    f"(frequency {100 * diff['frequency']:+.2f} %)."
)
if running.predicted:
    print(f"With the integrator running instead, the describing function would predict "
          f"{running.frequency_rad_s:.3f} rad/s and {running.amplitude:.2f} rad.")  # fmt: skip
else:
    print("With the integrator running instead, no limit cycle is predicted.")
ratios = [s[2].first_harmonic["z"] / s[0] for s in scaling]
print(
    f"Depth amplitude per degree of limit, simulated at {', '.join(f'{x:g}°' for x in lims)}: "
    + ", ".join(f"{r:.3f} m/°" for r in ratios)
    + "; frequencies "
    + ", ".join(f"{s[2].frequency_rad_s:.3f}" for s in scaling)
    + " rad/s."
)
