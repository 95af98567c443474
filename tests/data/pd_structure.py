"""A fourth control structure, for the test that a structure is one module and one registry line.

``tests/test_plugin_structure.py`` copies the package, writes this file as
``depth_design/control/pd.py``, adds one line to the registry and runs the
toolkit on it. The structure is a PD on the depth error with its own section
``[pd]``: ``u = kp·e + kd·(e − e_prev)/ts`` (no derivative at k = 0),
``δ_cmd = clip(u, ±u_limit)``.

Its law is written twice, as every structure's is: its python-control block (the
reference the engines are checked against) and its step, once
(:meth:`PdLaw.export_step`), from which the batch engine's compiled step and the
exported C, Python and JSON are rendered.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import control as ct
import numpy as np

from ..core.params import param
from ..core.validation import Interval, validate_dataclass
from .base import (
    CONTROL_LAW_INPUTS,
    ControlLaw,
    ControlStructure,
    LawContext,
    LawSignals,
    SearchSpace,
    StepWriter,
    saturation_block,
)

__all__ = ["PD", "Pd"]


@dataclass(frozen=True)
class Pd:
    """Gains of the PD (``[pd]``)."""

    kp: float = param(0.02, Interval(0.0, None, "left"), "proportional gain", "rad/m")
    kd: float = param(0.02, Interval(0.0, None, "left"), "derivative gain", "rad·s/m")

    def __post_init__(self) -> None:
        validate_dataclass(self, "pd")


class PdLaw(ControlLaw):
    structure = "pd"
    inputs = CONTROL_LAW_INPUTS

    def __init__(self, ctx: LawContext) -> None:
        self.gains: Pd = ctx.sections["pd"]
        self.ts, self.u_limit = ctx.ts, ctx.u_limit

    def controller(self) -> ct.InterconnectedSystem:
        kp, kd, ts = self.gains.kp, self.gains.kd, self.ts

        def out(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
            e = u[0] - u[1]
            return np.array([kp * e + kd * x[1] * (e - x[0]) / ts])

        def upd(t: float, x: Any, u: Any, params: dict[str, Any]) -> np.ndarray:
            return np.array([u[0] - u[1], 1.0])

        pd = ct.nlsys(upd, out, inputs=["z_ref", "z"], outputs=["u"],
                      states=["e_prev", "primed"], dt=ts, name="pd")  # fmt: skip
        sat = saturation_block(self.u_limit, ts)
        return ct.interconnect(
            [pd, sat], inplist=["z_ref", "z"], outlist=["delta_cmd", "u"], inputs=["z_ref", "z"],
            outputs=["delta_cmd", "u"], dt=ts,
        )  # fmt: skip

    def law_ss(self) -> ct.StateSpace:
        kp, kd, ts = self.gains.kp, self.gains.kd, self.ts
        d = kp + kd / ts
        return ct.ss(
            [[0.0]], [[1.0, -1.0, 0.0, 0.0]], [[-kd / ts]], [[d, -d, 0.0, 0.0]], dt=ts,
            inputs=CONTROL_LAW_INPUTS, outputs=["u"], states=["e_prev"],
        )  # fmt: skip

    def error_law(self) -> tuple[ct.TransferFunction, ct.StateSpace]:
        return ct.tf([self.gains.kd, self.gains.kp], [1.0]), self.law_ss()[0, 0]

    def continuous_loop(self, plant: ct.StateSpace, depth: ct.TransferFunction) -> ct.LTI:
        L = self.error_law()[0] * depth
        return ct.tf(L.num, L.den, name="L_continuous", inputs="e", outputs="z")

    def export_step(self, w: StepWriter, signals: LawSignals) -> tuple[Any, Any]:
        kp = w.const("KP", self.gains.kp, "rad/m", "proportional gain (pd.kp)")
        kd = w.const("KD", self.gains.kd, "rad·s/m", "derivative gain (pd.kd)")
        ts = w.const("TS", self.ts, "s", "sampling time (scenario.ts)")
        lim = w.const("U_LIMIT", self.u_limit, "rad", "command limit (controller.u_limit_deg)")
        e_prev = w.state("pd_e_prev", "m", "previous depth error")
        primed = w.state("pd_primed", "1", "0 before the first step, then 1")
        e = w.let("e", signals.z_ref - signals.z)
        u = w.let("u", kp * e + kd * primed * (e - e_prev) / ts)
        d = w.let("delta_cmd", w.clip(u, lim))
        w.update("pd_e_prev", e)
        w.update("pd_primed", 1.0)
        return u, d

    def summary(self) -> str:
        return f"PD kp {self.gains.kp:g}, kd {self.gains.kd:g}"

    def sentence(self) -> str:
        return f"PD kp = {self.gains.kp:g}, kd = {self.gains.kd:g}"

    def heading(self) -> str:
        return self.sentence()

    def parameters(self) -> dict[str, Any]:
        return {"structure": "pd", "kp": self.gains.kp, "kd": self.gains.kd}


class PdStructure(ControlStructure):
    name = "pd"
    title = "a PD on the depth error"
    sections: ClassVar[dict[str, type]] = {"pd": Pd}
    error_feedback = True

    def build(self, ctx: LawContext) -> PdLaw:
        return PdLaw(ctx)

    def search_space(self) -> SearchSpace:
        return SearchSpace.of("pd", (("log10:pd.kp", -3.0, -0.5), ("log10:pd.kd", -3.0, 0.0)))

    def apply(self, config: Any, values: Mapping[str, float]) -> Any:
        out = replace(config, controller=replace(config.controller, structure="pd"))
        if not values:
            return out
        return replace(out, pd=Pd(kp=values["pd.kp"], kd=values["pd.kd"]))


PD = PdStructure()
