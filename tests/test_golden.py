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

Tolerance: each value within a fraction of its signal's scale, ``|got − recorded| ≤
tol · max(|got|, |recorded|, scale)``. The scale of a trajectory sample is the largest
magnitude of that trajectory's recorded samples; of a metric, the largest of the metrics
beside it (a bias near zero is held to its group's RMS and maximum, not to itself); of a
sum over the run, ``sqrt(n · Σx²)``, the bound of ``|Σx|`` over ``n`` samples. Reference
loop: ``tol = 1e-10``. Another CPU or BLAS kernel rounds the last bits of each step's
matrix products differently and the closed loop carries those bits on: measured against
these recordings, the largest difference was 1.9e-13 of the scale under the OpenBLAS
kernels Haswell (numpy 2.4.6, OpenBLAS 0.3.31), Prescott and Sandybridge
(``OPENBLAS_CORETYPE``), while the same values differ by up to 9e-11 of themselves where a
trajectory passes near zero (a purely relative tolerance fails there). The batch
engine's metrics (and what is computed from them: the Monte Carlo summaries and the
limit cycle's measured oscillation in the loop analysis) are held to ``tol = 1e-9``, its
contract with the reference loop: its loop is compiled and sums in its own order. A real
change of behaviour moves these values by far more (a changed gain or step order moves
them at 1e-4 and above).

Two kinds of value are located by a search, and are held to what the search can locate.
The frequency of the peak sensitivity (``wms_rad_s``) is the argument of a maximum: ``|S|``
is flat there (it moves as the square of the step), so a change of the last bits of ``|S|``
moves the argument by about ``sqrt(eps) ≈ 1.5e-8`` of itself, more where the peak is
flatter (measured: 1.5e-8 under Haswell's kernels; 2.3e-6 under Sandybridge's for the
Tustin loop's peak at 157 rad/s, by the Nyquist frequency); it is held to
``ARGMAX_TOL = 1e-4``. A changed design is still caught, by the values beside it: a
0.1 % change of the paper's ``kp`` moves the peak's frequency by 1e-5 to 1.3e-3 of itself
and every loop's gain and phase margins by 2.5e-4 to 3.3e-4. A loop's poles are each held
to ``TOL`` of the largest pole (an eigenvalue is computed to ``eps·‖A‖``: a pole at 3.9e-7
beside poles near 1 moved by 1.1e-16 under Sandybridge's kernels). The disk margin and
its gain and phase (``disk_*``) are the largest value on a grid placed around the coarse
grid's largest point, and which point that is can change with the last bits (measured:
7e-10 of the value); they are held to ``PEAK_TOL = 1e-7``. Eigenvalues (``poles``) come in
the order LAPACK finds them, which another BLAS changes: each recorded pole is compared
with the nearest pole got.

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
#: Tolerance of the reference loop's values, relative to each signal's scale (see above).
TOL = 1e-10
#: The batch engine's loop is compiled (numba): it sums each step's products in its own
#: order instead of numpy's, so its metrics round differently in the last bits (seen: 1.5e-12
#: relative on a mean of cancelling errors); it is held to its contract with the reference.
BATCH_TOL = 1e-9
#: The argument of a maximum found by a bounded search (see above).
ARGMAX_TOL = 1e-4
#: A largest value on a grid whose placement depends on the coarse grid's largest point.
PEAK_TOL = 1e-7
#: The values located by a search, by the last key of their path, and their tolerance.
LOCATED = {"wms_rad_s": ARGMAX_TOL, "disk_margin": PEAK_TOL, "disk_gm_db": PEAK_TOL,
           "disk_pm_deg": PEAK_TOL}  # fmt: skip


def _num(x: Any) -> Any:
    return float(x) if isinstance(x, str) and x in ("nan", "inf", "-inf") else x


def _is_float(x: Any) -> bool:
    return isinstance(_num(x), float)


def _scale(values: Any) -> float:
    """The largest finite magnitude among ``values`` and the lists of numbers among them."""
    flat: list[float] = []
    for v in values:
        if isinstance(v, list):
            flat.extend(float(_num(u)) for u in v if _is_float(u) or isinstance(u, int))
        elif _is_float(v) or (isinstance(v, int) and not isinstance(v, bool)):
            flat.append(float(_num(v)))
    return max((abs(v) for v in flat if math.isfinite(v)), default=0.0)


def _differences(
    want: Any, got: Any, path: str, out: list[str], tol: float = TOL, scale: float = 0.0,
    fixed: bool = False,
) -> None:  # fmt: skip
    """Collect where ``got`` differs from ``want`` beyond ``tol`` of each value's scale.

    A dict's values are scaled by the largest of them (its metrics side by side); a
    list's elements by the largest element (one trajectory's samples); with ``fixed``,
    everything below by ``scale`` (the poles of one loop, by the largest of them).
    """
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(want) != set(got):
            keys = set(got) if isinstance(got, dict) else set()
            out.append(f"{path}: keys differ {sorted(set(want) ^ keys)}")
            return
        s = scale if fixed else _scale(want.values())
        for k in want:
            t = max(tol, LOCATED.get(k, 0.0))
            if k == "poles":  # a loop's eigenvalues, each to eps of the largest: ‖A‖
                g = _nearest_order(want[k], got[k])
                _differences(want[k], g, f"{path}.{k}", out, t, _scale(want[k]), fixed=True)
            else:
                _differences(want[k], got[k], f"{path}.{k}", out, t, s, fixed)
    elif isinstance(want, list):
        if not isinstance(got, list) or len(want) != len(got):
            out.append(
                f"{path}: length {len(want)} vs {len(got) if isinstance(got, list) else got}"
            )
            return
        s = scale if fixed else _scale(want)
        for i, (a, b) in enumerate(zip(want, got, strict=True)):
            _differences(a, b, f"{path}[{i}]", out, tol, s, fixed)
    else:
        a, b = _num(want), _num(got)
        if isinstance(a, float) and isinstance(b, float | int) and not isinstance(b, bool):
            b = float(b)
            if math.isnan(a) and math.isnan(b):
                return
            if a != b and not abs(a - b) <= tol * max(abs(a), abs(b), scale):
                out.append(f"{path}: recorded {a!r}, got {b!r} (scale {scale:.3g})")
        elif a != b:
            out.append(f"{path}: recorded {a!r}, got {b!r}")


def _nearest_order(want: Any, got: Any) -> Any:
    """``got``'s poles (``[re, im]`` pairs) reordered so each stands by the recorded pole
    it is nearest to (greedily, in the recorded order); other values as they are."""
    if not (isinstance(want, list) and isinstance(got, list) and len(want) == len(got)):
        return got
    try:
        w = [complex(float(_num(a)), float(_num(b))) for a, b in want]
        g = [complex(float(_num(a)), float(_num(b))) for a, b in got]
    except (TypeError, ValueError):
        return got
    left = list(range(len(g)))
    order = []
    for p in w:
        j = min(left, key=lambda k: abs(g[k] - p) if math.isfinite(abs(g[k] - p)) else math.inf)
        order.append(j)
        left.remove(j)
    return [got[j] for j in order]


def _check(want: Any, got: Any, path: str, tol: float = TOL) -> None:
    out: list[str] = []
    _differences(want, got, path, out, tol)
    assert not out, f"{len(out)} values differ, the first: " + "; ".join(out[:5])


def _check_simulation(want: dict[str, Any], got: dict[str, Any], name: str) -> None:
    """A recorded run: its metrics and samples as :func:`_differences` scales them, each
    column's sum against ``sqrt(n·Σx²)`` and its sum of squares against itself."""
    out: list[str] = []
    assert set(want) == set(got) == {"metrics", "samples", "sums", "sums_sq"}
    _differences(want["metrics"], got["metrics"], f"{name}.metrics", out)
    _differences(want["samples"], got["samples"], f"{name}.samples", out)
    assert set(want["sums"]) == set(got["sums"]) == set(want["sums_sq"])
    n = len(got["samples"]["t"]) * rg.EVERY  # at least the run's samples
    for col, s in want["sums"].items():
        bound = math.sqrt(n * abs(float(_num(want["sums_sq"][col]))))
        _differences(s, got["sums"][col], f"{name}.sums.{col}", out, scale=bound)
        _differences(want["sums_sq"][col], got["sums_sq"][col], f"{name}.sums_sq.{col}", out)
    assert not out, f"{len(out)} values differ, the first: " + "; ".join(out[:5])


def _by_run(flat: dict[str, list[Any]]) -> dict[str, list[dict[str, Any]]]:
    """The batch's ``{"tracking.z.rmse": [run 0, run 1, …]}`` as ``{"tracking.z": [{"rmse":
    run 0's, …}, …]}``: each run's metrics of one signal side by side, for their scale."""
    groups: dict[str, dict[str, list[Any]]] = {}
    for key, values in flat.items():
        head, _, field = key.rpartition(".")
        groups.setdefault(head, {})[field] = values
    return {
        head: [dict(zip(fields, run, strict=True)) for run in zip(*fields.values(), strict=True)]
        for head, fields in groups.items()
    }


def test_the_scaled_tolerance_holds_near_zero_and_catches_a_change() -> None:
    # a difference seen between two machines, 3e-17 on a sample near zero of a signal
    # whose samples reach 0.4, passes; a change of 1e-6 of the signal does not
    samples = [0.4, -3.4713926963117828e-06, 0.1]
    near = [0.4, -3.4713926963419236e-06, 0.1]
    _check(samples, near, "q")
    with pytest.raises(AssertionError, match="1 values differ"):
        _check(samples, [0.4, -3.4713926963117828e-06 + 4e-7, 0.1], "q")
    with pytest.raises(AssertionError, match="keys differ"):
        _check({"a": 1.0}, {"b": 1.0}, "d")
    # poles in another order are the same poles; a moved pole is not
    poles = {"poles": [[0.96, 0.04], [0.96, -0.04], [0.95, 0.01], [0.95, -0.01]]}
    _check(poles, {"poles": [poles["poles"][i] for i in (2, 3, 0, 1)]}, "d")
    with pytest.raises(AssertionError, match="1 values differ"):
        _check(poles, {"poles": [[0.96, 0.04], [0.96, -0.04], [0.95, 0.01], [0.9501, -0.01]]}, "d")
    # a peak's frequency is held to ARGMAX_TOL of itself, not to TOL
    _check({"wms_rad_s": 127.0}, {"wms_rad_s": 127.0 * (1 + 1e-8)}, "d")
    with pytest.raises(AssertionError, match="1 values differ"):
        _check({"wms_rad_s": 127.0}, {"wms_rad_s": 127.0 * (1 + 1e-3)}, "d")
    # a pole near zero is held to the largest pole of its loop, not to itself
    small = {"poles": [[3.856933632473414e-07, 0.0], [0.99, 0.0]]}
    _check(small, {"poles": [[3.856933631363191e-07, 0.0], [0.99, 0.0]]}, "d")
    with pytest.raises(AssertionError, match="1 values differ"):
        _check(small, {"poles": [[3.9e-07, 0.0], [0.99, 0.0]]}, "d")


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
    _check_simulation(GOLDEN["simulate"][name], rg._jsonable(rg._simulate(rg.CASES[name])), name)


@pytest.mark.parametrize("name", sorted(rg.CASES))
def test_batch_engine_unchanged(name: str) -> None:
    want, got = GOLDEN["batch"][name], rg._jsonable(rg._batch(rg.CASES[name]))
    assert set(want) == set(got)
    _check(_by_run(want), _by_run(got), name, BATCH_TOL)


@pytest.mark.parametrize("name", rg.ANALYSED)
def test_loop_analysis_unchanged(name: str) -> None:
    from depth_design.analysis import analyse_design

    got = rg._jsonable(analyse_design(rg.CASES[name]).to_dict())
    want = dict(GOLDEN["analysis"][name])
    # the limit cycle's measured oscillation now comes from a run of the batch engine
    _check(want.pop("limit_cycle", None), got.pop("limit_cycle", None), name, BATCH_TOL)
    _check(want, got, name)


#: Campaigns whose recorded stability and margins came from the unused PID gains (see above).
NOT_PID = ("cascade", "lqi")
FIXED = ("stable_fraction", "stability", "margins")


@pytest.mark.parametrize("name", sorted(rg.CAMPAIGNS))
def test_montecarlo_summary_unchanged(name: str) -> None:
    from depth_design.campaigns import run_montecarlo

    mc = run_montecarlo(rg.CASES[name], 24, vary=rg.CAMPAIGNS[name], progress=False)
    got = rg._jsonable(rg._without_timings(mc.to_dict()))
    # counted since the recording: no run of these campaigns leaves the floating-point range
    assert got.pop("diverged")["runs"] == 0
    want = dict(GOLDEN["montecarlo"][name])
    if name in NOT_PID:
        for key in FIXED:
            del want[key], got[key]
        assert mc.stable_fraction == 1.0  # the committed designs are stable on these samples
    _check(want, got, name, BATCH_TOL)
