"""The figures of an identification: the fit of each output, its residuals and their
autocorrelation.

Each function takes an :class:`~.result.Identification` and returns a
:class:`matplotlib.figure.Figure` drawn without pyplot (no GUI backend; saved as PNG
through matplotlib's Agg canvas). The signals are shown as the log has them, in the
marine convention (pitch positive nose up); the validation segment is shaded.

Examples
--------
>>> from depth_design.config import Config
>>> from depth_design.identification.experiment import run_experiment
>>> from depth_design.identification.fit import identify
>>> from dataclasses import replace
>>> cfg = Config()
>>> cfg = replace(cfg, scenario=replace(cfg.scenario, ts=0.05, discretization="zoh"))
>>> ident = identify(run_experiment(cfg, duration=30.0, seed=2).to_log())
>>> figs = identification_figures(ident)
>>> sorted(figs), len(figs["fit"].axes)
(['autocorrelation', 'fit', 'residuals'], 3)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.validation import HasAttributes, checked
from ..model.conventions import to_marine
from .log import OUTPUTS

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .result import Identification

__all__ = ["IDENTIFICATION_FIGURES", "fig_autocorrelation", "fig_fit", "fig_residuals",
           "identification_figures"]  # fmt: skip

_LABELS = {"z": ("z", "m"), "theta": ("θ", "rad"), "q": ("q", "rad/s")}
_IDENT = HasAttributes(("log", "y_hat", "n_estimation", "whiteness"), "an Identification")


def _axes(
    nrows: int, xlabel: str, title: str | None = None, height: float = 2.5
) -> tuple[Figure, np.ndarray]:
    """A figure of ``nrows`` axes one above the other, sharing the x axis labelled ``xlabel``
    at the bottom, ``title`` (if any) on the top one."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, height * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0])
    if title is not None:
        axes[0].set_title(title)
    axes[-1].set_xlabel(xlabel)
    return fig, axes


def _finish_output(ax: Any, ident: Identification, ylabel: str, legend_loc: str) -> None:
    """An output's axes over the log: the validation segment shaded, labelled, gridded."""
    log = ident.log
    if ident.n_estimation < log.n:
        t0 = log.t[ident.n_estimation]
        ax.axvspan(t0, log.t[-1], color="C2", alpha=0.08, lw=0, label="validation segment")
        ax.axvline(t0, color="C2", lw=0.8, ls="--")
    ax.set(ylabel=ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc=legend_loc, fontsize="small")


def _segmented(ident: Identification, y_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t`` and ``y_hat`` with a gap before each multiple-shooting segment's start."""
    t = ident.log.t
    info = getattr(ident, "info", None)  # an object with the figures' attributes may lack it
    if info is None or info.shooting != "multiple":
        return t, y_hat
    starts = [*info.segment_starts_s[1:], *info.validation_starts_s]
    if not starts:
        return t, y_hat
    index = np.searchsorted(t - t[0], np.asarray(starts) - 1e-9 * ident.log.ts)
    t_gap = np.insert(t.astype(float), index, np.nan)
    y_gap = np.insert(y_hat.astype(float), index, np.nan, axis=0)
    return t_gap, y_gap


@checked(ident=_IDENT)
def fig_fit(ident: Identification) -> Figure:
    """Measured and simulated ``z, θ, q`` over the log, estimation and validation marked
    (with multiple shooting, each segment's simulation drawn apart)."""
    log = ident.log
    y, y_hat = to_marine(log.y), to_marine(ident.y_hat)
    t_hat, y_hat = _segmented(ident, y_hat)
    simulated = "predicted per segment" if len(t_hat) > len(log.t) else "simulated"
    title = "Identified model: measured and simulated outputs (marine convention)"
    fig, axes = _axes(3, "time [s]", title)
    for j, (ax, name) in enumerate(zip(axes, OUTPUTS, strict=True)):
        label, unit = _LABELS[name]
        fe, fv = ident.fit["estimation_pct"][name], ident.fit["validation_pct"][name]
        fits = f"fit {fe:.1f} %" if fe is not None else "fit —"
        if fv is not None:
            fits += f", validation {fv:.1f} %"
        ax.plot(log.t, y[:, j], color="0.6", lw=0.6, label=f"{label} measured")
        ax.plot(t_hat, y_hat[:, j], color="C0", lw=1.1, label=f"{label} {simulated} ({fits})")
        _finish_output(ax, ident, f"{label} [{unit}]", "best")
    return fig


@checked(ident=_IDENT)
def fig_residuals(ident: Identification) -> Figure:
    """The residuals ``y − ŷ`` of each output over the log, with ±2 noise std."""
    log = ident.log
    e = to_marine(ident.residuals)
    fig, axes = _axes(3, "time [s]", "Residuals of the identified model (marine convention)")
    for j, (ax, name) in enumerate(zip(axes, OUTPUTS, strict=True)):
        label, unit = _LABELS[name]
        sigma = ident.noise_std[j]
        ax.plot(log.t, e[:, j], color="C3", lw=0.6, label=f"{label} − {label}̂")
        for sign in (1, -1):
            ax.axhline(sign * 2 * sigma, color="k", ls=":", lw=0.8,
                       label=f"±2σ, σ = {sigma:.3g} {unit}" if sign > 0 else None)  # fmt: skip
        _finish_output(ax, ident, f"residual [{unit}]", "upper right")
    return fig


@checked(ident=_IDENT)
def fig_autocorrelation(ident: Identification) -> Figure:
    """The residuals' normalised autocorrelation (estimation segment) with the ±1.96/√N band."""
    fig, axes = _axes(3, "lag k [samples]", height=2.2)
    for ax, name in zip(axes, OUTPUTS, strict=True):
        w = ident.whiteness[name]
        lags = np.arange(1, w.lags + 1)
        ax.vlines(lags, 0.0, w.autocorrelation, color="C0", lw=1.5)
        ax.plot(lags, w.autocorrelation, "o", color="C0", ms=3)
        ax.axhspan(-w.band, w.band, color="0.85", lw=0, label=f"±1.96/√N = ±{w.band:.3f}")
        ax.axhline(0.0, color="k", lw=0.6)
        verdict = "white" if w.passed else "NOT white"
        ax.set(ylabel=f"r_k of {_LABELS[name][0]}",
               title=f"{_LABELS[name][0]}: Ljung–Box Q = {w.q_statistic:.1f} ({w.lags} dof), "
               f"p = {w.p_value:.3g} → {verdict}")  # fmt: skip
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    return fig


IDENTIFICATION_FIGURES: dict[str, Callable[[Identification], Figure]] = {
    "fit": fig_fit,
    "residuals": fig_residuals,
    "autocorrelation": fig_autocorrelation,
}


@checked(ident=_IDENT)
def identification_figures(ident: Identification) -> dict[str, Figure]:
    """Every figure of the identification, by file stem."""
    return {name: make(ident) for name, make in IDENTIFICATION_FIGURES.items()}
