"""A fourth control structure is one new module and one line of the registry.

The package is copied to a temporary folder, ``tests/data/pd_structure.py`` (a PD
on the depth error with its own section ``[pd]``) is written into it as
``depth_design/control/pd.py``, and one line is added to ``STRUCTURES`` in
``control/registry.py`` — nothing else is changed. A fresh interpreter on that
copy then: reads a TOML file with ``structure = "pd"`` and a ``[pd]`` section (and
refuses an unknown key in it), writes it back, simulates it with the reference
loop and with the batch engine (which must agree to 1e-9, as every structure
does), analyses its three loops and gates them, checks its continuous loop
against ``(kd·s + kp)·G(s)`` written out here, flies a step through ``Design``,
runs a short tuner search over its search space, exports its controller (its law's
``export_step``) and replays the simulation through it, and runs ``depth-design
margins`` on the file.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import json, sys, warnings
import numpy as np
import depth_design as dd
from depth_design.analysis import analyse_design, continuous_loop
from depth_design.config import config_from_toml, config_to_toml
from depth_design.simulation import simulate_batch
from depth_design.tuning import tune

warnings.simplefilter("ignore")
out = {}
text = '[controller]\nstructure = "pd"\n[pd]\nkp = 0.016\nkd = 0.015\n'
cfg = config_from_toml(text)
out["sections"] = sorted(dd.config.SECTIONS)
out["roundtrip"] = config_from_toml(config_to_toml(cfg)) == cfg
try:
    config_from_toml('[pd]\nkq = 1.0\n')
except dd.ConfigError as exc:
    out["unknown_key"] = str(exc)
short = cfg.with_(scenario={"duration": 10.0, "steps": ((1.0, 5.0),), "disturbance": ()})
r = dd.simulate(short)
b = simulate_batch([short])
ref = r.metrics()
out["batch_vs_reference"] = max(
    abs(b.metrics["tracking.z.rmse"][0] - ref.tracking.z.rmse),
    abs(b.metrics["estimation.z.rmse"][0] - ref.estimation.z.rmse),
    abs(b.metrics["control.max_abs_delta_cmd"][0] - ref.control.max_abs_delta_cmd),
)
batch = simulate_batch([short], keep="trajectories")
out["trajectory_difference"] = float(np.max(np.abs(batch.trajectories.x[0] - r.x)))
a = analyse_design(cfg, simulate_run=False, discretization=False)
out["stable"] = {k: m.stable for k, m in a.loops.items()}
out["gate"] = a.gate().passed
L = continuous_loop(cfg)
w = 0.7j
G = 50.0 / (w * (w * w + 0.8 * w + 1.2) * (w + 2.0))
out["continuous_error"] = abs(complex(L(w)) - (0.015 * w + 0.016) * G)
d = dd.Design(cfg)
out["step_settles"] = d.step(5.0).report.settling_time_s is not None
out["with_gains"] = d.with_gains(kp=0.02).config.pd.kp
res = tune(short, structure="pd", maxiter=1, popsize=3)
out["tuned_structure"] = res.structure
out["tuned_gains"] = sorted(res.gains())
import pathlib, tempfile
from depth_design.export import write_export
from depth_design.export.check import check_export, load_python
from depth_design.system import build_models
models = build_models(short)
folder = pathlib.Path(tempfile.mkdtemp()) / "export"
write_export(models, "python", folder)
step = load_python(folder / "depth_controller.py")
out["export_difference"] = check_export(step, models).max_abs_diff
print(json.dumps(out))
"""


def test_a_fourth_structure_is_one_module_and_one_registry_line(tmp_path: Path) -> None:
    pkg = tmp_path / "depth_design"
    shutil.copytree(ROOT / "depth_design", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "tests" / "data" / "pd_structure.py", pkg / "control" / "pd.py")
    registry = pkg / "control" / "registry.py"
    text = registry.read_text()
    anchor = "    LQI.name: LQI,\n"
    assert anchor in text
    registry.write_text(
        text.replace(
            "from .pid import PID\n", "from .pid import PID\nfrom .pd import PD\n"
        ).replace(anchor, anchor + "    PD.name: PD,\n")
    )  # the one line (and its import)
    env = dict(os.environ, PYTHONPATH=str(tmp_path), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    assert "pd" in out["sections"] and out["roundtrip"]
    assert out["unknown_key"].startswith("unknown key pd.kq")
    assert out["batch_vs_reference"] < 1e-9 and out["trajectory_difference"] < 1e-9
    assert out["stable"] == {"continuous": True, "discrete": True, "estimator_loop": True}
    assert out["continuous_error"] < 1e-12
    assert out["step_settles"] and out["with_gains"] == 0.02
    assert out["tuned_structure"] == "pd" and out["tuned_gains"] == ["kd", "kp", "structure"]
    assert out["export_difference"] < 1e-12  # its exported step: simulate's to round-off
    cfg = tmp_path / "pd.toml"
    cfg.write_text('[controller]\nstructure = "pd"\n[pd]\nkp = 0.016\nkd = 0.015\n')
    cli = subprocess.run(
        [sys.executable, "-m", "depth_design", "margins", "--config", str(cfg), "--no-simulate"],
        env=env, capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    assert "design: PD kp 0.016, kd 0.015" in cli.stdout
