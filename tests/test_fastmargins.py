"""Vectorised margins and stacked models against python-control, one system at a time.

References: :func:`control.stability_margins` on the loop built with
python-control (continuous plant from the closed-form ``depth_tf``; discrete
plant ``ss2tf(c2d(...))``), closed-loop poles from ``control.feedback``,
``control.c2d`` / ``control.ss2tf`` for the stacked models. Tolerances:
1e-8 relative for the continuous loop (python-control solves the crossing
polynomials exactly; measured agreement ~1e-14); 1e-3 for the discrete loop,
where python-control's margins of the sampled loop move with how the BLAS rounds
its ``c2d`` and ``ss2tf`` (agreement measured at 1e-7 on one machine, 2.2e-5 on
another's OpenBLAS kernels: PM −6.466734° against −6.466592°). There the exact check is
the crossing conditions ``|L| = 1`` and ``Im L = 0``, on python-control's own
``c2d`` state space to 1e-9.
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest

from depth_design import Config, ConfigError, Vehicle
from depth_design.analysis.batch_margins import (
    MarginsBatch,
    batch_margins,
    config_margins,
    loop_polynomials,
    reference_margins,
)
from depth_design.model.discretization import discretize
from depth_design.model.stacked import (
    VEHICLE_FIELDS,
    discretize_stack,
    roots_stack,
    ss2tf_stack,
    vehicle_matrices,
    vehicle_params,
)
from depth_design.model.vehicle import depth_tf, vehicle_ss

NOMINAL = vehicle_params(Vehicle())


def sample(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Vehicles ±30 % around nominal; gains from a stable corner to the paper's."""
    rng = np.random.default_rng(seed)
    vehicles = NOMINAL * rng.uniform(0.7, 1.3, (n, 5))
    stable_ish = np.column_stack(
        [rng.uniform(0.005, 0.03, n), rng.uniform(0.0, 0.01, n), rng.uniform(0.005, 0.08, n)]
    )
    paper_ish = np.array([1.2, 0.4, 0.35]) * rng.uniform(0.05, 1.5, (n, 3))
    gains = np.where(np.arange(n)[:, None] % 2 == 0, stable_ish, paper_ish)
    return vehicles, gains


def test_paper_design_matches_stability_margins() -> None:
    m = config_margins(Config())
    c = Config().controller
    L = ct.tf([c.kd, c.kp, c.ki], [1.0, 0.0]) * depth_tf(Config().vehicle)
    gm, pm, _sm, wpc, wgc, _wms = ct.stability_margins(L)
    assert m.gm[0] == pytest.approx(gm, rel=1e-9)  # 0.02628…, −31.6 dB
    assert m.pm_deg[0] == pytest.approx(pm, rel=1e-9)  # −91.25°
    assert m.wpc[0] == pytest.approx(wpc, rel=1e-9)
    assert m.wgc[0] == pytest.approx(wgc, rel=1e-9)
    assert m.gm_db[0] == pytest.approx(-31.6, abs=0.05)
    poles = ct.feedback(L, 1).poles()
    assert not m.stable[0] and m.pole_max[0] == pytest.approx(poles.real.max(), rel=1e-9)


def test_continuous_sample_matches_stability_margins_one_by_one() -> None:
    vehicles, gains = sample(120, seed=1)
    fast = batch_margins(vehicles, gains)
    ref = reference_margins(vehicles, gains)
    assert 0.1 < np.mean(fast.stable) < 0.9  # both kinds of loop are in the sample
    np.testing.assert_array_equal(fast.stable, ref["stable"])
    for key in ("gm", "pm_deg", "wpc", "wgc", "pole_max"):
        a, b = getattr(fast, key), ref[key]
        np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b), err_msg=key)
        both = np.isfinite(a)
        np.testing.assert_allclose(a[both], b[both], rtol=1e-8, err_msg=key)


@pytest.mark.parametrize("loop", ["euler", "zoh"])
def test_discrete_loops_match_stability_margins(loop: str) -> None:
    ts = 0.02
    vehicles, gains = sample(4, seed=2)
    fast = batch_margins(vehicles, gains, loop=loop, ts=ts)
    ref = reference_margins(vehicles, gains, loop=loop, ts=ts)
    np.testing.assert_array_equal(fast.stable, ref["stable"])
    np.testing.assert_allclose(fast.pole_max, ref["pole_max"], rtol=1e-9)
    for key in ("gm", "pm_deg", "wpc", "wgc"):
        np.testing.assert_allclose(getattr(fast, key), ref[key], rtol=1e-3, err_msg=key)
    # the crossings satisfy their conditions on L(z) evaluated in state space
    # (python-control's c2d, a linear solve per frequency) and the PID's own formula
    for i in range(4):
        v = Vehicle(**dict(zip(VEHICLE_FIELDS, vehicles[i].tolist(), strict=True)))
        Gd = ct.c2d(vehicle_ss(v), ts, method=loop)[0, 0]
        lg = _discrete_loop(Gd, gains[i], ts, fast.wgc[i])
        assert abs(lg) == pytest.approx(1.0, abs=1e-9)
        pm = np.remainder(np.angle(lg, deg=True), 360.0) - 180.0
        assert pm == pytest.approx(fast.pm_deg[i], abs=1e-7)
        lp = _discrete_loop(Gd, gains[i], ts, fast.wpc[i])
        assert abs(lp.imag) < 1e-9 * abs(lp) and lp.real < 0
        assert 1 / abs(lp) == pytest.approx(fast.gm[i], rel=1e-9)


def _discrete_loop(Gd: ct.StateSpace, gains: np.ndarray, ts: float, w: float) -> complex:
    """``L(e^{jω·ts})``: the plant by a linear solve, the PID by its formula."""
    kp, ki, kd = gains
    z = np.exp(1j * w * ts)
    g = (Gd.C @ np.linalg.solve(z * np.eye(4) - Gd.A, Gd.B))[0, 0]
    return complex(g * (kp + ki * ts * z / (z - 1) + kd * (z - 1) / (ts * z)))


def test_loops_without_a_crossing_report_infinite_margins() -> None:
    # an integrating loop whose phase stays below −180°: no phase crossover at ω > 0
    v = np.array([12.77356837, 0.78025307, 1.52409721, 1.79579811, 0.36983308])
    m = batch_margins(v, np.array([0.27669355, 0.56364562, 0.43156735]))
    assert np.isinf(m.gm[0]) and np.isnan(m.wpc[0]) and np.isfinite(m.pm_deg[0])
    w = np.geomspace(1e-4, 1e6, 20000)
    num, den = loop_polynomials(v, np.array([0.27669355, 0.56364562, 0.43156735]))
    L = np.polyval(num[0], 1j * w) / np.polyval(den[0], 1j * w)
    assert not np.any((np.diff(np.sign(L.imag)) != 0) & (L.real[1:] < 0))


def test_stacked_models_equal_python_controls() -> None:
    rng = np.random.default_rng(3)
    params = NOMINAL * rng.uniform(0.6, 1.4, (6, 5))
    A, B = vehicle_matrices(params)
    for method in ("euler", "zoh"):
        Ad, Bd = discretize_stack(A, B, 0.05, method)
        for i in range(6):
            v = Vehicle(**dict(zip(VEHICLE_FIELDS, params[i].tolist(), strict=True)))
            sys = vehicle_ss(v)
            np.testing.assert_array_equal(A[i], sys.A)
            np.testing.assert_array_equal(B[i], sys.B)
            d = discretize(sys, 0.05, method)
            np.testing.assert_allclose(Ad[i], d.A, rtol=0, atol=1e-15)
            np.testing.assert_allclose(Bd[i], d.sys.B, rtol=0, atol=1e-15)
    num, den = ss2tf_stack(A, B[:, :, :1], np.array([1.0, 0.0, 0.0, 0.0]))
    for i in range(6):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v = Vehicle(**dict(zip(VEHICLE_FIELDS, params[i].tolist(), strict=True)))
            tf = ct.ss2tf(vehicle_ss(v)[0, 0])
        np.testing.assert_allclose(den[i], tf.den[0][0], rtol=0, atol=1e-12)
        ref_num = tf.num[0][0]
        np.testing.assert_allclose(num[i, -ref_num.size :], ref_num, rtol=0, atol=1e-12)
        assert np.all(num[i, : -ref_num.size] == 0)
    c = np.array([[1.0, -6.0, 11.0, -6.0], [2.0, 0.0, 0.5, 1.0]])
    r = roots_stack(c)
    for i in range(2):
        np.testing.assert_allclose(np.sort_complex(r[i]), np.sort_complex(np.roots(c[i])))


def test_summary_and_plot() -> None:
    vehicles, gains = sample(40, seed=4)
    m = batch_margins(vehicles, gains)
    d = m.to_dict()
    assert d["n"] == 40 and d["stable_fraction"] == pytest.approx(np.mean(m.stable))
    finite = m.gm_db[np.isfinite(m.gm_db)]
    assert d["gm_db"]["count"] == finite.size
    assert d["gm_db"]["p50"] == pytest.approx(np.percentile(finite, 50))
    assert len(m.plot().axes) == 2
    assert isinstance(m, MarginsBatch) and len(m) == 40


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"loop must be one of 'continuous', 'euler', 'zoh'"):
        batch_margins(NOMINAL, np.array([1.0, 0.1, 0.1]), loop="tustin")
    with pytest.raises(ConfigError, match=r"gains must have shape \(N, 3\)"):
        batch_margins(NOMINAL, np.array([1.0, 0.1]))
    with pytest.raises(ConfigError, match=r"ts must be a float in the range \(0, inf\)"):
        batch_margins(NOMINAL, np.array([1.0, 0.1, 0.1]), loop="zoh")
    with pytest.raises(ConfigError, match=r"vehicle parameters must have shape \(N, 5\)"):
        batch_margins(np.ones(4), np.array([1.0, 0.1, 0.1]))
