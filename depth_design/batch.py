"""The closed loop for a batch of runs at once: numpy over the runs, a loop over time.

:func:`simulate_batch` runs B closed loops of :mod:`depth_design.loop` side by
side, each with its own noise seed, gains, command limit, true plant and
filter model, in the same step order (measure, filter update, controller with
anti-windup, plant, filter predict), with the same discretisations, feedback
choices, controller structures (the PID written inline in the step loop; the
cascade and the LQI from :mod:`~depth_design.batchlaws`) and sensor faults.
For the same configuration and the same noise arrays its trajectories equal
:func:`~depth_design.loop.simulate`'s to 1e-9 (tests, and a property test
over random valid configurations). It is the one vectorised engine of the
package: the Monte Carlo campaigns, the report's consistency test and the
tuner's candidates all run through it.

How it is fast:

- the state of all runs is one ``(4, B)`` array, so each step is a handful of
  numpy calls over B-long rows; the plant step is one matrix product
  ``[A_d B_d G_d] @ [x; δ_cmd; w_z]`` and the filter step one product
  ``[I − K_k H, K_k] @ [x̂⁻_k; y_k]``;
- a linear Kalman filter's covariance and gain sequence does not depend on
  the measurements: it is computed once per distinct filter model
  (:class:`FilterGains`, vectorised over the models, cached and shared between
  calls) and stops being recomputed once the Riccati recursion reaches its
  floating-point fixed point;
- the metrics of :func:`depth_design.metrics.metrics_dict` (plus NEES) are
  accumulated block by block of ``block_steps`` steps (running sums, Chan's
  merge of variances, running maxima, first and last crossings for the step
  figures), so memory does not grow with the length of the run unless full
  trajectories are asked for (``keep="trajectories"``). Noise is drawn block
  by block from each run's generator, in the order the reference draws it;
- one helper thread draws the next block's noise and takes the last block's
  metrics while the steps run (numpy releases the GIL in both), in
  submission order, so the numbers are the same with ``threads=False``.

A run's noise is that of :func:`~depth_design.loop.draw_noise` for its seed:
``default_rng(seed)`` gives the ``(n, 3)`` measurement normals, then the
``(n, 4)`` process normals. Process noise with all-zero standard deviations
is not drawn at all (adding ``0·w`` leaves the state as it is, and nothing is
drawn after it).

With sensor faults (``[faults]``, :mod:`depth_design.faults`), or measurement
noise that is not finite, a run's filter skips or rejects updates of its own,
so its covariance no longer follows the shared sequence: the engine then keeps
a covariance stack (``(4, 4, B)``, the runs last) and applies each run's
:class:`~depth_design.faults.FaultPlan` as the reference does (a dropout or a
non-finite reading: prediction only; a stuck sensor repeats its last reading;
spikes added; the NIS gate rejects), with filterpy's update (Joseph form) and
predict written over the stack. The plan (dropouts, and the outliers' signs
as int8) and the filter's status are kept for the whole run, 4 bytes per step
and run (7 with outliers); everything else still streams. The ``faults.*``
counts of :func:`~depth_design.faults.fault_metrics` are in every run's metrics
(zeros, and every step updated, without faults).

Every run's metrics include the windowed NIS test of
:func:`~depth_design.diagnostics.filter_divergence` (``filter.diverging`` and
the fractions of windows above and below their bounds), summed window by
window as the run streams.

Examples
--------
>>> from dataclasses import replace
>>> from depth_design import Config
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, duration=2.0, steps=((0.5, 1.0),),
...                                        disturbance=()))
>>> spec = BatchSpec.from_config(cfg, seeds=[0, 1, 2])
>>> result = simulate_batch(spec)
>>> len(result), result.metrics["tracking.z.rmse"].shape
(3, (3,))
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .batchlaws import make_law
from .config import Config, Vehicle
from .covariance import _joseph_update
from .diagnostics import NIS_CONFIDENCE, _nis_window_edges, _window_verdicts
from .errors import ConfigError
from .faults import FAULT_COUNTS, MISSING, REJECTED, UPDATED, _fault_counts, _fault_draws
from .plant import measurement_matrix
from .scenario import ScenarioSignals, scenario_signals
from .stacked import discretize_stack, vehicle_matrices, vehicle_params

__all__ = [
    "KEEP",
    "BatchResult",
    "BatchSpec",
    "BatchTrajectories",
    "FilterGains",
    "filter_gains",
    "flatten_metrics",
    "metric_names",
    "riccati_step",
    "simulate_batch",
]

#: What :func:`simulate_batch` keeps: streamed metrics only, or every trajectory too.
KEEP = ("metrics", "trajectories")

_ERROR_NAMES = ("tracking.z", "tracking.theta", "tracking.q")
_ESTIMATE_NAMES = ("estimation.z", "estimation.theta", "estimation.q")
_STAT_NAMES = ("mae", "rmse", "bias", "std", "max_abs")
_HEALTH_NAMES = (
    "window_s", "confidence", "windows", "above_fraction", "below_fraction", "longest_above_s",
    "diverging",
)  # fmt: skip
_STEP_NAMES = ("t_step", "size", "band", "rise_time", "settling_time", "overshoot_pct")
_FILTER_BUDGET_BYTES = 64 * 2**20
#: Longest period of a filter's floating-point cycle that is detected and frozen.
_MAX_PERIOD = 8
_CACHE_SIZE = 16


# ---------------------------------------------------------------------------
# the batch description


def _rows(value: Any, width: int, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = np.broadcast_to(arr, (n, arr.size))
    if arr.shape != (n, width):
        raise ConfigError(f"{name} must have shape ({n}, {width}); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite; got a non-finite value")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True)
class BatchSpec:
    """B runs of one scenario: per-run plant, filter model, gains, noise and seed.

    Build it with :meth:`from_config` (one configuration, per-run seeds and
    optional sampled plants or gains) or :meth:`from_configs` (one
    configuration per run). All runs share ``config.scenario``'s time grid,
    reference, disturbance and discretisation, ``config.faults`` (each run
    draws its own faults from its seed) and ``config.controller``'s structure
    and feedback.

    Attributes
    ----------
    config : Config
        The shared scenario and feedback choice (and the nominal design).
    plant : ndarray, shape (B, 5)
        True plant of each run, rows ``[u0, a1, a2, b1, tau_act]``.
    filter_vehicle : ndarray, shape (B, 5)
        The filter's model of each run (its ``a2`` is ``a2_est``).
    gains : ndarray, shape (B, 4)
        ``[kp, ki, kd, u_limit]`` (the limit in radians).
    kalman : ndarray, shape (B, 11)
        ``q_diag`` (4), ``r_diag`` (3), ``p0_diag`` (4).
    x0_est : ndarray, shape (B, 4)
        The filter's prior mean at k = 0.
    noise_std : ndarray, shape (B, 3)
    process_noise_std : ndarray, shape (B, 4)
    seeds : ndarray of int64, shape (B,)
        Seed of each run's ``numpy.random.default_rng``.
    designs : tuple of Config, optional
        Each run's design, for the parameters of a cascade or an LQI
        (``[cascade]``, ``[lqi]``, ``[reference]``); default: ``config`` for every run.
    """

    config: Config
    plant: np.ndarray
    filter_vehicle: np.ndarray
    gains: np.ndarray
    kalman: np.ndarray
    x0_est: np.ndarray
    noise_std: np.ndarray
    process_noise_std: np.ndarray
    seeds: np.ndarray
    designs: tuple[Config, ...] | None = None

    def __post_init__(self) -> None:
        n = int(np.asarray(self.seeds).shape[0]) if np.ndim(self.seeds) == 1 else -1
        if n < 1:
            raise ConfigError(
                f"seeds must be a non-empty 1-d list of integers; got {self.seeds!r}"
            )
        seeds = np.asarray(self.seeds)
        if seeds.dtype.kind not in "iu" or np.any(seeds < 0):
            raise ConfigError("seeds must be integers in the range [0, 2**63 - 1]")
        object.__setattr__(self, "seeds", seeds.astype(np.int64))
        for name, width in (
            ("plant", 5), ("filter_vehicle", 5), ("gains", 4), ("kalman", 11),
            ("x0_est", 4), ("noise_std", 3), ("process_noise_std", 4),
        ):  # fmt: skip
            object.__setattr__(self, name, _rows(getattr(self, name), width, n, name))
        if np.any(self.plant[:, [0, 4]] <= 0) or np.any(self.filter_vehicle[:, [0, 4]] <= 0):
            raise ConfigError("u0 and tau_act must be > 0 in every run")
        if np.any(self.gains[:, 3] <= 0) or np.any(self.kalman <= 0):
            raise ConfigError("u_limit and the kalman diagonals must be > 0 in every run")
        if np.any(self.noise_std < 0) or np.any(self.process_noise_std < 0):
            raise ConfigError("noise standard deviations must be ≥ 0 in every run")
        if self.designs is not None:
            designs = tuple(self.designs)
            if len(designs) != n or not all(isinstance(d, Config) for d in designs):
                raise ConfigError(
                    f"designs must hold one Config per run ({n}); got {designs!r:.80}"
                )
            structure = self.config.controller.structure
            for i, d in enumerate(designs):
                if d.controller.structure != structure:
                    raise ConfigError(
                        f"designs[{i}].controller.structure is {d.controller.structure!r}; the "
                        f"batch's is {structure!r}"
                    )
            object.__setattr__(self, "designs", designs)

    def __len__(self) -> int:
        return int(self.seeds.shape[0])

    @classmethod
    def from_config(
        cls,
        config: Config,
        *,
        seeds: Sequence[int] | np.ndarray | None = None,
        plant: np.ndarray | None = None,
        gains: np.ndarray | None = None,
    ) -> BatchSpec:
        """Runs of ``config`` that differ in seed, true plant and/or gains.

        Parameters
        ----------
        config : Config
            The design; its filter model and filter settings are used by every run.
        seeds : sequence of int, optional
            One seed per run (default: ``[config.sensor.seed]``, or that seed
            repeated to the length of ``plant`` / ``gains``).
        plant : ndarray, shape (B, 5), optional
            Sampled true plants ``[u0, a1, a2, b1, tau_act]``; the filter keeps
            ``config``'s model (a robustness study of the nominal design).
        gains : ndarray, shape (B, 4), optional
            ``[kp, ki, kd, u_limit]`` per run (limit in radians).
        """
        sizes = {len(a) for a in (seeds, plant, gains) if a is not None}
        if len(sizes) > 1:
            raise ConfigError(f"seeds, plant and gains must have the same length; got {sizes}")
        n = sizes.pop() if sizes else 1
        c, k = config.controller, config.kalman
        return cls(
            config=config,
            plant=vehicle_params(config.vehicle) if plant is None else plant,
            filter_vehicle=vehicle_params(config.vehicle, a2=config.a2_est),
            gains=np.array([c.kp, c.ki, c.kd, c.u_limit]) if gains is None else gains,
            kalman=np.array([*k.q_diag, *k.r_diag, *k.p0_diag]),
            x0_est=np.array(k.x0),
            noise_std=np.array(config.sensor.noise_std),
            process_noise_std=np.array(config.scenario.process_noise_std),
            seeds=np.full(n, config.sensor.seed) if seeds is None else np.asarray(seeds),
        )

    @classmethod
    def from_configs(
        cls, configs: Sequence[Config], *, plants: Sequence[Vehicle] | None = None
    ) -> BatchSpec:
        """One run per configuration, each as :func:`~depth_design.loop.simulate` would run it.

        The configurations may differ in anything but the scenario (except
        ``process_noise_std``) and the feedback choice. ``plants`` replaces
        the true plant of each run (``simulate``'s ``plant=`` argument), the
        filter keeping the configuration's model.
        """
        configs = list(configs)
        if not configs:
            raise ConfigError("configs must hold at least one Config; got none")
        base = configs[0]
        for i, cfg in enumerate(configs):
            sc = dataclasses.replace(
                cfg.scenario, process_noise_std=base.scenario.process_noise_std
            )
            if sc != base.scenario:
                raise ConfigError(
                    f"configs[{i}].scenario differs from configs[0].scenario; a batch shares "
                    "one scenario (only process_noise_std may differ)"
                )
            if cfg.faults != base.faults:
                raise ConfigError(
                    f"configs[{i}].faults differs from configs[0].faults; a batch shares one "
                    "[faults] section (each run draws its own faults from its seed)"
                )
            if cfg.controller.structure != base.controller.structure:
                raise ConfigError(
                    f"configs[{i}].controller.structure is {cfg.controller.structure!r}, "
                    f"configs[0]'s is {base.controller.structure!r}; a batch shares one structure"
                )
            if cfg.controller.feedback != base.controller.feedback:
                raise ConfigError(
                    f"configs[{i}].controller.feedback is {cfg.controller.feedback!r}, "
                    f"configs[0]'s is {base.controller.feedback!r}; a batch shares one feedback"
                )
        if plants is not None and len(plants) != len(configs):
            raise ConfigError(
                f"plants must have one Vehicle per config ({len(configs)}); got {len(plants)}"
            )
        vehicles = [c.vehicle for c in configs] if plants is None else list(plants)
        return cls(
            config=base,
            plant=np.array([vehicle_params(v) for v in vehicles]),
            filter_vehicle=np.array([vehicle_params(c.vehicle, a2=c.a2_est) for c in configs]),
            gains=np.array(
                [
                    [c.controller.kp, c.controller.ki, c.controller.kd, c.controller.u_limit]
                    for c in configs
                ]
            ),
            kalman=np.array(
                [[*c.kalman.q_diag, *c.kalman.r_diag, *c.kalman.p0_diag] for c in configs]
            ),
            x0_est=np.array([c.kalman.x0 for c in configs]),
            noise_std=np.array([c.sensor.noise_std for c in configs]),
            process_noise_std=np.array([c.scenario.process_noise_std for c in configs]),
            seeds=np.array([c.sensor.seed for c in configs], dtype=np.int64),
            designs=None if base.controller.structure == "pid" else tuple(configs),
        )

    def subset(self, index: slice | np.ndarray) -> BatchSpec:
        """The runs ``index`` of this batch, as a batch."""
        return BatchSpec(
            config=self.config,
            plant=self.plant[index],
            filter_vehicle=self.filter_vehicle[index],
            gains=self.gains[index],
            kalman=self.kalman[index],
            x0_est=self.x0_est[index],
            noise_std=self.noise_std[index],
            process_noise_std=self.process_noise_std[index],
            seeds=self.seeds[index],
            designs=None
            if self.designs is None
            else tuple(np.asarray(self.designs, dtype=object)[index]),
        )


# ---------------------------------------------------------------------------
# the filter's gain sequence


def riccati_step(
    P: np.ndarray, F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One update + predict of a stack of covariances, as filterpy's ``KalmanFilter`` does.

    ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹``, the Joseph form
    ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``, then ``P⁻ = F P⁺ Fᵀ + Q``.

    Parameters
    ----------
    P : ndarray, shape (M, n, n)
        Prior covariances at step k.
    F : ndarray, shape (M, n, n)
    H : ndarray, shape (m, n)
    Q : ndarray, shape (M, n, n)
    R : ndarray, shape (M, m, m)

    Returns
    -------
    K : (M, n, m)
    S_inv : (M, m, m)
    P_post : (M, n, n)
    P_next : (M, n, n)
        Prior covariances at step k + 1.
    """
    PHT = P @ H.T
    S = H @ PHT + R
    SI = _inv3(S.transpose(1, 2, 0)).transpose(2, 0, 1) if S.shape[-1] == 3 else np.linalg.inv(S)
    K = PHT @ SI
    P_post = _joseph_update(P, K, H, R)
    P_next = F @ P_post @ np.swapaxes(F, -1, -2) + Q
    return K, SI, P_post, P_next


@dataclass(frozen=True)
class _GainBlock:
    """Filter quantities for steps k0 … k1−1, models on the last axis."""

    UK: np.ndarray  # (T, 4, 7, M): [I − K H, K]
    SI: np.ndarray  # (T, 3, 3, M): S⁻¹
    Ppost: np.ndarray  # (T, 4, 4, M): P⁺
    Pdiag: np.ndarray  # (T, 4, M)


def _parts(g: _GainBlock) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return g.UK, g.SI, g.Ppost, g.Pdiag


class FilterGains:
    """The gain and covariance sequence of M filter models over n steps.

    Computed with :func:`riccati_step` vectorised over the models. When the
    whole sequence fits in 64 MB it is computed once and kept (and
    :func:`filter_gains` caches it between calls); otherwise it is computed
    block by block as the simulation advances. Once a model's recursion
    repeats itself exactly — a floating-point fixed point, or a cycle of up to
    eight steps between neighbouring floating-point values — it is no longer
    stepped and its remaining steps copy the repeating ones (``fixed_step``:
    the step from which every model repeats).

    Parameters
    ----------
    models : ndarray, shape (M, 5)
        The filter models' vehicle rows (``a2`` = ``a2_est``).
    kalman : ndarray, shape (M, 11)
        ``q_diag``, ``r_diag``, ``p0_diag`` of each model.
    ts : float
    method : {"euler", "zoh"}
    n : int
        Number of steps.
    """

    def __init__(
        self, models: np.ndarray, kalman: np.ndarray, ts: float, method: str, n: int
    ) -> None:
        self.M = models.shape[0]
        self.n = n
        A, B = vehicle_matrices(models)
        Ad, Bd = discretize_stack(A, B, ts, method)
        self.F = Ad
        self.Bf = Bd[:, :, 0]  # (M, 4): the command's column
        self.H = measurement_matrix()
        self.Q = np.stack([np.diag(r) for r in kalman[:, 0:4]])
        self.R = np.stack([np.diag(r) for r in kalman[:, 4:7]])
        self._P = np.stack([np.diag(r) for r in kalman[:, 7:11]])
        self._k = 0
        L, M = _MAX_PERIOD, self.M
        # the last L steps of every model (by step mod L): priors, and what the engine reads
        self._P_ring = np.full((L, M, 4, 4), np.nan)
        self._ring = _GainBlock(
            np.empty((L, 4, 7, M)), np.empty((L, 3, 3, M)), np.empty((L, 4, 4, M)),
            np.empty((L, 4, M)),
        )  # fmt: skip
        self._period = np.zeros(M, dtype=np.int64)  # 0 while a model does not repeat
        self.fixed_step: int | None = None
        self._full: _GainBlock | None = None
        if self.M * n * 57 * 8 <= _FILTER_BUDGET_BYTES:
            self._full = self._advance(n)

    def _advance(self, T: int) -> _GainBlock:
        """Steps ``_k … _k+T−1`` of the recursion."""
        M, L = self.M, _MAX_PERIOD
        blk = _GainBlock(
            np.empty((T, 4, 7, M)), np.empty((T, 3, 3, M)), np.empty((T, 4, 4, M)),
            np.empty((T, 4, M)),
        )  # fmt: skip
        out, ring = _parts(blk), _parts(self._ring)
        for j in range(T):
            k = self._k
            if self.fixed_step is not None:  # every model repeats: the rest of the block at once
                self._repeat(out, j, T)
                break
            act = np.flatnonzero(self._period == 0)
            done = np.flatnonzero(self._period > 0)
            if done.size:  # repeating models: step k is step k − period
                back = (k - self._period[done]) % L
                for mine, kept in zip(out, ring, strict=True):
                    got = kept[back, ..., done]  # the runs first: (D, ...)
                    mine[j][..., done] = got.transpose(*range(1, got.ndim), 0)
            if act.size:
                P = self._P[act]
                K, S_inv, P_post, P_next = riccati_step(
                    P, self.F[act], self.H, self.Q[act], self.R[act]
                )
                UK, SI, Ppost, Pdiag = out
                UK[j][:, :4, act] = (np.eye(4) - K @ self.H).transpose(1, 2, 0)
                UK[j][:, 4:, act] = K.transpose(1, 2, 0)
                SI[j][..., act] = S_inv.transpose(1, 2, 0)
                Ppost[j][..., act] = P_post.transpose(1, 2, 0)
                Pdiag[j][:, act] = np.diagonal(P_post, axis1=1, axis2=2).T
                self._P_ring[k % L, act] = P
                # P_{k+1} equal to P_{k+1−p}: the model repeats with period p from here on
                for p in range(1, min(L, k + 1) + 1):
                    new = (self._period[act] == 0) & np.all(
                        P_next == self._P_ring[(k + 1 - p) % L, act], axis=(1, 2)
                    )
                    self._period[act[new]] = p
                self._P[act] = P_next
                if np.all(self._period > 0):
                    self.fixed_step = k + 1
            for mine, kept in zip(out, ring, strict=True):
                kept[k % L] = mine[j]
            self._k += 1
        return blk

    def _repeat(self, out: tuple[np.ndarray, ...], j: int, T: int) -> None:
        """Steps ``j … T−1`` of the block when every model repeats: copies of their cycles."""
        L, k, R = _MAX_PERIOD, self._k, T - j
        for p in np.unique(self._period):
            models = np.flatnonzero(self._period == p)
            slots = (k - p + np.arange(R) % p) % L  # step s is step k − p + (s − k) mod p
            for mine, kept in zip(out, _parts(self._ring), strict=True):
                got = kept[slots][..., models]
                mine[j:T][..., models] = got
        for i in range(max(j, T - L), T):  # the ring holds the last L steps again
            for mine, kept in zip(out, _parts(self._ring), strict=True):
                kept[(k + i - j) % L] = mine[i]
        self._k += R

    def block(self, k0: int, k1: int) -> _GainBlock:
        """The quantities for steps ``k0 … k1−1`` (blocks must be asked for in order)."""
        if self._full is not None:
            f = self._full
            return _GainBlock(f.UK[k0:k1], f.SI[k0:k1], f.Ppost[k0:k1], f.Pdiag[k0:k1])
        if k0 != self._k:
            raise ConfigError(f"filter blocks must be asked for in order; got k0 = {k0}")
        return self._advance(k1 - k0)

    def settled_step(self, rtol: float = 1e-2) -> int:
        """First step from which every model's posterior variances stay within ``rtol``
        of their final values (the end of the filter's start-up transient)."""
        if self._full is None:
            return 0 if self.fixed_step is None else self.fixed_step
        d = self._full.Pdiag  # (n, 4, M)
        final = d[-1]
        off = np.any(np.abs(d - final) > rtol * np.abs(final), axis=(1, 2))
        idx = np.flatnonzero(off)
        return int(idx[-1] + 1) if idx.size else 0


_gain_cache: dict[tuple[Any, ...], FilterGains] = {}
_gain_lock = threading.Lock()  # Dask may run two chunks in threads of one process


def filter_gains(
    models: np.ndarray, kalman: np.ndarray, ts: float, method: str, n: int
) -> FilterGains:
    """A :class:`FilterGains`, from a small cache when the same models were seen before."""
    key = (models.tobytes(), kalman.tobytes(), models.shape, float(ts), method, int(n))
    with _gain_lock:
        hit = _gain_cache.get(key)
    if hit is not None:
        return hit
    gains = FilterGains(models, kalman, ts, method, n)
    if gains._full is not None:  # a kept sequence is read only from here on
        with _gain_lock:
            while len(_gain_cache) >= _CACHE_SIZE:
                _gain_cache.pop(next(iter(_gain_cache)))
            _gain_cache[key] = gains
    return gains


# ---------------------------------------------------------------------------
# noise


class _Noise:
    """The noise of each run, block by block, in the order the reference draws it."""

    def __init__(
        self,
        spec: BatchSpec,
        n: int,
        noise: np.ndarray | None,
        process_noise: np.ndarray | None,
    ) -> None:
        B = len(spec)
        self.B, self.n = B, n
        self.v_std = spec.noise_std.T.copy()  # (3, B)
        self.w_std = spec.process_noise_std.T.copy()  # (4, B)
        self.has_w = process_noise is not None or bool(np.any(self.w_std > 0))
        self.given_v = None if noise is None else _check_batch_noise(noise, B, n, 3, "noise")
        self.given_w = (
            None
            if process_noise is None
            else _check_batch_noise(process_noise, B, n, 4, "process_noise")
        )
        self.gen_v: list[np.random.Generator] = []
        self.gen_w: list[np.random.Generator] = []
        if self.given_v is None:
            self.gen_v = [np.random.default_rng(int(s)) for s in spec.seeds]
        if self.has_w and self.given_w is None:
            # the process normals follow the run's n×3 measurement normals
            self.gen_w = [np.random.default_rng(int(s)) for s in spec.seeds]
            for g in self.gen_w:
                left = 3 * n
                while left:
                    take = min(left, 2**20)
                    g.standard_normal(take)
                    left -= take

    def block(self, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray | None]:
        """``V`` (T, 3, B) and ``W`` (T, 4, B) (None without process noise)."""
        T = k1 - k0
        if self.given_v is not None:
            V = np.ascontiguousarray(self.given_v[:, k0:k1, :].transpose(1, 2, 0))
        else:
            raw = np.empty((self.B, T, 3))
            for b, g in enumerate(self.gen_v):
                g.standard_normal(out=raw[b])
            V = np.empty((T, 3, self.B))
            np.multiply(raw.transpose(1, 2, 0), self.v_std, out=V)
        if not self.has_w:
            return V, None
        if self.given_w is not None:
            W = np.ascontiguousarray(self.given_w[:, k0:k1, :].transpose(1, 2, 0))
        else:
            raw = np.empty((self.B, T, 4))
            for b, g in enumerate(self.gen_w):
                g.standard_normal(out=raw[b])
            W = np.empty((T, 4, self.B))
            np.multiply(raw.transpose(1, 2, 0), self.w_std, out=W)
        return V, W


def _check_batch_noise(arr: Any, B: int, n: int, width: int, name: str) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.shape != (B, n, width):
        raise ConfigError(f"{name} must be an array of shape ({B}, {n}, {width}); got {a.shape}")
    if name == "process_noise" and not np.all(np.isfinite(a)):
        # measurement noise may be non-finite (a missing reading); the plant's may not
        raise ConfigError("process_noise must be finite; got a non-finite value")
    return a


# ---------------------------------------------------------------------------
# streamed metrics


def metric_names(signals: ScenarioSignals) -> list[str]:
    """The dotted metric names of a scenario, in the order of ``metrics.json``.

    ``tracking.{z,theta,q}.{mae,rmse,bias,std,max_abs}``, the same for
    ``estimation``, ``control.*``, ``filter.mean_nis``, ``filter.nis_dof``,
    ``filter.mean_nees``, ``filter.nees_dof``, the windowed NIS test
    ``filter.{window_s,confidence,windows,above_fraction,below_fraction,
    longest_above_s,diverging}``, the fault counts ``faults.*`` of
    :data:`~depth_design.faults.FAULT_COUNTS`, and ``steps.{i}.*`` for each
    reference step with a response window.
    """
    names = [f"{g}.{s}" for g in (*_ERROR_NAMES, *_ESTIMATE_NAMES) for s in _STAT_NAMES]
    names += [
        "control.saturated_fraction", "control.longest_saturation_s",
        "control.max_abs_delta_cmd", "control.u_limit",
        "filter.mean_nis", "filter.nis_dof", "filter.mean_nees", "filter.nees_dof",
        *(f"filter.{key}" for key in _HEALTH_NAMES),
        *(f"faults.{key}" for key in FAULT_COUNTS),
    ]  # fmt: skip
    for j in range(len(_step_windows(signals))):
        names += [f"steps.{j}.{s}" for s in _STEP_NAMES]
    return names


def flatten_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """``metrics_dict`` output as dotted names → floats.

    Nested tables join their keys with dots, list items add their index;
    ``None`` becomes NaN, booleans 0/1; text values are left out.

    Examples
    --------
    >>> flatten_metrics({"a": {"b": 1, "c": None}, "steps": [{"t": 2.0}], "s": "x"})
    {'a.b': 1.0, 'a.c': nan, 'steps.0.t': 2.0}
    """
    out: dict[str, float] = {}
    for key, value in metrics.items():
        _flatten_into(out, f"{prefix}{key}", value)
    return out


def _flatten_into(out: dict[str, float], name: str, value: Any) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten_into(out, f"{name}.{key}", item)
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            _flatten_into(out, f"{name}.{i}", item)
    elif value is None:
        out[name] = math.nan
    elif isinstance(value, bool | int | float | np.number):
        out[name] = float(value)


@dataclass(frozen=True)
class _Window:
    k0: int
    k1: int
    before: float
    level: float
    size: float
    band: float
    tt: np.ndarray  # t[k0:k1] - t[k0]
    t_step: float


def _step_windows(signals: ScenarioSignals, band_fraction: float | None = None) -> list[_Window]:
    """The response windows of :func:`depth_design.metrics.step_figures`, with its skips."""
    from .metrics import SETTLING_BAND_FRACTION

    frac = SETTLING_BAND_FRACTION if band_fraction is None else band_fraction
    t, zb = signals.t, signals.z_base
    out = []
    bounds = [*signals.step_indices, len(t)]
    for i, k0 in enumerate(signals.step_indices):
        k1 = bounds[i + 1]
        if k1 <= k0:
            continue
        before = float(zb[k0 - 1]) if k0 > 0 else 0.0
        level = float(zb[k0])
        size = float(level - before)
        if size == 0.0:
            continue
        out.append(
            _Window(k0, k1, before, level, size, frac * abs(size), t[k0:k1] - t[k0], float(t[k0]))
        )
    return out


class _Accumulator:
    """Running per-run sums of the metrics, fed block by block."""

    def __init__(
        self, B: int, n: int, signals: ScenarioSignals, tail_start: int, ts: float
    ) -> None:
        self.B, self.n = B, n
        self.count = 0
        self.nis_count = np.zeros(B)
        # the windowed NIS test of diagnostics.filter_divergence, summed as the run streams
        m, self.win_edges = _nis_window_edges(n, ts)
        self.window_s = m * ts
        n_win = self.win_edges.size - 1
        self.win_total = np.zeros((n_win, B))
        self.win_count = np.zeros((n_win, B), dtype=np.int64)
        self.win_gated = np.zeros((n_win, B), dtype=np.int64)
        self.sum = np.zeros((6, B))
        self.sumabs = np.zeros((6, B))
        self.mean = np.zeros((6, B))
        self.m2 = np.zeros((6, B))
        self.maxabs = np.zeros((6, B))
        self.sat_count = np.zeros(B)
        self.sat_run = np.zeros(B, dtype=np.int64)
        self.sat_best = np.zeros(B, dtype=np.int64)
        self.max_cmd = np.zeros(B)
        self.nis_sum = np.zeros(B)
        self.nees_sum = np.zeros(B)
        self.nis_step = np.zeros(n)
        self.nees_step = np.zeros(n)
        self.tail_start = tail_start
        self.tail_max = np.zeros(B)
        self.windows = _step_windows(signals)
        nw = len(self.windows)
        self.first10 = np.full((nw, B), -1, dtype=np.int64)
        self.first90 = np.full((nw, B), -1, dtype=np.int64)
        self.last_out = np.full((nw, B), -1, dtype=np.int64)
        self.max_exc = np.full((nw, B), -np.inf)
        self.progress0 = np.full((nw, B), np.nan)
        self._E = np.empty((0, 6, B))
        self._absE = np.empty((0, 6, B))

    def add(
        self,
        k0: int,
        zref: np.ndarray,
        X: np.ndarray,
        XH: np.ndarray,
        D: np.ndarray,
        SAT: np.ndarray,
        nis: np.ndarray,
        nees: np.ndarray,
        status: np.ndarray | None = None,
    ) -> None:
        """Steps ``k0 … k0+T−1``: X, XH (T, 4, B), D, SAT, nis, nees (T, B), zref (T,).

        ``status`` (T, B): the filter's UPDATED / MISSING / REJECTED of each step
        (None: every step updated). The NIS sums take the measurements used.
        """
        T = X.shape[0]
        if self._E.shape[0] < T:
            self._E = np.empty((T, 6, self.B))
            self._absE = np.empty((T, 6, self.B))
        E, absE = self._E[:T], self._absE[:T]
        np.subtract(zref[:, None], X[:, 0], out=E[:, 0])
        np.negative(X[:, 1:3], out=E[:, 1:3])
        np.subtract(X[:, :3], XH[:, :3], out=E[:, 3:6])
        np.abs(E, out=absE)
        sum_b = E.sum(axis=0)
        self.sum += sum_b
        self.sumabs += absE.sum(axis=0)
        np.maximum(self.maxabs, absE.max(axis=0), out=self.maxabs)
        # Chan et al.'s merge of (count, mean, M2), two-pass within the block
        mean_b = sum_b / T
        E -= mean_b
        m2_b = np.einsum("tib,tib->ib", E, E)
        n_a, n_ab = self.count, self.count + T
        delta = mean_b - self.mean
        self.mean += delta * (T / n_ab)
        self.m2 += m2_b + delta**2 * (n_a * T / n_ab)
        self.count = n_ab
        # saturation: count, longest run (carried across blocks), largest command
        self.sat_count += SAT.sum(axis=0)
        idx = np.arange(T)[:, None]
        last_free = np.maximum.accumulate(np.where(SAT, -1 - self.sat_run[None, :], idx), axis=0)
        run = idx - last_free
        np.maximum(self.sat_best, run.max(axis=0), out=self.sat_best)
        self.sat_run = run[-1].copy()
        np.maximum(self.max_cmd, np.abs(D).max(axis=0), out=self.max_cmd)
        if status is None:
            nis_used = nis
            self.nis_count += T
            used_count = None  # every step used: a window's count is its length
            gated = None
        else:
            used = status == UPDATED
            nis_used = np.where(used, nis, 0.0)
            self.nis_count += used.sum(axis=0)
            used_count = used.astype(np.int64)
            gated = (status == REJECTED).astype(np.int64)
        self.nis_sum += nis_used.sum(axis=0)
        self.nees_sum += nees.sum(axis=0)
        self.nis_step[k0 : k0 + T] = nis_used.sum(axis=1)
        edges = self.win_edges
        w0 = int(np.searchsorted(edges, k0, side="right")) - 1
        while w0 < edges.size - 1 and edges[w0] < k0 + T:
            a, b = max(int(edges[w0]), k0) - k0, min(int(edges[w0 + 1]), k0 + T) - k0
            self.win_total[w0] += nis_used[a:b].sum(axis=0)
            self.win_count[w0] += b - a if used_count is None else used_count[a:b].sum(axis=0)
            if gated is not None:
                self.win_gated[w0] += gated[a:b].sum(axis=0)
            w0 += 1
        self.nees_step[k0 : k0 + T] = nees.sum(axis=1)
        j0 = max(self.tail_start - k0, 0)
        if j0 < T:
            np.maximum(self.tail_max, absE[j0:, 0].max(axis=0), out=self.tail_max)
        for w_i, w in enumerate(self.windows):
            a, b = max(w.k0, k0), min(w.k1, k0 + T)
            if a >= b:
                continue
            zz = X[a - k0 : b - k0, 0]
            off = a - w.k0  # index of this slice's first sample inside the window
            progress = (zz - w.before) / w.size
            if a == w.k0:
                self.progress0[w_i] = progress[0]
            for hits, first in ((progress >= 0.1, self.first10), (progress >= 0.9, self.first90)):
                any_hit = hits.any(axis=0)
                new = any_hit & (first[w_i] < 0)
                first[w_i] = np.where(new, off + np.argmax(hits, axis=0), first[w_i])
            outside = np.abs(zref[a - k0 : b - k0, None] - zz) > w.band
            any_out = outside.any(axis=0)
            last = off + (b - a - 1) - np.argmax(outside[::-1], axis=0)
            self.last_out[w_i] = np.where(any_out, last, self.last_out[w_i])
            exc = ((zz - w.level) * np.sign(w.size)).max(axis=0)
            np.maximum(self.max_exc[w_i], exc, out=self.max_exc[w_i])

    def result(self, spec: BatchSpec, ts: float) -> dict[str, np.ndarray]:
        n = self.count
        out: dict[str, np.ndarray] = {}
        for i, group in enumerate((*_ERROR_NAMES, *_ESTIMATE_NAMES)):
            out[f"{group}.mae"] = self.sumabs[i] / n
            # mean(e²) = var + mean², both terms ≥ 0: no cancellation
            out[f"{group}.rmse"] = np.sqrt(self.m2[i] / n + self.mean[i] ** 2)
            out[f"{group}.bias"] = self.sum[i] / n
            out[f"{group}.std"] = np.sqrt(self.m2[i] / n)
            out[f"{group}.max_abs"] = self.maxabs[i].copy()
        B = self.B
        out["control.saturated_fraction"] = self.sat_count / n
        out["control.longest_saturation_s"] = self.sat_best * ts
        out["control.max_abs_delta_cmd"] = self.max_cmd.copy()
        out["control.u_limit"] = spec.gains[:, 3].copy()
        with np.errstate(invalid="ignore", divide="ignore"):  # no measurement used: NaN
            out["filter.mean_nis"] = np.where(
                self.nis_count > 0, self.nis_sum / self.nis_count, np.nan
            )
        out["filter.nis_dof"] = np.full(B, 3.0)
        out["filter.mean_nees"] = self.nees_sum / n
        out["filter.nees_dof"] = np.full(B, 4.0)
        health = _window_verdicts(
            self.win_total, self.win_count, self.win_gated, self.window_s, NIS_CONFIDENCE
        )
        out["filter.window_s"] = np.full(B, self.window_s)
        out["filter.confidence"] = np.full(B, NIS_CONFIDENCE)
        for key in _HEALTH_NAMES[2:]:
            out[f"filter.{key}"] = health[key].astype(float)
        for j, w in enumerate(self.windows):
            f10, f90 = self.first10[j], self.first90[j]
            defined = (f10 >= 0) & (f90 >= 0) & (self.progress0[j] < 0.1)
            rise = np.where(defined, w.tt[np.maximum(f90, 0)] - w.tt[np.maximum(f10, 0)], np.nan)
            last = self.last_out[j]
            after = np.minimum(last + 1, w.tt.size - 1)
            settling = np.where(
                last < 0, 0.0, np.where(last == w.tt.size - 1, np.nan, w.tt[after])
            )
            overshoot = np.maximum(0.0, self.max_exc[j]) / abs(w.size) * 100
            out[f"steps.{j}.t_step"] = np.full(B, w.t_step)
            out[f"steps.{j}.size"] = np.full(B, w.size)
            out[f"steps.{j}.band"] = np.full(B, w.band)
            out[f"steps.{j}.rise_time"] = rise
            out[f"steps.{j}.settling_time"] = settling
            out[f"steps.{j}.overshoot_pct"] = overshoot
        return out


# ---------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class BatchTrajectories:
    """Every sample of every run, leading axis the run, named as in ``SimulationResult``.

    Attributes
    ----------
    x, x_hat, P_diag : ndarray, shape (B, n, 4)
    y, innovation : ndarray, shape (B, n, 3)
    nis, nees, delta_cmd, u_unsat : ndarray, shape (B, n)
    saturated : ndarray of bool, shape (B, n)
    status : ndarray of int8, shape (B, n)
        The filter's status at each step (:data:`~depth_design.faults.UPDATED`,
        ``MISSING`` or ``REJECTED``), as in ``SimulationResult.fault_log.status``.
    """

    x: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    P_diag: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    nees: np.ndarray
    delta_cmd: np.ndarray
    u_unsat: np.ndarray
    saturated: np.ndarray
    status: np.ndarray


@dataclass(frozen=True)
class BatchResult:
    """B closed-loop runs: their metrics, ensemble NEES/NIS per step, and optional trajectories.

    Attributes
    ----------
    spec : BatchSpec
        What was run.
    signals : ScenarioSignals
        The shared time grid, reference and disturbance.
    metrics : dict of str to ndarray, shape (B,)
        Per-run metrics by the dotted names of :func:`metric_names` (NaN where
        ``metrics.json`` has ``null``).
    nees_step_sum, nis_step_sum : ndarray, shape (n,)
        Sum over the runs of each step's NEES ``eᵀP⁻¹e`` (``e = x − x̂``,
        posterior) and NIS ``rᵀS⁻¹r``.
    tail_max_error : ndarray, shape (B,)
        Largest ``|z_ref − z|`` over the last quarter of the run [m].
    depth_samples : ndarray, shape (B, m) or None
        True depth every ``sample_every`` steps (for fans of responses).
    sample_index : ndarray of int, shape (m,)
        The steps of ``depth_samples``.
    filter_settled_step : int
        First step after the filter's start-up transient (:meth:`FilterGains.settled_step`).
    trajectories : BatchTrajectories or None
        With ``keep="trajectories"``.
    diverged : ndarray of bool, shape (B,)
        Runs whose state left the floating-point range (their metrics are NaN or
        inf; the reference loop raises ``SimulationDivergedError`` for them).
    """

    spec: BatchSpec
    signals: ScenarioSignals
    metrics: dict[str, np.ndarray]
    nees_step_sum: np.ndarray
    nis_step_sum: np.ndarray
    tail_max_error: np.ndarray
    depth_samples: np.ndarray | None = None
    sample_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    filter_settled_step: int = 0
    trajectories: BatchTrajectories | None = None
    diverged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return len(self.spec)

    def run_metrics(self, i: int) -> dict[str, float]:
        """Run ``i``'s metrics, dotted name → float."""
        return {k: float(v[i]) for k, v in self.metrics.items()}

    def to_dict(self) -> dict[str, Any]:
        """Per-run metrics as lists (NaN as None), with the runs' seeds."""
        return {
            "n_runs": len(self),
            "seeds": [int(s) for s in self.spec.seeds],
            "metrics": {
                k: [None if not math.isfinite(x) else float(x) for x in v]
                for k, v in self.metrics.items()
            },
        }

    def plot(self) -> Figure:
        """The depth of every run against the reference (needs trajectories or samples)."""
        fig = Figure(figsize=(9, 3.6), layout="constrained")
        ax = fig.subplots()
        t = self.signals.t
        if self.trajectories is not None:
            tz, z = t, self.trajectories.x[:, :, 0]
        elif self.depth_samples is not None:
            tz, z = t[self.sample_index], self.depth_samples
        else:
            raise ConfigError(
                "plot needs trajectories or depth samples; run with keep= or sample_every="
            )
        for row in z:
            ax.plot(tz, row, color="C0", lw=0.5, alpha=max(0.05, 1.0 / math.sqrt(len(z))))
        ax.plot(t, self.signals.z_ref, "k--", lw=1.0, label="z reference")
        ax.set(xlabel="time [s]", ylabel="z [m]", title=f"Depth of {len(z)} runs")
        ax.invert_yaxis()
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
        return fig


# ---------------------------------------------------------------------------
# the engine


class _Buffers:
    """One block of the loop's arrays, runs along the last axis, and each step's views."""

    def __init__(self, T: int, B: int, feedback: str, faulty: bool = False) -> None:
        self.Xa = np.zeros((T + 1, 6, B))  # x_k, delta_cmd_k, w_z,k
        self.XY = np.zeros((T + 1, 7, B))  # prior x̂⁻_k, y_k
        self.XHd = np.zeros((T, 5, B))  # posterior x̂_k, delta_cmd_k
        self.U = np.zeros((T, B))  # command before saturation
        self.SAT = np.zeros((T, B), dtype=bool)
        # with faults: each run's NIS, posterior covariance, and the depth measurement
        # fed back (the last finite one while y_k is missing)
        self.NIS = np.zeros((T, B)) if faulty else None
        self.PP = np.zeros((T, 4, 4, B)) if faulty else None
        Xa, XY, XHd = self.Xa, self.XY, self.XHd
        # without faults the measurement fed back is y_k itself
        self.YF = np.zeros((T, 3, B)) if faulty else XY[:, 4:]
        # the fed-back signals: z, theta, q (and delta_act for the LQI), runs last
        fbs = {"estimate": XHd[:, :4], "measurement": self.YF, "truth": Xa[:, :4]}[feedback]
        # views made once: building them each step costs as much as some of the steps' arithmetic
        self.views = [
            (Xa[j], Xa[j, :3], Xa[j, 4], XY[j], XY[j, 4:], XHd[j], XHd[j, :4], fbs[j, 0],
             fbs[j], Xa[j + 1, :4], XY[j + 1, :4], self.U[j], self.SAT[j])
            for j in range(T)
        ]  # fmt: skip


def _inv3(S: np.ndarray) -> np.ndarray:
    """Inverses of ``(3, 3, B)`` matrices (runs last), by the adjugate over the run axis.

    Written out because :func:`numpy.linalg.inv` calls LAPACK once per 3×3
    matrix (about 1.1 ms for 1,000 of them, most of a faulty step); these
    products over B-long rows take a thirtieth of that. The innovation
    covariances ``S = C P Cᵀ + R`` it inverts are positive definite.
    """
    (a, b, c), (d, e, f), (g, h, i) = S
    co = np.array(
        [
            [e * i - f * h, c * h - b * i, b * f - c * e],
            [f * g - d * i, a * i - c * g, c * d - a * f],
            [d * h - e * g, b * g - a * h, a * e - b * d],
        ]
    )
    return co / (a * co[0, 0] + b * co[1, 0] + c * co[2, 0])


def _nees4(P: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``eᵀ P⁻¹ e`` for ``P`` ``(..., 4, 4, B)`` and ``e`` ``(..., 4, B)``, by Cholesky.

    Written out over the leading and run axes for the reason of :func:`_inv3`:
    ``P = L Lᵀ``, ``L w = e``, ``eᵀ P⁻¹ e = wᵀ w``.
    """
    L = np.zeros_like(P)
    for j in range(4):
        d = P[..., j, j, :] - np.sum(L[..., j, :j, :] ** 2, axis=-2)
        L[..., j, j, :] = np.sqrt(d)
        for r in range(j + 1, 4):
            off = np.sum(L[..., r, :j, :] * L[..., j, :j, :], axis=-2)
            L[..., r, j, :] = (P[..., r, j, :] - off) / L[..., j, j, :]
    w = np.zeros_like(e)
    for r in range(4):
        off = np.sum(L[..., r, :r, :] * w[..., :r, :], axis=-2)
        w[..., r, :] = (e[..., r, :] - off) / L[..., r, r, :]
    return np.sum(w**2, axis=-2)


class _FaultFilter:
    """Steps 1, 2 and 5 of the loop under sensor faults: each run's plan and covariance.

    The reference's :meth:`~depth_design.faults.FaultPlan.measure` and
    :func:`~depth_design.faults.update_filter` for B runs: each run's plan
    comes from :func:`~depth_design.faults.fault_draws` and its seed, and its
    covariance, ``(4, 4, B)`` with the runs last, is stepped with filterpy's
    arithmetic: update in Joseph form when the reading is finite and passes the
    gate, then predict. ``C = [I 0]`` (eq. 6), and ``Q``, ``R`` are diagonal
    (the ``[kalman]`` diagonals).
    """

    def __init__(self, spec: BatchSpec, n: int, F: np.ndarray, H: np.ndarray) -> None:
        if not np.array_equal(H, np.eye(3, 4)):
            raise ConfigError("the batch engine's fault path needs C = [I 0] (eq. 6)")
        cfg = spec.config
        f, ts, B = cfg.faults, cfg.scenario.ts, len(spec)
        draws = [_fault_draws(f, n, ts, int(seed)) for seed in spec.seeds]
        self.dropout = np.stack([d[0] for d in draws], axis=1)  # (n, B)
        self.stuck = draws[0][1]  # (n,): the windows are the same for every run
        size = np.asarray(f.outlier_size, dtype=float)
        self.spiked = np.zeros((n, B), dtype=bool)
        self.signs: np.ndarray | None = None
        if f.outlier_rate > 0 and np.any(size):
            self.signs = np.stack([d[2] for d in draws], axis=2)  # (n, 3, B) int8
            self.spiked = np.any((self.signs != 0) & (size != 0)[None, :, None], axis=1)
        self.size = size[:, None]
        self.gate = f.nis_gate
        self.max_rejections = f.gate_max_rejections
        self.rejections = np.zeros(B, dtype=np.int64)  # consecutive, by the gate
        self.reacquired = np.zeros((n, B), dtype=bool)
        self.status = np.zeros((n, B), dtype=np.int8)
        self.nonfinite = np.zeros((n, B), dtype=bool)
        self.last = np.zeros((3, B))  # last finite measurement delivered
        self.has_last = np.zeros(B, dtype=bool)
        self.held = spec.x0_est.T[:3].copy()  # fed back before the first measurement
        k = spec.kalman
        self.q = np.ascontiguousarray(k[:, 0:4].T)  # (4, B)
        self.r = np.ascontiguousarray(k[:, 4:7].T)  # (3, B)
        self.P = np.zeros((4, 4, B))
        self.P[range(4), range(4)] = k[:, 7:11].T
        self.F = F  # (4, 4) shared, or (4, 4, B)
        self._I_KH = np.zeros((4, 4, B))
        self._I_KH[3, 3] = 1.0

    def update(
        self,
        k: int,
        y: np.ndarray,
        prior: np.ndarray,
        post: np.ndarray,
        nis_out: np.ndarray,
        P_out: np.ndarray,
        y_fed: np.ndarray,
    ) -> None:
        """Turn the healthy reading ``y`` (3, B) into step k's measurement, in place, and
        update the filters from ``prior`` (4, B) into ``post``; NIS and posterior covariance
        into ``nis_out`` (B,) and ``P_out`` (4, 4, B), the fed-back measurement into
        ``y_fed`` (3, B: the last finite one while y_k is missing)."""
        if self.signs is not None:
            y += self.signs[k] * self.size
        if self.stuck[k]:
            np.copyto(y, self.last, where=self.has_last)
        drop = self.dropout[k]
        y[:, drop] = np.nan
        finite = np.isfinite(y).all(axis=0)
        self.nonfinite[k] = ~finite & ~drop
        np.copyto(self.last, y, where=finite)
        self.has_last |= finite
        np.copyto(self.held, y, where=finite)
        y_fed[:] = self.held
        P = self.P
        S = P[:3, :3].copy()
        S[range(3), range(3)] += self.r
        S_inv = _inv3(S)
        r = y - prior[:3]
        nis = np.einsum("ib,ijb,jb->b", r, S_inv, r)
        nis[~finite] = np.nan
        rejected = np.zeros_like(finite)
        if self.gate is not None:
            over = finite & ~(nis <= self.gate)
            if self.max_rejections is not None:  # the gate gives way after so many in a row
                give_way = over & (self.rejections >= self.max_rejections)
                self.reacquired[k] = give_way
                over &= ~give_way
            rejected = over
        used = finite & ~rejected
        self.rejections = np.where(
            rejected, self.rejections + 1, np.where(used, 0, self.rejections)
        )
        K = np.einsum("imb,mjb->ijb", P[:, :3], S_inv)
        K[:, :, ~used] = 0.0  # prediction only: the Joseph form leaves P as it is
        np.add(prior, np.einsum("ijb,jb->ib", K, np.where(used, r, 0.0)), out=post)
        # Joseph form (I − K C) P (I − K C)ᵀ + K R Kᵀ, C = [I 0], R diagonal
        I_KH = self._I_KH
        np.subtract(np.eye(4, 3)[:, :, None], K, out=I_KH[:, :3])
        A = np.einsum("ikb,klb->ilb", I_KH, P)
        np.einsum("ilb,jlb->ijb", A, I_KH, out=P_out)
        P_out += np.einsum("imb,mb,jmb->ijb", K, self.r, K)
        nis_out[:] = nis
        self.status[k] = np.where(~finite, MISSING, np.where(rejected, REJECTED, UPDATED))

    def predict(self, P_post: np.ndarray) -> None:
        """``P⁻ = F P⁺ Fᵀ + Q`` (filterpy's predict), Q diagonal."""
        F = self.F
        if F.ndim == 2:  # one model: two BLAS products over all runs at once
            FP = (F @ P_post.reshape(4, -1)).reshape(P_post.shape)
            P = np.tensordot(F, FP, axes=([1], [1])).transpose(1, 0, 2)
        else:
            P = np.einsum("ilb,jlb->ijb", np.einsum("ikb,klb->ilb", F, P_post), F)
        P = np.ascontiguousarray(P)
        P[range(4), range(4)] += self.q
        self.P = P

    def counts(self, ts: float) -> dict[str, np.ndarray]:
        """The ``faults.*`` counts of every run."""
        return _fault_counts(
            self.dropout, self.stuck, self.spiked, self.status, self.nonfinite, ts, self.reacquired
        )


class _Inline:
    """An executor that runs each task at once, in the calling thread."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        fut: Future[Any] = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # handed to .result(), as a thread pool would
            fut.set_exception(exc)
        return fut


def _executor(threads: bool) -> ThreadPoolExecutor | _Inline:
    return ThreadPoolExecutor(max_workers=1) if threads else _Inline()


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    uniq, inverse = np.unique(a, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1)


def simulate_batch(
    batch: BatchSpec | Sequence[Config],
    *,
    noise: np.ndarray | None = None,
    process_noise: np.ndarray | None = None,
    keep: str = "metrics",
    sample_every: int | None = None,
    block_steps: int = 128,
    max_runs: int = 1000,
    threads: bool = True,
) -> BatchResult:
    """Run a batch of closed loops.

    Parameters
    ----------
    batch : BatchSpec or sequence of Config
        The runs (a list of configurations goes through :meth:`BatchSpec.from_configs`).
    noise : ndarray, shape (B, n_steps, 3), optional
        Measurement noise of every run instead of drawing it from the seeds.
    process_noise : ndarray, shape (B, n_steps, 4), optional
        Process noise of every run instead of drawing it from the seeds.
    keep : {"metrics", "trajectories"}
        Streamed metrics only (bounded memory), or every trajectory too.
    sample_every : int, optional
        Also keep the true depth every this many steps (``depth_samples``).
    block_steps : int
        Steps per block of the streamed metrics and of the noise draws.
    max_runs : int
        Runs simulated side by side; larger batches are split into groups of
        this size (memory grows with it).
    threads : bool
        Draw the noise and take the metrics of a block in a helper thread while
        the next block's steps run (the numbers are the same either way).

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        On configurations that do not share what a batch shares, mismatched
        noise shapes or a bad argument.
    """
    spec = batch if isinstance(batch, BatchSpec) else BatchSpec.from_configs(batch)
    if keep not in KEEP:
        raise ConfigError(f"keep must be one of {', '.join(map(repr, KEEP))}; got {keep!r}")
    for name, value, lo in (("block_steps", block_steps, 1), ("max_runs", max_runs, 1)):
        if not isinstance(value, int) or isinstance(value, bool) or value < lo:
            raise ConfigError(f"{name} must be an integer ≥ {lo}; got {value!r}")
    if sample_every is not None and (not isinstance(sample_every, int) or sample_every < 1):
        raise ConfigError(f"sample_every must be an integer ≥ 1; got {sample_every!r}")
    B = len(spec)
    n = spec.config.n_steps
    if noise is not None:
        _check_batch_noise(noise, B, n, 3, "noise")
    if process_noise is not None:
        _check_batch_noise(process_noise, B, n, 4, "process_noise")
    parts = []
    for s in range(0, B, max_runs):
        idx = slice(s, min(s + max_runs, B))
        parts.append(
            _simulate_group(
                spec.subset(idx) if B > max_runs else spec,
                None if noise is None else np.asarray(noise)[idx],
                None if process_noise is None else np.asarray(process_noise)[idx],
                keep,
                sample_every,
                block_steps,
                threads,
            )
        )
    if len(parts) == 1:
        return parts[0]
    return _concatenate(spec, parts)


def _concatenate(spec: BatchSpec, parts: list[BatchResult]) -> BatchResult:
    first = parts[0]
    traj = None
    if first.trajectories is not None:
        traj = BatchTrajectories(
            **{
                f.name: np.concatenate([getattr(p.trajectories, f.name) for p in parts])
                for f in dataclasses.fields(BatchTrajectories)
            }
        )
    samples = (
        None
        if first.depth_samples is None
        else np.concatenate([p.depth_samples for p in parts if p.depth_samples is not None])
    )
    return BatchResult(
        spec=spec,
        signals=first.signals,
        metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics},
        nees_step_sum=np.sum([p.nees_step_sum for p in parts], axis=0),
        nis_step_sum=np.sum([p.nis_step_sum for p in parts], axis=0),
        tail_max_error=np.concatenate([p.tail_max_error for p in parts]),
        depth_samples=samples,
        sample_index=first.sample_index,
        filter_settled_step=max(p.filter_settled_step for p in parts),
        trajectories=traj,
        diverged=np.concatenate([p.diverged for p in parts]),
    )


def _simulate_group(
    spec: BatchSpec,
    noise: np.ndarray | None,
    process_noise: np.ndarray | None,
    keep: str,
    sample_every: int | None,
    block_steps: int,
    threads: bool,
) -> BatchResult:
    cfg = spec.config
    sc = cfg.scenario
    ts, n, B = sc.ts, cfg.n_steps, len(spec)
    signals = scenario_signals(sc)
    H = measurement_matrix()
    feedback = cfg.controller.feedback

    # true plants: [A_d B_d G_d] per distinct plant
    plants, plant_idx = _unique_rows(spec.plant)
    A, Bc = vehicle_matrices(plants)
    Ad, Bd = discretize_stack(A, Bc, ts, sc.discretization)
    ABG = np.concatenate([Ad, Bd], axis=2)  # (P, 4, 6)
    shared_plant = plants.shape[0] == 1
    # per-run matrices (4, 6, B) when the plants differ
    ABG_run = np.ascontiguousarray(np.moveaxis(ABG[plant_idx], 0, -1)) if not shared_plant else ABG
    ABG0 = ABG[0]

    # filter models: gains shared per distinct model
    fkeys = np.hstack([spec.filter_vehicle, spec.kalman])
    fmodels, model_idx = _unique_rows(fkeys)
    gains_seq = filter_gains(
        np.ascontiguousarray(fmodels[:, :5]), np.ascontiguousarray(fmodels[:, 5:]), ts,
        sc.discretization, n,
    )  # fmt: skip
    shared_filter = fmodels.shape[0] == 1
    FB = np.concatenate([gains_seq.F, gains_seq.Bf[:, :, None]], axis=2)  # (M, 4, 5)
    FB_run = np.ascontiguousarray(np.moveaxis(FB[model_idx], 0, -1)) if not shared_filter else FB
    FB0 = FB[0]

    kp, ki, kd, lim = (np.ascontiguousarray(spec.gains[:, i]) for i in range(4))
    nlim = -lim
    noise_src = _Noise(spec, n, noise, process_noise)
    acc = _Accumulator(B, n, signals, tail_start=math.floor(0.75 * (n - 1)), ts=ts)
    # sensor faults, or non-finite noise given: per-run covariances (see the module's notes)
    faulty = cfg.faults.any or (noise is not None and not np.all(np.isfinite(noise)))
    F_run = gains_seq.F[0] if shared_filter else np.moveaxis(gains_seq.F[model_idx], 0, -1)
    ff = _FaultFilter(spec, n, F_run, H) if faulty else None
    law = None
    if cfg.controller.structure != "pid":  # the PID is written inline in the step loop
        Bf_run = gains_seq.Bf[0] if shared_filter else gains_seq.Bf[model_idx].T
        designs = spec.designs if spec.designs is not None else (cfg,) * B
        law = make_law(designs, spec.gains[:, 3], F_run, Bf_run)

    T = min(block_steps, n)
    # two sets of block buffers: the steps fill one while the other's metrics are taken
    bufs = [_Buffers(T, B, feedback, faulty), _Buffers(T, B, feedback, faulty)]
    bufs[0].Xa[0, :4] = np.asarray(sc.x0, dtype=float)[:, None]
    bufs[0].XY[0, :4] = spec.x0_est.T
    integ = np.zeros(B)
    cand = np.empty(B)
    e = np.empty(B)
    e_prev = np.zeros(B)
    tmp = np.empty(B)
    zref_all, wz_all = signals.z_ref, signals.w_z
    select_y = np.array_equal(H, np.eye(3, 4))

    keep_traj = keep == "trajectories"
    tr: dict[str, np.ndarray] = {}
    if keep_traj:
        tr = {
            "x": np.empty((B, n, 4)), "y": np.empty((B, n, 3)), "x_hat": np.empty((B, n, 4)),
            "P_diag": np.empty((B, n, 4)), "innovation": np.empty((B, n, 3)),
            "nis": np.empty((B, n)), "nees": np.empty((B, n)), "delta_cmd": np.empty((B, n)),
            "u_unsat": np.empty((B, n)), "saturated": np.empty((B, n), dtype=bool),
            "status": np.zeros((B, n), dtype=np.int8),
        }  # fmt: skip
    sample_index = (
        np.arange(0, n, sample_every) if sample_every is not None else np.zeros(0, dtype=int)
    )
    samples = np.empty((B, sample_index.size)) if sample_every is not None else None

    def finish(buf: _Buffers, k0: int, k1: int, g: _GainBlock) -> None:
        """The streamed metrics (and kept trajectories) of steps k0 … k1−1."""
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's inf/NaN
            _finish(buf, k0, k1, g)

    def _finish(buf: _Buffers, k0: int, k1: int, g: _GainBlock) -> None:
        Tb = k1 - k0
        X, XH, Y, XP = buf.Xa[:Tb, :4], buf.XHd[:Tb, :4], buf.XY[:Tb, 4:], buf.XY[:Tb, :4]
        R = Y - np.einsum("ij,tjb->tib", H, XP)
        Ee = X - XH
        status = None
        if ff is not None:
            assert buf.NIS is not None and buf.PP is not None
            status = ff.status[k0:k1]
            R[np.broadcast_to((status == MISSING)[:, None, :], R.shape)] = np.nan
            nis = buf.NIS[:Tb]
            nees = _nees4(buf.PP[:Tb], Ee)
            Pd = buf.PP[:Tb, range(4), range(4)]
        elif shared_filter:
            nis = (R * np.matmul(g.SI[..., 0], R)).sum(axis=1)
            nees = (Ee * np.matmul(np.linalg.inv(g.Ppost[..., 0]), Ee)).sum(axis=1)
            Pd = np.broadcast_to(g.Pdiag[..., 0:1], (Tb, 4, B))
        else:
            nis = np.einsum("tib,tijb,tjb->tb", R, g.SI[..., model_idx], R)
            nees = _nees4(g.Ppost[..., model_idx], Ee)
            Pd = g.Pdiag[..., model_idx]
        D = buf.XHd[:Tb, 4]
        acc.add(k0, zref_all[k0:k1], X, XH, D, buf.SAT[:Tb], nis, nees, status)
        if samples is not None:
            sel = sample_index[(sample_index >= k0) & (sample_index < k1)]
            samples[:, np.searchsorted(sample_index, sel)] = X[sel - k0, 0].T
        if keep_traj:
            tr["x"][:, k0:k1] = X.transpose(2, 0, 1)
            tr["y"][:, k0:k1] = Y.transpose(2, 0, 1)
            tr["x_hat"][:, k0:k1] = XH.transpose(2, 0, 1)
            tr["P_diag"][:, k0:k1] = Pd.transpose(2, 0, 1)
            if status is not None:
                tr["status"][:, k0:k1] = status.T
            tr["innovation"][:, k0:k1] = R.transpose(2, 0, 1)
            tr["nis"][:, k0:k1] = nis.T
            tr["nees"][:, k0:k1] = nees.T
            tr["delta_cmd"][:, k0:k1] = D.T
            tr["u_unsat"][:, k0:k1] = buf.U[:Tb].T
            tr["saturated"][:, k0:k1] = buf.SAT[:Tb].T

    blocks = [(k0, min(k0 + T, n)) for k0 in range(0, n, T)]
    # One helper thread draws the next block's noise and takes the last block's
    # metrics while this thread runs the steps (numpy releases the GIL in both);
    # its tasks run in submission order, so the numbers do not depend on it.
    # a diverging run overflows to inf/NaN: expected, reported through `diverged`
    with _executor(threads) as pool, np.errstate(over="ignore", invalid="ignore"):
        noise_next = pool.submit(noise_src.block, *blocks[0])
        finishing: list[Future[None] | None] = [None, None]
        for b, (k0, k1) in enumerate(blocks):
            buf = bufs[b % 2]
            pending = finishing[b % 2]
            if pending is not None:
                pending.result()  # this buffer's previous block is done with
            if b > 0:
                prev = bufs[(b - 1) % 2]
                Tp = blocks[b - 1][1] - blocks[b - 1][0]
                buf.Xa[0, :4] = prev.Xa[Tp, :4]
                buf.XY[0, :4] = prev.XY[Tp, :4]
            V, W = noise_next.result()
            if b + 1 < len(blocks):
                noise_next = pool.submit(noise_src.block, *blocks[b + 1])
            g = gains_seq.block(k0, k1)
            buf.Xa[: k1 - k0, 5] = wz_all[k0:k1, None]  # the disturbance row of [x; δ; w_z]
            UKb = np.ascontiguousarray(g.UK[..., 0]) if shared_filter else g.UK
            zref_b = zref_all[k0:k1].tolist()
            for j, (xa, x3, d, xy, y, xhd, xh4, fb, fbv, nxt, prior_next, u, sat) in enumerate(
                buf.views[: k1 - k0]
            ):
                k = k0 + j
                # 1. measure: y = C x + v
                if select_y:
                    np.add(x3, V[j], out=y)
                else:
                    np.matmul(H, xa[:4], out=y)
                    y += V[j]
                # 2. filter update: x̂ = (I − K H) x̂⁻ + K y
                if ff is not None:  # through the faults, each run with its covariance
                    ff.update(k, y, xy[:4], xh4, buf.NIS[j], buf.PP[j], buf.YF[j])  # type: ignore[index]
                elif shared_filter:
                    np.matmul(UKb[j], xy, out=xh4)
                else:
                    np.einsum("ijb,jb->ib", UKb[j][:, :, model_idx], xy, out=xh4)
                # 3. the controller on the fed-back signals, with its anti-windup
                if law is not None:  # cascade or LQI (depth_design.batchlaws)
                    law.step(zref_b[j], fbv, u, d, sat)
                else:  # PID on the fed-back depth, with conditional integration
                    np.subtract(zref_b[j], fb, out=e)
                    np.multiply(e, ts, out=tmp)
                    np.add(integ, tmp, out=cand)
                    np.multiply(kp, e, out=u)
                    np.multiply(ki, cand, out=tmp)
                    u += tmp
                    if k > 0:
                        np.subtract(e, e_prev, out=tmp)
                        tmp /= ts
                        tmp *= kd
                        u += tmp
                    np.maximum(u, nlim, out=d)
                    np.minimum(d, lim, out=d)
                    np.not_equal(d, u, out=sat)
                    np.copyto(cand, integ, where=sat)
                    integ, cand = cand, integ
                    e, e_prev = e_prev, e
                xhd[4] = d
                # 4. plant: x⁺ = A_d x + B_d δ + G_d w_z (+ w)
                if shared_plant:
                    np.matmul(ABG0, xa, out=nxt)
                else:
                    np.einsum("ijb,jb->ib", ABG_run, xa, out=nxt)
                if W is not None:
                    nxt += W[j]
                # 5. filter predict: x̂⁻ = F x̂ + B_f δ
                if ff is not None:
                    ff.predict(buf.PP[j])  # type: ignore[index]
                if shared_filter:
                    np.matmul(FB0, xhd, out=prior_next)
                else:
                    np.einsum("ijb,jb->ib", FB_run, xhd, out=prior_next)
            finishing[b % 2] = pool.submit(finish, buf, k0, k1, g)
        for pending in finishing:
            if pending is not None:
                pending.result()

    metrics = acc.result(spec, ts)
    if ff is not None:
        counts = ff.counts(ts)
    else:  # every step updated
        zero = np.zeros(B)
        counts = {key: zero for key in FAULT_COUNTS}
        counts["filter.updates"] = np.full(B, float(n))
    for key in FAULT_COUNTS:
        metrics[f"faults.{key}"] = np.array(counts[key], dtype=float)
    return BatchResult(
        spec=spec,
        signals=signals,
        metrics=metrics,
        nees_step_sum=acc.nees_step,
        nis_step_sum=acc.nis_step,
        tail_max_error=acc.tail_max,
        depth_samples=samples,
        sample_index=sample_index,
        filter_settled_step=gains_seq.settled_step(),
        trajectories=BatchTrajectories(**tr) if keep_traj else None,
        diverged=~(np.isfinite(acc.maxabs).all(axis=0) & np.isfinite(acc.nees_sum)),
    )
