"""The report in a real browser: headless Chromium opens index.html from disk.

Needs Debian's chromium (.ci/run installs it). In CI a missing browser fails the test; on
a developer's machine without it, the test is skipped and says why.
"""

import os
import shutil
from pathlib import Path

import pytest
from conftest import ROOT

CHROMIUM = os.environ.get("CRASHVAL_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = ROOT / "reports" / "test-artifacts"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def _browser():
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail(f"no Chromium at {CHROMIUM}: .ci/run must install Debian's chromium")
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium, as .ci/run does)")
    return pytest.importorskip("playwright.sync_api")


def watched_page(p, own: tuple[str, ...]):
    """(browser, page, problems, outside): a 1280 x 1000 page in headless Chromium whose
    console errors and page errors go to `problems`, and whose requests for anything not
    starting with one of `own` go to `outside`."""
    browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    problems, outside = [], []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("request", lambda r: outside.append(r.url) if not r.url.startswith(own) else None)
    return browser, page, problems, outside


@pytest.mark.slow
def test_report_opens_with_every_image_loaded_and_no_console_errors(seed_report):
    sync_api = _browser()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as p:
        browser, page, problems, outside = watched_page(p, ("file:", "data:"))
        page.goto((seed_report / "index.html").as_uri(), wait_until="load")
        images = page.eval_on_selector_all("img", "imgs => imgs.map(i => [i.alt, i.complete, i.naturalWidth])")
        width = page.evaluate("document.documentElement.scrollWidth")
        page.screenshot(path=str(ARTIFACTS / "report-seed.png"), full_page=True)
        browser.close()
    # The seed's six figures, the difference plots, the parameter claims' panels and the seed's
    # car beside NHTSA test 10146.
    assert len(images) == 9 and all(complete and w > 0 for _, complete, w in images), images
    assert [i[0] for i in images[-2:]] == ["fig9_parameter_claims.png", "fig10_seed_against_test.png"]
    assert problems == [] and outside == []
    assert width <= 1280  # nothing wider than the window: no sideways scrolling
    assert (ARTIFACTS / "report-seed.png").stat().st_size > 100_000
