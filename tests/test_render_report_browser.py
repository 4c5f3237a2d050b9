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
    assert (
        run(
            "render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden=all", env={"CI": None}
        ).code
        == 0
    )
    _write_bracket(inputs[1], 8.0)  # a small failure
    _write_bracket(inputs[3], 40.0)  # a large one: listed first
    (golden / "part2.png").unlink()  # missing baseline
    result = run(
        "render",
        *inputs,
        tmp_path / "absent.stl",
        *SIZE,
        "--out-dir",
        out,
        "--golden-dir",
        golden,
        "--report",
        report,
        env={"CI": "true"},
    )
    assert result.code == 3  # an unreadable input (3) decides over failed checks (1), whatever the order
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


def _write_gltf_with_a_point(path):
    """A glTF of one triangle and one point primitive (the point is not drawn: a warning)."""
    import base64
    import json
    import struct

    data = struct.pack("<12f", 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1)
    document = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"mesh": 1}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0}}]},
            {"primitives": [{"attributes": {"POSITION": 1}, "mode": 0}]},
        ],
        "buffers": [
            {"byteLength": len(data), "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 1, "type": "VEC3", "min": [0, 0, 1], "max": [0, 0, 1]},
        ],
    }
    path.write_text(json.dumps(document))
    return path


def test_passes_are_thumbnails_linked_to_full_size_and_warnings_sit_beside_their_asset(gl, tmp_path, browser):
    import xml.etree.ElementTree as ET

    from rotcli.ops.golden.render_html import THUMBNAIL

    inputs = [_write_bracket(tmp_path / f"part{i}.stl", 5.0 * i) for i in range(3)]
    inputs.append(_write_gltf_with_a_point(tmp_path / "point.gltf"))
    out, golden, report, junit = tmp_path / "out", tmp_path / "golden", tmp_path / "report", tmp_path / "junit.xml"
    args = ["--size", "256", "--out-dir", out, "--golden-dir", golden]
    assert run("render", *inputs, *args, "--update-golden=all", env={"CI": None}).code == 0
    result = run("render", *inputs, *args, "--report", report, "--junit", junit, env={"CI": None})
    assert result.code == 0, result.stderr
    warning = "point.gltf: 1 geometries that are not triangle meshes are not drawn"
    assert f"rotcli: warning: {tmp_path / warning}" in result.stderr
    (case,) = [c for c in ET.parse(junit).getroot().iter("testcase") if c.get("file").endswith("point.gltf")]
    assert warning in case.find("system-out").text
    page, errors, failed = _open(browser, report / "index.html")
    assert errors == [] and failed == []
    # the asset with a warning is listed under Warnings, with its warning line beside it
    assert warning in page.inner_text("#case-4 .warnings") and page.locator("#case-4").is_visible()
    page.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
    thumbs = page.evaluate(
        "Array.from(document.querySelectorAll('.thumb img')).map(i => "
        "[i.naturalWidth, i.naturalHeight, i.parentElement.getAttribute('href')])"
    )
    assert len(thumbs) == 3 and all(0 < w <= THUMBNAIL and 0 < h <= THUMBNAIL for w, h, _ in thumbs), thumbs
    page.click("#case-1 a")  # the thumbnail opens the picture at full size
    page.wait_for_load_state("load")
    assert page.evaluate("[document.images[0].naturalWidth, document.images[0].naturalHeight]") == [256, 256]
    page.close()
