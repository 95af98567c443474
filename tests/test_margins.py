"""Margins against closed forms and independent computations.

Each row of ``CLOSED_FORMS`` says where its reference comes from. "Brute force"
means a dense frequency sweep written here (numpy only), independent of the
bracketing and root refinement in :mod:`depth_design.analysis.margins`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import control as ct
import numpy as np
import pytest

from depth_design import Config, ConfigError
from depth_design.analysis import (
    LoopMargins,
    continuous_loop,
    discrete_loop,
    estimator_loop,
    frequency_response,
    loop_margins,
)

PASSING: dict[str, Any] = dict(kp=0.016, ki=0.001, kd=0.015)
TS = 0.1


def _third_order_wc(K: float) -> float:
    """|K/(jω(jω+1)(jω+2))| = 1 ⇔ x³ + 5x² + 4x − K² = 0 with x = ω² (its one positive root)."""
    roots = np.roots([1.0, 5.0, 4.0, -(K**2)])
    x = max(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0)
    return math.sqrt(x)


def _third_order_pm(K: float) -> float:
    w = _third_order_wc(K)
    return 180.0 - 90.0 - math.degrees(math.atan(w) + math.atan(w / 2))


def _type1_wc(K: float) -> float:
    """|K/(jω(jω+1))| = 1 ⇔ ω²(ω² + 1) = K²."""
    return math.sqrt((-1.0 + math.sqrt(1.0 + 4.0 * K**2)) / 2.0)


def _type2_wc(K: float, a: float, b: float) -> float:
    """|K(jω+a)/((jω)²(jω+b))| = 1 ⇔ x³ + b²x² − K²x − K²a² = 0, x = ω²."""
    roots = np.roots([1.0, b**2, -(K**2), -(K**2) * a**2])
    return math.sqrt(max(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0))


@dataclass(frozen=True)
class Case:
    name: str
    L: ct.LTI
    expected: dict[str, float | bool]
    tol: float
    source: str


def db(x: float) -> float:
    return 20.0 * math.log10(x)


CLOSED_FORMS = [
    Case(
        "K/(s(s+1)(s+2)), K=4",
        ct.tf([4.0], [1.0, 3.0, 2.0, 0.0]),
        {
            "gm_db": db(6 / 4),
            "wpc_rad_s": math.sqrt(2),
            "pm_deg": _third_order_pm(4.0),
            "wgc_rad_s": _third_order_wc(4.0),
            "stable": True,
        },
        1e-9,
        "Routh: phase −180° at ω = √2 where |L| = K/6; PM from the cubic in ω²",
    ),
    Case(
        "K/(s(s+1)(s+2)), K=8 (unstable)",
        ct.tf([8.0], [1.0, 3.0, 2.0, 0.0]),
        {
            "gm_db": db(6 / 8),
            "wpc_rad_s": math.sqrt(2),
            "pm_deg": _third_order_pm(8.0),
            "stable": False,
            "delay_margin_s": 0.0,
        },
        1e-9,
        "Routh: unstable for K > 6; GM = 6/K < 1",
    ),
    Case(
        "K/(s(s+1)), K=2 (no phase crossover)",
        ct.tf([2.0], [1.0, 1.0, 0.0]),
        {
            "gm_db": math.inf,
            "pm_deg": 90.0 - math.degrees(math.atan(_type1_wc(2.0))),
            "wgc_rad_s": _type1_wc(2.0),
            "delay_margin_s": math.radians(90.0 - math.degrees(math.atan(_type1_wc(2.0))))
            / _type1_wc(2.0),
            "stable": True,
        },
        1e-9,
        "phase −90° − atan ω never reaches −180°; ωc²(ωc²+1) = K²; delay margin PM/ωc",
    ),
    Case(
        "type 2: K(s+a)/(s²(s+b)), K=1, a=0.2, b=2",
        ct.tf([1.0, 0.2], [1.0, 2.0, 0.0, 0.0]),
        {
            "gm_db": math.inf,
            "pm_deg": math.degrees(
                math.atan(_type2_wc(1, 0.2, 2) / 0.2) - math.atan(_type2_wc(1, 0.2, 2) / 2)
            ),
            "wgc_rad_s": _type2_wc(1.0, 0.2, 2.0),
            "stable": True,
        },
        1e-9,
        "phase −180° + atan(ω/a) − atan(ω/b) stays above −180°; Routh: stable iff b > a",
    ),
    Case(
        "type 2 lead-lag inverted: K(s+b)/(s²(s+a)), a < b (unstable for every K)",
        ct.tf([1.0, 2.0], [1.0, 0.2, 0.0, 0.0]),
        {"gm_db": math.inf, "stable": False},
        0.0,
        "Routh: s³ + a s² + K s + K b has a sign change when b > a; the phase never crosses",
    ),
    Case(
        "discrete K/(z(z−1)), K=0.5",
        ct.tf([0.5], [1.0, -1.0, 0.0], dt=TS),
        {
            "gm_db": db(1 / 0.5),
            "wpc_rad_s": math.pi / 3 / TS,
            "pm_deg": 90.0 - 3 * math.degrees(math.asin(0.25)),
            "wgc_rad_s": 2 * math.asin(0.25) / TS,
            "stable": True,
        },
        1e-9,
        "phase −90° − 3θ/2 = −180° at θ = π/3, |L| = K/(2 sin θ/2) = K; Jury: 0 < K < 1",
    ),
    Case(
        "discrete K/(z(z−1)), K=1.5 (unstable)",
        ct.tf([1.5], [1.0, -1.0, 0.0], dt=TS),
        {
            "gm_db": db(1 / 1.5),
            "wpc_rad_s": math.pi / 3 / TS,
            "pm_deg": 90.0 - 3 * math.degrees(math.asin(0.75)),
            "stable": False,
        },
        1e-9,
        "as above, K > 1",
    ),
    Case(
        "discrete integrator K·ts/(z−1), K=2 (crossover at the Nyquist frequency)",
        ct.tf([2.0 * TS], [1.0, -1.0], dt=TS),
        {
            "gm_db": db(2 / (2.0 * TS)),
            "wpc_rad_s": math.pi / TS,
            "pm_deg": 90.0 - math.degrees(math.asin(2.0 * TS / 2)),
            "stable": True,
        },
        1e-9,
        "|L| = K·ts/(2 sin(ωts/2)), phase −90° − ωts/2: real negative at z = −1 only",
    ),
    Case(
        "0.5/(s−1): no crossover at all, yet unstable",
        ct.tf([0.5], [1.0, -1.0]),
        {"gm_db": math.inf, "pm_deg": math.inf, "stable": False},
        0.0,
        "closed-loop pole s = 0.5: an unstable loop is unstable whatever the margins say",
    ),
]


@pytest.mark.parametrize("case", CLOSED_FORMS, ids=[c.name for c in CLOSED_FORMS])
def test_margins_against_closed_forms(case: Case) -> None:
    m = loop_margins(case.L)
    for key, expected in case.expected.items():
        got = getattr(m, key)
        if isinstance(expected, bool):
            assert got is expected, (key, case.source)
        elif math.isinf(expected):
            assert got == expected, (key, case.source)
        else:
            assert got == pytest.approx(expected, rel=case.tol, abs=case.tol), (key, case.source)


def test_unstable_loop_with_perfect_margins_is_unstable() -> None:
    m = loop_margins(ct.tf([0.5], [1.0, -1.0]))
    assert (m.gm_db, m.pm_deg) == (math.inf, math.inf) and not m.stable
    assert m.delay_margin_s == 0.0 and "unstable" in m.notes["stable"]


# ------------------------------------------------- against python-control (continuous)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize(
    "gains",
    [{}, PASSING, dict(kp=0.02, ki=0.001, kd=0.03), dict(kp=0.3, ki=0.0, kd=0.5)],
    ids=["paper", "passing", "tight", "pd"],
)
def test_continuous_depth_loop_matches_stability_margins(gains: dict[str, Any]) -> None:
    """python-control's polynomial method is reliable on these continuous loops."""
    cfg = Config()
    cfg = replace(cfg, controller=replace(cfg.controller, **gains))
    L = continuous_loop(cfg)
    m = loop_margins(L)
    gm, pm, sm, wpc, wgc, _ = ct.stability_margins(L)
    if math.isinf(gm):
        assert math.isinf(m.gm_db)
    else:
        assert m.gm_db == pytest.approx(db(gm), rel=1e-8)
        assert m.wpc_rad_s == pytest.approx(wpc, rel=1e-8)
    assert m.pm_deg == pytest.approx(pm, rel=1e-8)
    assert m.wgc_rad_s == pytest.approx(wgc, rel=1e-8)
    # sm = inf: |1+L| has no interior minimum; its infimum is the limit 1 as ω → ∞
    assert m.ms == pytest.approx(1.0 if math.isinf(sm) else 1.0 / sm, rel=1e-6)
    assert m.stable == bool(np.all(ct.feedback(L, 1).poles().real < 0))


# ---------------------------------------------------------- discrete: brute force


def brute_force(L: ct.LTI, n: int = 200_000) -> dict[str, float]:
    """Dense sweep: GM and PM linearly interpolated between the two samples that bracket each
    negative-real crossing or |L| = 1 crossing; Ms and the disk margin as the extremes over
    the sweep."""
    top = math.pi / L.dt if L.isdtime(strict=True) else 1e3
    w = np.geomspace(1e-4, top * (1 - 1e-12), n)
    Lw = frequency_response(L, w)
    ang = np.angle(-Lw)
    logmag = np.log(np.abs(Lw))
    i = np.flatnonzero((np.sign(ang[:-1]) != np.sign(ang[1:])) & (np.abs(ang[:-1]) < 1))
    gms = []
    for k in i:
        t = ang[k] / (ang[k] - ang[k + 1])
        gms.append(-20.0 / math.log(10.0) * ((1 - t) * logmag[k] + t * logmag[k + 1]))
    j = np.flatnonzero(np.sign(logmag[:-1]) != np.sign(logmag[1:]))
    pms = []
    for k in j:
        t = logmag[k] / (logmag[k] - logmag[k + 1])
        pms.append(math.degrees((1 - t) * ang[k] + t * ang[k + 1]))
    S = 1.0 / (1.0 + Lw)
    return {
        "gm_db": min(gms, key=abs) if gms else math.inf,
        "pm_deg": min(pms, key=abs) if pms else math.inf,
        "ms": float(np.max(np.abs(S))),
        "disk_margin": float(1.0 / np.max(np.abs(S - 0.5))),
    }


def _cfg(**gains: Any) -> Config:
    cfg = Config()
    return replace(cfg, controller=replace(cfg.controller, **gains))


@pytest.mark.parametrize(
    "make",
    [
        lambda: discrete_loop(_cfg()),
        lambda: discrete_loop(_cfg(**PASSING)),
        lambda: estimator_loop(_cfg(**PASSING)),
        lambda: discrete_loop(_cfg(**PASSING), "zoh"),
    ],
    ids=["discrete_paper", "discrete_passing", "estimator_passing", "zoh_passing"],
)
def test_discrete_margins_against_brute_force(make: Callable[[], ct.LTI]) -> None:
    """Grid spacing 3·10⁻⁵ in log₁₀ ω: interpolated crossings are good to ~10⁻⁶ and sampled
    extremes (Ms, disk margin) to ~10⁻⁸ relative; the tolerance is 10⁻⁵."""
    L = make()
    m = loop_margins(L)
    ref = brute_force(L)
    assert m.gm_db == pytest.approx(ref["gm_db"], rel=1e-5, abs=1e-5)
    assert m.pm_deg == pytest.approx(ref["pm_deg"], rel=1e-5, abs=1e-5)
    assert m.ms == pytest.approx(ref["ms"], rel=1e-5)
    assert m.ms >= ref["ms"] * (1 - 1e-12)  # refined: at least the sampled peak
    assert m.disk_margin == pytest.approx(ref["disk_margin"], rel=1e-5)


def test_disk_margin_against_brute_force_continuous() -> None:
    L = ct.tf([4.0], [1.0, 3.0, 2.0, 0.0])
    m = loop_margins(L)
    assert m.disk_margin == pytest.approx(brute_force(L)["disk_margin"], rel=1e-5)
    # the disk's guaranteed variations are within the classical margins
    assert m.disk_gm_db <= m.gm_db and m.disk_pm_deg <= m.pm_deg


def test_delay_margin_puts_the_loop_on_minus_one() -> None:
    """With the delay margin added, L(jωc)·e^{−jωc·τ} = −1 exactly (continuous and discrete)."""
    for L in (ct.tf([2.0], [1.0, 1.0, 0.0]), discrete_loop(_cfg(**PASSING))):
        m = loop_margins(L)
        w, tau = m.wgc_rad_s, m.delay_margin_s
        value = frequency_response(L, np.array([w]))[0] * np.exp(-1j * w * tau)
        assert value == pytest.approx(-1.0, abs=1e-9)


# ------------------------------------------------------------ the paper and the type-2 loop


def test_paper_loops_are_unstable_with_the_published_margins() -> None:
    """The figures quoted for the paper's gains (continuous poles 1.27 ± 2.42j, GM ≈ −31.6 dB,
    PM ≈ −91°) are found, and every loop of the paper's design is reported unstable."""
    cfg = Config()
    mc = loop_margins(continuous_loop(cfg))
    assert not mc.stable
    assert max(p.real for p in mc.poles) == pytest.approx(1.27309264, abs=1e-7)
    assert mc.gm_db == pytest.approx(-31.6069, abs=1e-3)
    assert mc.pm_deg == pytest.approx(-91.2504, abs=1e-3)
    assert mc.gm_lower_db == mc.gm_db and math.isinf(mc.gm_upper_db)
    for L in (discrete_loop(cfg), estimator_loop(cfg)):
        m = loop_margins(L)
        assert not m.stable and m.stability_index > 1.0


def test_type2_depth_loop_lower_and_upper_margins() -> None:
    """The passing PID's loop is type 2 (the PID's and the plant's integrators): its phase
    starts at −180°, and the only phase crossover found is the upper one at ~1.2 rad/s."""
    m = loop_margins(continuous_loop(_cfg(**PASSING)))
    assert m.stable
    assert len(m.phase_crossings) == 1 and m.gm_upper_db == m.gm_db > 6.0
    assert math.isinf(m.gm_lower_db)
    assert "gm_lower_db" in m.notes


# -------------------------------------------------------------------- serialisation, errors


def test_to_dict_is_json_with_nulls_and_notes() -> None:
    m = loop_margins(ct.tf([2.0], [1.0, 1.0, 0.0]))
    d = m.to_dict()
    text = json.dumps(d, allow_nan=False)
    assert d["gm_db"] is None and d["wpc_rad_s"] is None and "gm_db" in d["notes"]
    for key in (
        "gm_db",
        "pm_deg",
        "wpc_rad_s",
        "wgc_rad_s",
        "delay_margin_s",
        "disk_margin",
        "ms",
        "stable",
        "poles",
    ):
        assert key in d
    assert json.loads(text)["poles"] == [[p.real, p.imag] for p in m.poles]


def test_loop_margins_rejects_mimo_and_bad_grids() -> None:
    with pytest.raises(ConfigError, match="SISO"):
        loop_margins(ct.ss(np.eye(2) * -1.0, np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(ConfigError, match="omega must hold"):
        loop_margins(ct.tf([1.0], [1.0, 1.0]), omega=np.array([-1.0, 1.0]))
    with pytest.raises(ConfigError, match="up to π/dt"):
        loop_margins(ct.tf([1.0], [1.0, 0.5], dt=0.1), omega=np.array([1.0, 100.0]))


def test_plot_draws_a_bode_figure() -> None:
    m = loop_margins(continuous_loop(Config()))
    fig = m.plot()
    assert len(fig.axes) == 2
    with pytest.raises(ConfigError, match="no system"):
        replace(m, system=None).plot()
    assert isinstance(m, LoopMargins)
