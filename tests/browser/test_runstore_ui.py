"""The page's one run store (issue 24) in Debian's chromium: History follows the runs
feed (/ws/runs) with no poll of GET /api/scans while the feed is up; a run another client
deletes leaves History and the selection; *Delete files* reports what it freed from the
run as it is now; with the feed blocked the page polls, and stops once it is back.

Ground truth is the server's: runs made and deleted through the API, disk use from GET
/api/scans/{id}, requests counted with ``page.on("request")``.
"""

from __future__ import annotations

import json
import urllib.request
from collections.abc import Iterator
from typing import Any

import pytest
from tests.browser.conftest import VIEWPORT, Browser, Workstation, start_from_page

from stripescan.runnames import run_name

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

PART = "plate_matt_ceramic"
RANGE = {"start_mm": 10.0, "stop_mm": 12.0, "step_mm": 0.5}


def call(ws: Workstation, method: str, path: str, body: dict[str, Any] | None = None) -> Any:
    req = urllib.request.Request(
        f"{ws.base_url}{path}", method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={} if body is None else {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as resp:
        text = resp.read()
    return json.loads(text) if text else None


def ended(ws: Workstation, scan_id: str, timeout_s: float = 90.0) -> dict[str, Any]:
    return ws.ended(scan_id, timeout_s=timeout_s)


def new_run(ws: Workstation, **extra: Any) -> dict[str, Any]:
    return ended(ws, call(ws, "POST", "/api/scans", {"part": PART, **RANGE, **extra})["id"])


def lists(request: Any) -> bool:
    """A GET of the run list itself (not of one run, its trace or its files)."""
    path = request.url.split("://", 1)[1].split("/", 1)[1].split("?")[0]
    return request.method == "GET" and path == "api/scans"


class Page:
    """A page of its own (the 3D view off, as on a PC without a GPU), with the GET
    /api/scans it made and the errors it showed."""

    def __init__(self, browser: Browser, ws: Workstation, *, blocked: list[bool] | None = None):
        chromium = browser.page.context.browser
        self.context = chromium.new_context(viewport=VIEWPORT)
        self.page = self.context.new_page()
        self.page.set_default_timeout(30_000)
        self.listed: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.listed.append(r.url) if lists(r) else None)
        self.page.on("pageerror", lambda exc: self.errors.append(str(exc)))
        if blocked is not None:  # the runs feed refused while blocked[0]
            def route(socket: Any) -> None:
                if blocked[0]:
                    socket.close(code=1011, reason="blocked by the test")
                else:
                    socket.connect_to_server()

            self.page.route_web_socket("**/ws/runs**", route)
        self.page.goto(f"{ws.base_url}/")

    def history(self) -> Any:
        self.page.click("#tab-history")
        return self.page

    def row(self, scan_id: str) -> Any:
        return self.page.locator(f'#history tr[data-scan-id="{scan_id}"]')

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def pages(browser: Browser, workstation: Workstation) -> Iterator[list[Page]]:
    made: list[Page] = []
    yield made
    for p in made:
        assert p.errors == [], p.errors
        p.close()


def open_page(pages: list[Page], browser: Browser, ws: Workstation, **kw: Any) -> Page:
    page = Page(browser, ws, **kw)
    pages.append(page)
    return page


def feed_up(page: Any) -> None:
    page.wait_for_function("() => window.stripescan.runs.connected")


def test_a_run_started_from_the_page_shows_in_history_without_a_poll(
        workstation: Workstation, browser: Browser, pages: list[Page]) -> None:
    p = open_page(pages, browser, workstation)
    page = p.page
    feed_up(page)
    before = list(p.listed)
    page.wait_for_selector(f'#part-list [data-part="{PART}"]')
    page.click(f'[data-part="{PART}"]')
    page.click("details.advanced summary")
    page.fill("#start-mm", "10")
    page.fill("#stop-mm", "12")
    scan_id = start_from_page(page)
    p.history()
    row = p.row(scan_id)
    row.wait_for()
    page.wait_for_function(
        "id => document.querySelector(`#history tr[data-scan-id=\"${id}\"]`)"
        "?.dataset.status === 'finished'", arg=scan_id, timeout=90_000)
    done = workstation.get(f"/api/scans/{scan_id}")
    assert done["status"] == "finished"
    assert row.locator(".run-name").inner_text() == run_name(done)
    assert row.locator('[data-col="disk"]').get_attribute("title") == \
        f"{done['disk_bytes']} bytes on disk"  # the end as the server recorded it
    cells = row.locator("td.num").all_inner_texts()
    assert f"{done['frames']:,}" in cells and f"{done['points']:,}" in cells
    # The page itself made no GET /api/scans since the feed came up (nor before: the
    # snapshot replaced its first load and the latest run).
    assert p.listed == before == [], p.listed
    assert page.evaluate("() => window.stripescan.runs.polls") == 0


def test_a_run_deleted_by_another_client_leaves_history_and_the_selection(
        workstation: Workstation, browser: Browser, pages: list[Page]) -> None:
    keep, victim = new_run(workstation, label="keep"), new_run(workstation, label="victim")
    p = open_page(pages, browser, workstation)
    feed_up(p.page)
    page = p.history()
    for scan in (keep, victim):
        page.check(f'[data-testid="select-{scan["id"]}"]')
    button = page.locator("#compare-selected")
    assert button.inner_text() == "Compare selected (2)"
    call(workstation, "DELETE", f"/api/scans/{victim['id']}")  # another client
    p.row(victim["id"]).wait_for(state="detached")
    page.wait_for_function("() => document.getElementById('compare-selected').dataset.count === '1'")
    assert button.inner_text() == "Compare selected (1)"
    assert page.evaluate("() => window.stripescan.history.selection()") == [keep["id"]]
    assert p.row(keep["id"]).count() == 1
    assert p.listed == []
    # Compare of the selection: the deleted run is not asked for (no 404).
    button.click()
    page.wait_for_function("() => document.getElementById('compare-view').dataset.runs === '1'")
    assert page.locator("#compare-legend .legend-item").evaluate_all(
        "items => items.map(i => i.dataset.scanId)") == [keep["id"]]


def test_deleting_files_reports_what_the_run_freed_as_it_is_now(
        workstation: Workstation, browser: Browser, pages: list[Page]) -> None:
    scan = new_run(workstation, label="files")
    p = open_page(pages, browser, workstation)
    feed_up(p.page)
    page = p.history()
    row = p.row(scan["id"])
    row.wait_for()
    # The run's folder grows after its row was drawn (5 MB that the deletion keeps): what
    # the page drew is stale now, the server's disk use is not.
    extra = workstation.data_dir / "runs" / scan["id"] / "notes.bin"
    extra.write_bytes(b"\1" * 5_000_000)
    now = workstation.get(f"/api/scans/{scan['id']}")
    assert now["disk_bytes"] >= scan["disk_bytes"] + 5_000_000
    button = row.locator('button[data-action="delete-files"]')
    button.click()
    assert button.inner_text() == "Confirm: delete files"
    button.click()
    page.wait_for_function(
        "() => document.querySelector('#banner .banner-text').textContent.includes('freed')")
    after = workstation.get(f"/api/scans/{scan['id']}")
    assert after["files_deleted_at"] is not None
    freed = now["disk_bytes"] - after["disk_bytes"]
    assert freed > 0 and freed < 5_000_000  # the clouds and the mesh, not the notes
    text = page.locator("#banner .banner-text").inner_text()
    assert f"({_fmt_bytes(freed)} freed)" in text, (text, freed)
    row.locator("text=files deleted").wait_for()
    assert row.locator('[data-col="disk"]').get_attribute("title") == \
        f"{after['disk_bytes']} bytes on disk"


def _fmt_bytes(n: int) -> str:
    """history.js's fmtBytes."""
    if n >= 1e9:
        return f"{n / 1e9:.2f} GB"
    if n >= 1e6:
        return f"{n / 1e6:.1f} MB"
    return f"{round(n / 1e3)} kB"


def test_with_the_feed_blocked_the_page_polls_and_shows_a_new_run(
        workstation: Workstation, browser: Browser, pages: list[Page]) -> None:
    blocked = [True]
    p = open_page(pages, browser, workstation, blocked=blocked)
    page = p.history()
    page.wait_for_function("() => window.stripescan.runs.polls >= 1")
    assert page.evaluate("() => window.stripescan.runs.connected") is False
    scan = new_run(workstation, label="while blocked")
    p.row(scan["id"]).wait_for(timeout=60_000)  # from a poll: the feed is refused
    page.wait_for_function(
        "id => document.querySelector(`#history tr[data-scan-id=\"${id}\"]`)"
        "?.dataset.status === 'finished'", arg=scan["id"], timeout=60_000)
    assert len(p.listed) >= 2
    # The feed back: the store reconnects (its waits grow to 15 s at most), the poll stops.
    blocked[0] = False
    feed_up(page)
    polls = page.evaluate("() => window.stripescan.runs.polls")
    listed = len(p.listed)
    later = new_run(workstation, label="after")
    p.row(later["id"]).wait_for()
    page.wait_for_function(
        "id => document.querySelector(`#history tr[data-scan-id=\"${id}\"]`)"
        "?.dataset.status === 'finished'", arg=later["id"], timeout=60_000)
    assert page.evaluate("() => window.stripescan.runs.polls") == polls
    assert len(p.listed) == listed
