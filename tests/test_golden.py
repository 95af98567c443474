"""The same configuration gives the same numbers as before the package was split into layers.

Reference values: ``tests/data/golden.json``, recorded from commit e0087f6 (the
flat layout, before the split) by ``tests/data/record_golden.py``, which the
current code runs again here. For 14 configurations — the paper's design under
Euler, ZOH and measurement feedback; the passing PID with truth feedback, sensor
faults, process noise and a mismatched filter; the tuned PID; the cascade and
the LQI, with faults, measurement or truth feedback and ZOH (the tuned designs as
they were then, kept in ``tests/data/golden_designs/``: ``examples/`` holds the designs
tuned since) — it holds every
metric of ``metrics.json``, the trajectories every 200 steps and the sum and
sum of squares of every trajectory column over the whole run, and the batch
engine's metrics for three seeds; ``depth-design margins --json`` of six
designs; four Monte Carlo summaries (with sampled plants, faults, a cascade and
an LQI); and two short seeded searches of the tuner (a PID and a cascade), no longer
compared: the tuner's cost (steps of 0.2–30 m, the hold run) and its constraints (the
time-domain requirements of each structure) and search bounds changed on purpose since,
and the tuner is checked by its own tests (``tests/test_tuning.py``).

Tolerance: relative 1e-12 (absolute 1e-300 near zero). On the machine that
recorded them the values agree exactly; the tolerance only allows a different
BLAS or CPU to round the last bits of a matrix product differently. The batch
engine's metrics (and what is computed from them: the Monte Carlo summaries and
the limit cycle's measured oscillation in the loop analysis) are compared at
relative 1e-9, its contract with the reference loop: its loop is compiled and
sums in its own order.

One recorded result was wrong and is not compared: the Monte Carlo summary's
stability and margins of a cascade or an LQI design. The flat layout computed
them from the PID gains of ``[controller]``, which those designs do not use, and
reported the committed cascade and LQI designs as never stable (stable fraction
0, GM −31 dB: the paper's gains). They now come from the design's own law on
each sampled plant (:func:`~depth_design.analysis.batch_margins.law_loop_stable`),
checked against python-control in ``tests/test_campaign_stability.py``.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import pytest

DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(DATA))
import record_golden as rg  # noqa: E402

GOLDEN = json.loads((DATA / "golden.json").read_text())
RTOL = 1e-12
#: The batch engine's loop is compiled (numba): it sums each step's products in its own
#: order instead of numpy's, so its metrics round differently in the last bits (seen: 1.5e-12
#: relative on a mean of cancelling errors); it is held to its contract with the reference.
BATCH_RTOL = 1e-9


def _num(x: Any) -> Any:
    return float(x) if isinstance(x, str) and x in ("nan", "inf", "-inf") else x


def _differences(want: Any, got: Any, path: str, out: list[str], rtol: float = RTOL) -> None:
    if isinstance(want, dict):
        if set(want) != set(got):
            out.append(f"{path}: keys differ {sorted(set(want) ^ set(got))}")
            return
        for k in want:
            _differences(want[k], got[k], f"{path}.{k}", out, rtol)
    elif isinstance(want, list):
        if not isinstance(got, list) or len(want) != len(got):
            out.append(
                f"{path}: length {len(want)} vs {len(got) if isinstance(got, list) else got}"
            )
            return
        for i, (a, b) in enumerate(zip(want, got, strict=True)):
            _differences(a, b, f"{path}[{i}]", out, rtol)
    else:
        a, b = _num(want), _num(got)
        if isinstance(a, float) and isinstance(b, float | int) and not isinstance(b, bool):
            b = float(b)
            if math.isnan(a) and math.isnan(b):
                return
            if a != b and not abs(a - b) <= rtol * max(abs(a), abs(b)) + 1e-300:
                out.append(f"{path}: recorded {a!r}, got {b!r}")
        elif a != b:
            out.append(f"{path}: recorded {a!r}, got {b!r}")


def _check(want: Any, got: Any, path: str, rtol: float = RTOL) -> None:
    out: list[str] = []
    _differences(want, got, path, out, rtol)
    assert not out, f"{len(out)} values differ, the first: " + "; ".join(out[:5])


@pytest.fixture(autouse=True)
def _quiet() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's gains warn of their unstable loop
        yield


def test_the_fixture_covers_every_case() -> None:
    assert sorted(GOLDEN["simulate"]) == sorted(rg.CASES)
    assert sorted(GOLDEN["analysis"]) == sorted(rg.ANALYSED)
    assert sorted(GOLDEN["montecarlo"]) == sorted(rg.CAMPAIGNS)
    assert GOLDEN["every"] == rg.EVERY


@pytest.mark.parametrize("name", sorted(rg.CASES))
def test_reference_loop_unchanged(name: str) -> None:
    _check(GOLDEN["simulate"][name], rg._jsonable(rg._simulate(rg.CASES[name])), name)


@pytest.mark.parametrize("name", sorted(rg.CASES))
def test_batch_engine_unchanged(name: str) -> None:
    _check(GOLDEN["batch"][name], rg._jsonable(rg._batch(rg.CASES[name])), name, BATCH_RTOL)


@pytest.mark.parametrize("name", rg.ANALYSED)
def test_loop_analysis_unchanged(name: str) -> None:
    from depth_design.analysis import analyse_design

    got = rg._jsonable(analyse_design(rg.CASES[name]).to_dict())
    want = dict(GOLDEN["analysis"][name])
    # the limit cycle's measured oscillation now comes from a run of the batch engine
    _check(want.pop("limit_cycle", None), got.pop("limit_cycle", None), name, BATCH_RTOL)
    _check(want, got, name)


#: Campaigns whose recorded stability and margins came from the unused PID gains (see above).
NOT_PID = ("cascade", "lqi")
FIXED = ("stable_fraction", "stability", "margins")


@pytest.mark.parametrize("name", sorted(rg.CAMPAIGNS))
def test_montecarlo_summary_unchanged(name: str) -> None:
    from depth_design.campaigns import run_montecarlo

    mc = run_montecarlo(rg.CASES[name], 24, vary=rg.CAMPAIGNS[name], progress=False)
    got = rg._jsonable(rg._without_timings(mc.to_dict()))
    want = dict(GOLDEN["montecarlo"][name])
    if name in NOT_PID:
        for key in FIXED:
            del want[key], got[key]
        assert mc.stable_fraction == 1.0  # the committed designs are stable on these samples
    _check(want, got, name, BATCH_RTOL)
