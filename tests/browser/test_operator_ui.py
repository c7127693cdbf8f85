"""The operator UI in Debian's chromium against the real workstation (``serve --fast``).

One server and one page serve the module; the tests run in file order, as an operator
would: look at the parts, make mistakes, scan, download, compare, clean up.

Polled predicates are arrow functions (``"() => ..."``): Playwright evaluates a bare
expression string it polls with ``eval``, which the UI's Content-Security-Policy
forbids, as it should.
"""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import pytest
from PIL import Image
from plyfile import PlyData
from tests.browser.conftest import (
    Browser,
    Workstation,
    start_from_page,
    viewer_received,
    wait_until,
)

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]
SHOT_MS = 90_000
"""An element screenshot of the 3D view waits for a frame of software WebGL: on a loaded
box that took over 25 s (issue 24)."""

PART = "sphere"
SCAN_MM = (20.0, 40.0)  # 101 profiles at 0.2 mm: long enough to watch, still short
COMPARE_MM = (30.0, 32.0)
COMPARE_STEP_MM = 0.5
SCAN_LABEL = "browser adaptive"


def _open(browser: Browser, workstation: Workstation) -> Any:
    page = browser.page
    if not page.url.startswith(workstation.base_url):
        page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    return page


def _set_range(page: Any, lo: float, hi: float) -> None:
    details = page.locator("details.advanced")
    if not details.evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#start-mm", f"{lo:g}")
    page.fill("#stop-mm", f"{hi:g}")


def _changed_fraction(a: bytes, b: bytes) -> float:
    ia = np.asarray(Image.open(io.BytesIO(a)).convert("RGB"), dtype=np.int16)
    ib = np.asarray(Image.open(io.BytesIO(b)).convert("RGB"), dtype=np.int16)
    if ia.shape != ib.shape:
        return 1.0
    return float((np.abs(ia - ib).max(axis=-1) > 24).mean())


def test_parts_and_the_3d_view_load(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    page = _open(browser, workstation)
    parts = workstation.get("/api/parts")
    assert page.locator("#part-list [data-part]").count() == parts["count"]
    # Thumbnails are the API's pictures and they decode.
    page.wait_for_function(
        "() => [...document.querySelectorAll('#part-list img')].slice(0, 4)"
        ".every(i => i.complete && i.naturalWidth > 0)"
    )
    src = page.locator('[data-part="plate_matt_ceramic"] img').get_attribute("src")
    assert src == "/api/parts/plate_matt_ceramic/thumbnail.png"

    page.click(f'[data-part="{PART}"]')
    assert page.locator(f'[data-part="{PART}"]').get_attribute("aria-selected") == "true"
    part = next(p for p in parts["data"] if p["name"] == PART)
    assert page.locator("#part-material").inner_text() == part["material"]
    assert page.locator("#part-size").inner_text().startswith(
        f"{part['size_mm'][0]:.0f} × {part['size_mm'][1]:.0f} mm"
    )
    assert page.input_value("#step-mm") == f"{part['step_mm']:g}"

    # The 3D view is viser's own client, served by the workstation, and its websocket
    # goes through the workstation's /viewer (viser listens on loopback only).
    iframe_src = page.locator("#viewer iframe").get_attribute("src")
    assert iframe_src == (f"/viewer/?websocket="
                          f"{quote(f'ws://127.0.0.1:{workstation.port}/viewer', safe='')}")
    page.frame_locator("#viewer iframe").locator("canvas").first.wait_for(state="attached")
    wait_until(lambda: browser.viser_sockets, timeout_s=30, page=page,
               what="the viser client inside the iframe opening its websocket")
    assert page.locator("#rig-status").get_attribute("data-state") == "idle"
    page.screenshot(path=str(artifacts / "01-start.png"))


def test_form_and_api_errors_are_shown(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url) if r.method == "POST" else None)

    # A value outside the camera's limits is refused before anything is sent.
    page.fill("#exposure-ms", "500")
    page.click("#start")
    assert page.locator("#setup-error").inner_text() == "Exposure: must be within 0.05–50, got 500"
    assert requests == []
    page.fill("#exposure-ms", "2")
    assert page.locator("#setup-error").inner_text() == ""

    # The set point and band follow the API's rules (docs/api.md): a set point on
    # the band's edge, or a band reaching theta_w, is refused in the form.
    details = page.locator("details.advanced")
    if not details.evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#target-px", "12")
    page.click("#start")
    assert page.locator("#setup-error").inner_text() == (
        "Target: must lie strictly inside the band 8–12, got 12")
    page.fill("#target-px", "10")
    page.fill("#band-hi", "25")
    page.click("#start")
    assert page.locator("#setup-error").inner_text() == (
        "Band high: must be below theta_w = 25 px, got 25")
    page.fill("#band-hi", "12")
    assert requests == []

    # A comparison of no run at all is refused in the form (the runs are ticked under
    # the Compare button, Ta, Tb and adaptive by default).
    page.click(f'[data-part="{PART}"]')
    page.click("#compare-runs summary")
    boxes = page.locator('#compare-run-list input[name="compare-run"]')
    from stripescan.experiments.compare import RUN_LABELS

    assert boxes.count() == len(RUN_LABELS) == 10  # Ta .. clip_share, well_exposed
    for i in range(boxes.count()):
        boxes.nth(i).uncheck()
    page.click("#compare-btn")
    assert page.locator("#setup-error").inner_text() == "Tick at least one run to compare"
    assert requests == []
    for value in ("Ta", "Tb", "adaptive"):
        page.check(f'#compare-run-list input[value="{value}"]')

    # An error the API answers shows its detail in the banner.
    def refuse(route: Any) -> None:
        if route.request.method == "POST":
            route.fulfill(status=409, content_type="application/json",
                          body='{"detail": "the rig is not ready (test)"}')
        else:
            route.fallback()

    page.route("**/api/scans", refuse)
    try:
        page.click("#start")
        banner = page.locator("#banner")
        banner.wait_for(state="visible")
        assert banner.get_attribute("data-kind") == "error"
        assert banner.locator(".banner-text").inner_text() == (
            "Starting the scan failed: the rig is not ready (test) (HTTP 409)"
        )
    finally:
        page.unroute("**/api/scans", refuse)
    page.click("#banner .banner-close")
    assert not page.locator("#banner").is_visible()

    # The real server's detail, e.g. for runs that do not exist.
    page.evaluate("window.stripescan.compare.show(['0123456789abcdef0123456789abcdef'])")
    page.locator("#banner").wait_for(state="visible")
    text = page.locator("#banner .banner-text").inner_text()
    assert text.startswith("Loading the comparison failed: ")
    assert "0123456789abcdef0123456789abcdef" in text and text.endswith("(HTTP 404)")
    page.evaluate("window.stripescan.compare.show([])")
    page.click("#banner .banner-close")


def test_measure_the_set_point_of_a_part(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    """The Advanced section's button asks the workstation for the sensor's favourite
    width on the part and puts it, with its band, into the form."""
    page = _open(browser, workstation)
    page.click(f'[data-part="{PART}"]')
    details = page.locator("details.advanced")
    if not details.evaluate("d => d.open"):
        page.click("details.advanced summary")
    with page.expect_response("**/api/setpoint", timeout=60_000) as answer:
        page.click("#setpoint-btn")
    assert answer.value.status == 200
    sent = answer.value.request.post_data_json
    assert sent == {"part": PART, "method": "smoothness"}
    measured = answer.value.json()
    page.wait_for_function("() => !document.getElementById('setpoint-btn').disabled")
    lo, hi = measured["band_px"]
    assert float(page.input_value("#target-px")) == measured["favourite_px"]
    assert (float(page.input_value("#band-lo")), float(page.input_value("#band-hi"))) == (lo, hi)
    assert lo < measured["favourite_px"] < hi
    assert page.locator("#setpoint-result").inner_text().startswith(
        f"{PART}: smoothest at {measured['favourite_px']:g} px, band {lo:g}–{hi:g} px")
    # The sweep behind it, one row per width, the favourite marked.
    sweep = page.locator("#setpoint-sweep")
    assert sweep.is_visible()
    sweep.locator("summary").click()
    rows = sweep.locator("tbody tr")
    assert rows.count() == len(measured["rows"])
    favourite = sweep.locator("tbody tr.favourite td").first.inner_text()
    assert float(favourite) == pytest.approx(measured["favourite_px"], abs=0.051)
    saturated = [r.split("\t")[-1] for r in rows.all_inner_texts()]
    assert saturated[0] != saturated[-1]  # the sweep spans under to over exposure
    # What the form now holds is what a scan would be sent with.
    body = page.evaluate("window.stripescan.setup.read()")
    assert body["target_px"] == measured["favourite_px"] and body["band_px"] == [lo, hi]
    page.locator("aside").screenshot(path=str(artifacts / "02-set-point.png"))
    sweep.screenshot(path=str(artifacts / "02-set-point-sweep.png"))
    # Another part: the note of the sphere's set point goes (the fields stay as set).
    page.click('[data-part="plate_matt_ceramic"]')
    assert page.locator("#setpoint-result").inner_text() == ""
    assert not sweep.is_visible()
    page.click(f'[data-part="{PART}"]')
    # Back to the paper's set point for the tests that follow.
    page.fill("#band-lo", "8")
    page.fill("#band-hi", "12")
    page.fill("#target-px", "10")


def test_adaptive_scan_live_then_download_cloud(
    workstation: Workstation, browser: Browser, artifacts: Path, tmp_path: Path
) -> None:
    page = _open(browser, workstation)
    page.click("#tab-scan")
    page.click(f'[data-part="{PART}"]')
    page.check('input[name="mode"][value="adaptive"]')
    _set_range(page, *SCAN_MM)
    page.fill("#label", SCAN_LABEL)
    viewer_before = page.locator("#viewer iframe").screenshot(timeout=SHOT_MS)
    bytes_before = browser.viser_bytes[0]

    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    # The run bar names the run as History does: its label, then the part and mode.
    assert page.locator("#run-name").inner_text().startswith(f"{SCAN_LABEL} · {PART} · adaptive ")

    # The stripe preview is drawn (with the centres) and the ASW chart grows.
    page.wait_for_function(
        "() => Number(document.getElementById('preview-canvas').dataset.frames) >= 1", timeout=60_000
    )
    page.wait_for_function(
        "() => Number(document.getElementById('asw-chart').dataset.frames) >= 3", timeout=60_000
    )
    lit = page.evaluate(
        """() => {
            const c = document.getElementById('preview-canvas');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0;
            for (let i = 0; i < d.length; i += 4) if (d[i] > 60 || d[i + 1] > 60) n++;
            return n;
        }"""
    )
    assert lit > 100, "the stripe preview canvas is blank"
    # read together: the run may end between two reads (under CPU hogs it did)
    status, abort_enabled = page.evaluate(
        "() => [document.getElementById('run-status').dataset.status,"
        " !document.getElementById('abort').disabled]")
    if status == "running":
        assert abort_enabled
    page.screenshot(path=str(artifacts / "02-scanning.png"))

    page.wait_for_function(
        "() => document.getElementById('run-status').dataset.status === 'finished'", timeout=120_000
    )
    scan = workstation.get(f"/api/scans/{scan_id}")
    assert scan["status"] == "finished" and scan["points"] > 0
    frames = scan["frames"]
    assert page.locator("#asw-chart").get_attribute("data-frames") == str(frames)
    assert page.locator("#m-frames").inner_text() == f"{frames:,}"
    assert page.locator("#m-points").inner_text() == f"{scan['points']:,}"
    assert page.locator("#m-reff").inner_text() == f"{scan['metrics']['R_eff']:.3f}"
    assert page.locator("#m-rin").inner_text() == f"{scan['metrics']['R_in']:.3f}"
    assert page.locator("#progress").get_attribute("aria-valuenow") == "100"

    # Every point reached the 3D client (float32 xyz at least once) and the view changed.
    viewer_received(browser, bytes_before + 12 * scan["points"], timeout_s=60)
    view = page.locator("#viewer iframe")
    wait_until(lambda: _changed_fraction(viewer_before, view.screenshot(timeout=SHOT_MS)) > 0.005,
               timeout_s=60, page=page, what="the 3D view drawing the run")
    page.screenshot(path=str(artifacts / "03-finished.png"))

    # History lists the run with its metrics; its cloud downloads and parses.
    page.click("#tab-history")
    row = page.locator(f'#history tr[data-scan-id="{scan_id}"]')
    row.wait_for()
    assert row.get_attribute("data-status") == "finished"
    assert f"{scan['metrics']['R_eff']:.3f}" in row.inner_text()
    for name in ("cloud.ply", "mesh.ply", "report.json", "frames.csv"):
        href = row.locator(f'a[data-file="{name}"]').get_attribute("href")
        assert href == f"/api/scans/{scan_id}/files/{name}"
    with page.expect_download() as info:
        row.locator('a[data-file="cloud.ply"]').click()
    path = tmp_path / "cloud.ply"
    info.value.save_as(path)
    ply = PlyData.read(str(path))
    vertex = ply["vertex"]
    assert vertex.count == scan["points"]
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1)
    assert np.isfinite(xyz).all()
    assert SCAN_MM[0] - 1.0 <= xyz[:, 1].min() and xyz[:, 1].max() <= SCAN_MM[1] + 1.0
    page.screenshot(path=str(artifacts / "04-history.png"))


def test_compare_fixed_vs_adaptive(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    page = _open(browser, workstation)
    page.click(f'[data-part="{PART}"]')
    _set_range(page, *COMPARE_MM)
    page.fill("#step-mm", f"{COMPARE_STEP_MM:g}")
    with page.expect_request("**/api/compare") as asked:
        page.click("#compare-btn")
    sent = asked.value.post_data_json
    assert (sent["part"], sent["band_px"], sent["target_px"]) == (PART, [8, 12], 10)
    assert sent["runs"] == ["Ta", "Tb", "adaptive"]  # the ticked defaults under the button
    view = page.locator("#compare-view")
    page.wait_for_function(
        "() => document.getElementById('compare-view').dataset.runs === '3'", timeout=90_000
    )
    assert page.locator("#tab-compare").get_attribute("aria-selected") == "true"
    legend = page.locator("#compare-legend .legend-item")
    labels = legend.all_inner_texts()
    assert len(labels) == 3
    assert labels[0].startswith("Ta fixed") and labels[1].startswith("Tb fixed")
    assert labels[2].startswith("adaptive")

    page.wait_for_function(
        "() => document.querySelectorAll('#compare-legend .legend-item[data-status=finished]')"
        ".length === 3",
        timeout=180_000,
    )
    ids = legend.evaluate_all("items => items.map(i => i.dataset.scanId)")
    runs = workstation.get(f"/api/compare?ids={','.join(ids)}")["runs"]
    assert [r["status"] for r in runs] == ["finished"] * 3
    assert runs[0]["mode"] == "fixed" and runs[2]["mode"] == "adaptive"

    # The table names each run and shows its R_eff, R_in and points.
    heads = page.locator("#compare-table thead th").all_inner_texts()
    assert heads[1:] == labels_without_badges(labels)
    for key, digits in (("R_eff", 3), ("R_in", 3)):
        cells = page.locator(f'#compare-table tr[data-metric="{key}"] td').all_inner_texts()[1:]
        assert cells == [f"{r['metrics'][key]:.{digits}f}" for r in runs]
    points = page.locator('#compare-table tr[data-metric="points"] td').all_inner_texts()[1:]
    assert points == [f"{r['points']:,}" for r in runs]
    # The ASW traces chart and the bar charts are drawn.
    for canvas in ("compare-asw-chart", "bar-reff", "bar-rin", "bar-points", "bar-rmse"):
        assert page.evaluate(
            """id => {
                const c = document.getElementById(id);
                const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                let n = 0;
                for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
                return n;
            }""",
            canvas,
        ) > 500, f"{canvas} is empty"
    assert view.is_visible()
    page.screenshot(path=str(artifacts / "05-compare.png"), full_page=True)

    # Any selection compares too: two runs from the history.
    page.click("#tab-history")
    for scan_id in ids[:2]:
        page.locator(f'#history tr[data-scan-id="{scan_id}"] input[type=checkbox]').check()
    assert page.locator("#compare-selected").inner_text() == "Compare selected (2)"
    page.click("#compare-selected")
    page.wait_for_function("() => document.getElementById('compare-view').dataset.runs === '2'")
    assert page.locator("#compare-legend .legend-item").count() == 2


def labels_without_badges(labels: list[str]) -> list[str]:
    """Legend texts end with the run's status badge; the table heads do not."""
    return [re.sub(r"\s+(queued|running|finished|aborted|failed|interrupted)$", "", t)
            for t in labels]


def test_delete_a_run_from_the_history(workstation: Workstation, browser: Browser) -> None:
    page = _open(browser, workstation)
    page.click("#tab-history")
    listed = workstation.get("/api/scans?status=finished&limit=500")["data"]
    victim = next(s for s in listed if s["label"] == SCAN_LABEL)
    row = page.locator(f'#history tr[data-scan-id="{victim["id"]}"]')
    row.wait_for()
    button = row.locator('button[data-action="delete"]')
    button.click()
    assert button.inner_text() == "Confirm delete"
    # A refresh that redraws the rows (they poll) keeps the first click: it used to
    # put a fresh "Delete" button there, and the confirming click armed it again.
    page.evaluate("window.stripescan.history.refresh()")
    assert button.inner_text() == "Confirm delete"
    button.click()
    row.wait_for(state="detached")
    assert workstation.status_of(f"/api/scans/{victim['id']}") == 404
    assert page.locator("#banner .banner-text").inner_text().startswith("Deleted run")


def test_no_script_errors(browser: Browser) -> None:
    # Failed requests are the API errors provoked above (their messages were checked).
    unexpected = [e for e in browser.errors if "Failed to load resource" not in e]
    assert unexpected == []
