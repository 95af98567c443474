"""Hostile designs and ranges: every command that draws ends with its outputs or one line.

A plant coefficient varied by up to ±5000 % (its sign flipped in part of the runs), a
vehicle unstable in pitch with its rudder reversed, a step of kilometres, sensors a
thousand times noisier: the runs diverge, the loops are unstable and the margins
infinite. ``montecarlo --out``, ``simulate --out``, ``margins --plots``, ``report``
and ``compare --out`` must each end with status 0 and their figures written, or with
status 2 and one line ``depth-design <command>: error: …`` (a value the command
refuses; for ``simulate``, its one run left the floating-point range); a campaign's runs
that leave it are counted as diverged, and ``montecarlo`` ends with status 0, its files
written, whatever the ranges. An exception escaping
:func:`depth_design.cli.main` — a traceback on the console — fails the test. The
scenarios last 3 s so that each command takes about a second; hypothesis draws few
examples, derandomized (the cases are the same on every run), besides the chosen ones
of ``@example``.
"""

from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from depth_design.cli import main
from depth_design.estimation.consistency import ensemble_test

pytestmark = pytest.mark.filterwarnings(
    "ignore::depth_design.system.warnings.DepthDesignWarning",
    "ignore::RuntimeWarning",  # overflow in the diverged runs' own arithmetic
)

#: Designs: their vehicle's coefficients, other sections of their TOML, their step [m].
#: The paper's; its pitch unstable and its rudder reversed; a step of 3 km; sensors a
#: thousand times noisier than the paper's.
DESIGNS: dict[str, tuple[dict[str, float], str, float]] = {
    "paper": ({}, "", 10.0),
    "flipped": ({"a2": -30.0, "b1": -2.5}, "", 10.0),
    "deep": ({}, "", 3000.0),
    "noisy": ({}, "[sensor]\nnoise_std = [20.0, 8.7, 10.0]\n", 10.0),
}

#: The paper's coefficients the hostile designs scale.
NOMINAL = {"a1": 0.8, "a2": 1.2, "b1": 2.5}


def _toml(name: str, **vehicle: float) -> str:
    """The TOML of design ``name``, its vehicle's coefficients updated with ``vehicle``,
    over a 3 s scenario."""
    coefficients, extra, step = DESIGNS[name]
    lines = [f"{k} = {v!r}" for k, v in {**coefficients, **vehicle}.items()]
    head = "[vehicle]\n" + "".join(f"{line}\n" for line in lines) if lines else ""
    scenario = f"[scenario]\nduration = 3.0\nsteps = [[0.5, {step!r}]]\ndisturbance = []\n"
    return head + extra + scenario


#: What ``montecarlo --vary`` may sample (the vehicle's coefficients and the gains).
PARAMETERS = ("u0", "a1", "a2", "b1", "tau_act", "kp", "ki", "kd")

#: The files ``montecarlo --out`` writes.
MONTECARLO_FILES = {"config.toml", "consistency_nees.png", "consistency_nis.png", "fan.png",
                    "histograms.png", "margins.png", "montecarlo.json", "runs.csv"}  # fmt: skip

FEW = settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def _design(folder: Path, name: str, **vehicle: float) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(_toml(name, **vehicle))
    return path


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> int:
    """``main(args)``; its status is 0, or 2 with one error line naming the command."""
    return _run_text(capsys, *args)[0]


def _run_text(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """:func:`_run`, with what the command printed on stdout and stderr."""
    status = main(list(args))
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if f"depth-design {args[0]}: warning:" not in line]
    assert status in (0, 2), (status, err)
    if status == 2:
        assert len(lines) == 1 and lines[0].startswith(f"depth-design {args[0]}: error: "), err
    else:
        assert lines == [], err
    return status, out, err


vary = st.lists(
    st.tuples(st.sampled_from(PARAMETERS), st.sampled_from((0, 50, 200, 2000, 5000, 100_000))),
    min_size=1, max_size=3, unique_by=lambda item: item[0],
)  # fmt: skip


@settings(FEW, max_examples=2)
@given(items=vary, design=st.sampled_from(sorted(DESIGNS)))
@example(items=[("a2", 2000)], design="deep")
@example(items=[("b1", 5000)], design="paper")  # the rudder reversed in about half the runs
@example(items=[("a2", 5000), ("tau_act", 50)], design="flipped")
@example(items=[("a2", 100_000), ("b1", 5000)], design="paper")  # states past 1e308: inf
def test_montecarlo_over_hostile_ranges_writes_its_figures(
    items: list[tuple[str, int]], design: str, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = ",".join(f"{name}=±{width}%" for name, width in items)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        out = folder / "mc"
        status, _, err = _run_text(
            capsys, "montecarlo", "--config", str(_design(folder, design)), "-n", "4",
            "--vary", spec, "--no-progress", "--out", str(out),
        )  # fmt: skip
        assert "diverged" not in err  # diverged runs are counted, not an error
        if status == 0:  # else a range the command refuses (a width of 0 %)
            assert {p.name for p in out.iterdir()} == MONTECARLO_FILES
            _assert_strict_json(out / "montecarlo.json")


def _assert_strict_json(path: Path) -> dict[str, object]:
    """The file is JSON without NaN or Infinity (``allow_nan=False``: non-finite as null)."""

    def refuse(name: str) -> None:
        raise AssertionError(f"{path.name} holds {name}")

    return json.loads(path.read_text(), parse_constant=refuse)  # type: ignore[no-any-return]


@settings(FEW, max_examples=1)
@given(items=vary, engine=st.sampled_from(("batch", "reference")))
@example(items=[("a2", 100_000), ("b1", 500)], engine="batch")
@example(items=[("a2", 100_000), ("b1", 500)], engine="reference")
def test_a_campaign_counts_its_diverged_runs_in_its_json_and_text(
    items: list[tuple[str, int]], engine: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Whatever the ranges and the engine: status 0, the JSON strict, its ``diverged``
    count that of the runs whose metrics the divergence made undefined, and the printed
    summary saying how many diverged."""
    spec = ",".join(f"{name}=±{width}%" for name, width in items)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        args = ["montecarlo", "--config", str(_design(folder, "paper")), "-n", "4",
                "--vary", spec, "--no-progress", "--engine", engine]  # fmt: skip
        status, out, err = _run_text(capsys, *args, "--out", str(folder / "mc"))
        assert "diverged" not in err  # diverged runs are counted, not an error
        if status != 0:  # a range the command refuses (a width of 0 %)
            return
        d = _assert_strict_json(folder / "mc" / "montecarlo.json")
        diverged = d["diverged"]
        assert isinstance(diverged, dict) and 0 <= diverged["runs"] <= 4
        metrics = d["metrics"]
        assert isinstance(metrics, dict)
        assert metrics["tracking.z.rmse"]["undefined"] >= diverged["runs"]
        assert ("diverged  " in out) == (diverged["runs"] > 0), out


@settings(FEW, max_examples=1)
@given(items=vary, design=st.sampled_from(sorted(DESIGNS)))
@example(items=[("a2", 100_000)], design="paper")
@example(items=[("b1", 5000)], design="flipped")
def test_worst_case_margins_over_a_hostile_box(
    items: list[tuple[str, int]], design: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``margins --uncertain`` over boxes that flip signs and reach far past stability:
    status 0, or 2 with one line (a box the parameters refuse); its JSON strict."""
    spec = ",".join(f"{name}=±{width}%" for name, width in items)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        args = ["margins", "--config", str(_design(folder, design)), "--uncertain", spec,
                "--samples", "200", "--no-simulate"]  # fmt: skip
        status, text, _ = _run_text(capsys, *args, "--json")
        if status == 0:

            def refuse(name: str) -> None:
                raise AssertionError(f"margins --json holds {name}")

            json.loads(text, parse_constant=refuse)


def test_the_diverging_campaign_of_the_issue_draws_its_consistency(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The paper's scenario (80 s; the batch engine runs it in a fraction of a second)
    with ``-n 20 --vary a2=±2000%``, the case of the issue: runs diverge, the run-averaged
    NEES passes 1e299, which the log axis once overflowed drawing."""
    out = tmp_path / "mc"
    args = ["-n", "20", "--vary", "a2=±2000%", "--no-progress", "--out", str(out)]
    status = _run(capsys, "montecarlo", *args)
    assert status == 0
    assert {p.name for p in out.iterdir()} == MONTECARLO_FILES


@settings(FEW, max_examples=1)
@given(
    design=st.sampled_from(sorted(DESIGNS)),
    scale=st.sampled_from((-50.0, -1.0, 0.02, 50.0)),
    coefficient=st.sampled_from(("a1", "a2", "b1")),
)
@example(design="noisy", scale=-50.0, coefficient="a2")
@example(design="deep", scale=-1.0, coefficient="b1")
def test_simulate_and_margins_of_a_hostile_design_write_their_figures(
    design: str, scale: float, coefficient: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cfg = _design(folder, design, **{coefficient: scale * NOMINAL[coefficient]})
        sim, plots = folder / "sim", folder / "plots"
        if _run(capsys, "simulate", "--config", str(cfg), "--out", str(sim)) == 0:
            assert len(list(sim.glob("fig*.png"))) == 7
        margins = ["margins", "--config", str(cfg), "--plots", str(plots), "--no-simulate"]
        if _run(capsys, *margins) == 0:
            assert {"bode.png", "nyquist.png"} <= {p.name for p in plots.iterdir()}


def test_report_of_a_hostile_design(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _design(tmp_path, "flipped")
    if _run(capsys, "report", "--config", str(cfg), "--out", str(tmp_path / "report")) == 0:
        assert (tmp_path / "report" / "report.html").stat().st_size > 0


def test_compare_of_a_hostile_design(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg, out = _design(tmp_path, "deep"), tmp_path / "compare"
    if _run(capsys, "compare", "--design", f"deep={cfg}", "--out", str(out)) == 0:
        assert (out / "depth_responses.png").stat().st_size > 0


def test_a_diverged_filter_s_consistency_is_json_and_a_figure() -> None:
    """An ensemble NEES that overflowed to inf after 2 of 5 steps (and one beyond the
    draw limit): its JSON holds the mean as null (``allow_nan=False``, as the commands
    write it), and its figure leaves out and counts the 3 steps it cannot draw."""
    sums = np.array([4.0, 5.0, 1e250, np.inf, np.inf])
    test = ensemble_test("nees", sums, runs=1, dof=4)
    assert json.loads(json.dumps(test.to_dict(), allow_nan=False))["mean"] is None
    fig = test.plot()
    fig.savefig(io.BytesIO(), format="png")
    title = fig.axes[0].get_title()
    assert "3 of 5 steps not drawn" in title, title
