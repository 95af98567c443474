"""The loop-shaping report in a real headless browser (Debian's chromium, driven by Playwright).

It loads with no console error, requests nothing but itself (every figure is a
``data:`` URI), every figure is present and decoded (``naturalWidth > 0``), and a
full-page screenshot is kept as ``test-artifacts/report.png``. The browser is
Debian's ``/usr/bin/chromium`` (installed by ``make setup``); Playwright
downloads nothing. Without it the test is skipped, except under ``CI=true``,
where it fails.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from depth_design.cli import main
from tests.conftest import short_config

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _require_browser() -> None:
    missing = []
    if not CHROMIUM.exists():
        missing.append(f"{CHROMIUM} (make setup installs Debian's chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package (the test extra)")
    if missing:
        message = "no browser for the report test: missing " + ", ".join(missing)
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)


@pytest.fixture(scope="module")
def report_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report of the paper's design over a short scenario, written by the command."""
    from depth_design.config.toml import save_config

    tmp = tmp_path_factory.mktemp("report")
    save_config(short_config(duration=20.0), tmp / "short.toml")
    assert main(["report", "--config", str(tmp / "short.toml"), "--out", str(tmp / "out")]) == 0
    return tmp / "out" / "report.html"


def test_report_renders_in_chromium(report_file: Path, tmp_path: Path) -> None:
    _require_browser()
    from playwright.sync_api import sync_playwright

    html = report_file.read_text(encoding="utf-8")
    n_figures = html.count('class="report-figure"')
    assert n_figures >= 6  # Bode, Nyquist, root locus, gang of four, responses ...

    console_errors: list[str] = []
    page_errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "user-data"),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1200, "height": 900},
        )
        try:
            page = context.new_page()
            page.on("console", lambda m: m.type == "error" and console_errors.append(m.text))
            page.on("pageerror", lambda e: page_errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(report_file.as_uri(), wait_until="load")
            images = page.eval_on_selector_all(
                "img.report-figure",
                "els => els.map(e => ({complete: e.complete, w: e.naturalWidth,"
                " h: e.naturalHeight, alt: e.alt}))",
            )
            title = page.title()
            sections = page.eval_on_selector_all("section h2", "els => els.map(e => e.innerText)")
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=True)
        finally:
            context.close()

    assert not console_errors, console_errors
    assert not page_errors, page_errors
    external = [u for u in requests if not u.startswith(("file:", "data:"))]
    assert not external, external
    assert len(images) == n_figures
    for img in images:
        assert img["complete"] and img["w"] > 0 and img["h"] > 0, img
    assert "depth" in title.lower()
    assert any("Summary" in s for s in sections), sections
    assert (ARTIFACTS / "report.png").stat().st_size > 10_000


def test_missing_browser_fails_under_ci_and_skips_elsewhere(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import tests.test_report_browser as this

    monkeypatch.setattr(this, "CHROMIUM", Path("/nonexistent/chromium"))
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="no browser for the report test"):
        this._require_browser()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="make setup installs"):
        this._require_browser()
