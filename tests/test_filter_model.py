"""A 5-state design model filtered through the batch engine, against filterpy.

The REMUS 100's linearisation keeps its heave velocity ``w``: as a filter model of five
states (the design model's four, ``z, θ, q, δ_act``, then ``w``) it is the engine's filter
(:class:`~depth_design.estimation.filter_model.FilterModel`, the compiled loop compiled
for its sizes), flying the REMUS truth plant; a filterpy ``KalmanFilter`` run step by
step on the engine's own measurements and commands is the reference.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from depth_design.config.toml import load_config
from depth_design.core.errors import ConfigError
from depth_design.estimation.filter_model import FilterModel
from depth_design.model.faults import MISSING, REJECTED, UPDATED, Faults
from depth_design.model.remus100 import Remus100, linearize
from depth_design.simulation import BatchSpec, simulate_batch

#: The design model's states from the marine ``[w, q, z, theta, delta]``: ``z``,
#: ``θ = −theta``, ``q = −q`` (the design model's pitch is nose down), ``δ``, then ``w``.
_DESIGN_OF_MARINE = np.array(
    [[0, 0, 1, 0, 0], [0, 0, 0, -1, 0], [0, -1, 0, 0, 0], [0, 0, 0, 0, 1], [1, 0, 0, 0, 0]],
    dtype=float,
)


def _remus_filter_model(speed: float, ts: float, q: np.ndarray, r: np.ndarray,
                        p0: np.ndarray) -> FilterModel:  # fmt: skip
    """The REMUS 100 linearised at ``speed``, in the design model's states and heave,
    discretised with a zero-order hold of ``ts``."""
    lin = linearize(Remus100(), speed)
    T = _DESIGN_OF_MARINE
    A = T @ np.asarray(lin.ss.A) @ T.T  # T is a signed permutation: T⁻¹ = Tᵀ
    b = T @ np.asarray(lin.ss.B)[:, 0]  # the command's column
    M = scipy.linalg.expm(np.block([[A, b[:, None]], [np.zeros((1, 6))]]) * ts)
    return FilterModel(F=M[:5, :5], B=M[:5, 5], H=np.eye(3, 5), q_diag=q, r_diag=r,
                       p0_diag=p0, x0=np.zeros(5))  # fmt: skip


def _case(faults: Faults) -> tuple[object, FilterModel, np.ndarray]:
    cfg = load_config("examples/remus100.toml")
    sc = replace(cfg.scenario, duration=60.0, steps=((5.0, 3.0),))
    cfg = replace(cfg, scenario=sc, faults=faults)
    k = cfg.kalman
    fm = _remus_filter_model(
        cfg.plant.speed, sc.ts, np.array([*k.q_diag, 1e-5]), np.array(k.r_diag),
        np.array([*k.p0_diag, 1e-3]),
    )  # fmt: skip
    spec = BatchSpec.from_config(cfg, seeds=[0, 1, 2])
    rng = np.random.default_rng(24)
    noise = rng.normal(size=(len(spec), cfg.n_steps, 3)) * np.array(cfg.sensor.noise_std)
    return spec, fm, noise


def _filterpy(fm: FilterModel, y: np.ndarray, d: np.ndarray, faults: Faults) -> dict:
    """filterpy's filter of one run over the engine's measurements ``y`` and commands
    ``d``: no update for a missing reading or one the NIS gate rejects (the gate giving
    way after ``faults.gate_max_rejections`` rejections in a row)."""
    from filterpy.kalman import KalmanFilter

    n, m = fm.n_states, fm.n_outputs
    gate, give_way = faults.nis_gate, faults.gate_max_rejections
    kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=1)
    kf.F, kf.B, kf.H = np.array(fm.F), np.array(fm.B)[:, None], np.array(fm.H)
    kf.Q, kf.R, kf.P = np.diag(fm.q_diag), np.diag(fm.r_diag), np.diag(fm.p0_diag)
    kf.x = np.array(fm.x0)[:, None]
    out: dict[str, list] = {"x_hat": [], "P": [], "nis": [], "status": []}
    in_a_row = 0
    for k in range(y.shape[0]):
        status, nis = MISSING, np.nan
        if np.all(np.isfinite(y[k])):
            r = y[k] - (fm.H @ kf.x)[:, 0]
            S = fm.H @ kf.P @ fm.H.T + kf.R
            nis = float(r @ np.linalg.solve(S, r))
            over = gate is not None and not nis <= gate
            if over and give_way is not None and in_a_row >= give_way:
                over = False
            status = REJECTED if over else UPDATED
            in_a_row = in_a_row + 1 if over else 0
        if status == UPDATED:
            kf.update(y[k][:, None])
        out["x_hat"].append(kf.x[:, 0].copy())
        out["P"].append(kf.P.copy())
        out["nis"].append(nis)
        out["status"].append(status)
        kf.predict(u=np.array([[d[k]]]))
    return {key: np.array(v) for key, v in out.items()}


def _close(got: np.ndarray, want: np.ndarray, what: str) -> None:
    # 1e-9 of each value and of its signal's largest magnitude (the floor for the samples
    # that pass through zero): the engine's gain sequence (numpy over a stack, S⁻¹ by the
    # adjugate) or its per-run filter, and filterpy (np.linalg.inv, its own products), do
    # the same operations in other orders, which leave differences of a few ulps per step
    # that the filter does not grow (measured: at most 6e-15 of that sum, the NIS's).
    axes = tuple(range(want.ndim - 1)) or None  # each column's, or the series'
    scale = np.nanmax(np.abs(want), axis=axes, keepdims=True)
    same_nan = np.isnan(got) == np.isnan(want)
    err = np.abs(got - want) - 1e-9 * (np.abs(want) + scale)
    assert same_nan.all() and not np.any(err > 0), (
        f"{what}: {int(np.sum(err > 0))} values differ by more than 1e-9 of themselves "
        f"and of their signal's scale; the largest, {np.nanmax(np.abs(got - want)):.3g}"
    )


@pytest.mark.parametrize(
    "faults",
    [
        Faults(),
        # the gate gives way after 3 in a row: this design's loop (the paper's gains on a
        # vehicle seven times slower) swings its pitch past the linearisation, where the
        # filter's innovations stay above the gate for long stretches
        Faults(dropout_probability=0.05, outlier_rate=0.01, nis_gate=16.27, gate_max_rejections=3),
    ],
    ids=["nominal", "faults"],
)
def test_batch_engine_filters_a_five_state_model_as_filterpy(faults: Faults) -> None:
    spec, fm, noise = _case(faults)
    res = simulate_batch(spec, noise=noise, keep="trajectories", filter_model=fm)
    tr = res.trajectories
    assert tr is not None and tr.x_hat.shape[2] == 5 and tr.P_diag.shape[2] == 5
    assert np.all(np.isfinite(tr.x_hat))
    for b in range(len(spec)):
        ref = _filterpy(fm, tr.y[b], tr.delta_cmd[b], faults)
        np.testing.assert_array_equal(tr.status[b], ref["status"])
        _close(tr.x_hat[b], ref["x_hat"], f"x_hat of run {b}")
        _close(tr.P_diag[b], np.diagonal(ref["P"], axis1=1, axis2=2), f"P_diag of run {b}")
        _close(tr.nis[b], ref["nis"], f"NIS of run {b}")
        # the NEES over the truth's four states: their marginal covariance
        e = tr.x[b] - tr.x_hat[b, :, :4]
        nees = np.einsum(
            "ki,ki->k", e, np.linalg.solve(ref["P"][:, :4, :4], e[:, :, None])[..., 0]
        )
        _close(tr.nees[b], nees, f"NEES of run {b}")
    if faults.any:
        assert np.any(tr.status == MISSING) and np.any(tr.status == REJECTED)


def test_filter_model_is_checked() -> None:
    good = dict(F=np.eye(5), B=np.ones(5), H=np.eye(3, 5), q_diag=np.ones(5),
                r_diag=np.ones(3), p0_diag=np.ones(5), x0=np.zeros(5))  # fmt: skip
    assert FilterModel(**good).n_states == 5
    with pytest.raises(ConfigError, match=r"H must be \[I 0\]"):
        FilterModel(**{**good, "H": np.eye(3, 5)[::-1]})
    with pytest.raises(ConfigError, match="at least the design model's 4 states"):
        FilterModel(**{**good, "F": np.eye(3), "H": np.eye(3)})
    with pytest.raises(ConfigError, match=r"q_diag must have shape \(5,\)"):
        FilterModel(**{**good, "q_diag": np.ones(4)})
    with pytest.raises(ConfigError, match="r_diag must be > 0"):
        FilterModel(**{**good, "r_diag": np.zeros(3)})


def test_the_batch_takes_a_filter_of_its_three_measurements() -> None:
    spec, fm, _ = _case(Faults())
    two = FilterModel(F=fm.F, B=fm.B, H=np.eye(2, 5), q_diag=fm.q_diag,
                      r_diag=fm.r_diag[:2], p0_diag=fm.p0_diag, x0=fm.x0)  # fmt: skip
    with pytest.raises(ConfigError, match="must take the batch's 3 measurements"):
        simulate_batch(spec, filter_model=two)
