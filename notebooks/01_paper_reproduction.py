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
# gains. Everything below is computed here; nothing is typed in from the paper except its
# claims, which are quoted as such.

# %%
# %matplotlib inline
from IPython.display import Markdown, display

from depth_design import Config, config_to_toml, simulate
from depth_design.analysis import continuous_loop, discrete_loop, estimator_loop
from depth_design.analysis.margins import loop_margins
from depth_design.figures import paper_figures
from depth_design.metrics import metrics_dict

config = Config()  # the paper's values, with the readings of its NOTES
print(config_to_toml(config))

# %% [markdown]
# ## The scenario
#
# The reference depth steps to 10 m at 2 s and to 5 m at 40 s, with a 0.2 m sine on top (its
# frequency, 0.05 Hz, is not given by the paper); a 1.2 m/s vertical velocity disturbs the
# depth from 15 s to 17 s; depth, pitch and rate are measured with Gaussian noise (seed 0).
# The PID is fed the Kalman filter's depth estimate.

# %%
result = simulate(config)
metrics = metrics_dict(result)
figures = paper_figures(result)
print(f"{len(result.t)} samples, t = {result.t[0]:g} … {result.t[-1]:g} s")

# %% [markdown]
# ## The seven figures

# %%
for fig in figures.values():
    display(fig)

# %% [markdown]
# ## The measured figures beside the paper's claims

# %%
tr, est, co = metrics["tracking"], metrics["estimation"], metrics["control"]
steps = metrics["steps"]


def settle(s: dict) -> str:
    return "never" if s["settling_time"] is None else f"{s['settling_time']:.2f} s"


rows = [
    ("steady-state depth error", "below 0.05 m", f"depth MAE {tr['z']['mae']:.2f} m over the run"),
    (
        "settling time",
        "under 3 s",
        ", ".join(f"{s['size']:+g} m step: {settle(s)}" for s in steps),
    ),
    ("pitch", "within ±0.02 rad", f"max |θ| {tr['theta']['max_abs']:.3f} rad"),
    ("pitch rate", "below ±0.015 rad/s", f"max |q| {tr['q']['max_abs']:.3f} rad/s"),
    (
        "command",
        '"no prolonged saturation"',
        f"saturated {100 * co['saturated_fraction']:.1f} % of the run, "
        f"stretches up to {co['longest_saturation_s']:.2f} s",
    ),
    (
        "Fig. 5 error maxima",
        "13 m, 1.24 rad, 1.26 rad/s",
        f"{tr['z']['max_abs']:.2f} m, {tr['theta']['max_abs']:.3f} rad, "
        f"{tr['q']['max_abs']:.3f} rad/s",
    ),
    (
        "Fig. 7 estimation error maxima",
        "±0.25 m, ±0.025 rad, ±0.03 rad/s",
        f"{est['z']['max_abs']:.3f} m, {est['theta']['max_abs']:.4f} rad, "
        f"{est['q']['max_abs']:.4f} rad/s",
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
# Three loops: the continuous loop `L(s) = C(s)·G(s)` with the ideal PID, the discrete loop
# as the simulation runs it with the depth fed back directly (Euler, `ts = 0.02 s`), and the
# loop broken at the plant input with the steady-state Kalman filter inside it (what runs
# when the PID is fed the estimate).

# %%
loops = {
    "continuous": continuous_loop(config),
    "discrete": discrete_loop(config),
    "with the filter": estimator_loop(config),
}
margins = {name: loop_margins(L) for name, L in loops.items()}
lines = [
    "| loop | stable | GM [dB] | PM [deg] | unstable closed-loop poles |",
    "|---|---|---|---|---|",
]
for name, m in margins.items():
    if m.dt is None:
        bad = [p for p in m.poles if p.real >= 0]
    else:
        bad = [p for p in m.poles if abs(p) >= 1]
    poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in bad)
    lines.append(f"| {name} | {m.stable} | {m.gm_db:.2f} | {m.pm_deg:.1f} | {poles} |")
display(Markdown("\n".join(lines)))

# %% [markdown]
# A negative gain margin means the loop gain must be *reduced* by that much to reach the
# stability boundary: the published gains are about 40 times too large at the phase
# crossover. The closed loop has a pair of poles in the right half plane (outside the unit
# circle for the discrete loops), so the small-signal response grows until the rudder
# saturates, and the saturated loop settles into the limit cycle the paper's figures show
# (notebook 6 predicts it with the describing function).
#
# ## What it found

# %%
cont = margins["continuous"]
unstable = [p for p in cont.poles if p.real >= 0]
z_tail = result.x[result.t >= 50.0, 0]
print(
    f"The published gains give an unstable loop: {sum(not m.stable for m in margins.values())} "
    f"of {len(margins)} loops are unstable; continuous closed-loop poles "
    + ", ".join(f"{p.real:.3f}{p.imag:+.3f}j" for p in unstable)
    + f"; GM {cont.gm_db:.2f} dB, PM {cont.pm_deg:.1f}°."
)
print(
    f"The simulation limit-cycles in saturation: command saturated "
    f"{100 * co['saturated_fraction']:.1f} % of the run; depth error max "
    f"{tr['z']['max_abs']:.2f} m, pitch max {tr['theta']['max_abs']:.3f} rad, rate max "
    f"{tr['q']['max_abs']:.3f} rad/s (the paper's Fig. 5: 13 m, 1.24 rad, 1.26 rad/s)."
)
print(
    f"After 50 s the depth still swings between {z_tail.min():.2f} m and {z_tail.max():.2f} m "
    f"around a 5 m reference: it never settles, against the claimed < 3 s and < 0.05 m."
)
print(
    f"The Kalman filter is fine: estimation error maxima {est['z']['max_abs']:.3f} m, "
    f"{est['theta']['max_abs']:.4f} rad, {est['q']['max_abs']:.4f} rad/s."
)
