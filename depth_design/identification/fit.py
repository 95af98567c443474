"""The output-error fit of the design model to a trial log: :func:`identify`.

**The problem.** The parameters ``p = (u0, a1, a2, b1, tau_act)`` of the design model
and the nuisance parameters — the state at the first sample ``z0, theta0, q0,
delta_act0``, the fin angle ``delta0`` and the pitch ``theta_trim`` of level flight
(the trim, zero for the linear model, :mod:`.model`) — are those whose simulation
(:func:`~.model.simulate`, the exact zero-order-hold model at the log's ``ts``, driven
by the logged command alone) best matches the three measured outputs over the
estimation segment, the first ``estimation_fraction`` of the samples:

    minimise  Σ_i Σ_k ((y_i,k − ŷ_i,k(p)) / σ_i)²

with :func:`scipy.optimize.least_squares` (``trf``, within the bounds of ``[vehicle]``:
``u0 > 0`` and ``tau_act > 0``; ``a1`` and ``a2`` take any real value, a pitch mode
unstable open loop included). Missing samples are left out of the sum. With
measurement noise only (white, Gaussian, ``σ_i`` per output), this output-error fit is
the maximum-likelihood estimate.

**Multiple shooting.** The simulation of a model whose pitch mode is unstable grows
as ``exp(σ·t)`` (``σ`` the largest real part of its poles,
:func:`~.model.unstable_rate`): over a long log the least-squares problem is then
dominated by the end of the log and is hardly ever solved. The estimation segment is
then cut into segments of ``segment_s`` seconds (:func:`~.model.segment_bounds`), each
simulated from its own state ``z, theta, q, delta_act`` at its first sample
(:func:`~.model.simulate_segments`): four nuisance parameters more per segment, the
vehicle and the trim shared. They start from the measurements at the segment's first
sample and the command through the first guess's actuator lag, and every nuisance
parameter is then solved for exactly for the first guess (linear least squares, as
below). ``segment_s = None`` (the default) decides: multiple shooting when the first
guess's mode, or else the single-shooting fit's, would grow by more than
:data:`GROWTH_LIMIT` over the estimation segment (``σ·T > ln 10``), with segments of
``min(DEFAULT_SEGMENT_S, ln(SEGMENT_GROWTH)/σ)`` — 10 s, shortened so that the mode grows
at most a hundredfold within one — in whole samples, at least
:data:`MIN_SEGMENT_SAMPLES`; otherwise single shooting (one segment). A number sets
the length (``math.inf``: single shooting).

**The weights.** ``σ_i`` is not known: it is estimated from the residuals by
iteration. The first fit weights each output by a robust noise estimate from its
second differences (``1.4826·MAD/√6``: white noise of variance σ² has second
differences of variance 6σ², a smooth signal almost none); then each output's
residual RMS becomes its ``σ_i`` and the fit is repeated, until no ``σ_i`` changes
by more than 0.1 % (at most 8 times). The fixed point is the stationary point of the
concentrated likelihood ``Σ_i N_i·log(SSR_i/N_i)``. The final ``σ_i`` (the residual
RMS of each output, the maximum-likelihood estimate) is the estimate of
``[sensor] noise_std``.

**The intervals.** At the optimum, with ``J`` the Jacobian of the weighted residuals
(central differences; the segments' states included), ``cov = s²·(JᵀJ)⁻¹`` with ``s² =
‖r‖²/(M − P)`` (``M`` residuals, ``P`` parameters: 11, and 4 more per further segment);
the reported covariance is its block of :data:`~.model.NAMES`, the marginal covariance
of the vehicle, the first segment's state and the trim. The 95 % interval of each
parameter is its value ± 1.96 standard deviations, the normal approximation of its
distribution (which holds when the log determines the parameters well; it ignores that
``σ_i`` are estimated). When the column-scaled Jacobian's condition number exceeds 1e8
the log does not determine the parameters and :func:`identify` raises a
:class:`~depth_design.core.errors.ConfigError`; so it does when the standard deviation
of ``u0``, ``b1`` or ``tau_act`` — which no vehicle has at zero — exceeds its value.

**The first guess**, unless ``initial`` gives the vehicle, comes from equation-error
regressions in integral form on the estimation segment (missing samples
interpolated): ``z_k = c + u0·∫θ + c_t·t_k`` gives ``u0``, and ``q_k = c − a2·∫θ −
a1·∫q + b1·∫δ_f + c_t·t_k``, with ``δ_f`` the command through a first-order lag, gives
``a1, a2, b1`` for each ``tau_act`` of a grid of 16 from ``ts`` to 3 s, the one with the
smallest residual kept. The nuisance parameters of a guess are solved for exactly (the
outputs are affine in them). A negative ``u0`` there, well determined, means the log's
depth and pitch are not in the marine convention: a ``ConfigError`` says so.

**Validation.** With single shooting the whole log is simulated from the estimated
state at the first sample, so the validation segment's outputs are predicted from the
state the model carried through the estimation segment: nothing is fitted on the
held-out samples, and the depth, an integrator, shows how far the model's prediction
drifts. With multiple shooting the validation samples are cut into segments of the same
length, and each is simulated from a state fitted to it (four numbers a segment, by
linear least squares, the vehicle and the trim held at their estimates): the
validation fit is then that of a prediction up to one segment ahead, not of a pure
simulation, and is reported with the segment's length. :mod:`.statistics` gives the
NRMSE fits and the whiteness test of the estimation segment's residuals.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design.config import Config
>>> from depth_design.identification.experiment import run_experiment
>>> from depth_design.model.vehicle import Vehicle
>>> cfg = Config()
>>> cfg = replace(cfg, vehicle=Vehicle(u0=2.0, a1=0.9, a2=0.6, b1=1.3, tau_act=0.3),
...               scenario=replace(cfg.scenario, ts=0.05, discretization="zoh"))
>>> log = run_experiment(cfg, duration=40.0, amplitude_deg=5.0, seed=1).to_log()
>>> ident = identify(log)
>>> {k: round(e.value, 2) for k, e in ident.parameters.items()}
{'u0': 2.0, 'a1': 0.9, 'a2': 0.6, 'b1': 1.3, 'tau_act': 0.3}
>>> [round(s / n, 1) for s, n in zip(ident.noise_std, cfg.sensor.noise_std)]
[1.0, 1.0, 1.0]
>>> ms = identify(log, segment_s=10.0)  # multiple shooting: three segments of 28 s
>>> ident.info.shooting, ms.info.shooting, ms.info.segments
('single', 'multiple', 3)
>>> all(abs(ms.parameters[k].value - e.value) < e.std for k, e in ident.parameters.items())
True
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.errors import ConfigError
from ..core.validation import InstanceOf, Interval, IntInterval, Optional, checked
from ..model.vehicle import Vehicle
from .log import OUTPUTS, TrialLog
from .model import (
    NAMES,
    NUISANCE,
    PARAMETERS,
    segment_bounds,
    segment_sensitivity,
    simulate,
    simulate_segments,
    unstable_rate,
)
from .result import Estimate, FitInfo, Identification
from .statistics import MAX_LAG, nrmse_fit, whiteness_test

__all__ = [
    "DEFAULT_SEGMENT_S",
    "GROWTH_LIMIT",
    "MAX_CONDITION",
    "MIN_ESTIMATION_SAMPLES",
    "MIN_SEGMENT_SAMPLES",
    "SEGMENT_GROWTH",
    "identify",
    "initial_guess",
]

#: Largest condition number of the column-scaled Jacobian at the optimum.
MAX_CONDITION = 1e8
#: Fewest samples of the estimation segment.
MIN_ESTIMATION_SAMPLES = 150
_WEIGHT_ITERATIONS = 8
_WEIGHT_TOLERANCE = 1e-3
_TAU_GRID = 16
_Z95 = 1.959963984540054
#: Default length of a multiple-shooting segment [s].
DEFAULT_SEGMENT_S = 10.0
#: Multiple shooting (by default) when the model's unstable mode would grow by more than
#: this factor over the estimation segment.
GROWTH_LIMIT = 10.0
#: The default segment is shortened so that the unstable mode grows at most this much in it.
SEGMENT_GROWTH = 100.0
#: Fewest samples of a segment.
MIN_SEGMENT_SAMPLES = 20
#: Most entries of the (dense) Jacobian: residuals × parameters.
_MAX_JACOBIAN = 4e7
#: The parameters that no vehicle has at zero (u0, b1, tau_act): one whose standard
#: deviation exceeds its value is not determined by the log.
_NONZERO = (0, 3, 4)


def _lower_bounds(ts: float, size: int) -> np.ndarray:
    lb = np.full(size, -np.inf)
    lb[0] = 1e-9  # u0 > 0
    lb[4] = 1e-3 * ts  # tau_act > 0 (a1, a2: any real)
    return lb


def _interpolated(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y)
    for j in range(y.shape[1]):
        ok = np.isfinite(y[:, j])
        if ok.any():  # a column missing throughout (only in a log built by hand) stays 0
            out[:, j] = np.interp(t, t[ok], y[ok, j])
    return out


def _cumtrapz(x: np.ndarray, ts: float) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * ts * (x[1:] + x[:-1]))])


def _second_difference_std(y: np.ndarray) -> np.ndarray:
    """A robust noise estimate per output: ``1.4826·MAD(second difference)/√6``."""
    out = np.empty(y.shape[1])
    for j in range(y.shape[1]):
        d2 = y[2:, j] - 2.0 * y[1:-1, j] + y[:-2, j]
        d2 = d2[np.isfinite(d2)]
        mad = float(np.median(np.abs(d2 - np.median(d2)))) if d2.size else 0.0
        out[j] = 1.4826 * mad / math.sqrt(6.0)
    return out


def _rms(e: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The RMS of each output's residuals over the samples present."""
    return np.sqrt(np.sum(np.where(mask, e, 0.0) ** 2, axis=0) / np.maximum(mask.sum(axis=0), 1))


def _floor(sigma: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Noise estimates kept away from zero (a noise-free log): 1e-9 of each output's spread."""
    spread = np.array([np.std(c[np.isfinite(c)]) if np.isfinite(c).any() else 0.0 for c in y.T])
    return np.maximum(sigma, 1e-9 * np.maximum(spread, 1e-12))


def _lagged(u: np.ndarray, tau: float, ts: float) -> np.ndarray:
    """The command through the first-order lag ``tau`` (ZOH), from rest at ``u[0]``."""
    from scipy.signal import lfilter

    alpha = math.exp(-ts / tau)
    out: np.ndarray = lfilter([0.0, 1.0 - alpha], [1.0, -alpha], u, zi=[alpha * u[0]])[0]
    return out


def _start_states(theta: np.ndarray, log_t: np.ndarray, u: np.ndarray, y: np.ndarray,
                  bounds: np.ndarray, ts: float) -> np.ndarray:  # fmt: skip
    """Each segment's state from the measurements at its first sample and the lagged command."""
    yi = _interpolated(log_t, y)
    lag = _lagged(u, float(theta[4]), ts)
    first = bounds[:-1]
    return np.column_stack([yi[first], lag[first]])


def _solve_nuisance(
    p: np.ndarray, u: np.ndarray, y: np.ndarray, mask: np.ndarray, sigma: np.ndarray,
    bounds: np.ndarray, ts: float,
) -> np.ndarray:  # fmt: skip
    """The states and trim that fit best for the vehicle ``p[:5]`` (linear least squares)."""
    theta = p[:5]
    base = simulate_segments(np.concatenate([theta, np.zeros(p.size - 5)]), u, bounds, ts)
    a = (segment_sensitivity(theta, bounds, ts) / sigma[None, :, None])[mask]
    b = ((y - base) / sigma)[mask]
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    return np.concatenate([theta, sol])


def _pack(theta: np.ndarray, states: np.ndarray, trim: np.ndarray) -> np.ndarray:
    """The parameter vector: vehicle, first state, trim, the other states (see :mod:`.model`)."""
    return np.concatenate([theta, states[0], trim, states[1:].reshape(-1)])


@checked(log=InstanceOf(TrialLog, "a TrialLog"), samples=Optional(IntInterval(3, None)))
def initial_guess(log: TrialLog, samples: int | None = None) -> Vehicle:
    """The equation-error first guess of the vehicle from the first ``samples`` of ``log``.

    See the module's description. ``samples`` defaults to the whole log.

    Raises
    ------
    ConfigError
        When the depth and pitch are related with the sign of a log that is not in the
        marine convention.
    """
    n = log.n if samples is None else min(samples, log.n)
    ts, t = log.ts, log.t[:n] - log.t[0]
    y = _interpolated(t, log.y[:n])
    u = log.delta_cmd[:n]
    z, th, q = y[:, 0], y[:, 1], y[:, 2]
    ith, iq = _cumtrapz(th, ts), _cumtrapz(q, ts)
    a = np.column_stack([np.ones(n), ith, t])
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)
    u0 = float(coef[1])
    dof = max(n - 3, 1)
    resid = z - a @ coef
    spread = max(float(np.sum((ith - ith.mean()) ** 2)), 1e-300)
    se = math.sqrt(float(resid @ resid) / dof / spread)
    if u0 < 0 and abs(u0) > 5.0 * se:
        who = "log" if log.path is None else f"log {log.path!r}"
        raise ConfigError(
            f"{who}: depth and pitch are related as dz/dt ≈ {-u0:+.3g}·theta (theta as "
            "logged); in the marine convention (depth positive down, pitch positive nose "
            "up) a vehicle pitched nose up rises, dz/dt ≈ −u0·theta with u0 > 0: is the "
            "depth or the pitch of the log in the other convention?"
        )
    u0 = max(abs(u0), 1e-3)
    best: tuple[float, np.ndarray, float] | None = None
    for tau in np.geomspace(ts, 3.0, _TAU_GRID):
        df = _lagged(u, float(tau), ts)
        a = np.column_stack([np.ones(n), ith, iq, _cumtrapz(df, ts), t])
        c, *_ = np.linalg.lstsq(a, q, rcond=None)
        r = q - a @ c
        cost = float(r @ r)
        if best is None or cost < best[0]:
            best = (cost, c, float(tau))
    assert best is not None
    _, c, tau = best
    a2, a1, b1 = -float(c[1]), -float(c[2]), float(c[3])
    return Vehicle(u0=u0, a1=a1, a2=a2, b1=b1, tau_act=tau)


class _Residuals:
    """The weighted residuals of the estimation segment and their Jacobian.

    The columns of the vehicle's parameters are finite differences (forward in the
    search, central at the optimum); those of the states and the trim are exact (the
    outputs are affine in them, :func:`~.model.segment_sensitivity`).
    """

    def __init__(self, u: np.ndarray, y: np.ndarray, mask: np.ndarray, bounds: np.ndarray,
                 ts: float) -> None:  # fmt: skip
        self.u, self.y, self.mask, self.bounds, self.ts = u, y, mask, bounds, ts
        self.sigma = np.ones(y.shape[1])
        self._last: tuple[bytes, np.ndarray] | None = None

    def raw(self, p: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            return self.y - simulate_segments(p, self.u, self.bounds, self.ts)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        r = (self.raw(p) / self.sigma)[self.mask]
        self._last = (p.tobytes(), r)
        return r

    def jacobian(self, p: np.ndarray, central: bool = False) -> np.ndarray:
        n_theta = len(PARAMETERS)
        if self._last is not None and self._last[0] == p.tobytes():
            r0 = self._last[1]
        else:
            r0 = self(p)
        cols = []
        for j in range(n_theta):
            h = (1e-5 if central else 1.5e-8) * max(abs(p[j]), 1e-2)
            dp = np.zeros_like(p)
            dp[j] = h
            up = (self.raw(p + dp) / self.sigma)[self.mask]
            if central:
                down = (self.raw(p - dp) / self.sigma)[self.mask]
                cols.append((up - down) / (2.0 * h))
            else:
                cols.append((up - r0) / h)
        g = segment_sensitivity(p[:n_theta], self.bounds, self.ts)
        exact = -(g / self.sigma[None, :, None])[self.mask]
        return np.column_stack([*cols, exact])


def _segment_samples(segment_s: float | None, rate: float, ts: float, who: str) -> int:
    """Samples of a segment: ``segment_s``, or the default for the growth ``rate``."""
    if segment_s is None:
        length = DEFAULT_SEGMENT_S
        if rate > 0:
            length = min(length, math.log(SEGMENT_GROWTH) / rate)
        return max(MIN_SEGMENT_SAMPLES, round(length / ts))
    samples = round(segment_s / ts)
    if samples < MIN_SEGMENT_SAMPLES:
        raise ConfigError(
            f"identify: segment_s {segment_s:g} s is {samples} samples of {who} at ts = "
            f"{ts:g} s; a segment needs at least {MIN_SEGMENT_SAMPLES}"
        )
    return samples


def _check_segment_s(segment_s: float | None) -> float | None:
    if segment_s is None:
        return None
    ok = isinstance(segment_s, (int, float)) and not isinstance(segment_s, bool)
    if not ok or not (segment_s > 0) or math.isnan(segment_s):
        raise ConfigError(
            f"identify: segment_s must be None (automatic), a length > 0 [s] or math.inf "
            f"(single shooting); got {segment_s!r}"
        )
    return float(segment_s)


@checked(
    log=InstanceOf(TrialLog, "a TrialLog"),
    estimation_fraction=Interval(0.0, 1.0, "right"),
    initial=Optional(InstanceOf(Vehicle, "a Vehicle")),
)
def identify(
    log: TrialLog,
    *,
    estimation_fraction: float = 0.7,
    initial: Vehicle | None = None,
    segment_s: float | None = None,
) -> Identification:
    """Fit the design model to a trial log by output error (see the module's description).

    Parameters
    ----------
    log : TrialLog
        The checked log (:func:`~.log.read_log`).
    estimation_fraction : float
        The first fraction of the samples is the estimation segment, the rest the
        validation segment (default 0.7; 1 leaves no validation segment).
    initial : Vehicle, optional
        The first guess of the vehicle (default: the equation-error guess,
        :func:`initial_guess`).
    segment_s : float, optional
        Length of the multiple-shooting segments [s]; ``math.inf`` (or any length
        of the estimation segment or more) is single shooting; default ``None``:
        decided from the growth of the model's unstable mode (the module's
        description).

    Returns
    -------
    Identification

    Raises
    ------
    ConfigError
        When the estimation segment has fewer than :data:`MIN_ESTIMATION_SAMPLES`
        samples, when a segment has fewer than :data:`MIN_SEGMENT_SAMPLES`, when the
        log's signs are not the marine convention's, or when the log does not
        determine the parameters (rank-deficient Jacobian).
    """
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    segment_s = _check_segment_s(segment_s)
    # one BLAS thread: the fit multiplies and exponentiates 5×5 matrices hundreds of
    # times, where more threads only add their start-up (measured: 28 ms a fit of 800
    # samples on one thread, 96 ms on two, on a busy 2-core machine)
    with threadpool_limits(limits=1, user_api="blas"):
        return _identify(log, estimation_fraction, initial, segment_s)


class _Problem:
    """The estimation segment's data, and the fit of the design model to it."""

    def __init__(self, log: TrialLog, n_est: int) -> None:
        self.ts = log.ts
        self.t = log.t[:n_est] - log.t[0]
        self.u, self.y = log.delta_cmd[:n_est], log.y[:n_est]
        self.mask = np.isfinite(self.y)
        self.sigma0 = _floor(_second_difference_std(self.y), self.y)

    def start(self, theta: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """The first parameter vector: measured states, then every nuisance solved."""
        states = _start_states(theta, self.t, self.u, self.y, bounds, self.ts)
        p = _pack(theta, states, np.zeros(2))
        return _solve_nuisance(p, self.u, self.y, self.mask, self.sigma0, bounds, self.ts)

    def fit(self, theta: np.ndarray, bounds: np.ndarray, who: str) -> dict[str, Any]:
        """The weighted fit from the vehicle ``theta`` over the segments ``bounds``."""
        from scipy.optimize import least_squares

        size = len(NAMES) + 4 * (len(bounds) - 2)
        if self.mask.sum() * size > _MAX_JACOBIAN:
            raise ConfigError(
                f"identify: {who} with {len(bounds) - 1} segments has {size} parameters and "
                f"{int(self.mask.sum())} residuals, more than the fit holds; give a longer "
                "segment_s or a shorter log"
            )
        lb, ub = _lower_bounds(self.ts, size), np.full(size, np.inf)
        p = np.clip(self.start(theta, bounds), lb, ub)
        res = _Residuals(self.u, self.y, self.mask, bounds, self.ts)
        sigma = self.sigma0
        nfev, iterations = 0, 0
        for iterations in range(1, _WEIGHT_ITERATIONS + 1):  # noqa: B007
            res.sigma = sigma
            if not np.all(np.isfinite(res(p))):
                raise _Diverged
            sol = least_squares(res, p, jac=res.jacobian, bounds=(lb, ub), method="trf",
                                x_scale="jac", max_nfev=400)  # fmt: skip
            p, nfev = sol.x, nfev + int(sol.nfev)
            new = _floor(_rms(res.raw(p), self.mask), self.y)
            if not np.all(np.isfinite(new)):
                raise _Diverged
            change = float(np.max(np.abs(new / sigma - 1.0)))
            sigma = new
            if change < _WEIGHT_TOLERANCE:
                break
        res.sigma = sigma
        return {"p": p, "sigma": sigma, "res": res, "lb": lb, "bounds": bounds,
                "iterations": iterations, "nfev": nfev}  # fmt: skip


class _Diverged(Exception):
    """The single-shooting simulation left the floating-point range."""


def _validation(p: np.ndarray, sigma: np.ndarray, log: TrialLog, n_est: int,
                samples: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The multiple-shooting prediction of the validation samples and its segments.

    Each segment of the validation samples starts from the state that fits it best (linear
    least squares) with the vehicle and the trim at ``p``.
    """
    u, y = log.delta_cmd[n_est:], log.y[n_est:]
    bounds = segment_bounds(u.size, samples)
    count = len(bounds) - 1
    theta, trim = p[:5], p[9:11]
    base_p = _pack(theta, np.zeros((count, 4)), trim)
    base = simulate_segments(base_p, u, bounds, log.ts)
    g = segment_sensitivity(theta, bounds, log.ts)
    keep = [c for c in range(g.shape[2]) if c not in (4, 5)]  # the states, not the trim
    mask = np.isfinite(y)
    a = (g[:, :, keep] / sigma[None, :, None])[mask]
    b = ((y - base) / sigma)[mask]
    states, *_ = np.linalg.lstsq(a, b, rcond=None)
    full = base_p.copy()
    full[5:9] = states[:4]
    full[11:] = states[4:]
    return simulate_segments(full, u, bounds, log.ts), bounds


def _identify(
    log: TrialLog, estimation_fraction: float, initial: Vehicle | None,
    segment_s: float | None,
) -> Identification:  # fmt: skip
    who = "log" if log.path is None else f"log {log.path!r}"
    n_est = math.floor(estimation_fraction * log.n + 1e-9)
    if n_est < MIN_ESTIMATION_SAMPLES:
        raise ConfigError(
            f"identify: the estimation segment of {who} has {n_est} samples "
            f"(estimation_fraction {estimation_fraction:g} of {log.n}); it needs at least "
            f"{MIN_ESTIMATION_SAMPLES}"
        )
    ts = log.ts
    problem = _Problem(log, n_est)
    first = initial if initial is not None else initial_guess(log, n_est)
    guess = np.array([getattr(first, k) for k in PARAMETERS], dtype=float)
    reported = guess.copy()
    span = n_est * ts
    single = np.array([0, n_est])
    limit = math.log(GROWTH_LIMIT)
    rate0 = unstable_rate(guess)
    fitted: dict[str, Any] | None = None
    if segment_s is not None:
        samples = n_est if segment_s >= span else _segment_samples(segment_s, rate0, ts, who)
        rule = "given"
    elif rate0 * span > limit:
        samples = _segment_samples(None, rate0, ts, who)
        rule = (f"automatic: the first guess's unstable mode (σ = {rate0:.3g} 1/s) grows "
                f"×{math.exp(rate0 * span):.3g} over the estimation segment")  # fmt: skip
    else:
        samples, rule = n_est, "automatic: the first guess is not unstable enough to need it"
        try:
            fitted = problem.fit(guess, single, who)
        except _Diverged:
            rule = "automatic: the single-shooting simulation diverged"
            samples = _segment_samples(None, rate0, ts, who)
        if fitted is not None:
            rate1 = unstable_rate(fitted["p"][:5])
            if rate1 * span > limit:
                rule = (f"automatic: the single-shooting fit's unstable mode (σ = {rate1:.3g} "
                        f"1/s) grows ×{math.exp(rate1 * span):.3g} over the estimation "
                        "segment")  # fmt: skip
                samples = _segment_samples(None, rate1, ts, who)
                guess, fitted = fitted["p"][:5].copy(), None
    bounds = segment_bounds(n_est, samples)
    multiple = len(bounds) > 2
    if fitted is None:
        try:
            fitted = problem.fit(guess, bounds, who)
        except _Diverged:
            raise ConfigError(
                f"identify: the simulation of the first guess of {who} leaves the "
                "floating-point range; give segment_s (multiple shooting) or a first guess"
            ) from None
    shooting = {
        "shooting": "multiple" if multiple else "single",
        "segment_s": round(samples * ts, 12) if multiple else None,
        "segments": len(bounds) - 1,
        "shooting_rule": rule,
        "segment_starts_s": [float(log.t[k] - log.t[0]) for k in bounds[:-1]],
    }
    return _result(log, n_est, fitted, reported, initial, shooting, who)


def _result(
    log: TrialLog, n_est: int, fitted: dict[str, Any], guess: np.ndarray,
    initial: Vehicle | None, shooting: dict[str, Any], who: str,
) -> Identification:  # fmt: skip
    """The checks, intervals, fits and tests of the fit at its optimum."""
    ts = log.ts
    p, sigma, res, lb = fitted["p"], fitted["sigma"], fitted["res"], fitted["lb"]
    res.sigma = sigma
    r = res(p)
    jac = res.jacobian(p, central=True)
    norms = np.linalg.norm(jac, axis=0)
    names = list(NAMES) + [f"{k}[{s}]" for s in range(1, shooting["segments"])
                           for k in ("z0", "theta0", "q0", "delta_act0")]  # fmt: skip
    if not np.all(norms > 0):
        unused = ", ".join(names[i] for i in np.flatnonzero(norms == 0))
        raise ConfigError(
            f"identify: {who} does not determine the parameters: the Jacobian of the fit is "
            f"rank-deficient (the simulated outputs do not depend on {unused})"
        )
    growth = unstable_rate(p[:5]) * n_est * ts
    hint = (
        f"; the model's unstable mode grows ×{math.exp(growth):.3g} over the estimation "
        "segment: multiple shooting (segment_s) may determine it"
        if shooting["shooting"] == "single" and growth > math.log(GROWTH_LIMIT)
        else ""
    )
    scaled = jac / norms
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if cond > MAX_CONDITION:
        weak = np.argsort(-np.abs(vt[-1]))[:2]
        raise ConfigError(
            f"identify: {who} does not determine the parameters: the Jacobian of the fit is "
            f"rank-deficient (condition number {cond:.3g} > {MAX_CONDITION:g}; the least "
            f"determined direction is mostly {' and '.join(names[i] for i in weak)}); the "
            f"input does not excite the model enough{hint}"
        )
    m, n_par = r.size, p.size
    s2 = float(r @ r) / max(m - n_par, 1)
    k = len(NAMES)
    inv = (vt[:, :k].T / sv**2) @ vt[:, :k]  # the block of NAMES of (JᵀJ)⁻¹
    cov = s2 * inv / np.outer(norms[:k], norms[:k])
    std = np.sqrt(np.diag(cov))
    vague = [i for i in _NONZERO if std[i] > abs(p[i])]
    if vague:
        shown = ", ".join(f"{NAMES[i]} = {p[i]:.3g} ± {std[i]:.3g}" for i in vague)
        raise ConfigError(
            f"identify: {who} does not determine the parameters: the Jacobian of the fit is "
            f"nearly rank-deficient ({shown}: a standard deviation larger than the value); "
            f"the input does not excite the model enough{hint}"
        )

    def estimate(i: int) -> Estimate:
        return Estimate(float(p[i]), float(std[i]),
                        (float(p[i] - _Z95 * std[i]), float(p[i] + _Z95 * std[i])))  # fmt: skip

    multiple = shooting["shooting"] == "multiple"
    validation_starts: list[float] = []
    if multiple:
        y_hat = np.empty_like(log.y)
        y_hat[:n_est] = simulate_segments(p, log.delta_cmd[:n_est], fitted["bounds"], ts)
        if n_est < log.n:
            samples = int(fitted["bounds"][1] - fitted["bounds"][0])
            y_hat[n_est:], vb = _validation(p, sigma, log, n_est, samples)
            validation_starts = [float(log.t[n_est + k] - log.t[0]) for k in vb[:-1]]
    else:
        y_hat = simulate(p[: len(NAMES)], log.delta_cmd, ts)
    fit: dict[str, dict[str, float | None]] = {"estimation_pct": {}, "validation_pct": {}}
    for j, name in enumerate(OUTPUTS):
        fit["estimation_pct"][name] = nrmse_fit(log.y[:n_est, j], y_hat[:n_est, j])
        fit["validation_pct"][name] = (
            nrmse_fit(log.y[n_est:, j], y_hat[n_est:, j]) if n_est < log.n else None
        )
    resid = log.y[:n_est] - y_hat[:n_est]
    mask = res.mask
    lags = max(1, min(MAX_LAG, int(np.count_nonzero(mask, axis=0).min()) // 4))
    whiteness = {name: whiteness_test(resid[:, j], lags=lags) for j, name in enumerate(OUTPUTS)}
    at_bounds = [NAMES[i] for i in range(k) if p[i] <= lb[i] * (1 + 1e-9) + 1e-12]
    vehicle = Vehicle(**{name: float(p[i]) for i, name in enumerate(PARAMETERS)})
    info = FitInfo(
        **shooting,
        validation_segments=len(validation_starts),
        validation_starts_s=validation_starts,
        unstable_rate=unstable_rate(p[:5]),
        weight_iterations=fitted["iterations"],
        function_evaluations=fitted["nfev"],
        cost=0.5 * float(r @ r),
        residuals=m,
        parameters_fitted=n_par,
        s2=s2,
        condition_number=cond,
        at_bounds=at_bounds,
        initial={name: float(guess[i]) for i, name in enumerate(PARAMETERS)},
        initial_from="given" if initial is not None else "equation error",
    )
    return Identification(
        parameters={name: estimate(i) for i, name in enumerate(PARAMETERS)},
        nuisance={name: estimate(5 + i) for i, name in enumerate(NUISANCE)},
        noise_std=(float(sigma[0]), float(sigma[1]), float(sigma[2])),
        fit=fit,
        whiteness=whiteness,
        vehicle=vehicle,
        log=log,
        n_estimation=n_est,
        y_hat=y_hat,
        covariance=cov,
        info=info,
    )
