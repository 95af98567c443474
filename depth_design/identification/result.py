"""What an identification found: :class:`Identification`, its JSON, its configuration.

:func:`~.fit.identify` returns an :class:`Identification`: each parameter's value,
standard deviation and 95 % interval (:class:`Estimate`), the noise of each sensor,
the NRMSE fits of the estimation and validation segments, the whiteness tests of
the residuals, and the identified :class:`~depth_design.model.vehicle.Vehicle`.
:meth:`Identification.to_dict` (and :meth:`~Identification.to_json`) is what
``identification.json`` holds::

    {"parameters": {name: {"value", "std", "ci95": [lo, hi]}},
     "fit": {"estimation_pct": {output: pct}, "validation_pct": {output: pct}},
     "nuisance": {...}, "noise_std": {output: std}, "whiteness": {output: {...}},
     "log": {...}, "method": {...}}

and :meth:`Identification.config` the complete configuration ``identified.toml``.

Examples
--------
>>> est = Estimate(2.0, 0.01, (1.9804, 2.0196))
>>> est.to_dict()
{'value': 2.0, 'std': 0.01, 'ci95': [1.9804, 2.0196]}
>>> est.contains(2.015), est.contains(1.95)
(True, False)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.config import Config
from ..core.records import json_number
from ..model.vehicle import Vehicle
from . import tables
from .log import OUTPUTS, TrialLog
from .model import NAMES
from .statistics import WhitenessTest

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["UNITS", "Estimate", "FitInfo", "Identification"]

#: The unit of each parameter and output.
UNITS = {
    "u0": "m/s", "a1": "1/s", "a2": "1/s²", "b1": "1/s²", "tau_act": "s",
    "z0": "m", "theta0": "rad", "q0": "rad/s", "delta_act0": "rad", "delta0": "rad",
    "theta_trim": "rad",
    "z": "m", "theta": "rad", "q": "rad/s",
}  # fmt: skip


@dataclass(frozen=True)
class Estimate:
    """An estimated parameter.

    Attributes
    ----------
    value : float
        The estimate.
    std : float
        Its standard deviation, from ``cov = s²·(JᵀJ)⁻¹``.
    ci95 : tuple of 2 floats
        ``value ± 1.96·std`` (normal approximation).
    """

    value: float
    std: float
    ci95: tuple[float, float]

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the 95 % interval."""
        return self.ci95[0] <= x <= self.ci95[1]

    def to_dict(self) -> dict[str, Any]:
        """``{"value", "std", "ci95": [lo, hi]}``."""
        return {"value": self.value, "std": self.std, "ci95": [self.ci95[0], self.ci95[1]]}


@dataclass(frozen=True)
class FitInfo:
    """How a fit went (:attr:`Identification.info`).

    Attributes
    ----------
    shooting : {"single", "multiple"}
        Whether the fit simulated the whole log from one state, or segments each from its
        own.
    segment_s : float or None
        The segments' length [s] (None: single shooting).
    segments : int
        Segments of the estimation samples (1: single shooting).
    shooting_rule : str
        What chose the shooting.
    segment_starts_s : list of float
        Each segment's start, from the log's first sample [s].
    validation_segments : int
        Segments of the validation samples (multiple shooting; else 0).
    validation_starts_s : list of float
        Their starts [s].
    unstable_rate : float
        Growth rate of the identified model's unstable mode [1/s] (0: none).
    weight_iterations : int
        Iterations of the per-output weights to their fixed point.
    function_evaluations : int
        Of the residuals, by the least-squares solver.
    cost : float
        ``½·‖r‖²`` of the weighted residuals at the optimum.
    residuals : int
        Residuals fitted.
    parameters_fitted : int
        The vehicle's, the nuisance and, with multiple shooting, each further segment's
        state.
    s2 : float
        The residual variance ``‖r‖²/(m − n)``.
    condition_number : float
        Of the scaled Jacobian.
    at_bounds : list of str
        Parameters on a bound of ``[vehicle]`` (their interval is not meaningful).
    initial : dict of str to float
        The first guess of the vehicle's parameters.
    initial_from : str
        ``"given"`` or ``"equation error"``.
    """

    shooting: str
    segment_s: float | None
    segments: int
    shooting_rule: str
    segment_starts_s: list[float]
    validation_segments: int
    validation_starts_s: list[float]
    unstable_rate: float
    weight_iterations: int
    function_evaluations: int
    cost: float
    residuals: int
    parameters_fitted: int
    s2: float
    condition_number: float
    at_bounds: list[str]
    initial: dict[str, float]
    initial_from: str

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (``identification.json``'s ``method`` holds them)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`~depth_design.identification.fit.identify`.

    Attributes
    ----------
    parameters : dict of str to Estimate
        ``u0, a1, a2, b1, tau_act``.
    nuisance : dict of str to Estimate
        The state at the first sample ``z0, theta0, q0, delta_act0`` (design convention:
        pitch positive nose down), the fin angle ``delta0`` [rad] and the pitch
        ``theta_trim`` [rad] of level flight (the trim).
    noise_std : tuple of 3 floats
        The residual RMS of ``z`` [m], ``theta`` [rad], ``q`` [rad/s] on the estimation
        segment: the estimate of ``[sensor] noise_std``.
    fit : dict
        ``{"estimation_pct": {output: pct}, "validation_pct": {output: pct}}`` (NRMSE fit;
        ``None`` where not defined, e.g. without a validation segment).
    whiteness : dict of str to WhitenessTest
        The test of each output's residuals on the estimation segment.
    vehicle : Vehicle
        The identified design model.
    log : TrialLog
        The log fitted.
    n_estimation : int
        Samples of the estimation segment (the first ones).
    y_hat : ndarray, shape (n, 3)
        The model's simulated outputs over the whole log (design convention); with
        multiple shooting each segment from its own state.
    covariance : ndarray, shape (11, 11)
        Of the parameters, in the order of :data:`~.model.NAMES` (with multiple
        shooting the block of these of the whole covariance: the further segments'
        states left out).
    info : FitInfo
        How the fit went: the shooting (single or multiple, the segments' length, count
        and start times, the rule that chose it), weight iterations, function
        evaluations, cost, condition number of the scaled Jacobian, parameters on a
        bound, the first guess, the growth rate of the model's unstable mode.
    """

    parameters: dict[str, Estimate]
    nuisance: dict[str, Estimate]
    noise_std: tuple[float, float, float]
    fit: dict[str, dict[str, float | None]]
    whiteness: dict[str, WhitenessTest]
    vehicle: Vehicle
    log: TrialLog = field(repr=False)
    n_estimation: int
    y_hat: np.ndarray = field(repr=False)
    covariance: np.ndarray = field(repr=False)
    info: FitInfo = field(repr=False)

    @property
    def residuals(self) -> np.ndarray:
        """``y − ŷ`` over the whole log, ``(n, 3)``, design convention, NaN where missing."""
        return self.log.y - self.y_hat

    @property
    def correlation(self) -> np.ndarray:
        """The parameters' correlation matrix, in the order of :data:`~.model.NAMES`."""
        d = np.sqrt(np.diag(self.covariance))
        return self.covariance / np.outer(d, d)

    def estimates(self) -> dict[str, Estimate]:
        """Every estimate, the vehicle's then the nuisance parameters."""
        return {**self.parameters, **self.nuisance}

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (the shape of ``identification.json``, see the module)."""
        log = self.log
        return {
            "parameters": {k: e.to_dict() for k, e in self.parameters.items()},
            "fit": {
                part: {k: json_number(v) for k, v in values.items()}
                for part, values in self.fit.items()
            },
            "nuisance": {k: e.to_dict() for k, e in self.nuisance.items()},
            "noise_std": dict(zip(OUTPUTS, self.noise_std, strict=True)),
            "whiteness": {k: w.to_dict() for k, w in self.whiteness.items()},
            "log": {
                "path": log.path,
                "samples": log.n,
                "ts": log.ts,
                "duration_s": log.duration,
                "estimation_samples": self.n_estimation,
                "validation_samples": log.n - self.n_estimation,
                "missing": log.missing,
            },
            "method": {
                "fit": "output error (simulation error), scipy.optimize.least_squares (trf)",
                "model": "design model [z, theta, q, delta_act], zero-order hold at the log's ts",
                "weights": "per-output noise std from the residuals, iterated to a fixed point",
                "intervals": "value ± 1.96 std, cov = s²(JᵀJ)⁻¹ (normal approximation)",
                "fit_pct": "100·(1 − ‖y − ŷ‖/‖y − mean(y)‖)",
                "validation": self._validation_method(),
                "convention": "parameters and states in the design convention (pitch nose down)",
                **self.info.to_dict(),
                "correlation": {
                    "names": list(NAMES),
                    "matrix": [[float(x) for x in row] for row in self.correlation],
                },
            },
        }

    @property
    def multiple_shooting(self) -> bool:
        """Whether the fit simulated segments, each from its own state."""
        return self.info.shooting == "multiple"

    def _validation_method(self) -> str:
        if not self.multiple_shooting:
            return "simulated from the estimated state at the first sample"
        return (
            f"segments of {self.info.segment_s:g} s, each simulated from the state fitted "
            "to it with the vehicle held (a prediction up to one segment ahead)"
        )

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text (no NaN)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    def config(self, base: Config | None = None) -> Config:
        """A complete configuration of the identified vehicle, ready for ``tune``.

        ``[vehicle]`` is the identified model, ``[sensor] noise_std`` the estimated
        noise, ``[kalman] r_diag`` its square (the filter matched to the sensors) with
        ``a2_est`` unset (the filter uses the identified ``a2``), and ``[scenario] ts``
        the log's sampling time; every other key is ``base``'s (default: the paper's).
        """
        base = Config() if base is None else base
        if not isinstance(base, Config):
            from ..core.errors import ConfigError

            raise ConfigError(f"Identification.config: base must be a Config or None; got "
                              f"{type(base).__name__}")  # fmt: skip
        r_diag = tuple(max(s * s, 1e-30) for s in self.noise_std)
        return base.with_(
            vehicle=self.vehicle,
            sensor={"noise_std": tuple(self.noise_std)},
            kalman={"r_diag": r_diag, "a2_est": None},
            scenario={"ts": self.log.ts},
        )

    def plot(self) -> dict[str, Figure]:
        """The figures of the fit (:func:`~.figures.identification_figures`), by file stem."""
        from .figures import identification_figures

        return identification_figures(self)

    def _rows(self) -> list[list[Any]]:
        return [[k, e.value, e.std, e.ci95[0], e.ci95[1], UNITS[k]]
                for k, e in self.estimates().items()]  # fmt: skip

    def _output_rows(self) -> list[list[Any]]:
        rows = []
        for j, k in enumerate(OUTPUTS):
            w = self.whiteness[k]
            rows.append([k, self.noise_std[j], UNITS[k], self.fit["estimation_pct"][k],
                         self.fit["validation_pct"][k], w.p_value, w.passed])  # fmt: skip
        return rows

    def summary(self) -> str:
        """The tables a person reads: the estimates, then the fit of each output
        (:func:`~.tables.identification_summary`)."""
        return tables.identification_summary(self)

    def _shooting(self) -> str:
        if not self.multiple_shooting:
            return "single shooting"
        info = self.info
        return (
            f"multiple shooting, segments of {info.segment_s:g} s ({info.segments} "
            f"fitted, {info.validation_segments} validated: the validation fit is a "
            f"prediction up to {info.segment_s:g} s ahead)"
        )

    def __repr__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        return tables.identification_html(self)
