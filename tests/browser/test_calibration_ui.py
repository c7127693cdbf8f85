"""The Calibration page in Debian's chromium against the real workstation (``serve --fast``):
calibrate the simulated rig, read its per-view errors and plane sigma, activate it, and
start a scan whose report names it (acceptance 6 of issue 12).

Polled predicates are arrow functions (the UI's Content-Security-Policy forbids eval).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation, start_from_page

pytestmark = [pytest.mark.browser, pytest.mark.timeout(400)]

PART = "sphere"
SCAN_MM = (30.0, 32.0)
CALIBRATION_TIMEOUT_MS = 300_000
"""A simulated capture renders 30 images and calibrates: seconds, minutes on a loaded box."""


def _open(browser: Browser, workstation: Workstation) -> Any:
    page = browser.page
    if not page.url.startswith(workstation.base_url):
        page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    return page


def test_calibrate_the_simulated_rig(workstation: Workstation, browser: Browser,
                                     artifacts: Path) -> None:
    page = _open(browser, workstation)
    # the line reads "Calibration: …" until GET /api/calibrations has answered
    page.wait_for_function("() => document.getElementById('calibration-line').textContent "
                           "=== \"Calibration: the rig's own\"")
    page.click("#tab-calibration")
    page.locator("#cal-empty").wait_for(state="visible")
    page.fill("#cal-seed", "1")
    page.click("#cal-sim")
    page.wait_for_function("() => !document.getElementById('cal-detail').hidden",
                           timeout=CALIBRATION_TIMEOUT_MS)
    (cal,) = workstation.get("/api/calibrations")["data"]
    detail = workstation.get(f"/api/calibrations/{cal['id']}")
    # the per-view errors: one row per view, the numbers the API gives
    rows = page.locator("#cal-views tbody tr")
    assert rows.count() == detail["views"] == 18
    first = rows.nth(0).locator("td")
    assert first.nth(2).inner_text() == f"{detail['per_view'][0]['rms_px']:.3f}"
    assert first.nth(3).inner_text() == "used"
    assert rows.nth(17).locator("td").nth(5).inner_text() == str(
        detail["per_view"][17]["stripe_points"])
    # the camera table: its values whole (4 significant digits), wrapping inside its card
    camera = {r.locator("th").inner_text(): r.locator("td")
              for r in page.locator("#cal-camera tbody tr").all()}
    dist = camera["distortion"].inner_text()
    shown = [float(v) for v in dist.split(", ")]
    assert shown == pytest.approx(detail["result"]["camera"]["dist"], rel=6e-4, abs=1e-12), dist
    assert "laser plane" in camera and camera["laser plane"].inner_text().startswith("n (")
    card = page.locator("#cal-camera").locator("xpath=..").bounding_box()
    for cell in camera.values():
        assert cell.evaluate("e => e.scrollWidth <= e.clientWidth")
        box = cell.bounding_box()
        assert box["x"] + box["width"] <= card["x"] + card["width"] + 0.5, (box, card)
    # the plane sigma and the residual histogram
    sigma = page.locator("#cal-sigma").inner_text()
    assert sigma == (f"σ {detail['plane_sigma_mm']:.4f} mm over "
                     f"{len(detail['residuals_mm'])} points")
    assert page.locator("#cal-residuals rect").count() > 5
    assert page.locator("#cal-points circle").count() == len(detail["laser_points_mm"])
    # every view's image (corners drawn) loads
    page.locator("#cal-gallery img").last.scroll_into_view_if_needed()
    page.wait_for_function(
        "() => [...document.querySelectorAll('#cal-gallery img')].every(i => i.complete && "
        "i.naturalWidth === 1280)", timeout=60_000)
    page.screenshot(path=str(artifacts / "calibration.png"), full_page=True)
    # the workstation's first calibration is the default of the next scan by itself
    line = (f"Calibration: {cal['id'][:6]}… ({cal['rms_px']:.3f} px, plane "
            f"{cal['plane_sigma_mm']:.3f} mm)")
    page.wait_for_function(
        "(text) => document.getElementById('calibration-line').textContent === text", arg=line)
    assert workstation.get("/api/calibrations")["active"]["id"] == cal["id"]


def test_activate_it_and_scan_with_it(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    (cal,) = workstation.get("/api/calibrations")["data"]
    page.click("#tab-calibration")
    # back to the rig's own, then this one again, by the page's buttons
    page.click("button:has-text(\"Use the rig's own calibration\")")
    page.wait_for_function("() => document.getElementById('calibration-line').textContent "
                           "=== \"Calibration: the rig's own\"")
    assert workstation.get("/api/calibrations")["active"] is None
    page.click(f'#cal-table tr[data-id="{cal["id"]}"] button:has-text("Activate")')
    line = (f"Calibration: {cal['id'][:6]}… ({cal['rms_px']:.3f} px, plane "
            f"{cal['plane_sigma_mm']:.3f} mm)")
    page.wait_for_function(
        "(text) => document.getElementById('calibration-line').textContent === text", arg=line)
    assert page.locator(f'#cal-table tr[data-id="{cal["id"]}"] .badge').inner_text() == "active"
    assert workstation.get("/api/calibrations")["active"]["id"] == cal["id"]

    page.click("#tab-scan")
    page.click(f'[data-part="{PART}"]')
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#start-mm", f"{SCAN_MM[0]:g}")
    page.fill("#stop-mm", f"{SCAN_MM[1]:g}")
    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'",
        timeout=120_000)
    report = workstation.get(f"/api/scans/{scan_id}/files/report.json")
    assert report["calibration"] == {"id": cal["id"], "rms_px": cal["rms_px"],
                                     "plane_sigma_mm": cal["plane_sigma_mm"]}
    assert workstation.get(f"/api/scans/{scan_id}")["config"]["calibration"] == cal["id"]


def test_an_upload_shows_the_laser_view_it_dropped(workstation: Workstation, browser: Browser,
                                                   tmp_path: Path) -> None:
    """A simulated set whose last laser view has its line on the board's white margin:
    the page calibrates it and that view's row says its line was dropped, and why."""
    from stripescan.sim.target import render_calibration_set

    manifest = render_calibration_set(tmp_path / "set", seed=2, board_views=6, margin_view=True)
    images = sorted(p for p in manifest.parent.glob("*.png"))
    page = _open(browser, workstation)
    page.click("#tab-calibration")
    page.set_input_files("#cal-manifest", str(manifest))
    page.set_input_files("#cal-images", [str(p) for p in images])
    page.click("#cal-upload")
    page.wait_for_function("() => document.querySelectorAll('#cal-views tbody tr').length === 13",
                           timeout=CALIBRATION_TIMEOUT_MS)
    newest = workstation.get("/api/calibrations")["data"][0]
    detail = workstation.get(f"/api/calibrations/{newest['id']}")
    reason = detail["per_view"][12]["laser_reason"]
    assert "misses the board" in reason
    rows = page.locator("#cal-views tbody tr")
    assert rows.nth(12).locator("td").nth(3).inner_text() == (
        f"board used; laser line dropped: {reason}")
    assert rows.nth(11).locator("td").nth(3).inner_text() == "used"
    assert rows.nth(12).locator("td").nth(5).inner_text() == "–"


def test_no_script_errors(browser: Browser) -> None:
    unexpected = [e for e in browser.errors if "Failed to load resource" not in e]
    assert unexpected == []


def test_a_turntable_set_shows_its_axis_and_each_views_plate_angle(
        workstation: Workstation, browser: Browser, tmp_path: Path) -> None:
    """The simulated turntable's board views at 12 plate angles over 180 deg, uploaded
    from the page: the camera table gives the axis and its fit, each turntable view its
    angle and its corners' residual against the fitted axis."""
    from stripescan.calibrate.turntableset import render_turntable_set

    manifest = render_turntable_set(tmp_path / "turn", seed=0)
    page = _open(browser, workstation)
    page.click("#tab-calibration")
    page.set_input_files("#cal-manifest", str(manifest))
    page.set_input_files("#cal-images", [str(p) for p in sorted(manifest.parent.glob("*.png"))])
    page.click("#cal-upload")
    page.wait_for_function("() => document.querySelectorAll('#cal-views tbody tr').length === 24"
                           " && [...document.querySelectorAll('#cal-camera th')]"
                           ".some((th) => th.textContent === 'turntable axis')",
                           timeout=CALIBRATION_TIMEOUT_MS)
    newest = workstation.get("/api/calibrations")["data"][0]
    detail = workstation.get(f"/api/calibrations/{newest['id']}")
    turntable = detail["result"]["turntable"]
    camera = {page.locator("#cal-camera th").nth(i).inner_text():
              page.locator("#cal-camera td").nth(i).inner_text()
              for i in range(page.locator("#cal-camera th").count())}
    axis = turntable["axis_camera"]
    assert camera["turntable axis"] == f"({axis[0]:.5f}, {axis[1]:.5f}, {axis[2]:.5f}) camera frame"
    assert camera["axis fit"].startswith("12 views over 180.0°")
    rows = page.locator("#cal-views tbody tr")
    assert rows.nth(0).locator("td").nth(6).inner_text() == "–"  # a board-only view
    for k in (12, 17, 23):  # turntable views: their angle and residual against the axis
        view = detail["per_view"][k]
        cells = rows.nth(k).locator("td")
        assert cells.nth(6).inner_text() == f"{view['turntable_deg']:.2f}"
        assert cells.nth(7).inner_text().startswith(f"{view['axis_rms_px']:.3f} px")
