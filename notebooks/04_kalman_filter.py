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
# # 4 · The Kalman filter: estimation errors and consistency
#
# The paper's filter (eqs. 13–20) estimates depth, pitch, pitch rate and the actuator angle
# from noisy depth, pitch and rate measurements. This notebook shows its estimation errors in
# one run, then asks whether its covariance is honest: the NEES `(x − x̂)ᵀP⁻¹(x − x̂)` and the
# NIS `rᵀS⁻¹r` averaged over a Monte Carlo campaign (`Design.montecarlo`, on
# `depth_design.campaigns`), against their two-sided χ² bounds
# (`depth_design.estimation.consistency`). Then what goes wrong when the filter's model is
# not the plant: a `Q` that does not match the process noise, an `R` that does not match the
# sensors, and a restoring coefficient `a2_est ≠ a2` (the paper's eq. 14 allows one; notes
# item 3); and what sensor faults do with the NIS gate. The design is the stable
# `examples/passing_pid.toml` on the paper's scenario, and, for the model mismatch, the
# paper's own limit-cycling gains too.

# %%
# %matplotlib inline
import math
import warnings
from pathlib import Path

import matplotlib as mpl
from IPython.display import Markdown, display
from matplotlib.figure import Figure

import depth_design as dd
from depth_design.simulation.figures import fig_estimation_errors
from depth_design.simulation.metrics import filter_health
from depth_design.system.warnings import DepthDesignWarning

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80
RUNS = 60  # Monte Carlo runs per campaign (batch engine)

design = dd.Design.from_toml(Path("..") / "examples" / "passing_pid.toml")
kalman, sensor = design.config.kalman, design.config.sensor
print(f"Q = diag{kalman.q_diag}, R = diag"
      f"{tuple(float(f'{r:.4g}') for r in kalman.r_diag)}")  # fmt: skip

# %% [markdown]
# ## Estimation errors in one run
#
# The run's error statistics (its `estimation` rows are the filter's), against the standard
# deviations of the measurement noise printed below them.

# %%
result = design.simulate()
est = result.metrics().estimation
display(fig_estimation_errors(result), result)
noise = sensor.noise_std
print(f"measurement noise std: z {noise[0]:.4g} m, θ {noise[1]:.4g} rad, q {noise[2]:.4g} rad/s")

# %% [markdown]
# The estimates are better than the raw measurements. The depth error grows during the
# 15–17 s disturbance: the filter's model has no vertical-velocity input, so it learns of the
# disturbance only through the innovations.
#
# ## Consistency over a Monte Carlo campaign
#
# Each campaign runs the scenario `RUNS` times with independent noise seeds. The paper's
# simulation has no process noise, yet its filter assumes `Q > 0`; a filter that expects more
# noise than there is carries a covariance larger than its errors: a *conservative* filter.
# Adding process noise with exactly the filter's `Q` (`scenario.process_noise_std = √q_diag`)
# should make it consistent.

# %%
matched_noise = tuple(math.sqrt(q) for q in kalman.q_diag)
matched = design.with_(scenario={"process_noise_std": matched_noise})
cases = {
    "the paper's: no process noise, Q > 0": design,
    "process noise = Q (matched)": matched,
    "R ten times the sensor variance": matched.with_(
        kalman={"r_diag": tuple(10 * r for r in kalman.r_diag)}
    ),
    "Q a hundredth of the process noise": matched.with_(
        kalman={"q_diag": tuple(q / 100 for q in kalman.q_diag)}
    ),
}
campaigns = {name: d.montecarlo(RUNS) for name, d in cases.items()}
TABLE = [
    "| case | NEES mean | NEES verdict | NIS mean | NIS verdict | RMSE z [m] | RMSE q [rad/s] |",
    "|---" * 7 + "|",
]
ROW = (  # filled with name, c = a campaign's consistency tests, m = its metric summaries
    "| {name} | {c[nees].mean:.3g} | {c[nees].verdict} ({c[nees].inside_fraction:.0%} in) "
    "| {c[nis].mean:.3g} | {c[nis].verdict} ({c[nis].inside_fraction:.0%} in) "
    "| {m[estimation.z.rmse].mean:.4g} | {m[estimation.q.rmse].mean:.4g} |"
)
nees0 = campaigns["process noise = Q (matched)"].consistency["nees"]
print(f"{RUNS} runs per case; NEES (4 dof) interval of the run average "
      f"[{nees0.lower:.3f}, {nees0.upper:.3f}], at {100 * nees0.confidence:g} % confidence; "
      f"a case passes with ≥ {100 * nees0.required_inside:g} % of the steps inside.")  # fmt: skip
rows = [ROW.format(name=name, c=mc.consistency, m=mc.metrics) for name, mc in campaigns.items()]
display(Markdown("\n".join(TABLE + rows)))

# %% [markdown]
# One campaign as it shows itself: the statistics of its runs and its consistency verdicts.

# %%
display(campaigns["process noise = Q (matched)"])

# %%
for name in ("the paper's: no process noise, Q > 0", "process noise = Q (matched)"):
    mc = campaigns[name]
    fig = mc.consistency["nees"].plot(mc.signals.t)
    fig.suptitle(name)
    display(fig)

# %% [markdown]
# ## A filter whose model is not the plant: `a2_est ≠ a2`
#
# With matched noise, the filter's restoring coefficient is set to half and to twice the
# plant's. The effect depends on how far the vehicle pitches: the passing design keeps the
# pitch within a few hundredths of a radian, the paper's gains swing it by ±1.2 rad in their
# limit cycle, where the wrong `a2` predicts the pitch acceleration badly.

# %%
paper_matched = dd.Design.paper().with_(scenario={"process_noise_std": matched_noise})
mismatch = {
    f"{label}, a2_est = {factor:g}·a2": base.with_(
        kalman={"a2_est": factor * base.config.vehicle.a2}
    ).montecarlo(RUNS)
    for label, base in (("passing design", matched), ("paper gains", paper_matched))
    for factor in (1.0, 0.5, 2.0)
}
rows = [ROW.format(name=name, c=mc.consistency, m=mc.metrics) for name, mc in mismatch.items()]
display(Markdown("\n".join(TABLE + rows)))

# %%
fig = Figure(figsize=(9, 5), layout="constrained")
ax1, ax2 = fig.subplots(2, 1, sharex=True)
for factor, color in ((1.0, "C0"), (0.5, "C3")):
    r = paper_matched.with_(kalman={"a2_est": factor * paper_matched.config.vehicle.a2}).simulate()
    ax1.plot(r.t, r.x[:, 2] - r.x_hat[:, 2], color=color, lw=0.7, label=f"a2_est = {factor:g}·a2")
    ax2.plot(r.t, r.nis, ".", color=color, ms=1.5, label=f"a2_est = {factor:g}·a2")
    if factor == 0.5:
        health = filter_health(r)
ax1.set(ylabel="q − q̂ [rad/s]", title="Paper gains: pitch-rate estimation error and NIS")
ax2.set(xlabel="time [s]", ylabel="NIS", yscale="log")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
display(fig)

# %% [markdown]
# ## Sensor faults: the NIS gate, and how it locks out
#
# With `[faults]`, 1 % of the samples of each channel carry a spike, and the 99.9 % NIS gate
# (`chi2.ppf(0.999, 3)` ≈ 16.27) rejects them. The filter does not model the scenario's
# 15–17 s vertical disturbance, though: its prediction drifts away from the healthy
# measurements, and the gate rejects those too, a lock-out. `gate_max_rejections` lets the
# gate give way after that many rejections in a row. The campaigns run on the batch engine,
# each run with its own covariance.

# %%
spikes = {"outlier_rate": 0.01}
fault_cases = {
    "no faults": dd.Faults(),
    "1 % spikes, no gate": dd.Faults(**spikes),
    "1 % spikes, gate 16.27": dd.Faults(**spikes, nis_gate=16.27),
    "1 % spikes, gate, gives way after 5": dd.Faults(
        **spikes, nis_gate=16.27, gate_max_rejections=5
    ),
}
fault_campaigns = {
    name: design.with_(faults=f).montecarlo(RUNS) for name, f in fault_cases.items()
}
rows = ["| faults | depth-estimate RMSE, median | longest prediction-only stretch, max "
        "| spikes rejected | runs flagged diverging |", "|---|---|---|---|---|"]  # fmt: skip
for name, mc in fault_campaigns.items():
    runs = mc.per_run
    spiked = runs["faults.outliers.samples"].sum()
    caught = f"{100 * runs['faults.outliers.rejected'].sum() / spiked:.2f} %" if spiked else "—"
    rows.append(
        f"| {name} | {mc.metrics['estimation.z.rmse'].p50:.4f} m "
        f"| {runs['faults.filter.longest_prediction_only_s'].max():.2f} s | {caught} "
        f"| {100 * runs['filter.diverging'].mean():.0f} % |"
    )
display(Markdown("\n".join(rows)))

# %%
seed3 = design.with_(sensor={"seed": 3})
fig = Figure(figsize=(9, 3.6), layout="constrained")
ax = fig.subplots()
for label, f, color in (
    ("gate, no way back", fault_cases["1 % spikes, gate 16.27"], "C3"),
    ("gate that gives way after 5", fault_cases["1 % spikes, gate, gives way after 5"], "C0"),
):
    r = seed3.with_(faults=f).simulate()
    ax.plot(r.t, r.x[:, 0] - r.x_hat[:, 0], color=color, lw=0.8, label=label)
ax.axvspan(15.0, 17.0, color="0.85", label="unmodelled disturbance")
ax.set(xlim=(10, 30), xlabel="time [s]", ylabel="z − ẑ [m]",
       title="Depth estimation error around the disturbance (seed 3)")  # fmt: skip
ax.grid(True, alpha=0.3)
ax.legend(loc="upper right", fontsize="small")
display(fig)

# %% [markdown]
# ## What it found

# %%
for name, mc in {**campaigns, **mismatch}.items():
    nees, nis = mc.consistency["nees"], mc.consistency["nis"]
    print(f"{name}: NEES mean {nees.mean:.3g} ({nees.verdict}, {100 * nees.inside_fraction:.0f} % "
          f"of steps inside), NIS mean {nis.mean:.3g} ({nis.verdict}); estimation RMSE z "
          f"{mc.metrics['estimation.z.rmse'].mean:.4f} m, q "
          f"{mc.metrics['estimation.q.rmse'].mean:.4f} rad/s.")  # fmt: skip
print(
    f"One run: estimation RMSE z {est.z.rmse:.4f} m, θ {est.theta.rmse:.5f} rad, "
    f"q {est.q.rmse:.5f} rad/s against sensor noise {sensor.noise_std[0]:g} m, "
    f"{sensor.noise_std[1]:.5f} rad, {sensor.noise_std[2]:g} rad/s."
)
print(f"Paper gains with a2_est = 0.5·a2 in one run: {100 * health.above_fraction:.0f} % of the "
      f"NIS windows above their bound, diverging: {health.diverging}.")  # fmt: skip
locked = fault_campaigns["1 % spikes, gate 16.27"]
guarded = fault_campaigns["1 % spikes, gate, gives way after 5"]
longest = "faults.filter.longest_prediction_only_s"
print(
    f"NIS gate: {100 * (locked.per_run[longest] > 1).mean():.0f} % of the {RUNS} runs locked "
    f"out for more than 1 s (median depth-estimate RMSE "
    f"{locked.metrics['estimation.z.rmse'].p50:.4f} m); giving way after 5 rejections: median "
    f"{guarded.metrics['estimation.z.rmse'].p50:.4f} m, longest stretch "
    f"{guarded.per_run[longest].max():.2f} s."
)
