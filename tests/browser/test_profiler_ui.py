"""The profiler tools in Debian's chromium (issue 15 point 8): the live profile and a
column's cross-section of a running scan, then the height map of the finished run with
a section line. One sphere scan serves the module (~15 s)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation, start_from_page, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]

PART = "sphere"
SCAN_MM = (20.0, 50.0)  # 151 profiles at 0.2 mm, ending on the sphere


COUNT = """([id, r, g, b, tol]) => {
    const c = document.getElementById(id);
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) {
        if (d[i + 3] > 200 && Math.abs(d[i] - r) <= tol && Math.abs(d[i + 1] - g) <= tol
            && Math.abs(d[i + 2] - b) <= tol) n++;
    }
    return n;
}"""


def _pixels(page: Any, canvas: str, rgb: tuple[int, int, int], tol: int = 40) -> int:
    """Pixels of a canvas (device pixels, opaque) within ``tol`` of a colour."""
    return int(page.evaluate(COUNT, [canvas, *rgb, tol]))


def _start(page: Any, workstation: Workstation) -> str:
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    page.click(f'[data-part="{PART}"]')
    page.check('input[name="mode"][value="adaptive"]')
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#start-mm", f"{SCAN_MM[0]:g}")
    page.fill("#stop-mm", f"{SCAN_MM[1]:g}")
    start_from_page(page)
    return str(page.evaluate("window.stripescan.live.scanId"))


def test_live_profile_cross_section_and_height_map(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    page = browser.page
    scan_id = _start(page, workstation)

    # A click in the middle of the first stripe image chooses that column.
    page.wait_for_function("() => window.stripescan.live.previewBox !== null", timeout=60_000)
    page.locator("#preview-canvas").click()
    # The column under the click, from where the picture lies in the canvas (the preview
    # has a row axis on its left, so the canvas's centre is not the image's middle).
    expected = page.evaluate("""() => {
        const b = window.stripescan.live.previewBox;
        const w = document.getElementById('preview-canvas').clientWidth;
        return ((w / 2 - b.x0) / b.scale) * (1280 / b.width);
    }""")

    # The live profile: points of the latest frame, Z against X in mm, sent only while
    # the run runs (preview messages).
    page.wait_for_function(
        "() => Number(document.getElementById('profile-canvas').dataset.points) > 50",
        timeout=60_000)
    info = page.locator("#profile-info").inner_text()
    assert " points (" in info and "valid)" in info and "y " in info and " mm" in info
    assert _pixels(page, "profile-canvas", (0x3F, 0xB9, 0x50)) > 50

    # The column's cross-section (live while the run runs; on a loaded machine the run
    # may have ended first: then its last frame, kept in memory).
    page.wait_for_function(
        "() => document.getElementById('xsec-canvas').dataset.rows === '960'", timeout=20_000)
    source = page.locator("#xsec-canvas").get_attribute("data-source")
    status = workstation.get(f"/api/scans/{scan_id}")["status"]
    assert source == "live" or (source == "last" and status == "finished")
    xinfo = page.locator("#xsec-info").inner_text()
    column = int(xinfo.split()[1])
    assert abs(column - expected) <= 4, (column, expected)
    assert "fit C* " in xinfo and "BPNN " in xinfo, xinfo
    width = float(page.locator("#xsec-canvas").get_attribute("data-width") or "nan")
    assert 1.0 < width < 31.0
    # the fitted Gaussian (orange) and the saturation line (magenta) are drawn
    assert _pixels(page, "xsec-canvas", (0xE2, 0xA0, 0x3D)) > 30
    assert _pixels(page, "xsec-canvas", (0xFF, 0x00, 0xC8)) > 30
    page.screenshot(path=str(artifacts / "profiler-live.png"))

    # The finished run: its height map, and a section dragged across it.
    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'",
        timeout=90_000)
    page.wait_for_function(
        "() => Number(document.getElementById('heightmap-canvas').dataset.cells) > 0",
        timeout=20_000)
    hm = workstation.get(f"/api/scans/{scan_id}/heightmap")
    assert page.locator("#heightmap-canvas").get_attribute("data-cells") == str(hm["nx"] * hm["ny"])
    assert f"{hm['points']} points" in page.locator("#heightmap-info").inner_text()
    box = page.locator("#heightmap-canvas").bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + 10, box["y"] + 20)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.6, steps=5)
    page.mouse.up()
    page.wait_for_function(
        "() => Number(document.getElementById('section-canvas').dataset.samples) > 5")
    assert "→" in page.locator("#section-info").inner_text()
    page.select_option("#heightmap-colour", "deviation")
    # redrawn in deviation colours: near white where the deviation is about 0
    wait_until(lambda: _pixels(page, "heightmap-canvas", (240, 240, 240), tol=30) > 500,
               timeout_s=30, page=page, what="the height map in deviation colours")
    page.locator("#heightmap-card").scroll_into_view_if_needed()
    page.screenshot(path=str(artifacts / "profiler-heightmap.png"))
    assert not browser.errors, browser.errors
