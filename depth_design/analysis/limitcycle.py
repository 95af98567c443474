"""Limit cycles of the saturated loop: describing-function prediction against the simulation.

The loop as seen by the saturation is a linear part ``H`` from the saturation's
output ``δ_cmd`` to minus its input ``u`` (``z_ref = 0``): the plant, the filter
(fed ``δ_cmd``, as the loop feeds it the command actually sent) and the control
law, so that ``u = −H·sat(u)``. A describing-function analysis
(:func:`control.describing_function_response` with
:class:`control.saturation_nonlinearity`) looks for ``H(jω)·N(a) = −1``: a
limit cycle of amplitude ``a`` at the saturation input and frequency ``ω``.
The saturation's describing function is real, in (0, 1], so the candidates are
exactly the phase crossovers of ``H`` where ``|H| > 1``, with
``N(a) = 1/|H(jω)|``; the library's intersections are polished on the exact
frequency response with that identity (:func:`scipy.optimize.brentq`).

**Anti-windup.** The PID integrates only while the command is not clipped
(conditional integration). At a limit-cycle amplitude ``a`` the command is
unclipped a fraction ``(2/π)·asin(d/a)`` of the time (``d`` the limit), so for
``a ≫ d`` the integral is held nearly all the time and the loop the saturation
sees is the PID without its integral term. ``anti_windup=True`` (default)
analyses that loop; the textbook loop with the integrator running is reported
beside it.

A prediction's stability follows Loeb's criterion, checked on closed-loop
poles: the cycle is stable when the loop with gain ``N`` of a slightly larger
amplitude is stable (the oscillation shrinks back) and with a slightly smaller
one unstable (it grows back).

:func:`measure_oscillation` measures the oscillation of a simulated run: the
frequency from the zero crossings of the pitch over the tail of the run, the
amplitudes of depth, pitch, rate and saturation input.

Examples
--------
>>> from depth_design.config import Config
>>> p = predict_limit_cycle(Config())
>>> p.predicted, round(p.frequency_rad_s, 3), round(p.amplitude, 2)
(True, 1.017, 15.18)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..config.config import Config
from ..core.errors import ConfigError
from ..core.records import json_number
from ..simulation.batch import simulate_batch
from ..simulation.result import SimulationResult
from ..system.loops import open_controller_ss, plant_outputs
from ..system.models import LoopModels, as_models
from . import tables
from .frequency import frequency_grid, frequency_response
from .margins import loop_margins
from .plots import describing_function_figure

__all__ = [
    "DescribingFunctionPrediction",
    "LimitCycle",
    "Oscillation",
    "limit_cycle",
    "measure_oscillation",
    "predict_limit_cycle",
    "saturation_linear_part",
]


@dataclass(frozen=True)
class DescribingFunctionPrediction:
    """What the describing function predicts for one linear part.

    Attributes
    ----------
    predicted : bool
        Whether a stable limit cycle is predicted.
    amplitude : float
        Its amplitude ``a`` at the saturation input (the command before
        saturation) [rad]; ``nan`` when none is predicted.
    frequency_rad_s : float
        Its frequency [rad/s]; ``nan`` when none.
    amplitudes : dict of str to float
        First-harmonic amplitudes of ``z`` [m], ``theta`` [rad], ``q`` [rad/s]
        it implies: ``|P(jω)|·N(a)·a``.
    unsaturated_fraction : float
        Fraction of the cycle with the command inside the limit, ``(2/π)·asin(d/a)``.
    intersections : tuple of (a, ω, stable)
        Every intersection found (stable or not).
    library_intersections : tuple of (a, ω)
        The intersections as :func:`control.describing_function_response` returned them.
    model : str
        ``"integral held while saturated"`` or ``"integrator running"``.
    u_limit : float
        The saturation limit ``d`` [rad].
    notes : dict of str to str
        Remarks by field.
    response : control.DescribingFunctionResponse, optional
        The library's response (not serialised).
    linear_part : control.StateSpace, optional
        ``H`` (not serialised).
    """

    predicted: bool
    amplitude: float
    frequency_rad_s: float
    amplitudes: dict[str, float]
    unsaturated_fraction: float
    intersections: tuple[tuple[float, float, bool], ...]
    library_intersections: tuple[tuple[float, float], ...]
    model: str
    u_limit: float
    notes: dict[str, str] = field(default_factory=dict)
    response: Any = field(default=None, compare=False, repr=False)
    linear_part: Any = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (``nan`` as ``None``)."""
        return {
            "predicted": self.predicted,
            "amplitude": json_number(self.amplitude),
            "frequency_rad_s": json_number(self.frequency_rad_s),
            "period_s": json_number(2 * math.pi / self.frequency_rad_s)
            if self.frequency_rad_s > 0
            else None,
            "amplitude_signal": "u, the command before saturation [rad]",
            "amplitudes": {k: json_number(v) for k, v in self.amplitudes.items()},
            "unsaturated_fraction": json_number(self.unsaturated_fraction),
            "intersections": [
                {"amplitude": a, "frequency_rad_s": w, "stable": s}
                for a, w, s in self.intersections
            ],
            "model": self.model,
            "u_limit": self.u_limit,
            "notes": dict(self.notes),
        }


@dataclass(frozen=True)
class Oscillation:
    """A sustained oscillation measured in a simulated run.

    Attributes
    ----------
    periodic : bool
        Whether the tail holds at least two regular cycles of the pitch
        (periods within ±15 % of their mean).
    frequency_rad_s : float
        ``2π/period`` from the pitch's upward zero crossings [rad/s]; ``nan`` if none.
    period_s : float
        Mean period [s].
    n_cycles : int
        Whole cycles between the first and last upward crossings.
    t_from : float
        Start of the tail analysed [s].
    amplitudes : dict of str to float
        Half peak-to-peak over the tail of ``z_error`` (``z − z_ref``) [m],
        ``z`` [m], ``theta`` [rad], ``q`` [rad/s] and ``u`` (before saturation) [rad].
    first_harmonic : dict of str to float
        Amplitude of the component at the measured frequency (least squares over
        whole cycles), same keys: the quantity a describing function predicts.
    saturated_fraction : float
        Fraction of the tail with the command clipped.
    """

    periodic: bool
    frequency_rad_s: float
    period_s: float
    n_cycles: int
    t_from: float
    amplitudes: dict[str, float]
    first_harmonic: dict[str, float]
    saturated_fraction: float

    @property
    def is_limit_cycle(self) -> bool:
        """Periodic and saturating (≥ 5 % of the tail): a saturation limit cycle, not a
        response to the reference."""
        return self.periodic and self.saturated_fraction >= 0.05

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (``nan`` as ``None``)."""
        return {
            "periodic": self.periodic,
            "limit_cycle": self.is_limit_cycle,
            "frequency_rad_s": json_number(self.frequency_rad_s),
            "period_s": json_number(self.period_s),
            "n_cycles": self.n_cycles,
            "t_from": self.t_from,
            "amplitudes": {k: json_number(v) for k, v in self.amplitudes.items()},
            "first_harmonic": {k: json_number(v) for k, v in self.first_harmonic.items()},
            "saturated_fraction": self.saturated_fraction,
        }


@dataclass(frozen=True)
class LimitCycle:
    """Predicted and measured oscillation side by side.

    Attributes
    ----------
    prediction : DescribingFunctionPrediction
        With the loop the saturation sees (anti-windup modelled as asked).
    alternative : DescribingFunctionPrediction or None
        The other model of the integral (running when ``prediction`` holds it).
    measured : Oscillation or None
        From the simulation, when one was run.
    """

    prediction: DescribingFunctionPrediction
    alternative: DescribingFunctionPrediction | None = None
    measured: Oscillation | None = None

    @property
    def predicted(self) -> bool:
        return self.prediction.predicted

    @property
    def amplitude(self) -> float:
        return self.prediction.amplitude

    @property
    def frequency_rad_s(self) -> float:
        return self.prediction.frequency_rad_s

    def comparison(self) -> dict[str, float]:
        """Relative differences ``measured/predicted − 1`` of frequency and amplitudes."""
        m, p = self.measured, self.prediction
        if m is None or not p.predicted or not m.periodic:
            return {}
        out: dict[str, float] = {
            "frequency": m.frequency_rad_s / p.frequency_rad_s - 1.0,
            "u": m.first_harmonic["u"] / p.amplitude - 1.0,
        }
        for key in ("z", "theta", "q"):
            out[key] = m.first_harmonic[key] / p.amplitudes[key] - 1.0
        return out

    def to_dict(self) -> dict[str, Any]:
        """``predicted``, ``amplitude``, ``frequency_rad_s`` at the top, then the details."""
        p = self.prediction
        out: dict[str, Any] = {
            "predicted": p.predicted,
            "amplitude": json_number(p.amplitude),
            "frequency_rad_s": json_number(p.frequency_rad_s),
            "prediction": p.to_dict(),
            "alternative": None if self.alternative is None else self.alternative.to_dict(),
            "measured": None if self.measured is None else self.measured.to_dict(),
            "relative_difference": {k: json_number(v) for k, v in self.comparison().items()},
        }
        return out

    def _repr_html_(self) -> str:
        return tables.limit_cycle_html(self)

    def plot(self, **kwargs: Any) -> Any:
        """Describing-function plot (:func:`~.plots.describing_function_figure`)."""
        return describing_function_figure(self.prediction, **kwargs)


def _drop_dead_states(sys: ct.StateSpace) -> ct.StateSpace:
    """Remove states that no output and no other state sees (an integral with ``ki = 0``).

    Such a state changes nothing from input to output, but its pole (``z = 1``
    for a held integral) would stay in the closed loop's eigenvalues.
    (:func:`control.minreal` does this for state spaces only with slycot.)
    """
    A, C = np.asarray(sys.A), np.asarray(sys.C)
    keep = [
        j
        for j in range(sys.nstates)
        if np.any(C[:, j] != 0.0) or np.any(np.delete(A[:, j], j) != 0.0)
    ]
    names = [sys.state_labels[j] for j in keep]
    return ct.ss(
        A[np.ix_(keep, keep)],
        np.asarray(sys.B)[keep, :],
        C[:, keep],
        sys.D,
        dt=sys.dt,
        inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
        states=names,
        name=sys.name,
    )


def saturation_linear_part(
    design: Config | LoopModels, law: ct.StateSpace | None = None, *, anti_windup: bool = True
) -> ct.StateSpace:
    """``H``: the loop seen by the saturation, from ``δ_cmd`` to ``−u`` (``z_ref = 0``).

    ``u = K_y·P·δ_cmd + K_δ·δ_cmd`` with :func:`~.loops.open_controller_ss`
    (``K_δ`` the path through the filter's command input), so ``H = −(K_y·P + K_δ)``.

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    law : control.StateSpace, optional
        A linear law from ``[z_ref, z, theta, q]`` to ``u``, taken as given;
        default the design's.
    anti_windup : bool
        Model the conditional integration by holding the integral (for the PID:
        ``ki = 0``, :meth:`~depth_design.control.base.ControlLaw.held_integral_ss`);
        ignored when ``law`` is given or the design's law has no such form (its
        linear part is then taken as given).

    Returns
    -------
    control.StateSpace
        Discrete SISO, named ``H_saturation``.
    """
    m = as_models(design)
    if law is None:
        held = m.law.held_integral_ss() if anti_windup else None
        law = m.law_ss() if held is None else _drop_dead_states(held)
    K = open_controller_ss(m, law)
    P = plant_outputs(m, None, full_state="delta_act" in K.input_labels)
    # the plant's outputs and δ_cmd itself, so that the controller's states appear once in H
    P_aug = ct.ss(
        P.A,
        P.B,
        np.vstack([P.C, np.zeros((1, P.nstates))]),
        np.vstack([P.D, np.ones((1, 1))]),
        dt=P.dt,
    )
    H = -(K[:, 1:] * P_aug)
    return _drop_dead_states(
        ct.ss(
            H.A,
            H.B,
            H.C,
            H.D,
            dt=H.dt,
            inputs=["delta_cmd"],
            outputs=["minus_u"],
            name="H_saturation",
        )
    )


def _df_minus(a: float, F: Any, target: float) -> float:
    return float(F.describing_function(a)) - target


def _closed_loop_stable(H: ct.StateSpace, gain: float) -> bool:
    poles = np.atleast_1d(ct.feedback(gain * H, 1).poles())
    return (
        bool(np.all(np.abs(poles) < 1.0))
        if H.isdtime(strict=True)
        else bool(np.all(poles.real < 0.0))
    )


def predict_limit_cycle(
    design: Config | LoopModels,
    law: ct.StateSpace | None = None,
    *,
    anti_windup: bool = True,
    n_amplitudes: int = 120,
) -> DescribingFunctionPrediction:
    """Describing-function prediction of a saturation limit cycle.

    Parameters
    ----------
    design : Config or LoopModels
        The design; ``controller.u_limit`` is the saturation.
    law : control.StateSpace, optional
        A linear law taken as given (see :func:`saturation_linear_part`).
    anti_windup : bool
        Hold the PID's integral while saturated (default); see the module notes.
    n_amplitudes : int
        Amplitudes on which :func:`control.describing_function_response` draws
        ``−1/N(a)``.

    Returns
    -------
    DescribingFunctionPrediction
    """
    if not isinstance(n_amplitudes, int) or n_amplitudes < 2:
        raise ConfigError(f"n_amplitudes must be an integer ≥ 2; got {n_amplitudes!r}")
    models = as_models(design)
    config = models.config
    d = config.controller.u_limit
    has_held = law is None and models.law.held_integral_ss() is not None
    H = saturation_linear_part(models, law, anti_windup=anti_windup)
    model = (
        "integral held while saturated"
        if has_held and anti_windup
        else ("integrator running" if has_held else "law as given")
    )
    F = ct.saturation_nonlinearity(d)
    notes: dict[str, str] = {}

    # exact candidates: phase crossovers of H with |H| > 1
    m = loop_margins(H)
    candidates = [(w, 10 ** (g / 20)) for w, g in m.phase_crossings if g < 0]  # N = 1/|H|

    # the library's intersections, on the exact response sampled as an interpolating FRD:
    # describing_function_response evaluates H(jω), which a discrete system does not accept
    w = frequency_grid(H, points_per_decade=60)
    Hw = frequency_response(H, w)
    mags = np.abs(Hw)
    keep = (mags > 0.5) & (mags < 1e6)
    w_lib = w[keep] if keep.sum() >= 2 else w
    H_frd = ct.frd(Hw[keep] if keep.sum() >= 2 else Hw, w_lib, smooth=True)
    top = max([1.0 / N for _, N in candidates], default=2.0) * 2.0
    a_max = max(d * 1.01, 4.0 * d * top / math.pi * 1.5)
    amplitudes = np.geomspace(d * 1.0001, a_max, n_amplitudes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # refinement on the FRD spline may warn
        response = ct.describing_function_response(H_frd, F, amplitudes, omega=w_lib)
    library = tuple((float(a), float(x)) for a, x in response.intersections)

    intersections: list[tuple[float, float, bool]] = []
    for w_pc, N_target in candidates:
        if N_target >= 1.0:  # pragma: no cover - excluded by g < 0
            continue
        a = brentq(_df_minus, d * (1 + 1e-12), 1e12 * d, args=(F, N_target))
        eps = 1e-3
        grows_below = not _closed_loop_stable(H, F.describing_function(a * (1 - eps)))
        decays_above = _closed_loop_stable(H, F.describing_function(a * (1 + eps)))
        intersections.append((float(a), float(w_pc), bool(grows_below and decays_above)))
    stable_ones = [x for x in intersections if x[2]]
    if not intersections:
        notes["predicted"] = (
            "no phase crossover of H with |H| > 1: −1/N(a) never meets the Nyquist curve"
        )
    elif not stable_ones:
        notes["predicted"] = "every intersection is an unstable limit cycle (Loeb)"
    if len(library) != len(intersections):
        notes["library_intersections"] = (
            f"describing_function_response found {len(library)} intersection(s), "
            f"the exact phase crossovers {len(intersections)}"
        )
    nan = math.nan
    a = w_lc = frac = nan
    amps = {"z": nan, "theta": nan, "q": nan}
    if stable_ones:
        a, w_lc, _ = min(stable_ones, key=lambda x: x[0])
        N = F.describing_function(a)
        P = plant_outputs(models, None)
        Pw = np.asarray(P(np.exp(1j * w_lc * config.scenario.ts))).reshape(3)
        amps = {k: float(abs(Pw[i]) * N * a) for i, k in enumerate(("z", "theta", "q"))}
        frac = 2.0 / math.pi * math.asin(d / a)
        if len(stable_ones) > 1:
            notes["amplitude"] = f"{len(stable_ones)} stable cycles; reported the smallest"
    return DescribingFunctionPrediction(
        predicted=bool(stable_ones),
        amplitude=a,
        frequency_rad_s=w_lc,
        amplitudes=amps,
        unsaturated_fraction=frac,
        intersections=tuple(intersections),
        library_intersections=library,
        model=model,
        u_limit=d,
        notes=notes,
        response=response,
        linear_part=H,
    )


def _upward_crossings(t: np.ndarray, s: np.ndarray) -> np.ndarray:
    i = np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
    return t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])


def _first_harmonic(t: np.ndarray, s: np.ndarray, w: float) -> float:
    X = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    coef, *_ = np.linalg.lstsq(X, s, rcond=None)
    return float(math.hypot(coef[1], coef[2]))


def measure_oscillation(result: SimulationResult, tail_fraction: float = 0.4) -> Oscillation:
    """Measure a sustained oscillation over the tail of a simulated run.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`depth_design.simulation.loop.simulate`.
    tail_fraction : float
        Fraction of the run, at its end, that is analysed (in (0, 1]).

    Returns
    -------
    Oscillation

    Examples
    --------
    >>> from depth_design.config import Config
    >>> from depth_design.simulation.loop import simulate
    >>> cfg = Config().with_(scenario={"duration": 40.0, "steps": [[0.5, 10.0]],
    ...                                "disturbance": [], "sine_amplitude": 0.0})
    >>> osc = measure_oscillation(simulate(cfg))
    >>> osc.is_limit_cycle, round(osc.frequency_rad_s, 2)
    (True, 1.01)
    """
    if not (isinstance(tail_fraction, int | float) and 0.0 < tail_fraction <= 1.0):
        raise ConfigError(
            f"tail_fraction must be a float in the range (0, 1]; got {tail_fraction!r}"
        )
    t = result.t
    t_from = float(t[-1] - tail_fraction * (t[-1] - t[0]))
    sel = t >= t_from
    tt = t[sel]
    signals = {
        "z_error": result.x[sel, 0] - result.z_ref[sel],
        "z": result.x[sel, 0],
        "theta": result.x[sel, 1],
        "q": result.x[sel, 2],
        "u": result.u_unsat[sel],
    }
    amplitudes = {k: float((v.max() - v.min()) / 2.0) for k, v in signals.items()}
    theta = signals["theta"] - signals["theta"].mean()
    ups = _upward_crossings(tt, theta)
    periods = np.diff(ups)
    n_cycles = int(periods.size)
    if n_cycles >= 1:
        period = float((ups[-1] - ups[0]) / n_cycles)
        regular = bool(np.all(np.abs(periods / period - 1.0) <= 0.15))
    else:
        period, regular = math.nan, False
    periodic = regular and n_cycles >= 2
    w = 2.0 * math.pi / period if period > 0 else math.nan
    if periodic:
        span = (tt >= ups[0]) & (tt <= ups[-1])
        harmonic = {k: _first_harmonic(tt[span], v[span], w) for k, v in signals.items()}
    else:
        harmonic = {k: math.nan for k in signals}
    return Oscillation(
        periodic=periodic,
        frequency_rad_s=float(w),
        period_s=period,
        n_cycles=n_cycles,
        t_from=t_from,
        amplitudes=amplitudes,
        first_harmonic=harmonic,
        saturated_fraction=float(np.mean(result.saturated[sel])),
    )


def limit_cycle(
    design: Config | LoopModels,
    result: SimulationResult | None = None,
    *,
    law: ct.StateSpace | None = None,
    simulate_run: bool = True,
) -> LimitCycle:
    """Describing-function prediction (both integral models) and the measured oscillation.

    Parameters
    ----------
    design : Config or LoopModels
        The design.
    result : SimulationResult, optional
        A run to measure; default a run of the design when ``simulate_run``.
    law : control.StateSpace, optional
        A linear law taken as given (then only one prediction is made).
    simulate_run : bool
        Simulate the design when no ``result`` is given (with the batch engine,
        :func:`~depth_design.simulation.batch.simulate_batch`, which equals
        :func:`~depth_design.simulation.loop.simulate` to 1e-9).

    Returns
    -------
    LimitCycle
    """
    m = as_models(design)
    prediction = predict_limit_cycle(m, law, anti_windup=True)
    held = law is None and m.law.held_integral_ss() is not None
    alternative = predict_limit_cycle(m, anti_windup=False) if held else None
    if result is None and simulate_run:
        # the design's own run, through the compiled engine (equal to simulate to 1e-9)
        result = simulate_batch([m], keep="trajectories").run(0)
    measured = None if result is None else measure_oscillation(result)
    return LimitCycle(prediction=prediction, alternative=alternative, measured=measured)
