"""The step-size sweep, the noise-free hold run and the time-domain requirements.

References, each independent of the code under test:

* the reference loop :func:`depth_design.simulation.loop.simulate` on the same
  noise-free step, its figures taken by hand from the trajectory (the last
  sample outside 2 % of the size, the largest excursion), agreement 1e-9 (the
  batch engine does the same arithmetic in another order);
* the ITAE written out as a plain sum ``Σ (t − 2 s)·|z_ref − z|·ts`` over the
  reference run, 1e-9 relative;
* invariants: a loop that reaches no limit scales with the size (settling and
  overshoot the same, ITAE in proportion, to 1e-9); a noise-free run does not
  depend on the sensors' seed (exactly); a model-following design flies its
  shaped reference's trajectory whatever its feedback gains, so the cascade and
  the LQI with the same ``[reference]`` have the same sweep (1e-9);
* a linear programme over the rudder sequence on the sampled plant (scipy's
  HiGHS) for the physical bound behind the default sizes: the settling and
  pitch conditions are linear in the rudder sequence, so feasibility is exact up
  to HiGHS's tolerance (1e-7).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.optimize import linprog

from depth_design import Config, ConfigError, simulate
from depth_design.config import Controller
from depth_design.control.cascade import Cascade
from depth_design.control.reference import ReferenceModel
from depth_design.system.models import plant_model
from depth_design.system.warnings import DepthDesignWarning
from depth_design.tuning.evaluation import (
    HOLD_END_S,
    STEP_SIZES_M,
    STEP_TIME_S,
    HoldBatch,
    StepSweep,
    SweepBatch,
    hold_batch,
    hold_config,
    noise_free,
    step_sweep,
    sweep_batch,
    sweep_config,
)
from depth_design.tuning.requirements import (
    DEFAULT_SETTLED_UP_TO_M,
    STRUCTURE_STEP_REQUIREMENTS,
    StepRequirements,
    step_requirements,
    time_domain_violations,
)

#: A PID that reaches the rudder limit on large steps (kp·30 m = 0.48 rad > 20°).
PID = Config(controller=Controller(kp=0.016, ki=0.001, kd=0.015))
#: A shaped reference that clips its pitch command on the larger steps.
REFERENCE = ReferenceModel(bandwidth_rad_s=2.7, theta_limit_deg=30.0, u_fraction=0.9)


def model_following(structure: str) -> Config:
    cfg = replace(PID, controller=replace(PID.controller, structure=structure))
    return replace(cfg, reference=REFERENCE, cascade=Cascade(theta_limit_deg=35.0))


def reference_run(cfg: Config, size: float):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():  # the filter's R is not the silent sensors' noise
        warnings.simplefilter("ignore", DepthDesignWarning)
        return simulate(sweep_config(cfg, size))


def by_hand(run, size: float) -> tuple[float | None, float, float, float]:  # type: ignore[no-untyped-def]
    """Settling time, overshoot, ITAE and saturated time of a step run, from its trajectory."""
    t, z = run.t, run.x[:, 0]
    after = t >= STEP_TIME_S - 1e-9
    outside = np.flatnonzero(after & (np.abs(size - z) > 0.02 * size))
    if outside.size and outside[-1] == t.size - 1:
        settling = None
    else:
        settling = float(t[outside[-1] + 1] - STEP_TIME_S) if outside.size else 0.0
    overshoot = max(0.0, float(np.max(z[after] - size))) / size * 100.0
    ts = t[1] - t[0]
    itae = float(np.sum((t[after] - STEP_TIME_S) * np.abs(size - z[after])) * ts)
    return settling, overshoot, itae, float(np.sum(run.saturated)) * ts


# ----------------------------------------------------------------------------- the sweep


def mismatched(cfg: Config) -> Config:
    """The filter's model off the plant's (``a2_est``): the estimate is no longer exact, so
    a model-following design's feedback acts on the noise-free step."""
    return replace(cfg, kalman=replace(cfg.kalman, a2_est=1.0))


@pytest.mark.parametrize(("design", "size"), [(PID, 30.0), (mismatched(model_following(
    "cascade")), 5.0), (mismatched(model_following("lqi")), 0.2)])  # fmt: skip
def test_sweep_is_the_reference_loop(design: Config, size: float) -> None:
    other = replace(design, controller=replace(design.controller, kp=0.01),
                    reference=replace(REFERENCE, bandwidth_rad_s=2.0))  # fmt: skip
    out = sweep_batch([other, design], (1.0, size))  # two designs in each size's batch
    run = reference_run(design, size)
    settling, overshoot, itae, sat = by_hand(run, size)
    j = out.column(size)
    assert settling is not None
    assert out.settling_time_s[1, j] == pytest.approx(settling, abs=1e-9)
    assert out.overshoot_pct[1, j] == pytest.approx(overshoot, abs=1e-9)
    assert out.itae[1, j] == pytest.approx(itae, rel=1e-9)
    assert out.saturated_s[1, j] == pytest.approx(sat, abs=1e-9)
    if design.controller.structure == "pid":
        assert sat > 0.1  # the rudder limit and the anti-windup are exercised
    assert out.overshoot_pct[0, j] != out.overshoot_pct[1, j]  # the other design is another run
    # the single-design form is the same sweep (a batch of one: 1e-9)
    one = step_sweep(design, (1.0, size))
    assert one.settling_time_s[1] == pytest.approx(out.settling_time_s[1, j], abs=1e-9)
    assert one.overshoot_pct[1] == pytest.approx(out.overshoot_pct[1, j], abs=1e-9)


def test_sweep_is_noise_free_and_does_not_depend_on_the_seed() -> None:
    quiet = noise_free(replace(PID, scenario=replace(PID.scenario, process_noise_std=(1e-3,) * 4)))
    assert quiet.sensor.noise_std == (0.0, 0.0, 0.0)
    assert quiet.scenario.process_noise_std == (0.0,) * 4
    assert quiet.kalman == PID.kalman  # the filter is the design's
    cfg = sweep_config(PID, 2.0)
    assert cfg.scenario.steps == ((STEP_TIME_S, 2.0),) and cfg.scenario.disturbance == ()
    seeded = replace(PID, sensor=replace(PID.sensor, seed=7))
    a, b = (sweep_batch([d], (0.5, 10.0)) for d in (PID, seeded))
    for name in ("settling_time_s", "overshoot_pct", "itae", "saturated_s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_a_loop_that_reaches_no_limit_scales_with_the_size() -> None:
    """0.1 m and 0.2 m: the PID's command stays well inside 20° (its derivative kick on the
    step sample is kd·0.2 m/ts = 0.15 rad), so the loop is linear: the same settling time
    and overshoot, the ITAE in proportion, and so the same cost term once divided by the
    size (1e-9)."""
    out = sweep_batch([PID], (0.1, 0.2))
    assert np.all(out.saturated_s == 0.0)
    assert out.settling_time_s[0, 0] == pytest.approx(out.settling_time_s[0, 1], abs=1e-9)
    assert out.overshoot_pct[0, 0] == pytest.approx(out.overshoot_pct[0, 1], abs=1e-9)
    assert out.itae[0, 1] == pytest.approx(2.0 * out.itae[0, 0], rel=1e-9)
    # past the linear regime it does not: at 30 m the rudder clips and the figures change
    big = sweep_batch([PID], (0.2, 30.0))
    assert big.saturated_s[0, 1] > 0 and big.overshoot_pct[0, 1] != pytest.approx(
        big.overshoot_pct[0, 0], abs=0.1
    )


def test_model_following_designs_fly_their_reference_whatever_their_gains() -> None:
    """Noise-free, with the filter's model the plant's, the estimate is exact and the
    feedback of the cascade and of the LQI has nothing to correct: the vehicle flies the
    shaped reference's trajectory, so the sweep depends on ``[reference]`` alone (1e-9)."""
    cas, lqi = model_following("cascade"), model_following("lqi")
    other = replace(cas, cascade=Cascade(kz=0.01, kiz=1e-4, ktheta=0.3, kq=0.2,
                                         theta_limit_deg=35.0))  # fmt: skip
    slower = replace(lqi, reference=replace(REFERENCE, bandwidth_rad_s=2.0))
    out = sweep_batch([cas, other, lqi, slower], (0.2, 5.0, 30.0))
    for i in (1, 2):
        np.testing.assert_allclose(out.settling_time_s[i], out.settling_time_s[0], atol=1e-9)
        np.testing.assert_allclose(out.overshoot_pct[i], out.overshoot_pct[0], atol=1e-9)
        np.testing.assert_allclose(out.itae[i], out.itae[0], rtol=1e-9)
    assert np.all(np.abs(out.itae[3] / out.itae[2] - 1.0) > 0.01)  # another reference flies
    # another trajectory; and with the filter's model off the plant's, the gains show
    off = sweep_batch([mismatched(cas), mismatched(other)], (5.0,))
    assert abs(off.itae[1, 0] / off.itae[0, 0] - 1.0) > 1e-3


def test_sweep_of_designs_of_several_structures_in_one_call() -> None:
    designs = [PID, model_following("cascade"), model_following("lqi")]
    out = sweep_batch(designs, (1.0, 20.0))
    assert len(out) == 3 and out.settling_time_s.shape == (3, 2)
    for i, d in enumerate(designs):  # each as if it were swept alone (1e-9)
        alone = sweep_batch([d], (1.0, 20.0))
        np.testing.assert_allclose(out.overshoot_pct[i], alone.overshoot_pct[0], atol=1e-9)
        np.testing.assert_allclose(out.itae[i], alone.itae[0], rtol=1e-9)


def test_step_sweep_displays_itself() -> None:
    sweep = StepSweep((0.2, 5.0, 30.0), (2.0, None, 8.1), (0.8, 10.8, 0.1), max_settling_s=6.0,
                      max_overshoot_pct=5.0, checked_sizes=(0.2, 5.0))  # fmt: skip
    assert sweep.settles == (True, False, None)
    assert sweep.overshoot_within == (True, False, None)
    assert not sweep.meets
    text = str(sweep)
    assert text.splitlines()[3] == "| 5 | never (> 6 s) | 10.8 (> 5 %) |"
    assert text.splitlines()[4] == "| 30 | 8.10 | 0.1 |"  # not checked: no mark
    html = sweep._repr_html_()
    assert html.startswith("<table") and html.count("<tr>") == 4
    assert html.count("color:#b3261e") == 2 and "checked on 0.2, 5 m" in html
    d = sweep.to_dict()
    assert d["settles"] == [True, False, None] and d["meets"] is False
    unmarked = StepSweep((1.0,), (2.0,), (0.5,))
    assert unmarked.meets and unmarked.settles == (None,)


def test_bad_sweeps_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"overshoot_pct must hold one value per size \(2\)"):
        StepSweep((1.0, 2.0), (1.0, 1.0), (0.1,))
    with pytest.raises(ConfigError, match=r"sizes_m\[1\] must be a float in the range \(0, inf\)"):
        StepSweep((1.0, -2.0), (1.0, 1.0), (0.1, 0.1))
    with pytest.raises(ConfigError, match=r"max_settling_s must be unset or a float"):
        StepSweep((1.0,), (1.0,), (0.1,), max_settling_s=0.0)
    with pytest.raises(ConfigError, match=r"sweep_batch: sizes must not repeat a size"):
        sweep_batch([PID], (1.0, 1.0))
    with pytest.raises(ConfigError, match=r"sweep_batch: designs must hold at least one"):
        sweep_batch([], (1.0,))
    with pytest.raises(ConfigError, match=r"sweep_batch: designs must be a list"):
        sweep_batch(PID, (1.0,))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"settling_time_s must have shape \(D, 2\)"):
        SweepBatch((1.0, 2.0), np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)),
                   np.zeros((3, 1)))  # fmt: skip
    with pytest.raises(ConfigError, match=r"size 3\.0 m is not one of the sweep's sizes"):
        sweep_batch([PID], (1.0,)).column(3.0)


def test_default_sizes_span_the_range_and_the_transition() -> None:
    assert STEP_SIZES_M[0] == 0.2 and STEP_SIZES_M[-1] == 30.0
    assert {5.0, 10.0} <= set(STEP_SIZES_M)
    assert list(STEP_SIZES_M) == sorted(set(STEP_SIZES_M))
    # every metre through 2–8 m, where the pitch command starts to clip
    assert {2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0} <= set(STEP_SIZES_M)


# ----------------------------------------------------------------------------- the hold run


def test_hold_batch_is_the_reference_loop() -> None:
    pd = replace(PID, controller=replace(PID.controller, ki=0.0))
    out = hold_batch([pd, PID])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DepthDesignWarning)
        run = simulate(noise_free(hold_config(PID)))
    e = run.z_ref - run.x[:, 0]
    end = float(np.max(np.abs(e[run.t >= run.t[-1] - HOLD_END_S - 1e-9])))
    assert out.end_error_m[1] == pytest.approx(end, abs=1e-9)
    assert out.max_abs_error_m[1] == pytest.approx(float(np.max(np.abs(e))), abs=1e-9)
    ts = run.t[1] - run.t[0]
    on = run.t >= STEP_TIME_S - 1e-9  # the offset starts at 2 s: time counted from there
    itae = float(np.sum((run.t[on] - STEP_TIME_S) * np.abs(e[on])) * ts)
    assert out.itae[1] == pytest.approx(itae, rel=1e-9)
    # without integral action the offset stays; with it, it is removed
    assert out.end_error_m[0] > 0.2 > 0.03 > out.end_error_m[1]
    assert out.final_error_m[0] < -0.2  # the vehicle is pushed down (z grows): z_ref − z < 0


# ----------------------------------------------------------------------------- requirements


def _hand_sweep() -> tuple[SweepBatch, HoldBatch]:
    """Two designs over three sizes, written out: design 1 never settles at 30 m."""
    settling = np.array([[2.0, 4.0, 7.5], [3.0, 5.0, np.nan]])
    overshoot = np.array([[1.0, 6.0, 0.5], [0.0, 2.0, 0.1]])
    zeros = np.zeros((2, 3))
    hold = HoldBatch(np.array([0.045, 0.01]), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    return SweepBatch((1.0, 10.0, 30.0), settling, overshoot, zeros, zeros), hold


def test_violations_are_relative_to_each_bound() -> None:
    sweep, hold = _hand_sweep()
    req = StepRequirements(max_settling_s=6.0, max_overshoot_pct=5.0, max_hold_error_m=0.03,
                           sizes=(10.0, 30.0))  # fmt: skip
    assert req.names() == ["settling_10m", "settling_30m", "overshoot_10m", "overshoot_30m",
                           "hold_error"]  # fmt: skip
    v = req.violations(sweep, hold)
    never = (40.0 - STEP_TIME_S - 6.0) / 6.0  # never settled: as if at the end of the 40 s run
    expected = np.array([
        [(4.0 - 6.0) / 6.0, (5.0 - 6.0) / 6.0],
        [(7.5 - 6.0) / 6.0, never],
        [(6.0 - 5.0) / 5.0, (2.0 - 5.0) / 5.0],
        [(0.5 - 5.0) / 5.0, (0.1 - 5.0) / 5.0],
        [(0.045 - 0.03) / 0.03, (0.01 - 0.03) / 0.03],
    ])  # fmt: skip
    np.testing.assert_allclose(v, expected, rtol=1e-12)
    short = req.shortfalls(sweep, hold, 0)
    assert [text for _, text in short] == [
        "the hold run ends 0.0450 m off > 0.03 m",
        "the 30 m step settles in 7.50 s > 6 s",
        "the 10 m step overshoots 6.00 % > 5 %",
    ]
    assert req.shortfalls(sweep, hold, 1) == [(pytest.approx(never), "the 30 m step never "
                                               "settles > 6 s")]  # fmt: skip
    # only what is set is asked for
    assert StepRequirements(max_hold_error_m=0.03).violations(None, hold).shape == (1, 2)
    with pytest.raises(ConfigError, match=r"violations: sweep must be given"):
        req.violations(None, hold)
    with pytest.raises(ConfigError, match=r"size 2\.0 m is not one of the sweep's sizes"):
        StepRequirements(max_overshoot_pct=5.0, sizes=(2.0,)).violations(sweep, None)


def test_step_requirements_are_validated_and_described() -> None:
    with pytest.raises(ConfigError, match=r"StepRequirements: max_settling_s must be unset or"):
        StepRequirements(max_settling_s=-1.0)
    with pytest.raises(ConfigError, match=r"StepRequirements: max_hold_error_m must be unset"):
        StepRequirements(max_hold_error_m=math.nan)
    with pytest.raises(ConfigError, match=r"StepRequirements: sizes must be a non-empty list"):
        StepRequirements(sizes=())
    with pytest.raises(ConfigError, match=r"StepRequirements: sizes must not repeat"):
        StepRequirements(sizes=(1.0, 1.0))
    req = StepRequirements(max_settling_s=6.0, max_overshoot_pct=5.0, max_hold_error_m=0.03)
    assert req.describe() == (
        "settling (±2 %) ≤ 6 s and overshoot ≤ 5 % on every step of 0.2–30 m (13 sizes, "
        "noise-free); hold-run error ≤ 0.03 m at its end (noise-free)"
    )
    assert req.to_dict()["sizes_m"] == list(STEP_SIZES_M)
    assert StepRequirements().describe() == "no time-domain requirement"


def test_default_requirements_of_each_structure() -> None:
    """The issue's: the PID's hold run ends within 0.03 m; the cascade's and the LQI's steps
    settle within 6 s with at most 5 % overshoot, on the sizes up to 20 m."""
    assert set(STRUCTURE_STEP_REQUIREMENTS) == {"pid", "cascade", "lqi"}
    pid = step_requirements("pid")
    assert (pid.max_hold_error_m, pid.max_settling_s, pid.max_overshoot_pct) == (0.03, None, None)
    for name in ("cascade", "lqi"):
        r = step_requirements(name)
        assert (r.max_settling_s, r.max_overshoot_pct, r.max_hold_error_m) == (6.0, 5.0, None)
        assert r.sizes == tuple(s for s in STEP_SIZES_M if s <= 20.0)
    assert step_requirements("mpc") == StepRequirements()


def test_time_domain_violations_fly_what_is_asked() -> None:
    pd = replace(PID, controller=replace(PID.controller, ki=0.0))
    v = time_domain_violations([pd, PID], step_requirements("pid"))
    hold = hold_batch([pd, PID])
    np.testing.assert_allclose(v, [(hold.end_error_m - 0.03) / 0.03], rtol=1e-12)
    assert v[0, 0] > 0 >= v[0, 1]
    # the model-following default: the sweep's overshoot of the 5 m step, from the reference
    # loop (by hand) against the row of violations
    cas = model_following("cascade")
    req = StepRequirements(max_overshoot_pct=5.0, sizes=(5.0,))
    _, overshoot, _, _ = by_hand(reference_run(cas, 5.0), 5.0)
    got = time_domain_violations([cas], req)
    assert got[0, 0] == pytest.approx((overshoot - 5.0) / 5.0, abs=1e-9)
    # nothing asked, nothing flown
    assert time_domain_violations([pd, PID], StepRequirements()).shape == (0, 2)
    with pytest.raises(ConfigError, match=r"requirements must be a StepRequirements"):
        time_domain_violations([PID], None)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- the physical bound


def _step_lp(size: float, t_settle: float, theta_max_deg: float, rest: bool) -> bool:
    """Is there a rudder sequence, |δ_cmd| ≤ 20°, that keeps |θ| ≤ ``theta_max_deg`` and
    brings a ``size`` step from rest into its ±2 % band from ``t_settle`` on (over 12 s),
    on the sampled plant? ``rest``: and ends at rest (θ = q = δ = 0), so it can stay."""
    cfg = Config()
    m, ts = plant_model(cfg), cfg.scenario.ts
    A, B = m.A, np.asarray(m.B)[:, 0]
    H = round(12.0 / ts)
    h = np.zeros((H, 4))  # impulse response: x_{k+1} = Σ_j A^{k-j} B u_j
    x = B.copy()
    for i in range(H):
        h[i], x = x, A @ x
    Z, TH, Q, D = (toeplitz(h[:, i], np.zeros(H)) for i in range(4))
    K, band, th = round(t_settle / ts), 0.02 * size, math.radians(theta_max_deg)
    A_ub = np.vstack([Z[K - 1 :], -Z[K - 1 :], TH, -TH])
    b_ub = np.concatenate([np.full(H - K + 1, size + band), np.full(H - K + 1, band - size),
                           np.full(2 * H, th)])  # fmt: skip
    eq = {"A_eq": np.vstack([TH[-1], Q[-1], D[-1]]), "b_eq": np.zeros(3)} if rest else {}
    u = math.radians(cfg.controller.u_limit_deg)
    res = linprog(np.zeros(H), A_ub=A_ub, b_ub=b_ub, bounds=[(-u, u)] * H, method="highs", **eq)
    return bool(res.status == 0)


def test_a_30_m_step_cannot_settle_in_6_s_with_the_pitch_within_30_degrees() -> None:
    """The reason the cascade's and the LQI's default sizes stop at 20 m
    (:data:`DEFAULT_SETTLED_UP_TO_M`): the tuner's reference pitch limit is at most 30°.
    Without the condition to end at rest the programme is a relaxation, so its
    infeasibility is a proof; with it, feasibility is a trajectory that can stay."""
    assert not _step_lp(30.0, 6.98, 30.0, rest=False)  # not even 6.98 s, so not 6 s
    assert _step_lp(30.0, 7.00, 30.0, rest=True)  # 7.00 s is reachable: the bound is tight
    assert _step_lp(24.6, 6.0, 30.0, rest=True)  # the largest step that settles in 6 s
    assert not _step_lp(24.7, 6.0, 30.0, rest=False)
    assert DEFAULT_SETTLED_UP_TO_M < 24.6
