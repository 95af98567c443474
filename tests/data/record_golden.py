"""Record the reference values of ``golden.json`` from a checkout of depth_design.

The values were recorded from commit e0087f6 (the layout before the package was
split into layers) with::

    python tests/data/record_golden.py tests/data/golden.json

and ``tests/test_golden.py`` checks the current code against them: the same
configurations must give the same trajectories, metrics, margins, Monte Carlo
summaries and tuned designs. The script only uses names that both layouts
provide (it looks a name up in the new layout first, then in the old one).

What is recorded, for each configuration of :data:`CASES`:

* ``simulate``: every metric of ``metrics.json``, the trajectories every
  :data:`EVERY` steps, and the sum and sum of squares of every trajectory column
  over the whole run;
* ``batch``: the batch engine's per-run metrics for seeds 0, 1, 2;
* ``analysis``: ``depth-design margins --json`` for a few designs;
* ``montecarlo``: a 24-run campaign's summary without its timings;
* ``tuning``: short, seeded searches of a PID and a cascade.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import depth_design as dd

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: The tuned designs as they were committed when the values were recorded (``examples/``
#: holds the designs tuned since, on another cost).
DESIGNS = Path(__file__).resolve().parent / "golden_designs"
#: Steps between the recorded trajectory samples.
EVERY = 200


def _name(*candidates: str) -> Any:
    """The first of ``module:attribute`` that imports."""
    for c in candidates:
        mod, attr = c.split(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"none of {candidates} found")


metrics_dict = _name("depth_design.simulation:metrics_dict", "depth_design.metrics:metrics_dict")
simulate_batch = _name(
    "depth_design.simulation:simulate_batch", "depth_design.batch:simulate_batch"
)
flatten_metrics = _name(
    "depth_design.simulation:flatten_metrics", "depth_design.batch:flatten_metrics"
)


def _cases() -> dict[str, dd.Config]:
    paper = dd.Config()
    passing = dd.load_config(EXAMPLES / "passing_pid.toml")
    cascade = dd.load_config(DESIGNS / "cascade.toml")
    lqi = dd.load_config(DESIGNS / "lqi.toml")
    faults = dd.Faults(
        dropout_probability=0.1, dropout_windows=((20.0, 22.0),), outlier_rate=0.01,
        nis_gate=16.27, stuck_windows=((50.0, 51.0),), gate_max_rejections=5,
    )  # fmt: skip

    def sc(cfg: dd.Config, **kw: Any) -> dd.Config:
        return replace(cfg, scenario=replace(cfg.scenario, **kw))

    def ctl(cfg: dd.Config, **kw: Any) -> dd.Config:
        return replace(cfg, controller=replace(cfg.controller, **kw))

    return {
        "paper": paper,
        "paper_zoh": sc(paper, discretization="zoh"),
        "paper_measurement": ctl(paper, feedback="measurement"),
        "passing": passing,
        "passing_truth": ctl(passing, feedback="truth"),
        "passing_faults": replace(passing, faults=faults),
        "passing_process_noise": sc(
            replace(passing, kalman=replace(passing.kalman, a2_est=1.0)),
            process_noise_std=(0.01, 0.003, 0.003, 0.001),
        ),
        "tuned_pid": dd.load_config(DESIGNS / "tuned_pid.toml"),
        "cascade": cascade,
        "cascade_faults": replace(cascade, faults=faults),
        "cascade_measurement": ctl(cascade, feedback="measurement"),
        "lqi": lqi,
        "lqi_truth_zoh": sc(ctl(lqi, feedback="truth"), discretization="zoh"),
        "lqi_faults": replace(lqi, faults=faults),
    }


CASES = _cases()
ANALYSED = ("paper", "passing", "cascade", "lqi", "paper_zoh", "passing_truth")
CAMPAIGNS = {
    "paper": "u0=±10%,a2=±20%,b1=±20%,tau_act=±30%",
    "passing_faults": "a2=±20%,kp=±10%",
    "cascade": "a2=±20%,b1=±20%",
    "lqi": "tau_act=±30%",
}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)  # "nan", "inf", "-inf"
    return x


def _simulate(cfg: dd.Config) -> dict[str, Any]:
    r = dd.simulate(cfg)
    cols = r.columns()
    return {
        "metrics": metrics_dict(r),
        "samples": {k: np.asarray(v, dtype=float)[::EVERY] for k, v in cols.items()},
        "sums": {k: float(np.nansum(v)) for k, v in cols.items()},
        "sums_sq": {k: float(np.nansum(np.asarray(v, dtype=float) ** 2)) for k, v in cols.items()},
    }


def _batch(cfg: dd.Config) -> dict[str, Any]:
    runs = [replace(cfg, sensor=replace(cfg.sensor, seed=s)) for s in (0, 1, 2)]
    b = simulate_batch(runs)
    return {k: [float(x) for x in v] for k, v in b.metrics.items()}


def _without_timings(d: dict[str, Any]) -> dict[str, Any]:
    # the timings, and how a campaign ran (resumed chunks, a lost worker's recomputed ones):
    # not its results
    drop = {"elapsed_s", "wall_time_s", "runs_per_s", "resumed", "recomputed_chunks"}
    out = {}
    for k, v in d.items():
        if k in drop:
            continue
        out[k] = _without_timings(v) if isinstance(v, dict) else v
    return out


def record_tuning() -> dict[str, Any]:
    """Short, seeded searches of a PID and a cascade on a 20 s scenario (timings left out)."""
    tune_pid = _name("depth_design.tuning:tune_pid")
    tune_cascade = _name("depth_design.tuning:tune_cascade")
    short = replace(
        CASES["passing"],
        scenario=replace(CASES["passing"].scenario, duration=20.0, steps=((2.0, 10.0),)),
    )
    pid = tune_pid(short, seed=3, maxiter=2, popsize=4)
    cas = tune_cascade(
        replace(CASES["cascade"], scenario=short.scenario), seed=1, maxiter=1, popsize=3
    )
    return {"pid": _without_timings(pid.to_dict()), "cascade": _without_timings(cas.to_dict())}


def record() -> dict[str, Any]:
    out: dict[str, Any] = {"every": EVERY, "simulate": {}, "batch": {}, "analysis": {},
                           "montecarlo": {}, "tuning": {}}  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, cfg in CASES.items():
            out["simulate"][name] = _simulate(cfg)
            out["batch"][name] = _batch(cfg)
        analyse_design = _name("depth_design.analysis:analyse_design")
        run_montecarlo = _name(
            "depth_design.campaigns:run_montecarlo", "depth_design.montecarlo:run_montecarlo"
        )
        for name in ANALYSED:
            out["analysis"][name] = analyse_design(CASES[name]).to_dict()
        for name, vary in CAMPAIGNS.items():
            mc = run_montecarlo(CASES[name], 24, vary=vary, progress=False)
            out["montecarlo"][name] = _without_timings(mc.to_dict())
        out["tuning"] = record_tuning()
    return _jsonable(out)


if __name__ == "__main__":
    path = Path(sys.argv[1])
    path.write_text(json.dumps(record(), indent=None, separators=(",", ":")) + "\n")
    print(f"wrote {path} ({path.stat().st_size} bytes)")
