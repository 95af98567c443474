"""Is the Kalman filter's covariance honest? NEES and NIS over Monte Carlo runs.

For a consistent filter the normalised estimation error squared
``NEES_k = (x_k − x̂_k)ᵀ P_k⁻¹ (x_k − x̂_k)`` (posterior) is χ²-distributed with
4 degrees of freedom, and the normalised innovation squared
``NIS_k = r_kᵀ S_k⁻¹ r_k`` with 3. Over ``N`` independent runs the ensemble
average at one step, ``(1/N) Σ_i NEES_{i,k}``, is then ``χ²(4N)/N``: its
two-sided acceptance interval at confidence ``c`` is
``[χ²_{(1−c)/2}(4N)/N, χ²_{(1+c)/2}(4N)/N]`` (:func:`scipy.stats.chi2.ppf`).
Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking
and Navigation* (2001), §5.4.2.

The test (:func:`ensemble_test`): the ensemble average is compared with the
interval at every step after the filter's start-up transient; the filter
passes when at least ``required_inside`` (default 0.90) of those steps fall
inside. Under the hypothesis each step falls inside with probability ``c``
(0.95), so a consistent filter lands near 95 % and the 90 % threshold leaves
room for the correlation of the errors from step to step. Most steps below
the interval mean the covariance is larger than the errors (a conservative
filter); most above, smaller (an optimistic one).

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> runs, steps = 50, 400
>>> sums = rng.chisquare(3, (runs, steps)).sum(axis=0)
>>> test = ensemble_test("nis", sums, runs=runs, dof=3)
>>> test.passed, test.verdict
(True, 'consistent')
>>> ensemble_test("nis", 0.5 * sums, runs=runs, dof=3).verdict
'conservative'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.stats import chi2

from ..core.drawable import drawable, mark_off_scale, off_scale_note, with_note
from ..core.errors import ConfigError
from ..core.records import Verdict, json_number

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["ConsistencyTest", "chi2_bounds", "ensemble_test"]

#: Fraction of steps inside the interval a consistent filter must reach.
REQUIRED_INSIDE = 0.90


def chi2_bounds(dof: int, runs: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided acceptance interval of the ``runs``-run average of a χ²(dof) statistic.

    Examples
    --------
    >>> lo, hi = chi2_bounds(4, 100)
    >>> round(lo, 3), round(hi, 3)
    (3.46, 4.573)
    """
    if not (0.0 < confidence < 1.0):
        raise ConfigError(f"confidence must be a float in the range (0, 1); got {confidence!r}")
    if runs < 1 or dof < 1:
        raise ConfigError(f"runs and dof must be ≥ 1; got runs = {runs!r}, dof = {dof!r}")
    alpha = 1.0 - confidence
    total = dof * runs
    return (
        float(chi2.ppf(alpha / 2, total) / runs),
        float(chi2.ppf(1 - alpha / 2, total) / runs),
    )


def _fixed(x: float) -> str:
    """``x`` with three decimals, or in exponent form past 1e6 (a diverged filter's mean
    NEES of 1e299 is not three hundred digits)."""
    return f"{x:.3f}" if abs(x) < 1e6 else f"{x:.4g}"


@dataclass(frozen=True)
class ConsistencyTest(Verdict):
    """The two-sided χ² test of a filter statistic's ensemble average.

    Attributes
    ----------
    statistic : str
        ``"nees"`` or ``"nis"``.
    dof : int
        Degrees of freedom of one run's statistic at one step (4 or 3).
    runs : int
        Monte Carlo runs averaged.
    confidence : float
        Confidence level of the interval (two-sided).
    lower, upper : float
        Acceptance interval of the ``runs``-run average at one step.
    mean : float
        Mean over the tested steps of the ensemble average (``dof`` when consistent).
    first_step : int
        First tested step (the steps before are the filter's start-up transient).
    steps : int
        Number of tested steps.
    inside_fraction, below_fraction, above_fraction : float
        Fractions of the tested steps inside, below and above the interval.
    required_inside : float
        Fraction inside needed to pass.
    passed : bool
    verdict : str
        ``"consistent"``, ``"conservative"`` (covariance too large) or
        ``"optimistic"`` (covariance too small).
    ensemble_mean : ndarray, shape (n,)
        The ensemble average at every step (not serialised by :meth:`to_dict`).
    """

    statistic: str
    dof: int
    runs: int
    confidence: float
    lower: float
    upper: float
    mean: float
    first_step: int
    steps: int
    inside_fraction: float
    below_fraction: float
    above_fraction: float
    required_inside: float
    passed: bool
    verdict: str
    ensemble_mean: np.ndarray

    def __str__(self) -> str:
        """One line: the mean, the interval, the fraction inside and the verdict."""
        return (
            f"mean {_fixed(self.mean)}, {100 * self.confidence:g} % interval "
            f"[{self.lower:.3f}, {self.upper:.3f}] for {self.runs} runs; "
            f"{100 * self.inside_fraction:.1f} % of steps inside → "
            f"{'passed' if self.passed else 'failed'} ({self.verdict})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Everything but the per-step curve, JSON-ready (an infinite mean, a diverged
        filter's, as None)."""
        return {
            "mean": json_number(self.mean),
            "lower": self.lower,
            "upper": self.upper,
            "passed": self.passed,
            "verdict": self.verdict,
            "dof": self.dof,
            "runs": self.runs,
            "confidence": self.confidence,
            "first_step": self.first_step,
            "steps": self.steps,
            "inside_fraction": self.inside_fraction,
            "below_fraction": self.below_fraction,
            "above_fraction": self.above_fraction,
            "required_inside": self.required_inside,
        }

    def plot(self, t: np.ndarray | None = None) -> Figure:
        """The ensemble average over time with the acceptance interval.

        The steps whose average the log axis cannot draw (not finite, beyond
        :data:`~depth_design.core.drawable.DRAW_LIMIT` or below its inverse: a run that
        diverged) are marked on the upper edge and counted in the title.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(9, 3.6), layout="constrained")
        ax = fig.subplots()
        x = np.arange(self.ensemble_mean.size) if t is None else t
        shown, off = drawable(self.ensemble_mean, log=True)
        ax.plot(x, shown, color="C0", lw=0.7, label=f"mean {self.statistic.upper()}")
        for bound in (self.lower, self.upper):
            ax.axhline(bound, color="C3", ls="--", lw=1.0)
        ax.axhline(self.dof, color="k", lw=0.6, label=f"dof = {self.dof}")
        if self.first_step > 0:
            ax.axvline(x[self.first_step], color="0.5", ls=":", lw=1.0, label="start of the test")
        ax.set_yscale("log")
        note = off_scale_note(off, "steps")
        ax.set(
            xlabel="time [s]" if t is not None else "step",
            ylabel=f"{self.statistic.upper()} averaged over {self.runs} runs",
            title=with_note(
                f"{self.statistic.upper()}: {100 * self.inside_fraction:.1f} % of steps inside "
                f"the {100 * self.confidence:g} % interval — {self.verdict}",
                note,
            ),
        )
        mark_off_scale(ax, x, off, "not drawn (off scale)")
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3, which="both")
        return fig


def ensemble_test(
    statistic: str,
    step_sums: np.ndarray,
    *,
    runs: int,
    dof: int,
    confidence: float = 0.95,
    first_step: int = 0,
    required_inside: float = REQUIRED_INSIDE,
) -> ConsistencyTest:
    """Test the ensemble average ``step_sums / runs`` against its χ² interval.

    Parameters
    ----------
    statistic : {"nees", "nis"}
        Name of the statistic (for the report).
    step_sums : ndarray, shape (n,)
        Sum over the runs of the statistic at each step.
    runs : int
        Number of runs summed.
    dof : int
        Degrees of freedom of one run's statistic (4 for NEES, 3 for NIS).
    confidence : float
        Two-sided confidence level of the interval.
    first_step : int
        Steps before it are left out (the filter's start-up transient).
    required_inside : float
        Fraction of the tested steps that must fall inside to pass.

    Returns
    -------
    ConsistencyTest
    """
    sums = np.asarray(step_sums, dtype=float)
    if sums.ndim != 1 or sums.size == 0:
        raise ConfigError(f"step_sums must be a non-empty 1-d array; got shape {sums.shape}")
    if not (0 <= first_step < sums.size):
        raise ConfigError(f"first_step must be in [0, {sums.size - 1}]; got {first_step!r}")
    if not (0.0 < required_inside <= 1.0):
        raise ConfigError(
            f"required_inside must be a float in the range (0, 1]; got {required_inside!r}"
        )
    lower, upper = chi2_bounds(dof, runs, confidence)
    avg = sums / runs
    tested = avg[first_step:]
    below = float(np.mean(tested < lower))
    above = float(np.mean(tested > upper))
    inside = float(np.mean((tested >= lower) & (tested <= upper)))
    passed = inside >= required_inside
    if passed:
        verdict = "consistent"
    else:
        verdict = "conservative" if below >= above else "optimistic"
    mean = float(np.mean(tested))
    return ConsistencyTest(
        statistic=statistic,
        dof=dof,
        runs=runs,
        confidence=confidence,
        lower=lower,
        upper=upper,
        mean=mean if math.isfinite(mean) else math.inf,
        first_step=first_step,
        steps=int(tested.size),
        inside_fraction=inside,
        below_fraction=below,
        above_fraction=above,
        required_inside=required_inside,
        passed=bool(passed),
        verdict=verdict,
        ensemble_mean=avg,
    )
