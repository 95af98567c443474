"""The exported controller (C, Python, JSON) against the reference loop.

Reference values: ``simulate``'s ``delta_cmd`` on the paper's scenario (80 s at 50 Hz),
the run the export must equal. Tolerances: 1e-12 rad in double (the same operations
in the same order but for numpy's summation order and LAPACK's 3 × 3 inverse); in
float :func:`depth_design.export.check.tolerance` (0.1 % of the command limit, 3.5e-4 rad
for the paper's 20°: single precision's round-off through the covariance recursion and the
integrals), and on the paper's 80 s the measured 4.5e-5 rad with a margin, 1e-4 rad.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from depth_design import Config
from depth_design.cli import main
from depth_design.config.toml import load_config
from depth_design.control.base import ControlLaw
from depth_design.control.pid import PidLaw
from depth_design.control.program import C_DOUBLE, PYTHON, LawProgram
from depth_design.core.errors import ConfigError
from depth_design.estimation.kalman import steady_state_kalman_gain
from depth_design.export import C_FLAGS, export_files, write_export
from depth_design.export.check import (
    c_compiler,
    check_export,
    closed_loop,
    compile_c,
    load_python,
    replay,
    tolerance,
)
from depth_design.model.faults import Faults
from depth_design.simulation.loop import simulate
from depth_design.system import build_models

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Every sensor fault the loop knows, and the NIS gate that gives way.
FAULTS = Faults(
    dropout_probability=0.05, dropout_windows=((20.0, 21.0),), outlier_rate=0.01,
    nis_gate=16.27, stuck_windows=((40.0, 41.0),), gate_max_rejections=5,
)  # fmt: skip
DOUBLE = 1e-12

# the paper's design is unstable, and says so on every run: the toolkit's warning, not the test's
pytestmark = pytest.mark.filterwarnings("ignore::depth_design.system.warnings.DepthDesignWarning")

needs_cc = pytest.mark.skipif(
    c_compiler() is None, reason="no C compiler on this machine (make setup installs gcc)"
)


def _config(structure: str, faults: bool = False, feedback: str | None = None) -> Config:
    cfg = {
        "pid": Config(),
        "cascade": load_config(EXAMPLES / "cascade.toml"),
        "lqi": load_config(EXAMPLES / "lqi.toml"),
        "remus-lqi": load_config(EXAMPLES / "remus100_lqi.toml"),
    }[structure]
    if faults:
        cfg = replace(cfg, faults=FAULTS)
    if feedback is not None:
        cfg = replace(cfg, controller=replace(cfg.controller, feedback=feedback))
    return cfg


CASES = {
    "pid": ("pid", False, None),
    "pid-faults": ("pid", True, None),
    "cascade-faults": ("cascade", True, None),
    "lqi-faults": ("lqi", True, None),
    "pid-measurement-faults": ("pid", True, "measurement"),
    # a real vehicle: REMUS 100 the truth plant, its identified design model the filter's
    "remus-lqi": ("remus-lqi", False, None),
}


@pytest.fixture(scope="module", params=list(CASES))
def run(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> SimpleNamespace:
    """A design, its simulate run of the paper's scenario, and its three exports."""
    models = build_models(_config(*CASES[request.param]))
    result = simulate(models)
    out = tmp_path_factory.mktemp(f"export-{request.param}")
    for fmt, single, name in (("c", False, "c"), ("c", True, "c_float"), ("python", False, "py")):
        write_export(models, fmt, out / name, single=single, force=True)
    return SimpleNamespace(name=request.param, models=models, result=result, out=out)


def test_python_export_equals_simulate(run: SimpleNamespace) -> None:
    check = check_export(load_python(run.out / "py" / "depth_controller.py"), run.models,
                         run.result)  # fmt: skip
    assert check.max_abs_diff <= DOUBLE, check
    if "faults" in run.name:  # the faults were exercised: dropouts, rejections, saturation
        assert check.missing > 100
    if run.name.startswith("pid"):  # the paper's loop limit-cycles on its limit
        assert check.saturated > 1000


@needs_cc
def test_c_export_equals_simulate_in_double_and_float(run: SimpleNamespace) -> None:
    double = check_export(compile_c(run.out / "c"), run.models, run.result)
    assert double.max_abs_diff <= DOUBLE, double
    single = check_export(compile_c(run.out / "c_float", single=True), run.models, run.result)
    bound = tolerance(run.models, True)
    assert single.max_abs_diff <= (bound if run.name.startswith("remus") else min(bound, 1e-4))
    # float is not double: the check could tell them apart
    assert single.max_abs_diff > double.max_abs_diff


@needs_cc
def test_closed_loop_of_the_exported_controller_flies_simulate_s_trajectory(
    tmp_path: Path,
) -> None:
    """The paper's design (unstable, limit-cycling under the 20° limit) with the exported C and
    Python controllers against its plant: the same trajectory as simulate's."""
    models = build_models(Config())
    result = simulate(models)
    write_export(models, "c", tmp_path / "c")
    write_export(models, "c", tmp_path / "c_float", single=True)
    write_export(models, "python", tmp_path / "py")
    for step in (compile_c(tmp_path / "c"), load_python(tmp_path / "py" / "depth_controller.py")):
        flown = closed_loop(step, models)
        assert np.max(np.abs(flown.x - result.x)) < 1e-9, step.label
        assert np.max(np.abs(flown.delta_cmd - result.delta_cmd)) < 1e-9, step.label
    flown = closed_loop(compile_c(tmp_path / "c_float", single=True), models)
    assert np.max(np.abs(flown.x[:, 0] - result.x[:, 0])) < 1e-3  # float: within a millimetre


def test_steady_state_gain_export_equals_an_independent_steady_state_filter(
    tmp_path: Path,
) -> None:
    """With --steady-state-gain the export is the filter x = x⁻ + M (y − C x⁻), M from
    control.dlqe, and the law's python-control controller: computed here with numpy and
    the law's own ``controller()`` from the same readings, to 1e-12."""
    models = build_models(_config("lqi", faults=False))
    result = simulate(models)
    write_export(models, "python", tmp_path / "py", steady_state_gain=True)
    got = replay(load_python(tmp_path / "py" / "depth_controller.py"), result)
    f = models.filter_model
    M, _ = steady_state_kalman_gain(models.config.kalman, f)
    ctrl = models.controller()
    xc = np.zeros(ctrl.nstates)
    xp = np.array(models.config.kalman.x0, dtype=float)
    want = np.empty(len(got))
    for k, y in enumerate(result.y):
        x = xp + M @ (y - f.C @ xp)
        uc = np.array([result.signals.z_ref[k], *x])  # z_ref, z, theta, q, delta_act
        want[k] = float(ctrl.output(0.0, xc, uc)[0])
        xc = ctrl.dynamics(0.0, xc, uc)
        xp = f.A @ x + f.B[:, 0] * want[k]
    assert np.max(np.abs(got - want)) <= DOUBLE
    # and simulate, whose gain starts from P0, differs while it converges
    assert np.max(np.abs(got - result.delta_cmd)) > 1e-3


def test_json_alone_rebuilds_the_controller(tmp_path: Path) -> None:
    """A controller built from the JSON document alone (filterpy for the filter, its step's
    expressions evaluated in order) gives simulate's commands to 1e-12."""
    models = build_models(_config("cascade", faults=True))
    result = simulate(models)
    doc = json.loads(next(iter(export_files(models, "json").values())))
    filt, law = doc["filter"], doc["law"]
    assert filt["KF_F"]["value"] == models.filter_model.A.tolist()
    assert filt["KF_Q"]["unit"] and law["constants"]["KZ"]["value"] == models.config.cascade.kz
    assert doc["nis_gate"] == FAULTS.nis_gate and doc["gate_max_rejections"] == 5
    assert doc["command_limit"]["deg"] == pytest.approx(20.0, abs=1e-12)
    # the filter from the document's numbers alone
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=4, dim_z=3, dim_u=1)
    kf.F, kf.H = np.array(filt["KF_F"]["value"]), np.array(filt["KF_H"]["value"])
    kf.B = np.array(filt["KF_B"]["value"])[:, None]
    kf.Q, kf.R = np.diag(filt["KF_Q"]["value"]), np.diag(filt["KF_R"]["value"])
    kf.P, kf.x = np.diag(filt["KF_P0"]["value"]), np.array(filt["KF_X0"]["value"])[:, None]
    names = {n: (np.array(c["value"]) if isinstance(c["value"], list) else c["value"])
             for n, c in {**filt, **law["constants"]}.items()}  # fmt: skip
    names["clip"] = lambda x, lim: min(max(x, -lim), lim)
    state = SimpleNamespace(**{n: 0.0 for n in law["states"]})
    rejections, got = 0, []
    for k, y in enumerate(result.y):
        if np.all(np.isfinite(y)):
            r = y - kf.H @ kf.x[:, 0]
            S = kf.H @ kf.P @ kf.H.T + kf.R
            if not r @ np.linalg.solve(S, r) <= doc["nis_gate"] and rejections < 5:
                rejections += 1
            else:
                kf.update(y)
                rejections = 0
        fed = dict(zip(("fb_z", "fb_theta", "fb_q", "fb_delta_act"), kf.x[:, 0], strict=True))
        env = {**names, "s": state, "z_ref": float(result.signals.z_ref[k]), **fed}
        for item in law["step"]:
            env[item["name"]] = eval(item["value"], {}, env)
        nexts = {i["state"]: eval(i["value"], {}, env) for i in law["next"]}
        for n, v in nexts.items():
            setattr(state, n, v)
        got.append(env["delta_cmd"])
        kf.predict(u=np.array([[env["delta_cmd"]]]))
    assert np.max(np.abs(np.array(got) - result.delta_cmd)) <= DOUBLE


@needs_cc
def test_generated_c_is_self_contained_and_the_flags_are_live(tmp_path: Path) -> None:
    models = build_models(_config("lqi", faults=True))
    header, source = export_files(models, "c").values()
    for text in (header, source):
        assert text.isascii()
        assert "malloc" not in text and "free(" not in text
    includes = re.findall(r"#include\s+(\S+)", source + header)
    assert sorted(includes) == ['"depth_controller.h"', "<math.h>"]
    # the only calls: clip (not recursive) and isfinite; no function calls itself
    code = re.sub(r"/\*.*?\*/", "", source, flags=re.S)  # the comments aside
    calls = set(re.findall(r"\b([A-Za-z_]\w*)\s*\(", code)) - {"for", "if", "return"}
    assert calls == {"clip", "isfinite", "depth_controller_init", "depth_controller_step"}
    clip_body = source[source.index("static real clip") :].split("}", 1)[0]
    assert clip_body.count("clip(") == 1
    assert "-Werror" in C_FLAGS and "-Wpedantic" in C_FLAGS and "-std=c99" in C_FLAGS
    # clean under a stricter set too, which an autopilot's build may use (double and float)
    import subprocess

    cc = c_compiler()
    assert cc is not None
    stricter = ["-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes",
                "-Wmissing-prototypes", "-Wcast-qual", "-Wundef"]  # fmt: skip
    for single in (False, True):
        h, c = export_files(models, "c", single=single).values()
        (tmp_path / "depth_controller.h").write_text(h)
        (tmp_path / "depth_controller.c").write_text(c)
        done = subprocess.run(
            [cc, *C_FLAGS, *stricter, "-c", str(tmp_path / "depth_controller.c"),
             "-o", str(tmp_path / "depth_controller.o")], capture_output=True, text=True,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
    # the flags are enforced: one unused variable fails the compile
    (tmp_path / "depth_controller.h").write_text(header)
    (tmp_path / "depth_controller.c").write_text(
        source.replace("int kf_ok = 1;", "int kf_ok = 1;\n    int unused = 0;")
    )
    with pytest.raises(ConfigError, match="unused"):
        compile_c(tmp_path)


# --------------------------------------------------------------------------- the CLI


def test_cli_export_check_writes_the_files_and_reports(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "py"
    assert main(["export", "--format", "python", "--out", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    assert "depth_controller.py (" in text and "equal to simulate within 1e-12 rad" in text
    assert [p.name for p in out.iterdir()] == ["depth_controller.py"]
    assert main(["export", "--format", "json", "--out", str(tmp_path / "j")]) == 0
    doc = json.loads((tmp_path / "j" / "depth_controller.json").read_text())
    assert doc["structure"] == "pid" and doc["law"]["constants"]["KP"]["value"] == 1.2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "python", "--float"], "--float applies to --format c only"),
        (["--format", "json", "--check"], "--check applies to --format c or python"),
        (["--format", "fortran"], "invalid choice: 'fortran'"),
    ],
)
def test_cli_bad_options_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    out = tmp_path / "out"
    with pytest.raises(SystemExit) if "fortran" in args else _nothing():
        status = main(["export", *args, "--out", str(out)])
        assert status == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


class _nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return False


def _write_config(path: Path, cfg: Config) -> Path:
    from depth_design.config.toml import config_to_toml

    path.write_text(config_to_toml(cfg))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"feedback": "truth"}, "controller.feedback must be 'estimate' or 'measurement'"),
        ({"export_step": True}, "has no exported step"),
    ],
)
def test_cli_designs_that_cannot_be_exported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    change: dict[str, object], message: str,
) -> None:  # fmt: skip
    cfg = Config()
    if "feedback" in change:
        cfg = replace(cfg, controller=replace(cfg.controller, feedback="truth"))
    else:  # a structure that writes no exported step
        monkeypatch.setattr(PidLaw, "export_step", ControlLaw.export_step)
    path = _write_config(tmp_path / "d.toml", cfg)
    out = tmp_path / "out"
    assert main(["export", "--config", str(path), "--format", "c", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_cli_a_schedule_is_not_exported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from depth_design.config.schedule import Schedule

    cfg = Config()
    c = cfg.controller
    schedule = Schedule(points=((8.0, c.kp, c.ki, c.kd), (12.0, c.kp, c.ki, c.kd)))
    path = _write_config(tmp_path / "s.toml", replace(cfg, schedule=schedule))
    out = tmp_path / "o"
    assert main(["export", "--config", str(path), "--format", "c", "--out", str(out)]) == 2
    assert "a gain schedule cannot be exported" in capsys.readouterr().err
    assert not out.exists()


def test_cli_existing_output_needs_force_and_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["export", "--format", "c", "--out", str(out)]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert main(["export", "--format", "c", "--out", str(out), "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["depth_controller.c", "depth_controller.h"]


def test_cli_a_failed_check_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from depth_design.export import check

    monkeypatch.setattr(check, "DOUBLE_TOLERANCE", 0.0)  # round-off now counts as a mismatch
    out = tmp_path / "out"
    assert main(["export", "--format", "python", "--out", str(out), "--check"]) == 1
    assert "differs from simulate by" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    # over an older export, with --force: the old folder is kept whole
    out.mkdir()
    (out / "depth_controller.py").write_text("# the old export\n")
    assert main(["export", "--format", "python", "--out", str(out), "--check", "--force"]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert (out / "depth_controller.py").read_text() == "# the old export\n"


# ------------------------------------------------------------------ the step's program


def test_program_renders_python_s_order_with_full_parentheses() -> None:
    p = LawProgram()
    a, b = p.const("A", 1.5, "1", "a"), p.state("b", "1", "b")
    v = a * b + b / 2.0 - -a
    assert PYTHON.render(v) == "(((A * s.b) + (s.b / 2.0)) - (-A))"
    cond = p.or_(p.ne(v, 0.0), p.ne(b, a))
    assert C_DOUBLE.render(p.select(cond, a, b)) == (
        "((((((A * s->b) + (s->b / 2.0)) - (-A)) != 0.0) || (s->b != A)) ? A : s->b)"
    )
    # the rendering evaluates as Python evaluates the expression
    b_val = 0.7
    assert eval(PYTHON.render(v), {"A": 1.5, "s": SimpleNamespace(b=b_val)}) == (
        1.5 * b_val + b_val / 2.0 - -1.5
    )


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p: p.const("kp", 1.0, "", ""), "upper case"),
        (lambda p: p.state("X", "", ""), "lower case"),
        (lambda p: p.state("kf_acc", "", ""), "uses itself"),
        (lambda p: p.let("for", 1.0), "identifier"),
        (lambda p: (p.const("K", 1.0, "", ""), p.const("K", 2.0, "", "")), "different values"),
        (lambda p: p.update("nope", 1.0), "not a declared state"),
        (lambda p: bool(p.state("b", "", "")), "no truth value"),
        (lambda p: p.const("K", math.inf, "", "k"), "must be finite"),
    ],
)
def test_program_rejects_what_would_not_compile(call: object, message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        call(LawProgram())  # type: ignore[operator]


def test_every_state_needs_its_next_value() -> None:
    p = LawProgram()
    p.state("a", "", "")
    with pytest.raises(ValueError, match="no next value to a"):
        p.check_complete()


# ------------------------------------------------------------------------- the docs page

DOCS = Path(__file__).resolve().parent.parent / "docs" / "export.md"


def _c_blocks(text: str) -> list[str]:
    return re.findall(r"```c\n(.*?)```", text, flags=re.S)


def test_the_docs_header_is_the_generated_one(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(EXAMPLES.parent)
    source = Path("examples/passing_pid.toml")
    header, _ = export_files(build_models(load_config(source)), "c", source=source).values()
    assert _c_blocks(DOCS.read_text())[0] == header


@needs_cc
def test_the_docs_50_hz_loop_compiles_under_the_flags_and_runs(tmp_path: Path) -> None:
    import subprocess

    models = build_models(load_config(EXAMPLES / "passing_pid.toml"))
    write_export(models, "c", tmp_path / "c")
    (tmp_path / "c" / "autopilot.c").write_text(_c_blocks(DOCS.read_text())[1])
    exe = tmp_path / "autopilot"
    cc = c_compiler()
    assert cc is not None
    build = subprocess.run(
        [cc, *C_FLAGS, "-O2", str(tmp_path / "c" / "autopilot.c"),
         str(tmp_path / "c" / "depth_controller.c"), "-lm", "-o", str(exe)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split(
        "\n"
    )
    commands = [float(line.split("=")[-1].split()[0]) for line in lines if "delta_cmd" in line]
    assert len(commands) == 5 and all(math.isfinite(c) for c in commands)
    # 10 m below the vehicle: the first command dives at the limit the design allows
    lim = math.radians(models.config.controller.u_limit_deg)
    assert 0 < commands[0] <= lim + 1e-12
