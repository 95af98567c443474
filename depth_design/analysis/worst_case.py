"""Worst-case margins over a parameter box, and the box's robust stability scale.

:func:`worst_case_margins` answers, for a fixed design and a box of uncertain
parameters (:class:`~.uncertainty.UncertainBox`), what the *worst* plant of the
box does to each loop (continuous, discrete, estimator): the smallest upper gain
margin (``gm_db``), the lower gain margin nearest 0 dB (``gm_lower_db``), the
smallest ``|PM|`` (``pm_deg``), the smallest disk margin (``disk_margin``) and the
largest closed-loop pole index (``stability_index``), each with the parameters
that attain it. It is found by optimisation over the box, not by sampling:

1. every vertex of the box and a space-filling (scrambled Sobol) sample of it;
2. from the worst two vertices and the worst two sampled points of each
   criterion, a bounded compass search (a generalised pattern search: poll
   ``x ± h·e_i`` clipped to the box, move to the best improving poll, halve ``h``
   when none improves, stop at ``h < 1e-3`` of the half-width or 60 polls);
3. the worst point of each criterion re-analysed on the analysis layer's default
   frequency grid.

A criterion's value at a plant whose closed loop is unstable is not a margin
(the margins of an unstable loop are meaningless): such a plant ranks below every
stable one, the more unstable the lower, and the worst case is reported as
unstable (``value`` ``None``) with the parameters of the most unstable plant
found. The search evaluates many points per call because the margins cost
little per loop over a stack and much per call
(:func:`~.stacked_margins.stacked_margins`); scipy's local optimisers evaluate
one point at a time, which is why the polls of all searches are evaluated
together here.

The search is checked against a uniform sample of the box (10 000 plants by
default) through the same vectorised margins: the worst case reported is never
better than the worst sampled plant (when the sample finds a worse plant, the
search is restarted from it and the result says so, ``search_beaten_by_sample``),
and the result says by how much the search's worst case is worse than the
sample's (``gap``).

:func:`robust_stability_scale` is the largest factor by which the box's
half-widths can be multiplied before some plant in it destabilises a loop
(bisection on the factor, the worst-case stability search inside), with the
destabilising parameters: the idea of MATLAB's ``robstab`` on these loops.

Examples
--------
>>> from depth_design.config.toml import load_config
>>> from depth_design.analysis.uncertainty import UncertainBox
>>> cfg = load_config("examples/passing_pid.toml")
>>> box = UncertainBox.parse("b1=±20%", cfg)
>>> wc = worst_case_margins(cfg, box, n_samples=200, scale=False)
>>> w = wc.worst["continuous"]["gm_db"]
>>> round(w.value, 3), w.parameters  # gain grows with b1: the worst GM at b1 = 3
(6.17, {'b1': 3.0})
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.stats import qmc

from ..config.config import Config
from ..core.errors import ConfigError
from ..system.loops import LOOP_KEYS
from ..system.models import LoopModels, as_models
from . import tables
from .gate import CriterionResult, GateResult, GateThresholds
from .requirements import MarginRequirements, worst_shortfalls
from .stacked_margins import SEARCH_POINTS_PER_DECADE, StackedMargins
from .uncertainty import UncertainBox, box_loops

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "CRITERIA",
    "RobustStability",
    "WorstCase",
    "WorstCaseMargins",
    "robust_stability_scale",
    "worst_case_margins",
]

#: The margins sought, by their JSON keys.
CRITERIA = ("gm_db", "gm_lower_db", "pm_deg", "disk_margin")
#: Every criterion of a loop: the margins and the closed-loop pole index.
_ALL = (*CRITERIA, "stability_index")
_STEP0 = 0.5
_STEP_MIN = 1e-3
_POLLS = 60
_CHUNK = 2000


@dataclass(frozen=True)
class WorstCase:
    """One criterion's worst plant in the box.

    Attributes
    ----------
    value : float or None
        The criterion there (dB, deg, α, or the pole index: largest ``Re p``, or ``|p|``
        of a discrete loop); ``None`` when the plant's closed loop is unstable (a margin
        of an unstable loop means nothing) or the margin is infinite (no crossing).
    parameters : dict of str to float
        The plant's parameters (absolute values).
    stable : bool
        Whether that plant's closed loop is stable.
    stability_index : float
        Its largest ``Re p`` (continuous) or ``|p|`` (discrete).
    infinite : bool
        The margin is infinite there (no crossing) and everywhere the search looked.
    """

    value: float | None
    parameters: dict[str, float]
    stable: bool
    stability_index: float
    infinite: bool = False
    u: np.ndarray = field(default_factory=lambda: np.zeros(0), compare=False, repr=False)

    def cell(self, criterion: str = "") -> str:
        """The value as a table shows it: ``unstable``, ``∞``, or the number (for the
        ``stability_index`` criterion the pole index, stable or not)."""
        if criterion == "stability_index":
            return f"{self.stability_index:.6g}"
        if not self.stable:
            return "unstable"
        return "∞" if self.value is None else f"{self.value:.4g}"

    def describe(self, unit: str = "") -> str:
        where = ", ".join(f"{k}={v:.4g}" for k, v in self.parameters.items())
        if not self.stable:
            return f"unstable (pole {self.stability_index:.4g}) at {where}"
        if self.value is None:
            return f"∞ at {where}"
        return f"{self.value:.4g}{unit} at {where}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": self.value,
            "parameters": dict(self.parameters),
            "stable": self.stable,
            "stability_index": float(self.stability_index),
        }


@dataclass(frozen=True)
class RobustStability:
    """The robust stability scale of one loop.

    Attributes
    ----------
    value : float
        The largest factor on the box's half-widths with every plant stable (to a
        relative ``1e-3``); 0 when the nominal loop is unstable.
    parameters : dict of str to float
        The destabilising plant found just past it (absolute), or, when
        :attr:`reached_limit`, the worst plant at the limit.
    reached_limit : bool
        Stable up to the largest scale the parameters allow (:attr:`limit_reason`);
        the scale is then at least :attr:`value`.
    limit_reason : str
        The parameter that bounds the scale (``"tau_act > 0"``).
    """

    value: float
    parameters: dict[str, float]
    reached_limit: bool = False
    limit_reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": self.value,
            "parameters": dict(self.parameters),
            "reached_limit": self.reached_limit,
            "limit_reason": self.limit_reason,
        }


# ----------------------------------------------------------------------------- evaluation


class _Evaluator:
    """The criteria of chosen loops at points of the box, counted."""

    def __init__(self, m: LoopModels, box: UncertainBox, scale: float, ppd: int) -> None:
        self.m, self.box, self.scale, self.ppd = m, box, scale, ppd
        self.count = 0
        self._points: dict[tuple[str, int | None, bytes], StackedMargins] = {}

    def badness(self, loop: str, u: np.ndarray, poles_only: bool = False) -> np.ndarray:
        """``(len(_ALL), N)``: each criterion as a number to minimise (see the module
        notes), at the points ``u``; with ``poles_only`` only the stability row is
        filled (the others ``inf``)."""
        out = np.full((len(_ALL), u.shape[0]), np.inf)
        for i in range(0, u.shape[0], _CHUNK):
            part = u[i : i + _CHUNK]
            stack = box_loops(self.m, self.box, part, self.scale, [loop])[loop]
            self.count += part.shape[0]
            if poles_only:
                out[-1, i : i + part.shape[0]] = -stack.stability_index()
                continue
            sm = stack.margins(points_per_decade=self.ppd)
            out[:, i : i + part.shape[0]] = _badness(sm)
        return out

    def point_margins(self, loop: str, u: np.ndarray, ppd: int | None) -> StackedMargins:
        """The margins of ``loop`` at the one point ``u`` on the grid ``ppd``, analysed once
        (the criteria of a loop often share their worst point, and all share the nominal)."""
        key = (loop, ppd, u.tobytes())
        if key not in self._points:
            self.count += 1
            stack = box_loops(self.m, self.box, u[None, :], self.scale, [loop])[loop]
            self._points[key] = stack.margins(points_per_decade=ppd)
        return self._points[key]


def _badness(sm: StackedMargins) -> np.ndarray:
    bound = 1.0 if sm.dt is not None else 0.0
    excess = sm.stability_index - bound
    assert sm.disk_margin is not None
    measures = np.stack([sm.gm_upper_db, -sm.gm_lower_db, np.abs(sm.pm_deg), sm.disk_margin])
    measures = np.where(np.isnan(measures), np.inf, measures)
    unstable = -1.0 - np.maximum(excess, 0.0)
    rows = np.where(sm.stable[None, :], measures, unstable[None, :])
    return np.vstack([rows, -excess[None, :]])


def _compass(
    f: Any, starts: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Bounded compass search from each start at once (see the module notes).

    ``f(U) -> (N,)`` values to minimise. Returns the end points, their values and every
    evaluated ``(U, values)`` batch (each poll is a plant analysed; the caller keeps the
    best of them all).
    """
    x, fx = starts.copy(), values.copy()
    S, d = x.shape
    h = np.full(S, _STEP0)
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    directions = np.vstack([np.eye(d), -np.eye(d)])
    for _ in range(_POLLS):
        active = np.flatnonzero(h >= _STEP_MIN)
        if active.size == 0:
            break
        polls = np.clip(x[active, None, :] + h[active, None, None] * directions[None], -1, 1)
        P = polls.reshape(-1, d)
        fp = f(P).reshape(active.size, 2 * d)
        seen.append((P, fp.reshape(-1)))
        best = np.argmin(fp, axis=1)
        fb = fp[np.arange(active.size), best]
        with np.errstate(invalid="ignore"):  # inf − inf: no move
            better = fb < fx[active] - 1e-12 * (1.0 + np.abs(fx[active]))
        moved = active[better]
        x[moved] = polls[better, best[better]]
        fx[moved] = fb[better]
        h[active[~better]] *= 0.5
    return x, fx, seen


def _search_loop(
    ev: _Evaluator, loop: str, seeds: list[np.ndarray], poles_only: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The worst point of every criterion of ``loop`` (rows of :data:`_ALL`): starts from
    the worst of each seed set, compass searches, the best of all points analysed."""
    rows = [len(_ALL) - 1] if poles_only else list(range(len(_ALL)))
    all_u = np.vstack(seeds)
    all_b = ev.badness(loop, all_u, poles_only)
    offsets = np.cumsum([0] + [s.shape[0] for s in seeds])
    best_u = np.zeros((len(_ALL), all_u.shape[1]))
    best_b = np.full(len(_ALL), np.inf)
    for r in rows:
        # the worst two of each seed set start a search; their values are known already
        picked = np.concatenate([
            a + np.argsort(all_b[r, a:b], kind="stable")[:2]
            for a, b in itertools.pairwise(offsets)
        ])  # fmt: skip
        S, first = np.unique(all_u[picked], axis=0, return_index=True)
        f0 = all_b[r, picked[first]]

        def f(U: np.ndarray, r: int = r) -> np.ndarray:
            return ev.badness(loop, U, poles_only)[r]

        xe, fe, seen = _compass(f, S, f0)
        cand_u = np.vstack([all_u, xe, *(p for p, _ in seen)])
        cand_b = np.concatenate([all_b[r], fe, *(v for _, v in seen)])
        i = int(np.argmin(cand_b))
        best_u[r], best_b[r] = cand_u[i], cand_b[i]
    return best_u, best_b


def _seeds(box: UncertainBox, n_fill: int, seed: int) -> list[np.ndarray]:
    fill = qmc.Sobol(box.dim, scramble=True, seed=np.random.default_rng(seed)).random(n_fill)
    return [box.vertices(), 2.0 * fill - 1.0]


# ------------------------------------------------------------------------------ the result


@dataclass(frozen=True, eq=False)
class WorstCaseMargins:
    """Worst-case margins of a design over a parameter box (:func:`worst_case_margins`).

    Attributes
    ----------
    box : UncertainBox
        The box.
    nominal : dict
        ``loop → criterion → WorstCase`` at the nominal plant (its value, or unstable).
    worst : dict
        ``loop → criterion → WorstCase`` found by the search.
    sampled_worst : dict or None
        The same for the uniform sample (``None`` without one).
    n_samples : int
        Plants in the sample.
    beaten_by_sample : tuple of (str, str)
        ``(loop, criterion)`` pairs where the sample found a worse plant than the search
        from the box's vertices and fill (the search then restarted from it).
    robust_stability : dict or None
        ``loop → RobustStability``.
    evaluations : int
        Plants analysed (search, sample and scale).
    seconds : dict of str to float
        Wall time of the search, the sample and the scale.
    """

    box: UncertainBox
    nominal: dict[str, dict[str, WorstCase]]
    worst: dict[str, dict[str, WorstCase]]
    sampled_worst: dict[str, dict[str, WorstCase]] | None
    n_samples: int
    beaten_by_sample: tuple[tuple[str, str], ...]
    robust_stability: dict[str, RobustStability] | None
    evaluations: int
    seconds: dict[str, float]
    models: LoopModels | None = field(default=None, repr=False)

    @property
    def robust_stability_scale(self) -> RobustStability | None:
        """The smallest loop's scale (the box's), or ``None`` when not computed."""
        if not self.robust_stability:
            return None
        return min(self.robust_stability.values(), key=lambda r: r.value)

    def gap(self, loop: str, criterion: str) -> float | None:
        """How much worse the search's worst case is than the sample's (≥ 0; in the
        criterion's unit, ``|·|`` for the lower GM and the PM), or ``None``."""
        if self.sampled_worst is None:
            return None
        a, b = self.worst[loop][criterion], self.sampled_worst[loop][criterion]
        if not (a.stable and b.stable) or a.value is None or b.value is None:
            return None
        if criterion == "stability_index":
            return float(a.value - b.value)
        return float(_magnitude(criterion, b.value) - _magnitude(criterion, a.value))

    def gate(self, thresholds: MarginRequirements | None = None) -> GateResult:
        """The requirements applied to the worst case, loop by loop (``worst_case.<loop>``):
        stable over the box, gain margin both ways, phase margin, disk margin (``Ms`` is
        not sought over the box: a bound on it is checked on the nominal loops only)."""
        t = thresholds or GateThresholds()
        checks: list[CriterionResult] = []
        for loop, crits in self.worst.items():
            checks.extend(_worst_checks(f"worst_case.{loop}", crits, t, self.discrete(loop)))
        return GateResult(checks=tuple(checks), thresholds=t)

    def discrete(self, loop: str) -> bool:
        return loop != "continuous"

    def to_dict(self) -> dict[str, Any]:
        """``box``, ``nominal``, ``worst_case`` → loop → criterion → ``{"value",
        "parameters", …}``, ``sampled_worst`` (same shape), ``gap``,
        ``robust_stability_scale`` → ``{"value", "parameters", "loop", …}``, ``by_loop``,
        the counts and the times."""
        out: dict[str, Any] = {
            "box": self.box.to_dict(),
            "nominal": {
                k: {c: w.to_dict() for c, w in v.items()} for k, v in self.nominal.items()
            },
            "worst_case": {
                k: {c: w.to_dict() for c, w in v.items()} for k, v in self.worst.items()
            },
            "sampled_worst": None
            if self.sampled_worst is None
            else {
                k: {c: w.to_dict() for c, w in v.items()} for k, v in self.sampled_worst.items()
            },
            "n_samples": self.n_samples,
            "gap": None
            if self.sampled_worst is None
            else {k: {c: self.gap(k, c) for c in v} for k, v in self.worst.items()},
            "search_beaten_by_sample": [list(p) for p in self.beaten_by_sample],
            "evaluations": self.evaluations,
            "seconds": self.seconds,
        }
        rs = self.robust_stability_scale
        if rs is not None and self.robust_stability is not None:
            loop = next(k for k, v in self.robust_stability.items() if v is rs)
            out["robust_stability_scale"] = rs.to_dict() | {
                "loop": loop,
                "by_loop": {k: v.to_dict() for k, v in self.robust_stability.items()},
            }
        else:
            out["robust_stability_scale"] = None
        return out

    def table(self) -> str:
        """A readable table: per loop and criterion, nominal, worst case and where, sampled
        (:func:`~.tables.worst_case_table`)."""
        return tables.worst_case_table(self)

    def __str__(self) -> str:
        return self.table()

    def _repr_html_(self) -> str:
        return tables.worst_case_html(self)

    def sweep(self, loop: str, criterion: str, j: int, points: int = 41) -> tuple[
        np.ndarray, np.ndarray, np.ndarray
    ]:  # fmt: skip
        """``criterion`` of ``loop`` along parameter ``j`` of the box, the others at that
        margin's worst plant: the parameter's ``points`` values, the margin (signed, NaN
        where the loop is unstable) and whether each plant's loop is stable."""
        if self.models is None:
            raise ConfigError("the worst case was computed without its models: nothing to plot")
        w = self.worst[loop][criterion]
        U = np.tile(w.u, (points, 1))
        U[:, j] = np.linspace(-1.0, 1.0, points)
        sm = box_loops(self.models, self.box, U, 1.0, [loop])[loop].margins(
            points_per_decade=SEARCH_POINTS_PER_DECADE
        )
        y = _signed_rows(sm)[CRITERIA.index(criterion)]
        return self.box.absolute(U)[:, j], np.where(sm.stable, y, np.nan), sm.stable

    def shown_criteria(self) -> list[str]:
        """The criteria some plant of the box has a margin of (no lower gain margin, say,
        leaves that one out); the first when none has."""
        return [
            c for c in CRITERIA
            if any(v[c].stable and v[c].value is not None for v in self.worst.values())
        ] or list(CRITERIA[:1])  # fmt: skip

    def plot(self, points: int = 41) -> Figure:
        """Each margin against each parameter, the others at that margin's worst plant
        (:func:`~depth_design.analysis.worst_case_figure.worst_case_figure`)."""
        from .worst_case_figure import worst_case_figure

        if self.models is None:
            raise ConfigError("the worst case was computed without its models: nothing to plot")
        return worst_case_figure(self, points)


def _signed_rows(sm: StackedMargins) -> np.ndarray:
    assert sm.disk_margin is not None
    return np.stack([sm.gm_upper_db, sm.gm_lower_db, sm.pm_deg, sm.disk_margin])


def _magnitude(criterion: str, value: float) -> float:
    return abs(value) if criterion in ("gm_lower_db", "pm_deg") else value


def _cell(x: float | None) -> str:
    if x is None:
        return "∞"
    return f"{x:.4g}"


def _worst_checks(
    key: str, crits: Mapping[str, WorstCase], t: MarginRequirements, discrete: bool
) -> list[CriterionResult]:
    out = []
    s = crits["stability_index"]
    what, bound = ("|p|", 1.0) if discrete else ("Re(p)", 0.0)
    ok = s.stable
    out.append(CriterionResult(
        key, "stable", ok, s.stability_index, bound, 0.0 if ok else s.stability_index - bound,
        f"{key}: stable {'ok' if ok else 'FAILED'}: largest {what} over the box "
        f"{s.stability_index:.4g} at {_where(s)}, needs {what} < {bound:g}",
    ))  # fmt: skip
    short = worst_shortfalls(crits, t, discrete)
    up, down = crits["gm_db"], crits["gm_lower_db"]
    gm = [(w, abs(w.value)) for w in (up, down) if w.stable and w.value is not None]
    unstable = next((w for w in (up, down) if not w.stable), None)
    if unstable is not None:
        out.append(_unstable(key, "gain_margin", unstable, t.min_gm_db))
    else:
        w, v = min(gm, key=lambda p: p[1]) if gm else (up, math.inf)
        out.append(_margin(key, "gain_margin", w, v, float(short.gain), t.min_gm_db, " dB",
                           f"worst |GM| {_fmtv(v, ' dB')}", f"≥ {t.min_gm_db:g} dB"))  # fmt: skip
    pm = crits["pm_deg"]
    if not pm.stable:
        out.append(_unstable(key, "phase_margin", pm, t.min_pm_deg))
    else:
        v = math.inf if pm.value is None else abs(pm.value)
        out.append(_margin(key, "phase_margin", pm, v, short.pm, t.min_pm_deg, "°",
                           f"worst |PM| {_fmtv(v, '°')}", f"≥ {t.min_pm_deg:g}°"))  # fmt: skip
    if t.min_disk_margin is not None:
        dm = crits["disk_margin"]
        if not dm.stable:
            out.append(_unstable(key, "disk_margin", dm, t.min_disk_margin))
        else:
            v = math.inf if dm.value is None else dm.value
            out.append(_margin(key, "disk_margin", dm, v, short.disk, t.min_disk_margin, "",
                               f"worst α {_fmtv(v, '')}", f"≥ {t.min_disk_margin:g}"))  # fmt: skip
    return out


def _where(w: WorstCase) -> str:
    return ", ".join(f"{k}={v:.6g}" for k, v in w.parameters.items())


def _fmtv(v: float, unit: str) -> str:
    return "∞" if math.isinf(v) else f"{v:.4g}{unit}"


def _margin(
    key: str, criterion: str, w: WorstCase, value: float, shortfall: float, threshold: float,
    unit: str, measured: str, needs: str,
) -> CriterionResult:  # fmt: skip
    ok = shortfall <= 0
    short = 0.0 if ok else shortfall
    msg = (
        f"{key}: {criterion} {'ok' if ok else 'FAILED'}: {measured} at {_where(w)}, needs "
        f"{needs}" + ("" if ok else f", short by {short:.3g}{unit}")
    )
    return CriterionResult(key, criterion, ok, value, threshold, short, msg)


def _unstable(key: str, criterion: str, w: WorstCase, threshold: float) -> CriterionResult:
    msg = (
        f"{key}: {criterion} FAILED: the closed loop is unstable at {_where(w)} "
        f"(pole {w.stability_index:.4g}): the margin is meaningless"
    )
    return CriterionResult(key, criterion, False, None, threshold, math.inf, msg)


# ------------------------------------------------------------------------------ the search


def _worst_point(ev: _Evaluator, loop: str, c: str, u: np.ndarray, ppd: int | None) -> WorstCase:
    """The criterion ``c`` of ``loop`` at the point ``u``, on the grid ``ppd``."""
    sm = ev.point_margins(loop, np.asarray(u, dtype=float), ppd)
    stable = bool(sm.stable[0])
    index = float(sm.stability_index[0])
    params = ev.box.parameters(u, ev.scale)
    if c == "stability_index":
        return WorstCase(index, params, stable, index, False, u.copy())
    value = float(_signed_rows(sm)[CRITERIA.index(c), 0])
    if not stable:
        return WorstCase(None, params, False, index, False, u.copy())
    if not math.isfinite(value):
        return WorstCase(None, params, True, index, True, u.copy())
    return WorstCase(value, params, True, index, False, u.copy())


def _nominal(
    m: LoopModels, box: UncertainBox, loops: Sequence[str]
) -> dict[str, dict[str, WorstCase]]:
    ev = _Evaluator(m, box, 1.0, 0)
    u = np.zeros(box.dim)
    return {loop: {c: _worst_point(ev, loop, c, u, None) for c in _ALL} for loop in loops}


def worst_case_margins(
    design: Config | LoopModels,
    box: UncertainBox | str,
    *,
    n_samples: int = 10_000,
    seed: int = 0,
    n_fill: int = 64,
    scale: bool = True,
    loops: Sequence[str] = LOOP_KEYS,
) -> WorstCaseMargins:
    """The worst case of every loop's margins over ``box`` (see the module notes).

    Parameters
    ----------
    design : Config or LoopModels
        The design, held fixed.
    box : UncertainBox or str
        The box, or its ``--uncertain`` spec.
    n_samples : int
        Plants of the uniform check sample (0: none).
    seed : int
        Seeds the Sobol fill and the sample.
    n_fill : int
        Points of the space-filling sample that seeds the search (a power of 2).
    scale : bool
        Also compute the robust stability scale of every loop.
    loops : sequence of str
        The loops (default all three).

    Returns
    -------
    WorstCaseMargins
    """
    m = as_models(design)
    if isinstance(box, str):
        box = UncertainBox.parse(box, m.config)
    if not (isinstance(n_samples, int) and n_samples >= 0):
        raise ConfigError(f"n_samples must be an integer ≥ 0; got {n_samples!r}")
    if not (isinstance(n_fill, int) and n_fill >= 2 and n_fill & (n_fill - 1) == 0):
        raise ConfigError(f"n_fill must be a power of 2 ≥ 2; got {n_fill!r}")
    t0 = time.perf_counter()
    ev = _Evaluator(m, box, 1.0, SEARCH_POINTS_PER_DECADE)
    seeds = _seeds(box, n_fill, seed)
    found = {loop: _search_loop(ev, loop, seeds, False) for loop in loops}
    t_search = time.perf_counter() - t0
    sampled: dict[str, dict[str, WorstCase]] | None = None
    beaten: list[tuple[str, str]] = []
    t1 = time.perf_counter()
    if n_samples:
        U = box.sample(n_samples, seed)
        sampled = {}
        for loop in loops:
            b = ev.badness(loop, U)
            best = np.argmin(b, axis=1)
            sampled[loop] = {
                c: _worst_point(ev, loop, c, U[best[r]], None) for r, c in enumerate(_ALL)
            }
            bu, bb = found[loop]
            for r, c in enumerate(_ALL):
                if math.isfinite(b[r, best[r]]) and b[r, best[r]] < bb[r] - 1e-9 * (
                    1 + abs(bb[r])
                ):
                    # the sample found a worse plant: search on from it
                    beaten.append((loop, c))

                    def f(V: np.ndarray, r: int = r, loop: str = loop) -> np.ndarray:
                        return ev.badness(loop, V)[r]

                    xe, fe, _ = _compass(f, U[best[r]][None], b[r, best[r] : best[r] + 1])
                    bu[r], bb[r] = xe[0], fe[0]
    t_sample = time.perf_counter() - t1
    worst = {
        loop: {c: _worst_point(ev, loop, c, found[loop][0][r], None) for r, c in enumerate(_ALL)}
        for loop in loops
    }
    if sampled is not None:  # on the default grid, the sample's worst may still rank lower
        for loop in loops:
            for c in _ALL:
                w, s = worst[loop][c], sampled[loop][c]
                if _rank(c, s) < _rank(c, w):
                    worst[loop][c] = s
                    if (loop, c) not in beaten:
                        beaten.append((loop, c))
    t2 = time.perf_counter()
    robust = (
        {loop: robust_stability_scale(m, box, loop=loop, seed=seed, n_fill=n_fill)
         for loop in loops} if scale else None
    )  # fmt: skip
    t_scale = time.perf_counter() - t2
    return WorstCaseMargins(
        box=box, nominal=_nominal(m, box, loops), worst=worst, sampled_worst=sampled,
        n_samples=n_samples, beaten_by_sample=tuple(beaten), robust_stability=robust,
        evaluations=ev.count, seconds={"search": t_search, "sample": t_sample, "scale": t_scale},
        models=m,
    )  # fmt: skip


def _rank(c: str, w: WorstCase) -> float:
    """The number the search minimises, for a point already analysed."""
    if c == "stability_index":
        return -w.stability_index
    if not w.stable:
        return -1.0 - max(w.stability_index, 0.0)
    if w.value is None:
        return math.inf
    return _magnitude(c, w.value)


def robust_stability_scale(
    design: Config | LoopModels,
    box: UncertainBox | str,
    *,
    loop: str = "continuous",
    seed: int = 0,
    n_fill: int = 64,
    rtol: float = 1e-3,
) -> RobustStability:
    """The largest factor on the box's half-widths with every plant's ``loop`` stable.

    Bisection on the factor ``s``: at each ``s`` the largest closed-loop pole index over
    the scaled box is sought as :func:`worst_case_margins` seeks a criterion (vertices,
    Sobol fill, compass search, on the poles alone), and ``s`` is stable when it stays
    below the bound. The bracket starts at ``[0, min(limit, 1)]`` and doubles while
    stable, up to the scale the parameters allow
    (:attr:`~.uncertainty.UncertainBox.limit_scale`, or 1000).

    Examples
    --------
    >>> from depth_design.config.toml import load_config
    >>> cfg = load_config("examples/passing_pid.toml")
    >>> r = robust_stability_scale(cfg, "b1=±20%")
    >>> round(r.value, 2), round(r.parameters["b1"], 2)  # b1 → 0 leaves the loop marginal
    (5.0, 0.0)
    """
    m = as_models(design)
    if isinstance(box, str):
        box = UncertainBox.parse(box, m.config)
    if loop not in LOOP_KEYS:
        raise ConfigError(f"loop must be one of {', '.join(LOOP_KEYS)}; got {loop!r}")
    limit = min(box.limit_scale, 1000.0) * (1.0 - 1e-9)
    reason = box.limit_reason if box.limit_scale <= 1000.0 else "the scale 1000"
    seeds = _seeds(box, n_fill, seed)

    def worst(s: float) -> tuple[bool, np.ndarray]:
        ev = _Evaluator(m, box, s, SEARCH_POINTS_PER_DECADE)
        u, b = _search_loop(ev, loop, seeds, True)
        return bool(b[-1] > 0), u[-1]  # −(index − bound) > 0: stable

    nominal_ok, _u0 = worst(0.0)
    if not nominal_ok:
        return RobustStability(0.0, box.parameters(np.zeros(box.dim), 0.0))
    lo, hi = 0.0, min(1.0, limit)
    ok, u_hi = worst(hi)
    while ok:
        lo = hi
        if hi >= limit:
            return RobustStability(hi, box.parameters(u_hi, hi), True, reason)
        hi = min(2.0 * hi, limit)
        ok, u_hi = worst(hi)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        ok, u_mid = worst(mid)
        if ok:
            lo = mid
        else:
            hi, u_hi = mid, u_mid
    return RobustStability(lo, box.parameters(u_hi, hi))
