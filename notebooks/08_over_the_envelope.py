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
# # 8 · Over the envelope: worst-case margins, and gains scheduled over speed
#
# A margin computed at the nominal parameters says nothing about the vehicle whose restoring
# coefficient is 20 % off or whose fins are 20 % stronger. This notebook takes the PID that
# passes the gate, `examples/passing_pid.toml`, and asks what the *worst* plant of the box
# `a2 = ±20 %, b1 = ±20 %, tau_act = ±30 %, u0 = ±10 %` does to each of its loops
# (`Design.worst_case`: the box's vertices, a Sobol fill and compass searches from the worst
# of them, checked against a uniform sample), how far the box can grow before a plant in it
# destabilises the loop, and what a PID tuned against the worst case gives up for it.
# It then schedules an LQI over forward speed on the paper's model and checks the
# interpolated gains between the design points against one fixed-gain design
# (`docs/robust.md`, `docs/scheduling.md`).

# %%
# %matplotlib inline
import warnings
from pathlib import Path

import matplotlib as mpl
from IPython.display import display

import depth_design as dd
from depth_design.scheduling.check import check_schedule
from depth_design.scheduling.design import design_schedule
from depth_design.system.warnings import DepthDesignWarning
from depth_design.tuning.requirements import StepRequirements

warnings.simplefilter("ignore", DepthDesignWarning)
mpl.rcParams["figure.dpi"] = 80

BOX = "a2=±20%,b1=±20%,tau_act=±30%,u0=±10%"
design = dd.Design.from_toml(Path("..") / "examples" / "passing_pid.toml")

# %% [markdown]
# ## The worst plant of the box
#
# The law and the filter are held as built; only the true plant moves. Each criterion's
# worst case comes with the plant that attains it; the column beside it is the worst of
# 2,000 plants drawn uniformly from the box, and how much worse the search found.

# %%
wc = design.worst_case(BOX, n_samples=2000)
display(wc)

# %% [markdown]
# Each margin against each parameter, the others held at that margin's worst plant: the gain
# margins are worst at a corner of the box, the phase margin inside it, in `tau_act`.

# %%
display(wc.plot())

# %% [markdown]
# ## The gate on the worst case, and a PID tuned against it
#
# The nominal design keeps 7 dB and 74°; over the box the gate fails. The tuner takes the same
# box: every candidate's margins must hold on the box's vertices, and each search's design
# has its worst case sought over the whole box (a short search here, on the margins alone).

# %%
gate = wc.gate()
print(gate.summary())
short = design.with_(scenario={"duration": 10.0, "steps": ((2.0, 10.0),), "disturbance": ()})
robust = short.tune(
    "pid", uncertain=BOX, maxiter=6, popsize=5, time_domain=StepRequirements(), progress=False
)
robust_wc = dd.Design(robust.config).worst_case(BOX, n_samples=2000, scale=False)
print(robust_wc.gate().summary())

# %% [markdown]
# ## Gains scheduled over forward speed
#
# The paper's model at 6, 10 and 14 m/s (fin lift ∝ U², damping ∝ U, `a2` kept), an LQI at
# each speed (the weights kept, the gain by `dlqr`), its gains linear in speed between the
# points. The check freezes the scheduled design on a grid ten times finer, beside the design
# made at 10 m/s held at every speed.

# %%
lqi = dd.Design.from_toml(Path("..") / "examples" / "lqi.toml")
schedule = design_schedule(lqi.config, [6.0, 10.0, 14.0], design="lqr")
check = check_schedule(schedule.config)
display(check)
display(check.plot())

# %% [markdown]
# ## What it found

# %%
w = wc.worst["estimator_loop"]
rs = wc.robust_stability_scale
print(
    f"Over {BOX}, the passing PID's estimator loop keeps {w['gm_db'].value:.2f} dB (nominal "
    f"{wc.nominal['estimator_loop']['gm_db'].value:.2f} dB) at "
    + ", ".join(f"{k} = {v:.3g}" for k, v in w["gm_db"].parameters.items())
    + f", and {w['pm_deg'].value:.1f}° of phase (nominal "
    f"{wc.nominal['estimator_loop']['pm_deg'].value:.1f}°) at tau_act = "
    f"{w['pm_deg'].parameters['tau_act']:.3f} s; the sample of {wc.n_samples} found "
    f"{wc.sampled_worst['estimator_loop']['gm_db'].value:.2f} dB and "
    f"{wc.sampled_worst['estimator_loop']['pm_deg'].value:.1f}°."
)
print(f"The box can grow ×{rs.value:.3f} before a plant in it destabilises a loop.")
rw = robust_wc.worst["estimator_loop"]
print(
    f"Tuned against the worst case: kp {robust.config.controller.kp:.4g}, ki "
    f"{robust.config.controller.ki:.3g}, kd {robust.config.controller.kd:.4g}; worst GM "
    f"{rw['gm_db'].value:.2f} dB, worst PM {rw['pm_deg'].value:.1f}° over the box."
)
worst = check.worst()
for name in ("scheduled", "fixed"):
    pm = worst[name]["estimator_loop"]["pm_deg"]
    print(
        f"{name}: lowest estimator-loop PM {pm['value']:.1f}° at {pm['speed_m_s']:g} m/s over "
        f"{check.fine.size} speeds."
    )
