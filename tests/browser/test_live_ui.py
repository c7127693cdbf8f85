"""The live view stays with the rig (issue 15): Abort, run phases, the end-of-run card.

The page drives only the 2D view and the controls; the 3D view (viser in an iframe) must
not hold them back. Times are compared on one clock: the server and the test run on the
same machine, and the server's times (``abort_requested_at``) are UTC wall clock.
"""

from __future__ import annotations

import json
import time
import urllib.request
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import Browser, Workstation

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

PART = "sphere"


def _open(browser: Browser, workstation: Workstation) -> Any:
    """A fresh load of the UI (a test before may have left a busy page)."""
    page = browser.page
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    page.click("#tab-scan")
    page.click(f'[data-part="{PART}"]')
    page.frame_locator("#viewer iframe").locator("canvas").first.wait_for(state="attached")
    return page


def _form(page: Any, *, mode: str, lo: float, hi: float, step: float, label: str) -> None:
    page.click(f'label:has(> input[name="mode"][value="{mode}"])')
    details = page.locator("details.advanced")
    if not details.evaluate("d => d.open"):
        page.click("details.advanced summary")
    page.fill("#step-mm", f"{step:g}")
    page.fill("#start-mm", f"{lo:g}")
    page.fill("#stop-mm", f"{hi:g}")
    page.fill("#label", label)


def _post(workstation: Workstation, path: str, body: dict[str, Any]) -> Any:
    req = urllib.request.Request(f"{workstation.base_url}{path}", data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"}, method="POST")
    with urllib.request.urlopen(req, timeout=10) as resp:
        return json.loads(resp.read())


def _wait_api(workstation: Workstation, path: str, pred: Any, timeout_s: float,
              every_s: float = 0.05) -> tuple[Any, float]:
    """Poll GET ``path`` until ``pred(answer)``; the answer and the wall time it came."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = workstation.get(path)
        if pred(got):
            return got, time.time()
        if time.monotonic() > deadline:
            raise AssertionError(f"{path}: condition not met in {timeout_s} s: {got}")
        time.sleep(every_s)


def _utc_s(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def test_abort_of_a_long_scan_with_the_3d_view_open(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    page = _open(browser, workstation)
    # 1000 profiles: 10..59.95 mm at 0.05 mm; the 3D view is open and receives points.
    _form(page, mode="fixed", lo=10.0, hi=59.95, step=0.05, label="long fixed")
    bytes_before = browser.viser_bytes[0]
    page.click("#start")
    page.wait_for_function("() => window.stripescan.live.scanId !== null")
    scan_id = page.evaluate("window.stripescan.live.scanId")
    path = f"/api/scans/{scan_id}"
    _wait_api(workstation, path, lambda s: s["frames"] >= 150, 60)
    deadline = time.monotonic() + 10
    while browser.viser_bytes[0] < bytes_before + 12 * 1000 and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    assert browser.viser_bytes[0] >= bytes_before + 12 * 1000, "the 3D view received no points"
    t_click = time.time()
    page.click("#abort", no_wait_after=True, timeout=8000)
    scan, _ = _wait_api(workstation, path,
                        lambda s: s.get("abort_requested_at") is not None or s["status"] != "running",
                        10)
    assert scan.get("abort_requested_at") is not None, scan
    acted_s = _utc_s(scan["abort_requested_at"]) - t_click
    assert acted_s < 1.0, f"the server had the abort {acted_s:.2f} s after the click"
    ended, t_server = _wait_api(workstation, path, lambda s: s["status"] != "running", 30)
    assert ended["status"] == "aborted" and ended["frames"] < 1000, ended
    page.wait_for_function(
        "() => document.getElementById('run-status').textContent.trim() === 'aborted'",
        timeout=max(100, int(1000 * (2.0 - (time.time() - t_server)))))
    shown_s = time.time() - t_server
    assert shown_s < 2.0, f"the page said aborted {shown_s:.2f} s after the server"
    page.screenshot(path=str(artifacts / "live-01-aborted.png"))


def test_the_surface_phase_is_shown(workstation: Workstation, browser: Browser) -> None:
    """A run's phases reach the run bar from the server: the badge says "building surface"
    between the last frame and the end (the server's phase), never "100 %"-and-nothing."""
    page = _open(browser, workstation)
    page.evaluate("document.getElementById('viewer-frame').src = 'about:blank'")
    # 300 profiles of a full-width fixed scan: a surface of ~0.3 M points takes a while.
    _form(page, mode="fixed", lo=10.0, hi=55.0, step=0.15, label="surface phase")
    page.click("#start")
    page.wait_for_function("() => window.stripescan.live.scanId !== null")
    scan_id = page.evaluate("window.stripescan.live.scanId")
    seen = page.wait_for_function(
        """() => {
            const b = document.getElementById('run-status');
            return b.dataset.phase === 'building_surface' ? b.textContent.trim() : null;
        }""", timeout=60_000, polling=20).json_value()
    assert seen == "building surface"
    assert page.locator("#time-left").inner_text() == "building surface…"
    scan, _ = _wait_api(workstation, f"/api/scans/{scan_id}", lambda s: s["status"] != "running", 60)
    assert scan["status"] == "finished" and scan["metrics"]["surface"] == "built"
    page.wait_for_function(
        "() => document.getElementById('run-status').textContent.trim() === 'finished'",
        timeout=5_000)
