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
# # 1 · Reproducing the paper
#
# This notebook runs the paper's scenario with its published design (§3: `kp = 1.2 rad/m`,
# `ki = 0.4 rad/(m·s)`, `kd = 0.35 rad·s/m`, command limit ±20°, `ts = 0.02 s`, 80 s), draws
# the paper's seven figures from the simulation, puts the measured figures beside the claims
# the paper makes about them, and asks the linear analysis what it says about the published
# gains. Everything below is computed here, on `depth_design.Design`; nothing is typed in
# from the paper except its claims, which are quoted as such.

# %%
# %matplotlib inline
from IPython.display import Markdown, display

import depth_design as dd
from depth_design.simulation.figures import paper_figures

d = dd.Design.paper()  # the paper's values, with the readings of its NOTES
print(dd.config_to_toml(d.config))
display(d)

# %% [markdown]
# ## The scenario
#
# The reference depth steps to 10 m at 2 s and to 5 m at 40 s, with a 0.2 m sine on top (its
# frequency, 0.05 Hz, is not given by the paper); a 1.2 m/s vertical velocity disturbs the
# depth from 15 s to 17 s; depth, pitch and rate are measured with Gaussian noise (seed 0).
# The PID is fed the Kalman filter's depth estimate. `d.simulate()` runs it; the result
# shows its error statistics, its steps and its saturation.

# %%
result = d.simulate()
metrics = result.metrics()
print(f"{len(result.t)} samples, t = {result.t[0]:g} … {result.t[-1]:g} s")
display(result)

# %% [markdown]
# ## The seven figures

# %%
for fig in paper_figures(result).values():
    display(fig)

# %% [markdown]
# ## The measured figures beside the paper's claims

# %%
tr, est, co = metrics.tracking, metrics.estimation, metrics.control
settling = ", ".join(
    f"{s.size:+g} m step: " + ("never" if s.settling_time is None else f"{s.settling_time:.2f} s")
    for s in metrics.steps
)
rows = [
    ("steady-state depth error", "below 0.05 m", f"depth MAE {tr.z.mae:.2f} m over the run"),
    ("settling time", "under 3 s", settling),
    ("pitch", "within ±0.02 rad", f"max |θ| {tr.theta.max_abs:.3f} rad"),
    ("pitch rate", "below ±0.015 rad/s", f"max |q| {tr.q.max_abs:.3f} rad/s"),
    (
        "command",
        '"no prolonged saturation"',
        f"saturated {100 * co.saturated_fraction:.1f} % of the run, "
        f"stretches up to {co.longest_saturation_s:.2f} s",
    ),
    (
        "Fig. 5 error maxima",
        "13 m, 1.24 rad, 1.26 rad/s",
        f"{tr.z.max_abs:.2f} m, {tr.theta.max_abs:.3f} rad, {tr.q.max_abs:.3f} rad/s",
    ),
    (
        "Fig. 7 estimation error maxima",
        "±0.25 m, ±0.025 rad, ±0.03 rad/s",
        f"{est.z.max_abs:.3f} m, {est.theta.max_abs:.4f} rad, {est.q.max_abs:.4f} rad/s",
    ),
]
table = "| quantity | the paper says | measured |\n|---|---|---|\n"
table += "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
display(Markdown(table))

# %% [markdown]
# The Fig. 5 maxima are reproduced, but they are not those of a transient that dies out: the
# figures show a sustained oscillation in saturation. The linear analysis says why.
#
# ## What the linear analysis says about the published gains
#
# Three loops (`d.margins()`): `continuous`, the loop `L(s) = C(s)·G(s)` with the ideal PID;
# `discrete`, the loop as the simulation runs it with the depth fed back directly (Euler,
# `ts = 0.02 s`); and `estimator_loop`, the loop broken at the plant input with the
# steady-state Kalman filter inside it (what runs when the PID is fed the estimate). The
# table's last column is each loop's largest closed-loop pole (`Re p` for the continuous
# loop, `|p|` for the discrete ones); the unstable poles are listed below it.

# %%
margins = d.margins()
display(margins)
for key, m in margins.loops.items():
    bad = [p for p in m.poles if (p.real >= 0 if m.dt is None else abs(p) >= 1)]
    print(f"{key}: unstable closed-loop poles " + ", ".join(f"{p:.4g}" for p in bad))

# %% [markdown]
# A negative gain margin means the loop gain must be *reduced* by that much to reach the
# stability boundary: the published gains are about 40 times too large at the phase
# crossover. The closed loop has a pair of poles in the right half plane (outside the unit
# circle for the discrete loops), so the small-signal response grows until the rudder
# saturates, and the saturated loop settles into the limit cycle the paper's figures show
# (notebook 6 predicts it with the describing function). The CI gate says the same:

# %%
d.check()

# %% [markdown]
# ## What it found

# %%
loops = margins.loops
cont = loops["continuous"]
unstable = [p for p in cont.poles if p.real >= 0]
z_tail = result.x[result.t >= 50.0, 0]
print(
    f"The published gains give an unstable loop: {sum(not m.stable for m in loops.values())} "
    f"of {len(loops)} loops are unstable; continuous closed-loop poles "
    + ", ".join(f"{p.real:.3f}{p.imag:+.3f}j" for p in unstable)
    + f"; GM {cont.gm_db:.2f} dB, PM {cont.pm_deg:.1f}°."
)
print(
    f"The simulation limit-cycles in saturation: command saturated "
    f"{100 * co.saturated_fraction:.1f} % of the run; depth error max "
    f"{tr.z.max_abs:.2f} m, pitch max {tr.theta.max_abs:.3f} rad, rate max "
    f"{tr.q.max_abs:.3f} rad/s (the paper's Fig. 5: 13 m, 1.24 rad, 1.26 rad/s)."
)
print(
    f"After 50 s the depth still swings between {z_tail.min():.2f} m and {z_tail.max():.2f} m "
    f"around a 5 m reference: it never settles, against the claimed < 3 s and < 0.05 m."
)
print(
    f"The Kalman filter is fine: estimation error maxima {est.z.max_abs:.3f} m, "
    f"{est.theta.max_abs:.4f} rad, {est.q.max_abs:.4f} rad/s."
)
