"""A page that never waits for the 3D view (issue 24, acceptance 1), with the view ON in
headless chromium (software WebGL, SwiftShader: the page's default there is off, the
suite's init script switches it on).

- a finished run of about a million points shown in the scene: clicks answered within
  300 ms at the 95th percentile;
- Start of a 600-frame scan: its first stripe image drawn at most 1.5 s after the click;
- during that scan: clicks within 300 ms at the 95th percentile, and the 3D view receives
  the growing cloud (viser's bytes grow while the run is running).

A click's answer is measured in the page: from the click event's timeStamp (when the
input reached the renderer, so time queued behind a busy main thread counts) to the
first animation frame after the tab's view was shown. The figures are printed (pytest
-s) and written to test-artifacts/browser/viewer-load.json.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests.browser.conftest import Browser, Workstation, serving

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600)]

PART = "sphere"
CLICKS = 24
P95_MS = 300.0
FIRST_IMAGE_MS = 1500.0
BIG_RUN = {"part": PART, "mode": "fixed", "exposure_ms": 2.0, "start_mm": 10.0,
           "stop_mm": 59.95, "step_mm": 0.05, "label": "a million points"}  # 1000 profiles
SCAN_600 = (10.0, 39.95, 0.05)  # 600 profiles

CLICK_PROBE = """() => {
  if (window.__clicks) return;
  window.__clicks = [];
  for (const b of document.querySelectorAll('.tabs [data-tab]')) {
    b.addEventListener('click', (ev) => {
      const view = document.getElementById(`view-${b.dataset.tab}`);
      requestAnimationFrame(() => window.__clicks.push(
        { ms: performance.now() - ev.timeStamp, shown: !view.hidden }));
    });
  }
}"""


@pytest.fixture(scope="module")
def workstation(tmp_path_factory: pytest.TempPathFactory, artifacts: Path) -> Iterator[Workstation]:
    """This module's workstation scans at the camera's frame rate, not ``--fast``: the
    600-frame scan lasts as long as on the rig (11 s at 54 fps) whatever the box's load,
    so the clicks are taken during it (on a loaded box a ``--fast`` scan ended after 12)."""
    with serving(tmp_path_factory.mktemp("viewer-load"), artifacts / "server-viewer-load.log",
                 fast=False) as ws:
        yield ws


def _click_tabs(page: Any, n: int, *, while_: Any = lambda: True) -> list[float]:
    """Click History and Scan in turn, n times (while ``while_()``); each click's answer, ms."""
    page.evaluate(CLICK_PROBE)
    boxes = {t: page.locator(f"#tab-{t}").bounding_box() for t in ("history", "scan")}
    start = page.evaluate("window.__clicks.length")
    for i in range(n):
        if not while_():
            break
        box = boxes["history" if i % 2 == 0 else "scan"]
        assert box is not None
        page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.wait_for_function("n => window.__clicks.length >= n", arg=start + i + 1,
                               timeout=60_000)
    clicks = page.evaluate("window.__clicks").__getitem__(slice(start, None))
    assert all(c["shown"] for c in clicks), clicks
    return [float(c["ms"]) for c in clicks]


def _figures(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"n": len(a), "median_ms": round(float(np.median(a)), 1),
            "p95_ms": round(float(np.percentile(a, 95)), 1), "max_ms": round(float(a.max()), 1)}


def _guard(page: Any) -> dict[str, Any]:
    return dict(page.evaluate("() => { const g = window.stripescan.viewerGuard;"
                              " return { paused: g.paused, attached: g.attached, stalls: g.stalls,"
                              " resumes: g.resumes, now: performance.now() }; }"))


def test_clicks_first_image_and_the_growing_cloud_with_the_3d_view_on(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    report: dict[str, Any] = {}
    # A finished run of about a million points: the latest run, so the page shows it
    # (live view and 3D scene) when it loads.
    big = workstation.post("/api/scans", BIG_RUN)
    big = workstation.until(f"/api/scans/{big['id']}", lambda s: s["status"] == "finished",
                           timeout_s=400)
    assert big["points"] >= 900_000, big["points"]
    report["big_run_points"] = big["points"]

    page = browser.page
    bytes_before = browser.viser_bytes[0]
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    assert page.locator("#viewer-switch").is_checked()
    page.wait_for_function("id => window.stripescan.live.scanId === id", arg=big["id"])
    page.wait_for_function("() => window.stripescan.viewerGuard.settled", timeout=120_000,
                           polling=200)
    report["scene_bytes"] = browser.viser_bytes[0] - bytes_before
    report["guard_after_load"] = _guard(page)
    clicks = _click_tabs(page, CLICKS)
    report["clicks_big_run_in_scene"] = _figures(clicks)

    # Start a 600-frame scan from the page.
    page.click("#tab-scan")
    page.click(f'[data-part="{PART}"]')
    page.click('label:has(> input[name="mode"][value="fixed"])')
    if not page.locator("details.advanced").evaluate("d => d.open"):
        page.click("details.advanced summary")
    lo, hi, step = SCAN_600
    page.fill("#step-mm", f"{step:g}")
    page.fill("#start-mm", f"{lo:g}")
    page.fill("#stop-mm", f"{hi:g}")
    page.fill("#label", "600 frames")
    page.evaluate("""() => {
        window.__start = null; window.__drawn = null;
        document.getElementById('start').addEventListener('click',
            (ev) => { window.__start = ev.timeStamp; }, { once: true, capture: true });
        const c = document.getElementById('preview-canvas');
        new MutationObserver(() => {
            const live = window.stripescan.live;
            if (window.__drawn === null && window.__start !== null && Number(c.dataset.frames) >= 1
                && live.scanId !== window.__before && live.active) window.__drawn = performance.now();
        }).observe(c, { attributes: true, attributeFilter: ['data-frames'] });
        window.__before = window.stripescan.live.scanId;
    }""")
    box = page.locator("#start").bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_function("() => window.__drawn !== null", timeout=60_000, polling=50)
    first_ms = float(page.evaluate("window.__drawn - window.__start"))
    report["first_image_ms"] = round(first_ms, 1)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    path = f"/api/scans/{scan_id}"
    bytes_at_start = browser.viser_bytes[0]

    def running() -> bool:
        return bool(workstation.get(path)["status"] == "running")

    clicks_from = page.evaluate("performance.now()")
    clicks = _click_tabs(page, CLICKS, while_=running)
    report["clicks_during_scan"] = _figures(clicks)
    report["clicks_during_scan"]["from_to_ms"] = [round(clicks_from),
                                                  round(page.evaluate("performance.now()"))]
    report["viser_bytes_during_scan"] = browser.viser_bytes[0] - bytes_at_start
    report["still_running_after_clicks"] = running()
    report["guard_during_scan"] = _guard(page)
    ended = workstation.until(path, lambda s: s["status"] != "running", timeout_s=120)
    report["scan_frames"] = ended["frames"]
    (artifacts / "viewer-load.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))

    assert ended["status"] == "finished" and ended["frames"] == 600, ended
    assert first_ms <= FIRST_IMAGE_MS, report
    assert report["clicks_big_run_in_scene"]["p95_ms"] <= P95_MS, report
    assert len(clicks) >= 20, report
    assert report["clicks_during_scan"]["p95_ms"] <= P95_MS, report
    # The growing cloud reached the 3D view while the run was running: at least a chunk
    # of points (12 bytes each) beyond the first frames.
    assert report["viser_bytes_during_scan"] >= 12 * 10_000, report
