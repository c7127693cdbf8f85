"""Importing a recording through the page (issue 22): the zip of tests/data/real_turntable
(every 5th frame of a real FabScanPi turn) uploaded from History, the run listed with its
name, shown in the 3D view, its kept frames walked with the slider, its cloud.ply
downloaded and parsed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from plyfile import PlyData
from tests.api.importzips import turntable_zip
from tests.browser.conftest import Browser, Workstation, viewer_received

from stripescan.runnames import run_name

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]


@pytest.fixture(scope="module")
def imported(workstation: Workstation, browser: Browser,
             tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The zip uploaded through History's import control; the run the API then lists."""
    path = tmp_path_factory.mktemp("zip") / "real_turntable.zip"
    path.write_bytes(turntable_zip())
    page = browser.page
    page.goto(f"{workstation.base_url}/")
    page.click("#tab-history")
    page.set_input_files("#import-file", str(path))
    page.click("#import-btn")
    page.wait_for_function("() => ['done', 'error'].includes("
                           "document.getElementById('import-form').dataset.state)",
                           timeout=60_000)
    assert page.locator("#import-form").get_attribute("data-state") == "done", (
        page.locator("#import-status").inner_text())
    scan_id = page.locator("#import-form").get_attribute("data-scan-id")
    scan: dict[str, Any] = workstation.get(f"/api/scans/{scan_id}")
    assert scan["status"] == "finished" and scan["part"] == "imported: real_turntable"
    return scan


def test_the_imported_run_is_listed_with_its_name(browser: Browser,
                                                  imported: dict[str, Any]) -> None:
    page = browser.page
    row = page.locator(f'#history tr[data-scan-id="{imported["id"]}"]')
    row.wait_for()
    want = run_name(imported)
    assert want == "imported: real_turntable · turntable · 18.00°"
    assert row.locator(".run-name").inner_text() == want
    assert f"imported {want}" in page.locator("#import-status").inner_text()
    assert row.locator('[data-col="step"]').inner_text() == "18.00°"  # the angle between frames
    # FabScanPi keeps no exposure: the row says so, not "0.00 ms" (the API's 0: unknown)
    assert imported["exposure_ms"] == 0
    assert row.locator('[data-col="exposure"]').inner_text() == "not recorded"
    for name in ("cloud.ply", "mesh.ply", "mesh.stl", "cloud.csv"):
        assert row.locator(f'a[data-file="{name}"]').count() == 1


def test_its_cloud_downloads_and_parses(browser: Browser, imported: dict[str, Any],
                                        tmp_path: Path) -> None:
    page = browser.page
    row = page.locator(f'#history tr[data-scan-id="{imported["id"]}"]')
    with page.expect_download(timeout=10_000) as got:
        row.locator('a[data-file="cloud.ply"]').click()
    path = tmp_path / "cloud.ply"
    got.value.save_as(str(path))
    v = PlyData.read(str(path))["vertex"]
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1)
    assert len(xyz) == imported["points"] > 15_000
    # the turntable frame: the figurine stands on the plate, around the axis
    assert np.median(np.hypot(xyz[:, 0], xyz[:, 1])) < 60 and xyz[:, 2].max() > 20


def test_its_3d_view_and_its_frames(browser: Browser, imported: dict[str, Any]) -> None:
    page = browser.page
    page.click("#tab-history")
    row = page.locator(f'#history tr[data-scan-id="{imported["id"]}"]')
    before = browser.viser_bytes[0]
    with page.expect_response("**/api/viewer/show", timeout=30_000) as answer:
        row.get_by_role("button", name="view").click()
    assert answer.value.status == 200
    assert answer.value.json() == {"shown": [imported["id"]], "missing": []}
    # the cloud reaches the page's 3D view: at least its points' float32 xyz, over viser
    # (on a loaded machine the view's guard may pause it: resumed, as the operator would)
    viewer_received(browser, before + 12 * imported["points"], timeout_s=60)
    assert page.locator("#run-name").inner_text() == run_name(imported)
    # the last frame is drawn first (as for a scanned run), then the slider walks them
    page.wait_for_function("() => document.getElementById('preview-canvas').dataset.index"
                           " === '19'")
    strip = page.locator("#frame-strip")
    strip.wait_for(state="visible")
    assert strip.get_attribute("data-count") == "20"
    page.locator("#frame-slider").fill("3")
    page.wait_for_function("() => document.getElementById('frame-strip').dataset.index === '3'"
                           " && document.getElementById('preview-canvas').dataset.index === '3'")
    assert "kept frame 4 of 20 · #3 · 54.0°" in page.locator("#frame-slider-info").inner_text()
    # the picture is the kept frame with its centres: the canvas shows a lit stripe
    lit = page.evaluate("""() => {
        const c = document.getElementById('preview-canvas');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i] > 100) n += 1;
        return n; }""")
    assert lit > 500
    assert [e for e in browser.errors if "Failed to load resource" not in e] == []


def test_a_refused_zip_says_why_on_the_page(browser: Browser, workstation: Workstation,
                                            tmp_path: Path) -> None:
    page = browser.page
    page.click("#tab-history")
    before = workstation.get("/api/scans")["count"]
    path = tmp_path / "no_config.zip"
    path.write_bytes(turntable_zip(frames=3, edit=lambda n, d: None if n.endswith(".json")
                                   else d))
    page.set_input_files("#import-file", str(path))
    page.click("#import-btn")
    page.wait_for_function("() => document.getElementById('import-form').dataset.state"
                           " === 'error'")
    assert "not imported: file: no configuration in the zip" in (
        page.locator("#import-status").inner_text())
    assert workstation.get("/api/scans")["count"] == before
