"""How well a model fits: the NRMSE fit and the whiteness test of the residuals.

**NRMSE fit** (the definition of MATLAB's ``compare``), in percent::

    fit = 100 · (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)

over the samples that are not missing: 100 % is a perfect fit, 0 % no better than
the mean, and it is negative when worse than the mean.

**Whiteness.** The residuals of a model that explains the data are white. For the
residual series ``e`` (mean removed, ``N`` samples present) the normalised
autocorrelation ``r_k = Σ_j e_j e_{j+k} / Σ_j e_j²`` for lags ``k = 1 … m`` (the biased
estimate; a sum over the pairs present when samples are missing) is compared with the
band ``±1.96/√N`` (where 95 % of the ``r_k`` of white noise lie), and the Ljung–Box
statistic

    Q = N (N + 2) Σ_{k=1}^{m} r_k² / n_k

(``n_k`` the pairs at lag ``k``: ``N − k`` without missing samples, the usual
statistic) with ``m`` degrees of freedom (``scipy.stats.chi2``) gives the p-value. The
series passes when ``p ≥ alpha`` (default 0.05): white residuals fail 5 % of the time
(a little more on short series: 6.4 % at N = 300, 5.6 % at N = 1000 for m = 25,
measured on 20 000 series). With missing samples the band is slightly wide (the
variance of ``r_k`` is ``n_k/N²``), the statistic is not.

Examples
--------
>>> import numpy as np
>>> y = np.array([1.0, 2.0, 3.0, 4.0])
>>> round(nrmse_fit(y, y + 0.1), 3)
91.056
>>> rng = np.random.default_rng(0)
>>> whiteness_test(rng.standard_normal(1000)).passed
True
>>> e = np.zeros(1000)
>>> w = rng.standard_normal(1000)
>>> for k in range(1, 1000):
...     e[k] = 0.6 * e[k - 1] + w[k]
>>> test = whiteness_test(e)
>>> test.passed, test.p_value < 1e-10, round(float(test.autocorrelation[0]), 1)
(False, True, 0.6)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import ConfigError
from ..core.records import Verdict
from ..core.validation import Array, Interval, IntInterval, checked

__all__ = ["MAX_LAG", "WhitenessTest", "nrmse_fit", "whiteness_test"]

#: The lags of the whiteness test, 1 … MAX_LAG.
MAX_LAG = 25


@checked(y=Array((None,), finite=False), y_hat=Array((None,), finite=False))
def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> float | None:
    """``100·(1 − ‖y − ŷ‖/‖y − mean(y)‖)`` over the samples where ``y`` is not NaN [%].

    Returns ``None`` when fewer than two samples are present or ``y`` is constant.
    """
    if y.shape != y_hat.shape:
        raise ConfigError(f"nrmse_fit: y and y_hat must have one shape; got {y.shape}, "
                          f"{y_hat.shape}")  # fmt: skip
    present = np.isfinite(y)
    if np.count_nonzero(present) < 2:
        return None
    yy, yh = y[present], y_hat[present]
    spread = float(np.linalg.norm(yy - yy.mean()))
    if spread == 0.0:
        return None
    return 100.0 * (1.0 - float(np.linalg.norm(yy - yh)) / spread)


@dataclass(frozen=True, eq=False)
class WhitenessTest(Verdict):
    """The whiteness test of one residual series.

    Attributes
    ----------
    n : int
        Samples present.
    lags : int
        Lags tested, 1 … ``lags``.
    autocorrelation : ndarray, shape (lags,)
        ``r_1 … r_lags``.
    band : float
        ``1.96/√n``.
    outside : int
        Lags with ``|r_k| > band`` (about 5 % of them for white noise).
    q_statistic : float
        The Ljung–Box statistic.
    p_value : float
        ``P(χ²(lags) ≥ Q)``.
    alpha : float
        The test's level.
    passed : bool
        ``p_value ≥ alpha``.
    """

    n: int
    lags: int
    autocorrelation: np.ndarray
    band: float
    outside: int
    q_statistic: float
    p_value: float
    alpha: float
    passed: bool

    def __str__(self) -> str:
        """One line: the Ljung–Box statistic, its p-value against the level, the verdict."""
        return (
            f"Ljung–Box Q = {self.q_statistic:.4g} over {self.lags} lags, p = "
            f"{self.p_value:.3g} ({'≥' if self.passed else '<'} {self.alpha:g}): "
            f"{'white' if self.passed else 'NOT white'} ({self.outside} of {self.lags} lags "
            f"outside ±{self.band:.3g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "passed": self.passed,
            "ljung_box_q": self.q_statistic,
            "dof": self.lags,
            "p_value": self.p_value,
            "alpha": self.alpha,
            "lags": self.lags,
            "band": self.band,
            "outside_band": self.outside,
            "autocorrelation": [float(r) for r in self.autocorrelation],
            "samples": self.n,
        }


@checked(
    e=Array((None,), finite=False),
    lags=IntInterval(1, None),
    alpha=Interval(0.0, 1.0, "neither"),
)
def whiteness_test(e: np.ndarray, lags: int = MAX_LAG, alpha: float = 0.05) -> WhitenessTest:
    """Autocorrelation against its 95 % band and the Ljung–Box test of a residual series.

    Parameters
    ----------
    e : ndarray, shape (N,)
        The residuals; NaN marks a missing sample.
    lags : int
        Test lags 1 … ``lags`` (default 25).
    alpha : float
        Level of the Ljung–Box test (default 0.05).

    Raises
    ------
    ConfigError
        When the series has no more than ``2·lags`` samples present.
    """
    from scipy.stats import chi2

    present = np.isfinite(e)
    n = int(np.count_nonzero(present))
    if n <= 2 * lags:
        raise ConfigError(f"whiteness_test: e must have more than {2 * lags} samples present "
                          f"for {lags} lags; got {n}")  # fmt: skip
    x = np.where(present, e - e[present].mean(), 0.0)
    m = present.astype(float)
    s0 = float(x @ x)
    r = np.empty(lags)
    pairs = np.empty(lags)
    for k in range(1, lags + 1):
        pairs[k - 1] = max(float(m[:-k] @ m[k:]), 1.0)
        r[k - 1] = float(x[:-k] @ x[k:]) / s0 if s0 > 0 else 0.0
    band = 1.96 / math.sqrt(n)
    q = float(n * (n + 2) * np.sum(r**2 / pairs))
    p = float(chi2.sf(q, lags))
    r.setflags(write=False)
    return WhitenessTest(
        n=n,
        lags=lags,
        autocorrelation=r,
        band=band,
        outside=int(np.count_nonzero(np.abs(r) > band)),
        q_statistic=q,
        p_value=p,
        alpha=alpha,
        passed=p >= alpha,
    )
