"""The live view stays with the rig (issue 15): Abort, run phases, the end-of-run card.

The page drives only the 2D view and the controls; the 3D view (viser in an iframe) must
not hold them back. Times are compared on one clock: the server and the test run on the
same machine, and the server's times (``abort_requested_at``) are UTC wall clock.
"""

from __future__ import annotations

import json
import re
import time
import urllib.error
import urllib.request
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from tests.browser.conftest import (
    Browser,
    Workstation,
    start_from_page,
    viewer_received,
    wait_until,
)

from stripescan.runnames import run_name

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

PART = "sphere"


def _open(browser: Browser, workstation: Workstation) -> Any:
    """A fresh load of the UI (a test before may have left a busy page)."""
    page = browser.page
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    page.click("#tab-scan")
    page.click(f'[data-part="{PART}"]')
    # The 3D view drew its canvas, or the guard paused it (a stall while it loaded the
    # scene the test before left: software WebGL on a loaded box, frontend/viewerguard.js).
    page.wait_for_function(
        "() => window.stripescan.viewerGuard.paused || Boolean(document.getElementById("
        "'viewer-frame')?.contentDocument?.querySelector('canvas'))", polling=100)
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


@pytest.fixture(autouse=True)
def no_run_left(workstation: Workstation) -> Any:
    """After each test no run is left running or queued (a failed test's long scan would
    otherwise run into the next test's)."""
    yield
    for scan in workstation.get("/api/scans?limit=50")["data"]:
        if scan["status"] in ("running", "queued"):
            req = urllib.request.Request(f"{workstation.base_url}/api/scans/{scan['id']}/abort",
                                         method="POST")
            try:
                urllib.request.urlopen(req, timeout=10).close()
            except urllib.error.HTTPError:
                pass  # it ended meanwhile
    _wait_api(workstation, "/api/scans?limit=50",
              lambda b: all(x["status"] not in ("running", "queued") for x in b["data"]), 60)


def _wait_api(workstation: Workstation, path: str, pred: Any, timeout_s: float,
              every_s: float = 0.05) -> tuple[Any, float]:
    """Poll GET ``path`` until ``pred(answer)``; the answer and the wall time it came."""
    got: list[Any] = []

    def holds() -> bool:
        got[:] = [workstation.get(path)]
        return bool(pred(got[0]))

    wait_until(holds, timeout_s=timeout_s, poll_s=every_s, what=lambda: f"{path}: {got}")
    return got[0], time.time()


MAX_POINTS_SHOWN = 200_000
"""The 3D view draws at most this many points of a run (every k-th beyond; docs/ui.md)."""


def _drawn(points: int) -> int:
    """At least how many points of a run the 3D view sends: every k-th, k = ceil(n / max)."""
    return points // max(1, -(-points // MAX_POINTS_SHOWN))


def _utc_s(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def test_abort_of_a_long_scan_with_the_3d_view_open(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    page = _open(browser, workstation)
    # 1000 profiles: 10..59.95 mm at 0.05 mm; the 3D view is open and receives points.
    _form(page, mode="fixed", lo=10.0, hi=59.95, step=0.05, label="long fixed")
    bytes_before = browser.viser_bytes[0]
    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    path = f"/api/scans/{scan_id}"
    _wait_api(workstation, path, lambda s: s["frames"] >= 100, 60)
    viewer_received(browser, bytes_before + 12 * 1000, timeout_s=30, resume=False)
    # Software WebGL (headless, no GPU) holds the page's thread: the guard detaches the view
    # and says so; the frames it misses count up from the websocket's frame index. Where
    # the page kept up (the guard watches long tasks and its timer's lag, and a light box
    # may never stall it), the view is paused as the guard would (its own pause()), so the
    # rest (abort, the scene resent afterwards) is held either way.
    # The wait is bounded by the scan's progress, not by time: on an idle box the scan
    # had ended within a 15 s wait, before the abort.
    page.wait_for_function(
        "() => !document.getElementById('viewer-paused').hidden"
        " || (window.stripescan.live.lastFrame?.index ?? 0) >= 400",
        timeout=120_000, polling=100)
    if page.locator("#viewer-paused").is_hidden():
        page.evaluate("window.stripescan.viewerGuard.pause()")
    note = page.locator("#viewer-paused-text")
    first = int(page.locator("#viewer-paused").get_attribute("data-behind") or "0")
    page.wait_for_function(
        f"() => Number(document.getElementById('viewer-paused').dataset.behind) >= {first + 20}",
        timeout=10_000)
    assert re.fullmatch(r"3D view paused: \d+ frames behind", note.inner_text()), note.inner_text()
    assert page.locator("#viewer-frame").get_attribute("src") == "about:blank"
    # The operator's click: one press and release where the enabled button is (Playwright's
    # page.click would first wait on the page for scrolling and a stable layout).
    abort = page.locator("#abort")
    assert abort.is_enabled() and abort.inner_text() == "Abort"
    box = abort.bounding_box()
    assert box is not None
    sockets, received = len(browser.viser_sockets), browser.viser_bytes[0]
    t_click = time.time()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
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
    # The run is over: the guard attaches the 3D view by itself, and viser sends it the
    # whole scene (the points it missed while paused included).
    page.wait_for_function("() => document.getElementById('viewer-paused').hidden",
                           timeout=30_000)
    viewer_received(browser, received + 12 * _drawn(ended["points"]), timeout_s=60, resume=False)
    assert len(browser.viser_sockets) > sockets, "the 3D view did not connect again"
    # Its million points leave the 3D view: the next tests load a light scene.
    req = urllib.request.Request(f"{workstation.base_url}{path}", method="DELETE")
    with urllib.request.urlopen(req, timeout=10) as resp:
        assert resp.status == 204


def test_the_surface_phase_is_shown(workstation: Workstation, browser: Browser) -> None:
    """A run's phases reach the run bar from the server: the badge says "building surface"
    between the last frame and the end (the server's phase), never "100 %"-and-nothing."""
    page = _open(browser, workstation)
    page.evaluate("document.getElementById('viewer-frame').src = 'about:blank'")
    # 150 profiles of a full-width fixed scan: ~0.3 M candidate triangles, three chunks of
    # the triangulation, then the metrics and mesh.ply: a surface step of about a second.
    _form(page, mode="fixed", lo=10.0, hi=55.0, step=0.3, label="surface phase")
    # Every text the badge shows, as it changes.
    page.evaluate("""() => { const b = document.getElementById('run-status'); window.__badges = [];
        new MutationObserver(() => window.__badges.push(b.textContent.trim()))
            .observe(b, { childList: true, characterData: true, subtree: true }); }""")
    start_from_page(page)
    scan_id = page.evaluate("window.stripescan.live.scanId")
    # The badge and the time line, read together while the phase lasts (read one after the
    # other, an idle box had ended the run in between: "took 3 s").
    seen = page.wait_for_function(
        """() => {
            const b = document.getElementById('run-status');
            const left = document.getElementById('time-left').textContent.trim();
            return b.dataset.phase === 'building_surface' && left === 'building surface…'
                ? b.textContent.trim() : null;
        }""", timeout=60_000, polling=20).json_value()
    assert re.fullmatch(r"building surface \d+ %", seen), seen
    scan, _ = _wait_api(workstation, f"/api/scans/{scan_id}", lambda s: s["status"] != "running", 60)
    assert scan["status"] == "finished" and scan["metrics"]["surface"] == "built"
    page.wait_for_function(
        "() => document.getElementById('run-status').textContent.trim() === 'finished'",
        timeout=30_000)
    # The surface step's own progress: from 0 % up, never back (engine.SURFACE_STEPS).
    shown = [int(m.group(1)) for t in page.evaluate("window.__badges")
             if (m := re.fullmatch(r"building surface (\d+) %", t))]
    assert shown and shown[0] == 0, shown
    assert shown == sorted(shown) and len(set(shown)) >= 3, shown


def _number(text: str) -> float:
    """A number as the page writes it (thin or plain spaces between thousands)."""
    return float(re.sub(r"[^\d.\-]", "", text))


def test_a_finished_runs_summary_survives_a_queued_run_starting(
    workstation: Workstation, browser: Browser, artifacts: Path
) -> None:
    """Two runs queued, the first short: when it ends the second takes over the live view,
    and the first's summary card stays, with the numbers the API has for it. Then "view"
    on the first shows its last frame and its trace (not "waiting for frames")."""
    page = _open(browser, workstation)
    page.evaluate("document.getElementById('viewer-frame').src = 'about:blank'")
    _form(page, mode="fixed", lo=10.0, hi=14.0, step=0.5, label="first short")  # 9 frames
    start_from_page(page)
    first_id = page.evaluate("window.stripescan.live.scanId")
    second = _post(workstation, "/api/scans", {
        "part": PART, "mode": "fixed", "exposure_ms": 2.0, "start_mm": 10.0, "stop_mm": 40.0,
        "step_mm": 0.1, "label": "second long"})
    page.wait_for_function(f"() => window.stripescan.live.scanId === {json.dumps(second['id'])}",
                           timeout=60_000)
    first = workstation.get(f"/api/scans/{first_id}")
    assert first["status"] == "finished"
    card = page.locator("#run-summary")
    assert card.is_visible() and card.get_attribute("data-scan") == first_id
    field = lambda key: card.locator(f'[data-field="{key}"]').inner_text()  # noqa: E731
    assert field("status") == "finished"
    assert field("part") == PART and field("mode") == "fixed 2.00 ms"
    assert _number(field("frames")) == first["frames"] == 9
    assert _number(field("points")) == first["points"]
    assert _number(field("reff")) == pytest.approx(first["metrics"]["R_eff"], abs=5e-4)
    assert _number(field("rin")) == pytest.approx(first["metrics"]["R_in"], abs=5e-4)
    assert _number(field("rmse")) == pytest.approx(first["metrics"]["truth_rmse_mm"], abs=5e-4)
    assert re.fullmatch(r"\d+(\.\d+)? s", field("duration")), field("duration")
    # the name every place gives a run (stripescan.runnames, checked against names.js)
    assert f"Run {run_name(first)} finished" in page.locator("#banner").inner_text()
    page.wait_for_function("n => document.getElementById('run-name').textContent === n",
                           arg=run_name(second))
    page.screenshot(path=str(artifacts / "live-02-summary.png"))
    # Resume: the guard paused the view (as when the page lags); the button attaches it
    # again and viser's client connects.
    page.evaluate("window.stripescan.viewerGuard.setSrc("
                  "`/viewer/?websocket=${encodeURIComponent(`ws://${location.host}/viewer`)}`)")
    page.evaluate("window.stripescan.viewerGuard.pause()")
    # N counts the frames of the second run since the pause while it runs; once it has
    # ended (a loaded box: before the pause) the note says how long the page was held
    assert re.fullmatch(r"3D view paused: (\d+ frames? behind|it held the page \d+(\.\d+)? s)",
                        page.locator("#viewer-paused-text").inner_text())
    assert page.locator("#viewer-frame").get_attribute("src") == "about:blank"
    sockets = len(browser.viser_sockets)
    page.click("#viewer-resume")
    assert page.locator("#viewer-paused").is_hidden()
    assert page.locator("#viewer-frame").get_attribute("src") != "about:blank"
    wait_until(lambda: len(browser.viser_sockets) > sockets, timeout_s=30, page=page,
               what="Resume: the 3D view connecting again")
    req = urllib.request.Request(f"{workstation.base_url}/api/scans/{second['id']}/abort",
                                 method="POST")
    try:  # the second run is stopped here; it may have ended already, or be building its
        # surface, too late to abort (409; under CPU hogs it was): then it finishes
        urllib.request.urlopen(req, timeout=10).close()
    except urllib.error.HTTPError as exc:
        assert exc.code == 409 and workstation.ended(second["id"])["status"] == "finished", exc
    _wait_api(workstation, f"/api/scans/{second['id']}", lambda s: s["status"] != "running", 30)
    # "view" on the finished run (what History's view does): its last frame and its trace.
    trace = workstation.get(f"/api/scans/{first_id}/trace")["frames"]
    page.evaluate("async (id) => window.stripescan.live.attach("
                  "await (await fetch(`/api/scans/${id}`)).json())", first_id)
    shown = lambda: page.evaluate(  # noqa: E731
        "() => [window.stripescan.live.scanId, document.getElementById('preview-canvas').dataset.index]")
    wait_until(lambda: shown() == [first_id, str(trace[-1]["index"])], timeout_s=30, page=page,
               what=lambda: f"the first run's last frame drawn (run, frame shown: {shown()})")
    assert page.locator("#preview-info").inner_text().startswith(f"#{trace[-1]['index']}")
    assert page.locator("#asw-chart").get_attribute("data-frames") == str(len(trace))
    page.click("#run-summary .run-summary-close")
    assert card.is_hidden()
