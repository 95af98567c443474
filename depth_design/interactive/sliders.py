"""The slider tuner of a design's gains, for Jupyter: :class:`SliderTuner`.

One logarithmic slider per gain of the design's structure (the PID's ``kp``,
``ki``, ``kd``; the cascade's ``kz``, ``kiz``, ``ktheta``, ``kq``; the LQI's weights),
over the bounds its tuner searches. Each move builds the new design (its
unchanged models reused), computes the margins of every loop, the CI gate's
verdict and a reference step, and shows them — a table and two figures — in
the tuner's output area. Every evaluation is kept (:attr:`SliderTuner.history`),
and :meth:`SliderTuner.set` moves sliders from code, firing the same callback
a drag fires (how the test suite drives it headless).

ipywidgets is needed (``pip install 'depth-design[notebook]'``).

Examples
--------
>>> import depth_design as dd
>>> tuner = dd.Design.from_toml("examples/passing_pid.toml").sliders()  # doctest: +SKIP
>>> tuner  # in a notebook cell: the sliders and their output  # doctest: +SKIP
>>> view = tuner.set(kp=0.04)  # doctest: +SKIP
>>> view.gate.passed  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from matplotlib.figure import Figure

from ..analysis.gate import GateResult
from ..analysis.plots import bode_figure
from ..analysis.summary import DesignAnalysis
from ..core.errors import ConfigError
from ..core.html import Mark, html_table
from ..tuning.evaluation import StepResponse

if TYPE_CHECKING:  # pragma: no cover
    from .design import Design

__all__ = ["SliderTuner", "TunerView"]


@dataclass(frozen=True, repr=False)
class TunerView:
    """What the slider tuner shows for one set of gains.

    Attributes
    ----------
    design : Design
        The design at these gains.
    margins : DesignAnalysis
        The margins of its three loops.
    gate : GateResult
        The CI gate's verdict on them.
    step : StepResponse
        Its reference step.
    """

    design: Design
    margins: DesignAnalysis
    gate: GateResult
    step: StepResponse

    def _repr_html_(self) -> str:
        r = self.step.report
        settle = "never" if r.settling_time_s is None else f"{r.settling_time_s:.3g} s"
        head = html_table(
            ["design", "gate", "step: settling", "overshoot", "clipped"],
            [[self.design.models.law.summary(),
              Mark("PASSED" if self.gate.passed else "FAILED", self.gate.passed), settle,
              f"{r.overshoot_pct:.3g} %", f"{100 * r.saturation_fraction:.0f} %"]],
        )  # fmt: skip
        return head + self.margins._repr_html_()

    def __repr__(self) -> str:
        return (
            f"TunerView({self.design.models.law.summary()}: gate "
            f"{'PASSED' if self.gate.passed else 'FAILED'})"
        )

    def plot(self) -> Figure:
        """The Bode plot of every loop (the step is :meth:`StepResponse.plot`)."""
        return bode_figure(
            list(self.margins.loops.values()), title=self.design.models.law.summary()
        )


class SliderTuner:
    """Sliders for the gains of a design's structure, with margins, gate and step shown.

    Parameters
    ----------
    design : Design
        The starting point.
    step_size : float
        The reference step shown [m].
    step_duration : float
        Its length [s].
    ranges : mapping of str to (low, high), optional
        Slider bounds in log10 of the gain, overriding the tuner's search bounds.
    """

    def __init__(
        self,
        design: Design,
        *,
        step_size: float = 10.0,
        step_duration: float = 60.0,
        ranges: dict[str, tuple[float, float]] | None = None,
    ) -> None:
        try:
            import ipywidgets as widgets
        except ImportError:  # pragma: no cover - an optional extra
            raise ConfigError(
                "sliders need ipywidgets; install it with pip install 'depth-design[notebook]'"
            ) from None
        self.design = design
        self.step_size, self.step_duration = float(step_size), float(step_duration)
        self.history: list[TunerView] = []
        bounds = self._bounds(ranges or {})
        self.sliders = {
            name: widgets.FloatLogSlider(
                value=self._start(name, lo, hi), base=10, min=lo, max=hi, step=0.01,
                description=name, readout_format=".4g", continuous_update=False,
            )
            for name, (lo, hi) in bounds.items()
        }  # fmt: skip
        self.output = widgets.Output()
        for s in self.sliders.values():
            s.observe(self._on_change, names="value")
        self.widget = widgets.VBox([widgets.HBox(list(self.sliders.values())), self.output])
        self._show(self.evaluate())

    def _bounds(self, ranges: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        """log10 bounds of each scalar gain of the structure's search space (or ``ranges``)."""
        space = self.design.models.structure.search_space()
        own = set(self.design.gain_sections())
        out: dict[str, tuple[float, float]] = {}
        for name, lo, hi in zip(space.names, space.lower, space.upper, strict=True):
            if not name.startswith("log10:"):
                continue
            section, _, key = name[len("log10:") :].partition(".")
            if section in own:
                out[key] = (lo, hi)  # a vector's element as "q_diag[0]"
        for name, (lo, hi) in ranges.items():
            if name not in out:
                raise ConfigError(
                    f"sliders: ranges names {name!r}, not a gain of structure "
                    f"{self.design.structure!r}; allowed: {', '.join(out)}"
                )
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"sliders: ranges[{name!r}] must be (low, high), low < high")
            out[name] = (float(lo), float(hi))
        return out

    def _gain(self, key: str) -> Any:
        """The design's value of the gain ``key`` (from the structure's gain sections), or
        None."""
        value = None
        for section in self.design.gain_sections():
            sec = self.design.config.section(section)
            if hasattr(sec, key):
                value = getattr(sec, key)
        return value

    def _start(self, name: str, lo: float, hi: float) -> float:
        """The design's own value of a gain (an element ``key[i]`` of a vector), clipped to
        the slider; the middle of the slider when it is not positive."""
        key, _, index = name.partition("[")
        value = self._gain(key)
        if index and value is not None:
            value = value[int(index.rstrip("]"))]
        if not isinstance(value, int | float) or value <= 0:
            return float(10 ** ((lo + hi) / 2))
        return float(min(max(value, 10**lo), 10**hi))

    def _gains(self, values: dict[str, float]) -> dict[str, Any]:
        """Slider values as :meth:`Design.with_gains` takes them (vector elements gathered)."""
        out: dict[str, Any] = {}
        vectors: dict[str, dict[int, float]] = {}
        for name, value in values.items():
            key, _, index = name.partition("[")
            if index:
                vectors.setdefault(key, {})[int(index.rstrip("]"))] = float(value)
            else:
                out[key] = float(value)
        for key, items in vectors.items():
            base = list(self._gain(key))
            for i, v in items.items():
                base[i] = v
            out[key] = tuple(base)
        return out

    def evaluate(self, **gains: float) -> TunerView:
        """The view at the sliders' gains, with ``gains`` changed (nothing is moved)."""
        values = {name: s.value for name, s in self.sliders.items()} | gains
        d = self.design.with_gains(**self._gains(values))
        view = TunerView(
            design=d, margins=d.margins(), gate=d.check(),
            step=d.step(self.step_size, self.step_duration),
        )  # fmt: skip
        self.history.append(view)
        return view

    def set(self, **gains: float) -> TunerView:
        """Move sliders from code (the observers fire as on a drag); the last view."""
        for name, value in gains.items():
            if name not in self.sliders:
                raise ConfigError(
                    f"set: {name!r} is not a slider; sliders: {', '.join(self.sliders)}"
                )
            self.sliders[name].value = value
        return self.history[-1]

    @property
    def current(self) -> TunerView:
        """The last view shown."""
        return self.history[-1]

    def _on_change(self, _change: Any = None) -> None:
        self._show(self.evaluate())

    def _show(self, view: TunerView) -> None:
        from IPython import get_ipython
        from IPython.display import display

        if get_ipython() is None:  # not in a notebook: nothing to draw into (history kept)
            return
        self.output.clear_output(wait=True)
        with self.output:
            display(view)
            display(view.plot())
            display(view.step.plot())

    def _ipython_display_(self) -> None:
        from IPython.display import display

        display(self.widget)

    def __repr__(self) -> str:
        return f"SliderTuner({', '.join(self.sliders)}; {len(self.history)} views)"
