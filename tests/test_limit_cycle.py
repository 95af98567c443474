"""Describing-function prediction of the saturation limit cycle against the simulation.

The tolerance, and why. A describing function keeps only the fundamental of the
oscillation: it assumes the saturation's input is a pure sinusoid and ignores the
harmonics of its output. Here the command is clipped ~98 % of the cycle, so the
rudder command is nearly a square wave (third harmonic 1/3 of the fundamental),
but the plant from rudder to depth rolls off as ω⁻⁴ and the loop's linear part
attenuates the third harmonic by more than 30 dB, so the fundamental dominates.
The noise, the held integral's offset and the reference's mean are not modelled
either. Measured, the agreement is within 1 %; the test allows 3 % on the
frequency and 8 % on amplitudes — a bound for the approximation, not a fit.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from depth_design import Config, SimulationResult, simulate
from depth_design.analysis import (
    LimitCycle,
    frequency_response,
    limit_cycle,
    measure_oscillation,
    predict_limit_cycle,
    saturation_linear_part,
)

from .conftest import short_config

pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

PASSING: dict[str, Any] = dict(kp=0.016, ki=0.001, kd=0.015)


@pytest.fixture(scope="module")
def paper_run() -> tuple[Config, SimulationResult]:
    """The paper's gains after one 10 m step (no sine, no disturbance), 40 s."""
    cfg = short_config(40.0, steps=((0.5, 10.0),), disturbance=(), sine_amplitude=0.0)
    return cfg, simulate(cfg)


def test_prediction_matches_the_simulated_limit_cycle(
    paper_run: tuple[Config, SimulationResult],
) -> None:
    cfg, result = paper_run
    lc = limit_cycle(cfg, result)
    measured = measure_oscillation(result, tail_fraction=0.5)
    lc = LimitCycle(lc.prediction, lc.alternative, measured)
    p = lc.prediction
    assert p.predicted and measured.is_limit_cycle
    assert measured.n_cycles >= 3
    diff = lc.comparison()
    assert abs(diff["frequency"]) < 0.03  # measured: −0.4 %
    for key in ("u", "z", "theta", "q"):  # measured: within 1 %
        assert abs(diff[key]) < 0.08, key
    # the textbook analysis with the integrator running misses the frequency by ~13 %:
    # with conditional integration the integral is held while the command is clipped
    alt = lc.alternative
    assert alt is not None and alt.predicted
    assert abs(measured.frequency_rad_s / alt.frequency_rad_s - 1) > 0.10
    assert p.unsaturated_fraction < 0.02


def test_prediction_solves_the_harmonic_balance() -> None:
    """H(jω)·N(a) = −1 at the prediction, N the saturation's describing function
    (4d/πa·… written out here), and the library's intersection agrees."""
    cfg = Config()
    p = predict_limit_cycle(cfg)
    d, a, w = cfg.controller.u_limit, p.amplitude, p.frequency_rad_s
    r = d / a
    N = 2 / math.pi * (math.asin(r) + r * math.sqrt(1 - r * r))
    H = saturation_linear_part(cfg)
    value = frequency_response(H, np.array([w]))[0] * N
    assert value == pytest.approx(-1.0, abs=1e-9)
    ((a_lib, w_lib),) = p.library_intersections
    assert a_lib == pytest.approx(a, rel=1e-3) and w_lib == pytest.approx(w, rel=1e-3)
    assert p.intersections == ((a, w, True),)  # a stable cycle (Loeb)


def test_filter_fed_the_sent_command_sees_the_same_loop() -> None:
    """With an exact model and the filter told the saturated command, the estimate's error
    does not depend on the command, so the saturation sees the measurement loop."""
    cfg = Config()
    meas = replace(cfg, controller=replace(cfg.controller, feedback="measurement"))
    a, b = predict_limit_cycle(cfg), predict_limit_cycle(meas)
    assert a.frequency_rad_s == pytest.approx(b.frequency_rad_s, rel=1e-9)
    assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)


def test_passing_design_has_no_limit_cycle() -> None:
    cfg = short_config(30.0, steps=((0.5, 10.0), (15.0, 5.0)))
    cfg = replace(cfg, controller=replace(cfg.controller, **PASSING))
    lc = limit_cycle(cfg)
    assert not lc.predicted and math.isnan(lc.amplitude)
    assert "never meets" in lc.prediction.notes["predicted"]
    assert lc.measured is not None and not lc.measured.is_limit_cycle
    d = lc.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["predicted"] is False and d["amplitude"] is None and d["frequency_rad_s"] is None


def test_measure_oscillation_on_a_known_sinusoid(
    paper_run: tuple[Config, SimulationResult],
) -> None:
    """A synthetic run: pitch 0.3·sin(0.7t + 0.2), u = 2 + 5·cos(0.7t) (+ a third harmonic):
    the frequency from zero crossings and the first-harmonic amplitudes come out exact."""
    _, result = paper_run
    t = result.t
    w = 0.7
    x = result.x.copy()
    x[:, 1] = 0.3 * np.sin(w * t + 0.2)
    x[:, 0] = 4.0 * np.cos(w * t)
    u = 2.0 + 5.0 * np.cos(w * t) + 1.0 * np.cos(3 * w * t)
    synthetic = replace(result, x=x, u_unsat=u, saturated=np.zeros_like(result.saturated))
    osc = measure_oscillation(synthetic, tail_fraction=0.6)
    assert osc.periodic and not osc.is_limit_cycle  # periodic but never clipped
    assert osc.frequency_rad_s == pytest.approx(w, rel=1e-4)
    assert osc.first_harmonic["theta"] == pytest.approx(0.3, rel=1e-3)
    assert osc.first_harmonic["u"] == pytest.approx(5.0, rel=1e-3)
    assert osc.amplitudes["theta"] == pytest.approx(0.3, rel=1e-3)


def test_no_oscillation_is_reported_as_such(paper_run: tuple[Config, SimulationResult]) -> None:
    _, result = paper_run
    flat = replace(result, x=np.zeros_like(result.x) + 1e-3)
    osc = measure_oscillation(flat)
    assert not osc.periodic and math.isnan(osc.frequency_rad_s)
    assert all(v is None for v in osc.to_dict()["first_harmonic"].values())


def test_bad_arguments(paper_run: tuple[Config, SimulationResult]) -> None:
    from depth_design import ConfigError

    _, result = paper_run
    with pytest.raises(ConfigError, match="tail_fraction"):
        measure_oscillation(result, tail_fraction=0.0)
    with pytest.raises(ConfigError, match="n_amplitudes"):
        predict_limit_cycle(Config(), n_amplitudes=1)


def test_to_dict_and_plot(paper_run: tuple[Config, SimulationResult]) -> None:
    cfg, result = paper_run
    lc = limit_cycle(cfg, result)
    d = lc.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["predicted"] is True
    assert d["amplitude"] == pytest.approx(lc.amplitude)
    assert d["frequency_rad_s"] == pytest.approx(lc.frequency_rad_s)
    assert set(d["relative_difference"]) == {"frequency", "u", "z", "theta", "q"}
    fig = lc.plot()
    assert len(fig.axes) == 1
