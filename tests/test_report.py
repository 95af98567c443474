"""The HTML report: the ``Report`` object, the design report and ``depth-design report``."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from depth_design import Config, ConfigError, OutputExistsError, load_config
from depth_design.analysis.gate import GateThresholds
from depth_design.analysis.margins import loop_margins
from depth_design.cli import main
from depth_design.config.toml import save_config
from depth_design.reporting.design_report import DESIGN_SECTIONS, design_report
from depth_design.reporting.report import Cell, Report, Section, TableBlock
from depth_design.system.loops import continuous_loop, design_loops
from tests.conftest import short_config

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _small_figure() -> Figure:
    fig = Figure(figsize=(2.0, 1.5))
    fig.add_subplot().plot([0, 1, 2], [0, 1, 0])
    return fig


# ------------------------------------------------------------------ the Report object


def test_figures_are_embedded_as_png_data_uris() -> None:
    report = Report("t")
    report.add_section("Figures").add_figure(_small_figure(), "a caption")
    html = report.to_html()
    uris = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(uris) == 1
    png = base64.b64decode(uris[0])
    assert png.startswith(PNG_SIGNATURE)
    # 2 × 1.5 inches at the report's 100 dpi, and the <img> says so
    assert 'width="200" height="150"' in html
    assert "a caption" in html


def test_text_is_escaped_and_nothing_is_fetched() -> None:
    report = Report("<b>title</b>")
    section = report.add_section("Notes")
    section.add_text("<script>alert(1)</script>")
    section.add_table(["a"], [[Cell("<i>x</i>")]])
    html = report.to_html()
    assert "<script" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<i>x</i>" not in html
    assert not re.search(r'(src|href)="(https?:)?//', html)


def test_section_ids_are_unique_and_statuses_checked() -> None:
    report = Report("t")
    ids = [report.add_section("Margins").id, report.add_section("Margins").id]
    assert ids == ["margins", "margins-2"]
    with pytest.raises(ConfigError, match="section status must be one of"):
        report.add_section("x", status="ok")
    with pytest.raises(ConfigError, match="table row 0 must have 2 cells"):
        report.add_section("y").add_table(["a", "b"], [[1]])


def test_save_refuses_to_overwrite(tmp_path: Path) -> None:
    report = Report("t")
    report.add_section("Only").add_text("first")
    path = report.save(tmp_path / "r.html")
    first = path.read_text()
    report.add_section("Second").add_text("second")
    with pytest.raises(OutputExistsError, match="already exists"):
        report.save(path)
    assert path.read_text() == first
    report.save(path, overwrite=True)
    assert "second" in path.read_text()


# ------------------------------------------------------------------ the design report


@pytest.fixture(scope="module")
def paper_report() -> Report:
    """The paper's (unstable) design over a 20 s run."""
    return design_report(short_config(duration=20.0))


def test_design_report_has_every_section(paper_report: Report) -> None:
    titles = [s.title for s in paper_report.sections]
    assert titles == list(DESIGN_SECTIONS)  # the docs list the sections from this mapping
    figures = {s.title: len(s.figures) for s in paper_report.sections}
    assert figures["Bode and Nyquist"] == 2
    assert figures["Root locus"] == 2
    assert figures["Gang of four"] == 1
    assert figures["Closed-loop time response"] == 3
    assert figures["Limit cycle"] == 1
    assert all(f.png.startswith(PNG_SIGNATURE) and f.width > 0 for f in paper_report.figures)


def test_paper_design_fails_the_summary_with_the_libraries_numbers(paper_report: Report) -> None:
    summary = paper_report.section("Summary")
    assert summary.status == "fail"
    html = paper_report.to_html()
    # the continuous loop's margins, as the analysis computes them, appear in the report
    m = loop_margins(continuous_loop(short_config(duration=20.0)))
    assert not m.stable
    assert f"{m.gm_db:.4g} dB" in html
    assert f"{m.pm_deg:.4g}°" in html
    assert "unstable_loop" in html  # the design's stated warning
    assert paper_report.section("Limit cycle").status == "fail"


def _table(section: Section, column: str) -> TableBlock:
    """The one table of ``section`` that has ``column`` in its header."""
    (table,) = [b for b in section.blocks if isinstance(b, TableBlock) and column in b.header]
    return table


@pytest.fixture(scope="module")
def full_paper_report() -> Report:
    """The paper's design, ``Config()`` as it is (the whole 80 s scenario)."""
    return design_report(Config())


def test_gate_table_shows_the_signed_gain_margin(full_paper_report: Report) -> None:
    """The paper's loops are unstable with GM ≈ −31.6 dB: the CI-gate table's value is the
    signed margin of the critical crossing (as :func:`loop_margins` gives it), not |GM|."""
    table = _table(full_paper_report.section("Summary"), "criterion")
    col = {name: i for i, name in enumerate(table.header)}
    values = {
        row[col["loop"]].text: row[col["value"]].text
        for row in table.rows
        if row[col["criterion"]].text == "gain_margin"
    }
    margins = {k: loop_margins(L) for k, L in design_loops(Config()).items()}
    assert set(values) == set(margins) == {"continuous", "discrete", "estimator_loop"}
    for key, text in values.items():
        assert margins[key].gm_db < 0
        assert text == f"{margins[key].gm_db:.4g} dB", key
        assert text.startswith("-"), key
    assert values["continuous"] == "-31.61 dB"


def test_unstable_loops_have_undefined_peak_sensitivity(full_paper_report: Report) -> None:
    """Every loop of the paper's design is unstable: its Ms cell says so, not a number."""
    table = _table(full_paper_report.section("Margins of every loop"), "Ms")
    ms = [row[table.header.index("Ms")] for row in table.rows]
    assert len(ms) == 3
    assert all(cell == Cell("undefined (unstable)", "fail") for cell in ms)


def test_stable_design_passes_and_has_no_limit_cycle_section() -> None:
    # Small gains found by a coarse grid search on the continuous loop (GM ≈ 10 dB,
    # PM ≈ 95°); every loop's margins are recomputed below by the analysis, not assumed.
    from dataclasses import replace

    from depth_design.system.loops import discrete_loop, estimator_loop

    cfg = short_config(duration=12.0)
    cfg = replace(cfg, controller=replace(cfg.controller, kp=0.01, ki=0.0002, kd=0.02))
    loops = [continuous_loop(cfg), discrete_loop(cfg), estimator_loop(cfg)]
    margins = [loop_margins(L) for L in loops]
    assert all(m.stable for m in margins)
    assert all(m.gm_min_abs_db >= 6.0 and abs(m.pm_deg) >= 45.0 for m in margins)
    report = design_report(cfg)
    assert "Limit cycle" not in [s.title for s in report.sections]
    assert report.section("Margins of every loop").status == "pass"
    assert report.section("Summary").status == "pass"
    assert "The design passes" in report.to_html()
    # a threshold this design cannot meet turns the summary to fail
    strict = design_report(cfg, thresholds=GateThresholds(min_gm_db=40.0))
    assert strict.section("Summary").status == "fail"


# ------------------------------------------------------------------ the command


def test_report_command_writes_report_and_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg_path = tmp_path / "short.toml"
    save_config(short_config(duration=12.0), cfg_path)
    out = tmp_path / "rep"
    assert main(["report", "--config", str(cfg_path), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"report.html", "config.toml"}
    assert load_config(out / "config.toml") == load_config(cfg_path)
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == f"wrote {out / 'report.html'}"
    assert printed[0].startswith("Summary: FAIL")
    # refuses to replace it without --force, and leaves it as it was
    before = (out / "report.html").read_bytes()
    assert main(["report", "--config", str(cfg_path), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "report.html").read_bytes() == before


def test_report_command_bad_input_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nkp = 'high'\n")
    assert main(["report", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.kp" in err[0]
    assert not (tmp_path / "o").exists()
    assert main(["report", "--min-pm-deg", "200", "--out", str(tmp_path / "o")]) == 2
    assert "min_pm_deg" in capsys.readouterr().err


def test_state_feedback_design_report() -> None:
    # a cascade design (the [cascade] defaults): no PID gang of four, the sensitivity at the
    # plant input instead; its consistency campaign runs on the batch engine, NEES and NIS
    from dataclasses import replace

    cfg = short_config(duration=6.0)
    cfg = replace(cfg, controller=replace(cfg.controller, structure="cascade"))
    report = design_report(cfg, consistency_runs=2)
    assert "cascade design" in report.subtitle
    gang = report.section("Gang of four")
    assert len(gang.figures) == 1
    assert "at the plant input" in gang.figures[0].caption
    html = report.to_html()
    assert "Monte Carlo over 2 runs of the scenario (batch engine" in html
    assert "NEES" in html and "NIS" in html
