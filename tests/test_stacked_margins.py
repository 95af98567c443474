"""The margins of a stack of loops (:mod:`depth_design.analysis.stacked_margins`) against
:func:`~depth_design.analysis.margins.loop_margins`, one loop at a time.

The reference is the analysis layer's own computation: ``loop_margins`` on the loops of
:func:`~depth_design.system.loops.design_loops` (python-control systems), on its default
grid; the stacked margins are computed on the same density from the loops' matrices
composed with numpy (:func:`~depth_design.system.loop_matrices.loop_matrices`). The
designs: the committed examples, the paper's (unstable) gains, and 30 candidates of each
structure drawn uniformly from its search space (seeded), as a tuner draws them.

Tolerances, and where they come from:

* stability: exactly the same verdict; the pole index to 1e-9 (the eigenvalues of two
  realisations of one closed loop differ by rounding);
* gain and phase margins and their frequencies: 1e-6 relative (both refine every
  crossing to ~1e-14 in ω; what is left is the two frequency responses' rounding,
  1e-12 where ``|L|`` is near 1 and growing as ``1/ω`` towards a double integrator, where
  a lower gain margin of −100 dB sits);
* ``Ms`` and the disk margin: 1e-4 relative. ``Ms`` is the grid's smallest ``|1 + L|``
  refined between the grid neighbours of that point, the disk margin the largest
  ``|S − ½|`` on 201 points between the neighbours of the grid's worst point; both move
  with those neighbours. python-control's grid counts a mode that is both a pole and a
  zero of the loop (a reference model's, unreachable from the plant input) twice, 1e-12
  apart (``numpy.unique`` keeps both), and the two neighbours of such a point can be the
  point itself and its twin: the refinement then has nothing to search, and
  ``loop_margins`` returns the grid's value (1.5e-5 below the ``Ms`` a dense sweep finds,
  on one of these candidates). The stacked grids count such a mode once.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
import pytest

from depth_design import Config, ConfigError
from depth_design.analysis.frequency import frequency_grid, frequency_grids, frequency_response
from depth_design.analysis.margins import LoopMargins, loop_margins
from depth_design.analysis.stacked_margins import (
    StackedMargins,
    stack_margins,
    stacked_design_margins,
    stacked_margins,
)
from depth_design.config.toml import load_config
from depth_design.control.registry import STRUCTURES
from depth_design.model.faults import Faults
from depth_design.system.loop_matrices import loop_matrices
from depth_design.system.loops import LOOP_KEYS, design_loops
from depth_design.system.models import LoopModels, build_models

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DESIGNS = {"pid": "passing_pid.toml", "cascade": "cascade.toml", "lqi": "lqi.toml"}
N_RANDOM = 30


def _candidates(structure: str, n: int, seed: int) -> list[LoopModels]:
    """The example of ``structure`` and ``n`` candidates drawn from its search space (the
    ones whose law can run, as the tuner keeps them)."""
    base = build_models(replace(load_config(EXAMPLES / DESIGNS[structure]), faults=Faults()))
    st = STRUCTURES[structure]
    space = st.search_space()
    rng = np.random.default_rng(seed)
    out = [base]
    for x in rng.uniform(space.lower, space.upper, size=(n, len(space.lower))):
        m = base.with_config(st.apply(base.config, space.values(x)))
        try:
            m.law.validate()
        except ConfigError:
            continue
        out.append(m)
    return out


def _close(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * max(abs(b), 1e-300)


def assert_same(s: StackedMargins, i: int, m: LoopMargins, what: str) -> None:
    """Entry ``i`` of ``s`` against ``loop_margins``'s ``m``, to the module's tolerances."""
    assert bool(s.stable[i]) == m.stable, what
    assert abs(s.stability_index[i] - m.stability_index) <= 1e-9, what
    for field in ("gm_db", "gm_upper_db", "gm_lower_db", "pm_deg", "wpc_rad_s", "wgc_rad_s"):
        assert _close(float(getattr(s, field)[i]), getattr(m, field), 1e-6), (what, field)
    if s.ms is not None:
        assert _close(float(s.ms[i]), m.ms, 1e-4), (what, "ms")
    if s.disk_margin is not None:
        assert _close(float(s.disk_margin[i]), m.disk_margin, 1e-4), (what, "disk_margin")


@pytest.fixture(scope="module", params=sorted(DESIGNS))
def population(request: pytest.FixtureRequest) -> tuple[str, list[LoopModels]]:
    structure = str(request.param)
    return structure, _candidates(structure, N_RANDOM, seed=2024)


def test_stacked_margins_are_loop_margins_on_examples_and_random_candidates(
    population: tuple[str, list[LoopModels]],
) -> None:
    structure, designs = population
    assert len(designs) >= 20  # a guard: the draw cannot silently shrink to nothing
    stacked = stacked_design_margins(designs, ms=True, disk=True)
    assert set(stacked) == set(LOOP_KEYS)
    for key in LOOP_KEYS:
        assert len(stacked[key]) == len(designs)
        for i, m in enumerate(designs):
            assert_same(
                stacked[key], i, loop_margins(design_loops(m)[key]), f"{structure} {key} {i}"
            )
    # the comparison covers both verdicts (an LQI's loops are stable whatever its weights)
    verdicts = {bool(v) for key in LOOP_KEYS for v in stacked[key].stable}
    assert verdicts == ({True} if structure == "lqi" else {True, False})


def test_the_paper_design_is_unstable_in_both() -> None:
    stacked = stacked_design_margins([Config()], ms=True, disk=True)
    for key, L in design_loops(Config()).items():
        assert_same(stacked[key], 0, loop_margins(L), key)
    assert not stacked["continuous"].stable[0]
    assert stacked["continuous"].gm_db[0] == pytest.approx(-31.61, abs=5e-3)


def test_composed_matrices_are_the_loops_of_design_loops() -> None:
    """Same transfer function and closed-loop poles as python-control's loops, for every
    example and every ``feedback`` the structure can run with. The responses are compared
    for ω ≥ 1e-3 rad/s: below, both realisations lose digits to the loops' double
    integrator (``zI − A`` is ill conditioned as ``1/|z − 1|²``)."""
    for structure, name in DESIGNS.items():
        for feedback in STRUCTURES[structure].feedbacks:
            cfg = load_config(EXAMPLES / name)
            m = build_models(replace(cfg, controller=replace(cfg.controller, feedback=feedback)))
            mats = loop_matrices(m)
            for key, L in design_loops(m).items():
                what = (structure, feedback, key)
                w = frequency_grid(L, 40)
                w = w[w >= 1e-3]
                mm = mats[key]
                assert (mm.dt is None) == (not L.isdtime(strict=True)), what
                x = np.exp(1j * w * mm.dt) if mm.dt is not None else 1j * w
                ref = frequency_response(L, w)
                assert np.max(np.abs(mm.response(x) - ref) / np.abs(ref)) < 1e-9, what
                p_ref = np.atleast_1d(ct.feedback(L, 1).poles())
                p = mm.poles()
                assert p.size == p_ref.size, what
                gap = np.abs(p[:, None] - p_ref[None, :]).min(axis=1)
                assert gap.max() < 1e-9, what


def test_frequency_grids_are_frequency_grid() -> None:
    """Row by row, the points of :func:`frequency_grid` (within 1e-12: break frequencies
    that differ by rounding count once in the stacked grids)."""
    loops = [
        L for s in DESIGNS for m in _candidates(s, 3, seed=5) for L in design_loops(m).values()
    ]
    for L in loops:
        dt = float(L.dt) if L.isdtime(strict=True) else None
        for ppd in (40, 400):
            g = frequency_grid(L, ppd)
            roots = np.concatenate([L.poles(), L.zeros()])[None, :]
            w, valid = frequency_grids(roots, dt, ppd)
            row = w[0][valid[0]]
            assert np.all(np.diff(row) > 0)
            near = np.abs(g[:, None] / row[None, :] - 1.0).min(axis=1)
            assert near.max() < 1e-12
            assert row[0] == pytest.approx(g[0], rel=1e-14) and row[-1] == pytest.approx(g[-1])


def test_textbook_loop_in_closed_form() -> None:
    """``K/(s(s+1)(s+2))``: phase crossover at √2 with ``GM = 6/K``; a stack of several
    gains at once, one of them past instability (K = 8: GM < 0 dB, unstable)."""
    K = np.array([1.0, 4.0, 8.0])
    A = np.broadcast_to(np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -2.0]]), (3, 3, 3))
    B = np.broadcast_to(np.array([[0.0], [0.0], [1.0]]), (3, 3, 1))
    C = np.zeros((3, 1, 3))
    C[:, 0, 0] = K
    m = stacked_margins(A, B, C, np.zeros((3, 1, 1)))
    assert m.gm_db == pytest.approx(20 * np.log10(6.0 / K), rel=1e-12)
    assert m.wpc_rad_s == pytest.approx(np.full(3, math.sqrt(2.0)), rel=1e-12)
    assert m.stable.tolist() == [True, True, False]
    for i, k in enumerate(K):
        assert_same(m, i, loop_margins(ct.tf([k], [1.0, 3.0, 2.0, 0.0])), f"K = {k}")


def test_one_loop_at_a_time_is_the_same_as_the_stack() -> None:
    designs = _candidates("cascade", 6, seed=11)
    mats = [loop_matrices(m)["estimator_loop"] for m in designs]
    whole = stack_margins(mats, 40, ms=True, disk=True)
    for i, one in enumerate(mats):
        alone = stack_margins([one], 40, ms=True, disk=True)
        for field in ("gm_upper_db", "gm_lower_db", "pm_deg", "ms", "disk_margin"):
            a, b = getattr(alone, field)[0], getattr(whole, field)[i]
            assert _close(float(a), float(b), 1e-12), (i, field)


def test_ms_and_the_disk_margin_only_when_asked() -> None:
    m = stacked_design_margins([Config()])["discrete"]
    assert m.ms is None and m.disk_margin is None
    d = m.to_dict()
    assert "ms" not in d and d["stable"] == [False] and d["dt"] == 0.02
    assert "<table" in m._repr_html_()


@pytest.mark.parametrize(
    ("A", "B", "C", "D", "dt", "message"),
    [
        (np.zeros((2, 3)), np.zeros((2, 3, 1)), np.zeros((2, 1, 3)), np.zeros((2, 1, 1)), None,
         r"A must have shape \(N, n, n\)"),
        (np.zeros((2, 3, 3)), np.zeros((2, 3)), np.zeros((2, 1, 3)), np.zeros((2, 1, 1)), None,
         r"B must have shape \(2, 3, 1\)"),
        (np.full((1, 1, 1), np.nan), np.ones((1, 1, 1)), np.ones((1, 1, 1)), np.zeros((1, 1, 1)),
         None, "A must be finite; loop 0 is not"),
        (np.zeros((1, 1, 1)), np.ones((1, 1, 1)), np.ones((1, 1, 1)), -np.ones((1, 1, 1)), None,
         "D = −1 has no closed loop"),
        (np.zeros((1, 1, 1)), np.ones((1, 1, 1)), np.ones((1, 1, 1)), np.zeros((1, 1, 1)), -0.1,
         r"dt must be None or a float in the range \(0, inf\); got -0.1"),
    ],
)  # fmt: skip
def test_bad_stacks_are_one_line_errors(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, message: str
) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        stacked_margins(A, B, C, D, dt)
    assert "\n" not in str(info.value)


def test_loops_of_different_orders_do_not_stack() -> None:
    pid = loop_matrices(Config())["estimator_loop"]
    lqi = loop_matrices(load_config(EXAMPLES / "lqi.toml"))["estimator_loop"]
    with pytest.raises(ConfigError, match="share their order and sampling time"):
        stack_margins([pid, lqi], 40)
