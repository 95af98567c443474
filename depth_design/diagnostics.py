"""Warnings a control engineer needs, and the filter's health over a run.

:func:`design_warnings` looks at a configuration before it runs and states, as
:class:`DesignWarning` records, what is legal but probably not meant:

``euler_sampling``
    under forward Euler (the paper's eq. 8) a mode ``λ`` of the vehicle model
    becomes ``1 + ts·λ`` per step; a stable mode with ``|1 + ts·λ| ≥ 1`` is made
    unstable by the discretisation, and ``ts·|λ| >`` :data:`EULER_MAX_TS_LAMBDA`
    makes the per-step error ``≈ (ts·|λ|)²/2`` large (over 0.5 %);
``unstable_loop``
    the linear closed loop (continuous, ideal PID; and discrete, as it runs)
    has a pole in the right half-plane / outside the unit circle. The paper's
    published gains give one: the warning is correct for the default;
``filter_model_mismatch``
    the filter's model differs from the plant (``kalman.a2_est ≠ vehicle.a2``);
``measurement_noise_mismatch``
    the filter's ``R`` is not the sensors' noise variance (``kalman.r_diag ≠
    sensor.noise_std²``).

:func:`warn_design` issues them as Python warnings of category
:class:`DepthDesignWarning` (the simulation does so before it runs); the
command line prints each on one line of stderr.

:func:`filter_divergence` judges the filter from its NIS over a run: in
windows of :data:`NIS_WINDOW_S`, the mean NIS of the measurements the filter
used (3 degrees of freedom each) against its two-sided χ² bounds at
:data:`NIS_CONFIDENCE`. A window in which the NIS gate rejected more
measurements than it let through counts as above the bound (the filter no
longer agrees with its sensors: a gate lock-out). A filter whose last
:data:`DIVERGING_WINDOWS` windows all lie above the upper bound is
**diverging** (its covariance no longer covers its errors, and it is not
coming back).

Examples
--------
>>> from depth_design import Config
>>> [w.code for w in design_warnings(Config())]
['unstable_loop']
"""

from __future__ import annotations

import itertools
import os
import sys
import warnings
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np
from scipy.stats import chi2

from .config import Config
from .errors import ConfigError
from .plant import depth_tf, vehicle_ss
from .validation import Array, InstanceOf, Interval, Optional, checked

if TYPE_CHECKING:  # pragma: no cover
    from .loop import SimulationResult

__all__ = [
    "DIVERGING_WINDOWS",
    "EULER_MAX_TS_LAMBDA",
    "NIS_CONFIDENCE",
    "NIS_WINDOW_S",
    "DepthDesignWarning",
    "DesignWarning",
    "FilterHealth",
    "closed_loop_poles",
    "design_warnings",
    "filter_divergence",
    "filter_health",
    "warn_design",
]

#: Largest ``ts·|λ|`` accepted without warning under forward Euler.
EULER_MAX_TS_LAMBDA = 0.1
#: Length of the windows of the NIS test [s].
NIS_WINDOW_S = 2.0
#: Confidence level of the two-sided χ² bounds of the windowed NIS.
NIS_CONFIDENCE = 0.99
#: Number of final windows above the bound that make a filter "diverging".
DIVERGING_WINDOWS = 3
#: Relative difference of ``r_diag`` and ``noise_std²`` taken as a mismatch.
_NOISE_RTOL = 1e-6


class DepthDesignWarning(UserWarning):
    """A configuration that is allowed but probably not what was meant."""


@dataclass(frozen=True)
class DesignWarning:
    """One stated warning about a configuration.

    Attributes
    ----------
    code : str
        ``euler_sampling``, ``unstable_loop``, ``filter_model_mismatch`` or
        ``measurement_noise_mismatch``.
    message : str
        One line naming the values concerned.
    """

    code: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


@checked(config=InstanceOf(Config, "a Config"))
def closed_loop_poles(config: Config) -> dict[str, np.ndarray]:
    """Poles of the linear depth loop (no saturation), continuous and discrete.

    ``"continuous"``: ``1 + C(s)G(s) = 0`` with the ideal PID
    ``C(s) = kp + ki/s + kd·s``; ``"discrete"``: the loop as the simulation runs
    it with the plant's depth fed back (the PID of eq. 11 and the scenario's
    discretisation). For ``controller.structure`` ``"cascade"`` or ``"lqi"``
    (discrete designs) ``"continuous"`` is empty and ``"discrete"`` is the
    structure's :func:`~depth_design.analysis.discrete_loop`. Built with python-control; when the
    :mod:`depth_design.analysis` loops are available they are used.

    Examples
    --------
    >>> from depth_design import Config
    >>> p = closed_loop_poles(Config())
    >>> bool(max(p["continuous"].real) > 0), bool(max(abs(p["discrete"])) > 1)
    (True, True)
    """
    try:
        from .analysis import continuous_loop, discrete_loop
    except ImportError:  # analysis not installed: the same loops, built here
        c = config.controller
        L = ct.tf([c.kd, c.kp, c.ki], [1.0, 0.0]) * depth_tf(config.vehicle)
        from .controller import control_law_ss
        from .discretization import plant_model

        plant = plant_model(config).sys[0, 0]  # delta_cmd -> z
        law = control_law_ss(config)[0, 1]  # z -> u (the law's sign: u = ... − kp·z)
        Ld = ct.series(plant, -law)
    else:
        if config.controller.structure != "pid":  # cascade, LQI: discrete designs only
            return {
                "continuous": np.zeros(0, dtype=complex),
                "discrete": np.asarray(ct.feedback(discrete_loop(config), 1).poles()),
            }
        L = continuous_loop(config)
        Ld = discrete_loop(config)
    return {
        "continuous": np.asarray(ct.feedback(L, 1).poles()),
        "discrete": np.asarray(ct.feedback(Ld, 1).poles()),
    }


def _euler_warnings(config: Config) -> list[DesignWarning]:
    ts = config.scenario.ts
    out: list[DesignWarning] = []
    models = {"plant": config.vehicle.a2, "filter model": config.a2_est}
    for name, a2 in models.items():
        lam = np.linalg.eigvals(np.asarray(vehicle_ss(config.vehicle, a2=a2).A))
        lam = lam[np.abs(lam) > 1e-12]  # the depth integrator (λ = 0) is exact under Euler
        if lam.size == 0:
            continue
        growth = np.abs(1.0 + ts * lam)
        made_unstable = (lam.real < 0) & (growth >= 1.0)
        if np.any(made_unstable):
            i = int(np.argmax(np.where(made_unstable, np.abs(lam), -1.0)))
            out.append(
                DesignWarning(
                    "euler_sampling",
                    f"scenario.ts = {ts:g} s is too coarse for forward Euler: the {name}'s "
                    f"stable mode λ = {lam[i]:.4g} becomes |1 + ts·λ| = {growth[i]:.4g} ≥ 1 "
                    "per step (unstable); use a smaller ts or discretization = 'zoh'",
                )
            )
            continue
        i = int(np.argmax(np.abs(lam)))
        if ts * abs(lam[i]) > EULER_MAX_TS_LAMBDA:
            out.append(
                DesignWarning(
                    "euler_sampling",
                    f"scenario.ts = {ts:g} s is coarse for forward Euler: the {name}'s fastest "
                    f"mode λ = {lam[i]:.4g} has ts·|λ| = {ts * abs(lam[i]):.3g} > "
                    f"{EULER_MAX_TS_LAMBDA:g}; use a smaller ts or discretization = 'zoh'",
                )
            )
    return out


def _fmt_poles(p: np.ndarray) -> str:
    return ", ".join(f"{complex(z):.3g}".strip("()") for z in p)


@checked(config=InstanceOf(Config, "a Config"))
def design_warnings(config: Config) -> list[DesignWarning]:
    """The stated warnings about ``config`` (empty when there is nothing to say).

    Examples
    --------
    >>> from depth_design import Config, Controller
    >>> design_warnings(Config(controller=Controller(kp=0.02, ki=0.001, kd=0.05)))
    []
    """
    out: list[DesignWarning] = []
    if config.scenario.discretization == "euler":
        out += _euler_warnings(config)
    poles = closed_loop_poles(config)
    cont, disc = poles["continuous"], poles["discrete"]
    unstable_c = cont[cont.real >= 0]
    unstable_d = disc[np.abs(disc) >= 1.0]
    if unstable_c.size or unstable_d.size:
        c = config.controller
        where = []
        if unstable_c.size:
            where.append(f"continuous poles {_fmt_poles(unstable_c)} with Re ≥ 0")
        if unstable_d.size:
            where.append(
                f"discrete poles with |p| up to {float(np.max(np.abs(unstable_d))):.4g} ≥ 1"
            )
        gains = (
            f"kp = {c.kp:g}, ki = {c.ki:g}, kd = {c.kd:g}"
            if c.structure == "pid"
            else f"structure {c.structure!r} ([{c.structure}])"
        )
        out.append(
            DesignWarning(
                "unstable_loop",
                f"the linear closed loop with {gains} is "
                f"unstable ({'; '.join(where)}); the run will be held only by the ±"
                f"{c.u_limit_deg:g}° command limit",
            )
        )
    if config.a2_est != config.vehicle.a2:
        out.append(
            DesignWarning(
                "filter_model_mismatch",
                f"the filter's model differs from the plant: kalman.a2_est = "
                f"{config.a2_est:g} but vehicle.a2 = {config.vehicle.a2:g}",
            )
        )
    r = np.asarray(config.kalman.r_diag)
    var = np.asarray(config.sensor.noise_std) ** 2
    if not np.allclose(r, var, rtol=_NOISE_RTOL, atol=0.0):
        out.append(
            DesignWarning(
                "measurement_noise_mismatch",
                "the filter's R differs from the sensors' noise: kalman.r_diag = "
                f"[{', '.join(f'{v:.3g}' for v in r)}] but sensor.noise_std² = "
                f"[{', '.join(f'{v:.3g}' for v in var)}]",
            )
        )
    return out


@checked(config=InstanceOf(Config, "a Config"))
def warn_design(config: Config) -> list[DesignWarning]:
    """Issue :func:`design_warnings` as :class:`DepthDesignWarning` warnings; return them."""
    found = design_warnings(config)
    level = _outside_package_stacklevel()
    for w in found:
        warnings.warn(f"{w.code}: {w.message}", DepthDesignWarning, stacklevel=level)
    return found


def _outside_package_stacklevel() -> int:
    """The ``stacklevel`` that points a warning at the first caller outside depth_design."""
    package_dir = os.path.dirname(os.path.abspath(__file__))
    frame = sys._getframe(1)
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(
        package_dir + os.sep
    ):
        frame = frame.f_back  # type: ignore[assignment]
        level += 1
    return level


@dataclass(frozen=True)
class FilterHealth:
    """The filter's NIS over a run, windowed, against its χ² bounds.

    Attributes
    ----------
    mean_nis : float or None
        Mean NIS over the measurements the filter used (None if there were none).
    window_s : float
        Window length [s].
    confidence : float
        Two-sided confidence level of the bounds.
    windows : int
        Number of windows with at least one measurement.
    above_fraction, below_fraction : float
        Fraction of those windows whose mean NIS is above / below its bounds.
    longest_above_s : float
        Longest stretch of consecutive windows above the upper bound [s].
    diverging : bool
        The last :data:`DIVERGING_WINDOWS` windows all lie above the upper bound.
    """

    mean_nis: float | None
    window_s: float
    confidence: float
    windows: int
    above_fraction: float
    below_fraction: float
    longest_above_s: float
    diverging: bool

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@checked(
    nis=Array((None,), finite=False),
    ts=Interval(0.0, None, "neither"),
    rejected=Optional(Array((None,))),
    window_s=Interval(0.0, None, "neither"),
    confidence=Interval(0.0, 1.0, "neither"),
)
def filter_divergence(
    nis: np.ndarray,
    ts: float,
    rejected: np.ndarray | None = None,
    window_s: float = NIS_WINDOW_S,
    confidence: float = NIS_CONFIDENCE,
) -> FilterHealth:
    """Windowed NIS test of a run's normalised innovations (3 degrees of freedom).

    Parameters
    ----------
    nis : ndarray, shape (n,)
        NIS per step, NaN where no measurement was available.
    ts : float
        Sampling time [s].
    rejected : ndarray of bool, shape (n,), optional
        Steps whose measurement the NIS gate rejected (default: none).
    window_s : float
        Window length [s] (at least one sample); the run is cut into
        ``n // round(window_s/ts)`` windows of equal length to a sample.
    confidence : float
        Two-sided confidence level of the χ² bounds, in (0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> healthy = filter_divergence(rng.chisquare(3, 4000), ts=0.02)
    >>> healthy.diverging, healthy.windows
    (False, 40)
    >>> filter_divergence(50 * rng.chisquare(3, 4000), ts=0.02).diverging
    True
    """
    finite = np.isfinite(nis)
    if rejected is None:
        gated = np.zeros(nis.size, dtype=bool)
    elif rejected.shape != nis.shape:
        raise ConfigError(
            f"filter_divergence: rejected must have the shape of nis {nis.shape}; "
            f"got {rejected.shape}"
        )
    else:
        gated = rejected.astype(bool) & finite
    used = finite & ~gated
    m, edges = _nis_window_edges(nis.size, ts, window_s)
    total = np.array([np.sum(nis[a:b][used[a:b]]) for a, b in itertools.pairwise(edges)])
    count = np.array([np.sum(used[a:b]) for a, b in itertools.pairwise(edges)])
    n_gated = np.array([np.sum(gated[a:b]) for a, b in itertools.pairwise(edges)])
    v = _window_verdicts(total[:, None], count[:, None], n_gated[:, None], m * ts, confidence)
    return FilterHealth(
        mean_nis=float(np.mean(nis[used])) if np.any(used) else None,
        window_s=m * ts,
        confidence=confidence,
        windows=int(v["windows"][0]),
        above_fraction=float(v["above_fraction"][0]),
        below_fraction=float(v["below_fraction"][0]),
        longest_above_s=float(v["longest_above_s"][0]),
        diverging=bool(v["diverging"][0]),
    )


def _nis_window_edges(n: int, ts: float, window_s: float = NIS_WINDOW_S) -> tuple[int, np.ndarray]:
    """Samples per window ``m`` and the window edges of an ``n``-step run.

    The run is cut into ``n // m`` windows (at least one), the remainder spread
    over them: no window is short, none empty. Shared with the batch engine,
    which sums the NIS window by window as it streams.
    """
    m = max(1, round(window_s / ts))
    return m, np.linspace(0, n, max(1, n // m) + 1).round().astype(int)


def _window_verdicts(
    total: np.ndarray, count: np.ndarray, gated: np.ndarray, window_s: float, confidence: float
) -> dict[str, np.ndarray]:
    """The windowed NIS test of B runs from their per-window sums, each ``(W, B)``.

    ``total``: sum of the NIS of the measurements used; ``count``: how many were
    used; ``gated``: how many the gate rejected. A window with more rejected than
    used counts as above (a gate lock-out); one with neither is skipped. Returns
    ``windows``, ``above_fraction``, ``below_fraction``, ``longest_above_s`` and
    ``diverging``, each ``(B,)``.
    """
    lo_q, hi_q = (1 - confidence) / 2, 1 - (1 - confidence) / 2
    lock = gated > count
    measured = count > 0
    valid = lock | measured
    # the bounds depend on the count only, and the counts repeat: one ppf per distinct count
    counts, where = np.unique(np.where(measured, count, 1), return_inverse=True)
    where = where.reshape(count.shape)
    upper, lower = chi2.ppf(hi_q, 3 * counts)[where], chi2.ppf(lo_q, 3 * counts)[where]
    above = lock | (measured & (total > upper))
    below = ~lock & measured & (total < lower)
    n_win = valid.sum(axis=0)
    shown = np.maximum(n_win, 1)
    run = np.zeros(total.shape[1], dtype=np.int64)
    longest = run.copy()
    for w in range(total.shape[0]):  # runs of consecutive windows above, skipped ones left out
        run = np.where(valid[w], np.where(above[w], run + 1, 0), run)
        np.maximum(longest, run, out=longest)
    return {
        "windows": n_win,
        "above_fraction": np.where(n_win > 0, (above & valid).sum(axis=0) / shown, 0.0),
        "below_fraction": np.where(n_win > 0, (below & valid).sum(axis=0) / shown, 0.0),
        "longest_above_s": longest * window_s,
        "diverging": (n_win >= DIVERGING_WINDOWS) & (run >= DIVERGING_WINDOWS),
    }


@checked(result=InstanceOf("depth_design.loop:SimulationResult", "a SimulationResult"))
def filter_health(result: SimulationResult) -> FilterHealth:
    """:func:`filter_divergence` of a run's NIS (and of its gate's rejections)."""
    from .faults import REJECTED

    log = result.fault_log
    rejected = None if log is None else log.status == REJECTED
    return filter_divergence(result.nis, result.config.scenario.ts, rejected)
