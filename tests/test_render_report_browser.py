"""``--report DIR``'s index.html opened in a real headless Chromium (Debian's package, driven by Playwright)."""

import shutil

import pytest

from conftest import run
from test_render_batch import SIZE, _write_bracket

pytestmark = pytest.mark.render

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium; skips with the reason when Playwright or the browser is absent."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install 'rotcli[test]' installs Playwright")
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)")
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield chromium
        finally:
            chromium.close()


def _open(browser, page_path):
    """Load the page with the network blocked; return (page, console errors, failed requests)."""
    page = browser.new_page()
    errors, failed = [], []
    page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("requestfailed", lambda request: failed.append(request.url))
    page.route("http*://**", lambda route: (failed.append(route.request.url), route.abort()))
    page.goto(page_path.resolve().as_uri())
    page.wait_for_load_state("load")
    return page, errors, failed


def test_report_page_loads_clean_with_every_image_and_failures_first(gl, tmp_path, browser):
    inputs = [_write_bracket(tmp_path / f"part{i}.stl", 5.0 * i) for i in range(4)]
    out, golden, report = tmp_path / "out", tmp_path / "golden", tmp_path / "report"
    assert run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden=all",
               env={"CI": None}).code == 0
    _write_bracket(inputs[1], 8.0)    # a small failure
    _write_bracket(inputs[3], 40.0)   # a large one: listed first
    (golden / "part2.png").unlink()   # missing baseline
    result = run("render", *inputs, tmp_path / "absent.stl", *SIZE, "--out-dir", out, "--golden-dir", golden,
                 "--report", report, env={"CI": "true"})
    assert result.code == 1
    shutil.rmtree(out)  # the report folder stands alone (as a CI artifact does)
    shutil.rmtree(golden)
    page, errors, failed = _open(browser, report / "index.html")
    assert errors == [] and failed == []
    sizes = page.evaluate("Array.from(document.images).map(i => [i.getAttribute('src'), i.naturalWidth])")
    assert sizes and all(width > 0 for _src, width in sizes), sizes
    assert all(not src.startswith(("/", "http", "file:")) for src, _w in sizes)
    order = page.evaluate("Array.from(document.querySelectorAll('.case')).map(c => c.dataset.status)")
    assert order == ["error", "fail", "fail", "missing", "pass"], order
    titles = page.evaluate("Array.from(document.querySelectorAll('.case h3')).map(h => h.textContent)")
    assert "part3.stl" in titles[1] and "part1.stl" in titles[2]  # worst failure first
    trio = page.evaluate("Array.from(document.querySelectorAll('#case-4 figcaption')).map(f => f.textContent)")
    assert trio == ["EXPECTED", "ACTUAL", "DIFF"]
    summary = page.inner_text("#summary")
    assert "llvmpipe" in summary or "GL renderer" in summary
    assert "rotcli" in summary and "Thresholds" in summary
    # passes are collapsed: present but not shown until opened
    assert page.locator("details").count() == 1 and not page.locator("#case-1").is_visible()
    page.close()
