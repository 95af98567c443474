"""Identification of the design model: known answers with stated tolerances.

The data come from the identification experiment flown on the linear truth plant
with known parameters — a slower vehicle than the paper's, ``Vehicle(u0=2, a1=0.9,
a2=0.6, b1=1.3, tau_act=0.3)`` — discretised with the zero-order hold (the exact
sampled model, which the fit simulates) and measurement noise only, so that the
output-error fit is the maximum-likelihood estimate and its 95 % intervals should
cover the true parameters 95 % of the time.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from depth_design.config import Config, config_from_toml, config_to_toml
from depth_design.core.errors import ConfigError
from depth_design.identification import (
    NAMES,
    PARAMETERS,
    Identification,
    TrialLog,
    identify,
    nrmse_fit,
    read_log,
    run_experiment,
    whiteness_test,
    write_log,
)
from depth_design.identification.experiment import (
    default_clock_period,
    doublet_signal,
    prbs_signal,
)
from depth_design.identification.log import MIN_SAMPLES, input_crossings
from depth_design.identification.model import simulate
from depth_design.model.discretization import discretize
from depth_design.model.plant import LinearPlant
from depth_design.model.vehicle import Vehicle, vehicle_ss

#: The vehicle the logs are generated with.
TRUE = Vehicle(u0=2.0, a1=0.9, a2=0.6, b1=1.3, tau_act=0.3)
#: The short log of the known-answer tests: 40 s at 0.05 s (801 samples), PRBS ±5°.
LOG = {"duration": 40.0, "amplitude_deg": 5.0}


def true_config(ts: float = 0.05) -> Config:
    cfg = Config()
    return replace(cfg, vehicle=TRUE, scenario=replace(cfg.scenario, ts=ts, discretization="zoh"))


def experiment_log(seed: int, **kw: object) -> TrialLog:
    return run_experiment(true_config(), seed=seed, **{**LOG, **kw}).to_log()  # type: ignore[arg-type]


# ----------------------------------------------------------------------- the simulation


@pytest.mark.parametrize("ts", [0.02, 0.1])
@pytest.mark.parametrize(
    ("p", "rtol"),
    [
        ([2.0, 0.9, 0.6, 1.3, 0.3, 1.0, 0.02, -0.01, 0.01, 0.003, 0.0], 1e-9),
        ([10.0, 0.8, 1.2, 2.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-9),
        ([1.5, 2.0, 1.0, 1.0, 0.1, 3.0, 0.1, 0.1, 0.1, 0.01, -0.04], 1e-9),  # critical damping
        ([1.5, 0.9, 0.6, 1.3, 0.3, 0.0, 0.05, 0.0, -0.16, -0.16, 0.05], 1e-9),  # at a trim
        # unstable pitch (a2 < 0), b1 < 0: the round-off grows with the mode, e^13 in 30 s
        ([3.0, 0.0, -0.2, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-6),
    ],
)
def test_simulation_is_the_zoh_recursion_of_control_c2d(
    p: list[float], rtol: float, ts: float
) -> None:
    # the fit's simulation against x_{k+1} = A_d x_k + B_d u_k of discretize(..., "zoh")
    rng = np.random.default_rng(1)
    u = 0.05 * np.sign(rng.standard_normal(1500))
    pa = np.array(p)
    m = discretize(vehicle_ss(Vehicle(*pa[:5])), ts, "zoh")
    # the deviation from the trim (theta_trim, delta0) obeys the design model
    trim = np.array([0.0, pa[10], 0.0, pa[9]])
    x, ref = pa[5:9] - trim, []
    for uk in u:
        ref.append((x + trim)[:3].copy())
        x = m.A @ x + m.B[:, 0] * (uk - pa[9])
    ref_a = np.array(ref)
    scale = np.maximum(np.abs(ref_a).max(axis=0), 1e-12)
    assert np.max(np.abs(simulate(pa, u, ts) - ref_a) / scale) < rtol


# ------------------------------------------------------------------------ known answers


def test_known_answer_one_log() -> None:
    ident = identify(experiment_log(0))
    for name in PARAMETERS:
        est, true = ident.parameters[name], getattr(TRUE, name)
        assert est.contains(true), (name, est, true)
        assert abs(est.value - true) < 4 * est.std  # P(fail) < 1e-4 for each
        assert est.std < 0.03 * abs(true)  # the log determines every parameter to 3 %
    # the noise estimate is the configured [sensor] noise_std, to 10 % (≈ 560 samples each)
    np.testing.assert_allclose(ident.noise_std, Config().sensor.noise_std, rtol=0.1)
    # the linear plant starts at its trim: zero state, zero fin angle
    for name, est in ident.nuisance.items():
        assert abs(est.value) < 4 * est.std, (name, est)
    assert all(w.passed for w in ident.whiteness.values())
    for part in ("estimation_pct", "validation_pct"):
        assert all(v is not None and v > 80 for v in ident.fit[part].values())
    assert ident.vehicle == Vehicle(**{k: ident.parameters[k].value for k in PARAMETERS})


# Coverage of the 95 % intervals over 200 seeds. The number of the 200 intervals that
# cover a parameter is Binomial(200, 0.95) when they are exact; the test accepts its
# central 99.8 % range, [179, 198] of 200, i.e. coverage in [0.895, 0.99] (each of the
# five parameters fails by chance with probability ≤ 0.2 %).
COVERAGE_SEEDS = 200
COVERAGE_LOW = int(binom.ppf(0.001, COVERAGE_SEEDS, 0.95))
COVERAGE_HIGH = int(binom.isf(0.001, COVERAGE_SEEDS, 0.95))


def test_interval_coverage_over_seeds() -> None:
    assert (COVERAGE_LOW, COVERAGE_HIGH) == (179, 198)
    t0 = time.perf_counter()
    inside = dict.fromkeys(PARAMETERS, 0)
    z_scores: dict[str, list[float]] = {k: [] for k in PARAMETERS}
    for seed in range(COVERAGE_SEEDS):
        ident = identify(experiment_log(seed))
        for name, est in ident.parameters.items():
            inside[name] += est.contains(getattr(TRUE, name))
            z_scores[name].append((est.value - getattr(TRUE, name)) / est.std)
    elapsed = time.perf_counter() - t0
    coverage = {k: v / COVERAGE_SEEDS for k, v in inside.items()}
    spread = {k: round(float(np.std(v)), 3) for k, v in z_scores.items()}
    print(f"\ncoverage of the 95 % intervals over {COVERAGE_SEEDS} seeds: {coverage}; "
          f"std of (estimate − true)/std: {spread}; {elapsed:.1f} s")  # fmt: skip
    for name, count in inside.items():
        assert COVERAGE_LOW <= count <= COVERAGE_HIGH, (name, count)
    for name, sd in spread.items():  # the stated std is the estimates' spread, to 15 %
        assert 0.85 < sd < 1.15, (name, sd)


def test_missing_samples_are_left_out() -> None:
    run = run_experiment(true_config(), seed=4, **LOG)  # type: ignore[arg-type]
    y = run.y.copy()
    rng = np.random.default_rng(0)
    y[rng.random(y.shape) < 0.15] = np.nan  # 15 % of each output missing
    ident = identify(TrialLog.from_arrays(run.t, run.delta_cmd, y))
    assert sum(ident.log.missing.values()) > 0.14 * y.size
    for name in PARAMETERS:
        est = ident.parameters[name]
        assert abs(est.value - getattr(TRUE, name)) < 4 * est.std, name
    assert np.isnan(ident.residuals).sum() == np.isnan(y).sum()


class _TrimmedPlant(LinearPlant):
    """A linear plant whose level flight needs a fin angle of 0.02 rad (its trim)."""

    TRIM = 0.02

    def step(self, t: float, x: np.ndarray, delta_cmd: float, w_z: float) -> np.ndarray:
        return super().step(t, x, delta_cmd - self.TRIM, w_z)

    def trim_point(self) -> tuple[np.ndarray, float]:
        return np.zeros(4), self.TRIM


def test_experiment_flies_from_the_trim_and_the_fit_finds_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import depth_design.system.models as models

    build = models.build_models

    def trimmed(config: Config) -> object:
        m = build(config)
        return replace(m, plant=_TrimmedPlant(m.plant_model))

    monkeypatch.setattr(models, "build_models", trimmed)
    run = run_experiment(true_config(), seed=5, **LOG)  # type: ignore[arg-type]
    assert run.trim_command == _TrimmedPlant.TRIM
    np.testing.assert_allclose(run.delta_cmd - run.excitation, _TrimmedPlant.TRIM)
    ident = identify(run.to_log())
    assert ident.nuisance["delta0"].contains(_TrimmedPlant.TRIM)
    assert ident.nuisance["theta_trim"].contains(0.0)
    for name in PARAMETERS:
        est = ident.parameters[name]
        assert abs(est.value - getattr(TRUE, name)) < 4 * est.std, name


def test_given_initial_guess_gives_the_same_optimum() -> None:
    log = experiment_log(6)
    a = identify(log)
    b = identify(log, initial=Vehicle(u0=3.0, a1=0.5, a2=1.0, b1=2.0, tau_act=0.6))
    # the same optimum to a hundredth of its standard error: the fit reweights its residuals
    # until the noise estimates change by less than 1e-3 of themselves, so two starts stop
    # that close to it, not closer (measured: 1.2e-3 of the standard error, 7.3e-6 in a
    # parameter of std 6.5e-3, under OpenBLAS's Sandybridge kernels; 4.8e-4 under Haswell's,
    # 1.5e-4 under Prescott's)
    for name in PARAMETERS:
        assert (
            abs(a.parameters[name].value - b.parameters[name].value)
            < 1e-2 * a.parameters[name].std + 1e-9
        )
    assert b.info.initial_from == "given"


def test_rank_deficient_fit_is_one_line_error() -> None:
    # no input, no motion: only noise, so nothing determines the vehicle
    n = 400
    rng = np.random.default_rng(0)
    log = TrialLog(t=np.arange(n) * 0.05, ts=0.05, delta_cmd=np.zeros(n),
                   y=0.01 * rng.standard_normal((n, 3)))  # fmt: skip
    with pytest.raises(ConfigError, match="does not determine the parameters") as info:
        identify(log, initial=TRUE)
    assert "\n" not in str(info.value)
    # no depth at all: nothing determines u0 (nor z0)
    y = 0.01 * rng.standard_normal((n, 3))
    y[:, 0] = np.nan
    log = TrialLog(t=np.arange(n) * 0.05, ts=0.05, y=y,
                   delta_cmd=0.05 * np.sign(np.sin(np.arange(n) * 0.05)))  # fmt: skip
    with pytest.raises(ConfigError, match=r"rank-deficient .* do not depend on u0, z0"):
        identify(log, initial=TRUE)


def test_an_open_loop_log_of_a_vehicle_unstable_in_pitch_is_identified() -> None:
    # a1 < 0 is a valid estimate: the simulated log (σ = 0.15 1/s, ×23 over the 21 s
    # estimation segment) is fitted by multiple shooting, chosen automatically
    p = np.array([1.5, -0.3, 0.3, 1.3, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u = math.radians(1.0) * prbs_signal(601, 20)
    y = simulate(p, u, 0.05) + np.random.default_rng(0).standard_normal((601, 3)) * 0.01
    log = TrialLog.from_arrays(np.arange(601) * 0.05, u, y * np.array([1.0, -1.0, -1.0]))
    ident = identify(log)
    assert ident.info.shooting == "multiple" and ident.info.segment_s == 10.0
    assert "first guess's unstable mode" in ident.info.shooting_rule
    for i, name in enumerate(PARAMETERS):
        est = ident.parameters[name]
        assert abs(est.value - p[i]) < 4 * est.std, (name, est)
    assert ident.vehicle.a1 < 0 and ident.config().vehicle == ident.vehicle


def test_a_log_in_the_design_convention_is_refused() -> None:
    run = run_experiment(true_config(), seed=7, **LOG)  # type: ignore[arg-type]
    y = run.y * np.array([1.0, -1.0, -1.0])  # pitch positive nose down: not marine
    with pytest.raises(ConfigError, match="marine convention"):
        identify(TrialLog.from_arrays(run.t, run.delta_cmd, y))


def test_estimation_fraction() -> None:
    log = experiment_log(8)
    whole = identify(log, estimation_fraction=1.0)
    assert whole.n_estimation == log.n
    assert whole.fit["validation_pct"] == {"z": None, "theta": None, "q": None}
    assert whole.to_dict()["fit"]["validation_pct"]["z"] is None
    with pytest.raises(ConfigError, match="at least 150"):
        identify(log, estimation_fraction=0.1)
    with pytest.raises(ConfigError, match="estimation_fraction"):
        identify(log, estimation_fraction=1.5)


# ------------------------------------------------------------------- fit and whiteness


def test_nrmse_fit_against_numpy() -> None:
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.standard_normal(500))
    y_hat = y + 0.3 * rng.standard_normal(500)
    y[rng.random(500) < 0.1] = np.nan
    ok = ~np.isnan(y)
    expected = 100 * (1 - np.sqrt(np.sum((y[ok] - y_hat[ok]) ** 2))
                      / np.sqrt(np.sum((y[ok] - np.mean(y[ok])) ** 2)))  # fmt: skip
    assert nrmse_fit(y, y_hat) == pytest.approx(expected, rel=1e-12)
    assert nrmse_fit(y, y) == 100.0
    assert nrmse_fit(y, np.full(500, np.nanmean(y))) == pytest.approx(0.0, abs=1e-9)
    assert nrmse_fit(np.ones(10), np.zeros(10)) is None


def test_fit_percentages_are_the_nrmse_of_the_segments() -> None:
    ident = identify(experiment_log(9))
    n = ident.n_estimation
    for j, name in enumerate(("z", "theta", "q")):
        y, yh = ident.log.y[:, j], ident.y_hat[:, j]
        for part, sl in (("estimation_pct", slice(0, n)), ("validation_pct", slice(n, None))):
            e = y[sl] - yh[sl]
            d = y[sl] - y[sl].mean()
            assert ident.fit[part][name] == pytest.approx(
                100 * (1 - np.linalg.norm(e) / np.linalg.norm(d)), rel=1e-12
            )


def _ar1(phi: float, n: int, rng: np.random.Generator) -> np.ndarray:
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -phi], rng.standard_normal(n))


def test_whiteness_rejects_coloured_residuals() -> None:
    rng = np.random.default_rng(10)
    rejected = [not whiteness_test(_ar1(0.3, 1000, rng)).passed for _ in range(200)]
    assert all(rejected)  # an AR(1) of 0.3 at N = 1000: Q ≈ 90 against the 37.7 bound
    test = whiteness_test(_ar1(0.8, 1000, rng))
    assert test.autocorrelation[0] == pytest.approx(0.8, abs=0.06)
    assert test.outside > 10  # 0.8^k > 0.062 for k ≤ 12


# White series fail the 5 % test 5 % of the time. The Ljung–Box statistic of 25 lags
# is slightly over-sized on short series (measured on 20 000 series: 6.4 % at N = 300,
# 5.9 % at 560, 5.6 % at 1000, 5.0 % at 2000): the test takes N = 2000, where the
# rate of 1000 series is Binomial(1000, 0.05)/1000, inside [0.031, 0.073] (99.9 %).
WHITE_SERIES = 1000


def test_whiteness_accepts_white_residuals_at_its_rate() -> None:
    rng = np.random.default_rng(11)
    lo = binom.ppf(0.0005, WHITE_SERIES, 0.05) / WHITE_SERIES
    hi = binom.isf(0.0005, WHITE_SERIES, 0.05) / WHITE_SERIES
    rate = np.mean([not whiteness_test(rng.standard_normal(2000)).passed
                    for _ in range(WHITE_SERIES)])  # fmt: skip
    print(f"\nwhite series rejected: {rate:.3f} (bound [{lo:.3f}, {hi:.3f}])")
    assert lo <= rate <= hi
    # with 10 % of the samples missing, the same
    gaps = []
    for _ in range(WHITE_SERIES):
        e = rng.standard_normal(2000)
        e[rng.random(2000) < 0.1] = np.nan
        gaps.append(not whiteness_test(e).passed)
    assert lo <= np.mean(gaps) <= hi


def test_whiteness_band_and_statistic() -> None:
    rng = np.random.default_rng(12)
    e = rng.standard_normal(800)
    t = whiteness_test(e, lags=10)
    x = e - e.mean()
    r = np.array([x[:-k] @ x[k:] for k in range(1, 11)]) / (x @ x)
    np.testing.assert_allclose(t.autocorrelation, r, rtol=1e-12)
    q = 800 * 802 * np.sum(r**2 / (800 - np.arange(1, 11)))
    assert t.q_statistic == pytest.approx(q, rel=1e-12)
    assert t.band == pytest.approx(1.96 / math.sqrt(800))
    with pytest.raises(ConfigError, match="more than 50 samples"):
        whiteness_test(np.zeros(40), lags=25)


# ------------------------------------------------------------------ result and config


def test_result_json_config_and_tables() -> None:
    ident = identify(experiment_log(13))
    d = ident.to_dict()
    assert set(d) == {"parameters", "fit", "nuisance", "noise_std", "whiteness", "log", "method"}
    assert list(d["parameters"]) == list(PARAMETERS)
    for body in d["parameters"].values():
        assert set(body) == {"value", "std", "ci95"} and len(body["ci95"]) == 2
    assert set(d["fit"]) == {"estimation_pct", "validation_pct"}
    assert all(set(v) == {"z", "theta", "q"} for v in d["fit"].values())
    assert d["method"]["correlation"]["names"] == list(NAMES)
    assert ident.to_json().endswith("\n") and "NaN" not in ident.to_json()

    base = Config().with_(controller={"kp": 0.7}, kalman={"a2_est": 1.0})
    cfg = ident.config(base)
    assert cfg.vehicle == ident.vehicle
    assert cfg.sensor.noise_std == ident.noise_std
    assert cfg.kalman.r_diag == pytest.approx([s * s for s in ident.noise_std])
    assert cfg.kalman.a2_est is None and cfg.a2_est == ident.vehicle.a2
    assert cfg.scenario.ts == ident.log.ts
    assert cfg.controller.kp == 0.7  # the rest from the base
    assert config_from_toml(config_to_toml(cfg)) == cfg
    assert ident.config().controller == Config().controller
    with pytest.raises(ConfigError, match="base must be a Config"):
        ident.config("x")  # type: ignore[arg-type]

    text = repr(ident)
    assert "u0" in text and "95 % interval" in text and "Ljung-Box" in text
    html = ident._repr_html_()
    assert html.count("<table") == 2 and "tau_act" in html
    assert isinstance(ident, Identification)


def test_figures() -> None:
    from matplotlib.figure import Figure

    from depth_design.reporting.outputs import figure_png

    ident = identify(experiment_log(14))
    figs = ident.plot()
    assert sorted(figs) == ["autocorrelation", "fit", "residuals"]
    for fig in figs.values():
        assert isinstance(fig, Figure) and len(fig.axes) == 3
        assert figure_png(fig).startswith(b"\x89PNG")


# ------------------------------------------------------------------------- the log


def test_log_round_trip(tmp_path: Path) -> None:
    run = run_experiment(true_config(), seed=15, **LOG)  # type: ignore[arg-type]
    y = run.y.copy()
    y[[3, 7], 1] = np.nan
    write_log(tmp_path / "a.csv", run.t, run.delta_cmd, y)
    log = read_log(tmp_path / "a.csv")
    np.testing.assert_array_equal(log.t, run.t)
    np.testing.assert_array_equal(log.delta_cmd, run.delta_cmd)
    np.testing.assert_array_equal(log.y_marine, y)
    assert log.missing == {"z": 0, "theta": 2, "q": 0} and log.ts == pytest.approx(0.05)
    # columns in any order, extra columns ignored, surrounding blanks allowed
    text = (tmp_path / "a.csv").read_text().splitlines()
    cols = [line.split(",") for line in text]
    shuffled = [",".join([c[4], "extra", c[2], c[0], c[3], c[1]]) for c in cols]
    shuffled[0] = " q ,extra, z,t,theta,delta_cmd"
    (tmp_path / "b.csv").write_text("\n".join(shuffled) + "\n")
    other = read_log(tmp_path / "b.csv")
    np.testing.assert_array_equal(other.y, log.y)


def _write(path: Path, n: int = 400, **columns: object) -> Path:
    t = np.arange(n) * 0.05
    cols: dict[str, list[str]] = {
        "t": [repr(float(v)) for v in t],
        "delta_cmd": [repr(0.05 * float(np.sign(np.sin(0.8 * v) + 0.01))) for v in t],
        "z": [repr(float(v)) for v in 0.1 * t],
        "theta": [repr(float(v)) for v in 0.01 * np.sin(t)],
        "q": [repr(float(v)) for v in 0.01 * np.cos(t)],
    }
    for k, v in columns.items():
        if v is None:
            del cols[k]
        elif isinstance(v, dict):
            for i, cell in v.items():
                cols[k][i] = cell
        else:
            cols[k] = list(v)  # type: ignore[call-overload]
    names = list(cols)
    lines = [",".join(names)] + [",".join(cols[c][i] for c in names) for i in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_log_checks_name_the_problem(tmp_path: Path) -> None:
    ok = read_log(_write(tmp_path / "ok.csv"))
    assert ok.n == 400
    with pytest.raises(ConfigError, match=rf"has 150 samples; .* at least {MIN_SAMPLES}"):
        read_log(_write(tmp_path / "short.csv", n=150))
    with pytest.raises(ConfigError, match="missing column theta"):
        read_log(_write(tmp_path / "col.csv", theta=None))
    with pytest.raises(ConfigError, match=r"line 12, column 'q': 'abc' is not a number"):
        read_log(_write(tmp_path / "num.csv", q={10: "abc"}))


def test_input_crossings() -> None:
    assert input_crossings(np.r_[np.zeros(50), np.ones(50)]) == 1  # a step
    assert input_crossings(np.r_[np.zeros(50), np.ones(20), -np.ones(20), np.zeros(50)]) == 1
    assert input_crossings(doublet_signal(160, 10)) == 7  # four doublets
    assert input_crossings(prbs_signal(1000, 5)) > 50


# ------------------------------------------------------------------------ the experiment


def test_experiment_is_seeded(tmp_path: Path) -> None:
    cfg = true_config()
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        run_experiment(cfg, seed=seed, **LOG).write(tmp_path / f"{name}.csv")  # type: ignore[arg-type]
    a, b, c = ((tmp_path / f"{n}.csv").read_bytes() for n in "abc")
    assert a == b and a != c
    # the seed draws only the noise: the excitation and the true state are the same
    r3 = run_experiment(cfg, seed=3, **LOG)  # type: ignore[arg-type]
    r4 = run_experiment(cfg, seed=4, **LOG)  # type: ignore[arg-type]
    np.testing.assert_array_equal(r3.delta_cmd, r4.delta_cmd)
    np.testing.assert_array_equal(r3.x, r4.x)
    # the default seed is [sensor] seed
    cfg7 = cfg.with_(sensor={"seed": 7})
    default = run_experiment(cfg7, **LOG)  # type: ignore[arg-type]
    np.testing.assert_array_equal(default.y, run_experiment(cfg, seed=7, **LOG).y)  # type: ignore[arg-type]


def test_experiment_measures_the_plant_in_the_marine_convention() -> None:
    cfg = true_config().with_(sensor={"noise_std": (0.0, 0.0, 0.0)})
    run = run_experiment(cfg, seed=0, **LOG)  # type: ignore[arg-type]
    np.testing.assert_array_equal(run.y, run.x[:, :3] * np.array([1.0, -1.0, -1.0]))
    # open loop from trim: the plant's own recursion of the logged command
    m = discretize(vehicle_ss(TRUE), 0.05, "zoh")
    x = np.zeros(4)
    for k in range(run.n):
        np.testing.assert_allclose(run.x[k], x, atol=1e-12)
        x = m.A @ x + m.B[:, 0] * run.delta_cmd[k]
    assert run.t[-1] == 40.0 and run.n == 801


def test_excitation_signals() -> None:
    s = prbs_signal(31 * 4, 4, order=5)
    clocks = s[::4]
    assert set(s) == {-1.0, 1.0} and np.all(s.reshape(-1, 4) == clocks[:, None])
    assert clocks.sum() == 1  # a maximum-length sequence: one more +1 than −1 a period
    assert prbs_signal(10, 1).size == 10
    d = doublet_signal(16, 2)
    assert d.tolist() == [1, 1, -1, -1, 0, 0, 0, 0] * 2
    assert default_clock_period(Vehicle(), 0.02) == 1.1
    assert default_clock_period(TRUE, 0.05) == 1.55
    run = run_experiment(true_config(), signal="doublet", seed=0, duration=30.0)
    assert run.clock_period == 2.95  # 2.3/√0.6 in whole samples
    assert np.allclose(np.abs(run.excitation[run.excitation != 0]), math.radians(3.0))


def test_experiment_checks_its_arguments() -> None:
    cfg = true_config()
    with pytest.raises(ConfigError, match="at least 200"):
        run_experiment(cfg, duration=5.0)
    with pytest.raises(ConfigError, match="rudder's limit"):
        run_experiment(cfg, amplitude_deg=cfg.controller.u_limit_deg + 1.0)
    with pytest.raises(ConfigError, match="signal must be one of"):
        run_experiment(cfg, signal="chirp")


def test_experiment_checks_the_kind_of_experiment() -> None:
    cfg = true_config()
    with pytest.raises(ConfigError, match="closed loop the excitation is the depth reference"):
        run_experiment(cfg, closed_loop=True, amplitude_deg=3.0)
    with pytest.raises(ConfigError, match="open loop the excitation is the fin's"):
        run_experiment(cfg, reference_amplitude=0.5)
    # the paper's PID does not stabilise the paper's design model (|z| = 1.027 at 0.02 s)
    with pytest.raises(ConfigError, match="does not stabilise its design model"):
        run_experiment(Config(), closed_loop=True)


def test_a_saturated_closed_loop_experiment_is_warned_about() -> None:
    from depth_design.system.warnings import DepthDesignWarning

    # a PID that stabilises TRUE, driven by ±2 m levels: its command clips on 45 % of the
    # samples (±0.5 m: 6.5 %, no warning)
    cfg = true_config().with_(controller={"kp": 0.2, "ki": 0.02, "kd": 0.3})
    with pytest.warns(DepthDesignWarning, match=r"clipped on 4\d % of the samples"):
        run = run_experiment(cfg, closed_loop=True, reference_amplitude=2.0, duration=40.0)
    assert run.saturated_fraction > 0.2
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DepthDesignWarning)
        assert run_experiment(cfg, closed_loop=True, duration=40.0).saturated_fraction < 0.2


# ------------------------------------------------------- closed loop, multiple shooting

#: A vehicle unstable in pitch open loop: poles 0.25 ± 0.49j (σ = 0.25 1/s).
UNSTABLE = Vehicle(u0=1.5, a1=-0.5, a2=0.3, b1=1.3, tau_act=0.5)


def unstable_config() -> Config:
    """:data:`UNSTABLE` on the ZOH plant at 0.05 s, flown by an LQI of the default weights.

    The LQI is ``dlqr`` on the design model, so it stabilises it (closed-loop poles
    inside |z| ≤ 0.986); the shaped reference is slowed to 0.7 rad/s: at the default 3
    rad/s its command saturates on the ±0.5 m levels and the reference model, a copy of
    the unstable vehicle, diverges.
    """
    return true_config().with_(vehicle=UNSTABLE, controller={"structure": "lqi"},
                               reference={"bandwidth_rad_s": 0.7})  # fmt: skip


def test_closed_loop_experiment_is_the_toolkits_loop_with_a_reference_prbs() -> None:
    from depth_design.identification.closed_loop import (
        open_loop_unstable,
        reference_bandwidth,
        reference_steps,
    )
    from depth_design.model.conventions import to_marine
    from depth_design.simulation.loop import simulate as fly

    cfg = unstable_config()
    assert open_loop_unstable(cfg) and not open_loop_unstable(true_config())
    assert reference_bandwidth(cfg) == pytest.approx(0.559, abs=1e-3)  # it stabilises it
    run = run_experiment(cfg, duration=30.0, seed=3)  # closed loop by default
    assert run.closed_loop and run.amplitude_deg is None and run.reference_amplitude == 0.5
    assert run.clock_period == 5.35  # 3/ω_b, ω_b = 0.559 rad/s of the linear closed loop
    assert sorted(set(run.excitation.tolist())) == [-0.5, 0.5]
    assert "closed loop (lqi" in run.summary() and "biased" in run.summary()
    # the same as flying the scenario of those steps through simulation.loop.simulate
    steps = reference_steps(run.n, 0.05, 107, 0.5, 0.0)
    result = fly(cfg.with_(scenario={"duration": 30.0, "steps": steps, "sine_amplitude": 0.0,
                                     "disturbance": ()}, sensor={"seed": 3}))  # fmt: skip
    np.testing.assert_array_equal(run.delta_cmd, result.delta_cmd)
    np.testing.assert_array_equal(run.y, to_marine(result.y))
    np.testing.assert_array_equal(run.reference, result.z_ref)
    assert run.max_pitch_deg < 10.0  # stabilised: an open-loop run would diverge
    again = run_experiment(cfg, duration=30.0, seed=3)
    np.testing.assert_array_equal(again.y, run.y)


def test_multiple_shooting_recovers_an_unstable_vehicle_flown_closed_loop() -> None:
    # Known answer, tolerance 4 std for every parameter. Closed loop the command depends
    # on the measurement noise through the feedback, so the output-error fit is not the
    # maximum-likelihood estimate in general; here the noise is white measurement noise
    # only, and over 20 seeds (docs/identification.md) the mean of (estimate − true)/std
    # was within ±0.47 (its standard error 0.22), its spread 0.8–1.15, the coverage of the
    # 95 % intervals 90–100 %, the largest error 3.4 std (5.4 % of b1, 11 % of tau_act).
    cfg = unstable_config()
    for seed in range(4):
        ident = identify(run_experiment(cfg, seed=seed).to_log())
        assert ident.info.shooting == "multiple" and ident.info.segments == 4
        for name in PARAMETERS:
            est, true = ident.parameters[name], getattr(UNSTABLE, name)
            assert abs(est.value - true) < 4 * est.std, (seed, name, est)
        assert ident.info.validation_segments == 2
        for part in ("estimation_pct", "validation_pct"):
            assert all(v is not None and v > 40 for v in ident.fit[part].values())
        np.testing.assert_allclose(ident.noise_std, Config().sensor.noise_std, rtol=0.12)


def test_single_shooting_of_the_unstable_closed_loop_log_drifts_in_validation() -> None:
    # the same log by single shooting: the unstable simulation leaves the validation
    # samples (what multiple shooting's segments prevent); its fit is many times worse
    log = run_experiment(unstable_config(), seed=0).to_log()
    single = identify(log, segment_s=math.inf)
    multiple = identify(log)
    assert single.info.shooting == "single" and single.info.segment_s is None
    for name in ("z", "theta", "q"):
        s_fit, m_fit = single.fit["validation_pct"][name], multiple.fit["validation_pct"][name]
        assert s_fit is not None and m_fit is not None and s_fit < m_fit - 40.0, name


def test_multiple_shooting_agrees_with_single_shooting_on_a_stable_open_loop_log() -> None:
    # Single shooting is efficient here (the ML estimate); multiple shooting spends the
    # information of the segments' states, so its std is larger, and the difference of
    # the two is (asymptotically) independent of the efficient one: its std is
    # √(std_ms² − std_ss²). Tolerance 4 of those (measured over 30 seeds: rms 0.5–1.25
    # std_ss, std_ms/std_ss 1.08–1.68).
    for seed in range(4):
        log = experiment_log(seed)
        ss, ms = identify(log), identify(log, segment_s=10.0)
        assert ss.info.shooting == "single" and ms.info.segments == 3
        for name in PARAMETERS:
            a, b = ss.parameters[name], ms.parameters[name]
            assert 1.0 <= b.std / a.std < 2.0, (seed, name)
            assert abs(b.value - a.value) < 4 * math.sqrt(b.std**2 - a.std**2), (seed, name)
            assert abs(b.value - getattr(TRUE, name)) < 4 * b.std


def test_multiple_shooting_segments_validation_and_json() -> None:
    from depth_design.identification.model import segment_bounds, simulate_segments

    log = experiment_log(21)
    ident = identify(log, segment_s=7.0)
    info = ident.info
    assert (info.segment_s, info.segments, info.validation_segments) == (7.0, 4, 2)
    assert info.segment_starts_s == [0.0, 7.0, 14.0, 21.0]
    assert info.validation_starts_s == [28.0, 35.0]
    assert info.parameters_fitted == 11 + 4 * 3 and ident.covariance.shape == (11, 11)
    method = ident.to_dict()["method"]
    assert method["shooting"] == "multiple" and method["segment_s"] == 7.0
    assert "prediction up to one segment ahead" in method["validation"]
    assert "multiple shooting, segments of 7 s" in ident.summary()
    # each estimation segment is the model simulated from a state of its own
    n = ident.n_estimation
    first = simulate_segments(
        np.r_[[e.value for e in ident.estimates().values()]], log.delta_cmd[:140],
        segment_bounds(140, 140), log.ts,
    )  # fmt: skip
    np.testing.assert_allclose(ident.y_hat[:140], first, rtol=0, atol=1e-12)
    assert n == 560 and np.all(np.isfinite(ident.y_hat))
    figs = ident.plot()
    assert np.size(figs["fit"].axes[0].lines[1].get_xdata()) == log.n + 5  # gaps at the starts
    with pytest.raises(ConfigError, match="a segment needs at least 20"):
        identify(log, segment_s=0.5)
    with pytest.raises(ConfigError, match="segment_s must be None"):
        identify(log, segment_s=-1.0)
    assert identify(log, segment_s=1e6).info.shooting == "single"


REMUS_VEHICLE = Vehicle(u0=1.4151719818824975, a1=-0.8028602614032201,
                        a2=0.30174549553063545, b1=1.3532734436673877, tau_act=1.0)  # fmt: skip


def test_remus100_identified_from_a_closed_loop_experiment() -> None:
    # examples/remus100.toml (REMUS 100 at 1.5 m/s, ts = 0.1 s) with the design model of
    # `depth-design linearize` (a1 = −0.80: unstable in pitch) flown by an LQI of the
    # default weights, its shaped reference at 0.7 rad/s; 300 s of ±0.5 m reference.
    from depth_design.config import load_config

    root = Path(__file__).resolve().parents[1]
    cfg = load_config(root / "examples" / "remus100.toml").with_(
        vehicle=REMUS_VEHICLE, controller={"structure": "lqi"}, reference={"bandwidth_rad_s": 0.7}
    )
    t0 = time.perf_counter()
    run = run_experiment(cfg, duration=300.0, seed=1)
    t1 = time.perf_counter()
    ident = identify(run.to_log())
    t2 = time.perf_counter()
    print(f"\n{run.summary()}\n{ident.summary()}\nexperiment {t1 - t0:.1f} s, identify "
          f"{t2 - t1:.1f} s")  # fmt: skip
    assert run.closed_loop and run.saturated_fraction == 0.0 and run.max_pitch_deg < 10.0
    assert ident.info.shooting == "multiple" and ident.info.segment_s == 10.0
    # the log holds the fin's command and the pitch as read: the trim is found
    assert ident.nuisance["delta0"].value == pytest.approx(math.radians(-9.13), abs=2e-3)
    assert ident.nuisance["theta_trim"].value == pytest.approx(math.radians(2.60), abs=2e-3)
    assert ident.vehicle.a1 < 0  # unstable in pitch, as the linearisation says
    assert 1.3 < ident.vehicle.u0 < 1.5  # ≈ U cos(θ_trim) less the heave's share
    for part in ("estimation_pct", "validation_pct"):
        assert all(v is not None and v > 60 for v in ident.fit[part].values()), ident.fit
