"""A station on a shared PostgreSQL history, in Debian's chromium (issue 27): another
station's finished run shows in its History, named, with its metrics, marked as made on
that station and without the actions only that station may take; the database server
stopped, the page's header says the history is unreachable (the page keeps working),
and the notice goes when the server is back. A server of its own (tests/pg.py)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import pytest
from playwright.sync_api import sync_playwright
from tests.browser.conftest import CHROMIUM, CHROMIUM_ARGS, VIEWPORT
from tests.pg import MISSING, PgServer, pg_binaries, pg_server
from tests.reliability.conftest import ServerProcess

from stripescan.runnames import run_name
from stripescan.store import RunState, Store

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]


@pytest.fixture
def own_pg() -> Iterator[PgServer]:
    bin_dir = pg_binaries()
    if bin_dir is None:
        pytest.skip(MISSING)
    with pg_server(bin_dir) as server:
        yield server


@pytest.fixture
def log(tmp_path: Path) -> Iterator[IO[bytes]]:
    with open(tmp_path / "server.log", "wb") as fh:
        yield fh


@contextmanager
def desk_page(desk: ServerProcess) -> Iterator[Any]:
    """The desk's page in chromium, loaded, its station known (the rig idle)."""
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                     args=CHROMIUM_ARGS)
        try:
            page = chromium.new_context(viewport=VIEWPORT).new_page()
            page.set_default_timeout(30_000)
            page.goto(f"{desk.base_url}/")
            page.wait_for_function("() => document.getElementById('rig-status').dataset.state "
                                   "=== 'idle'")
            yield page
        finally:
            chromium.close()


def test_the_page_shows_other_stations_runs_and_an_unreachable_history(
        own_pg: PgServer, tmp_path: Path, log: IO[bytes]) -> None:
    url = own_pg.url(own_pg.create_database())
    line = Store(tmp_path / "line-1", url, station="line-1")  # the other station's run
    try:
        run = line.create(part="plate_matt_ceramic", mode="adaptive", controller="linear",
                          exposure_ms=2.0, label="on the line", config={"step_mm": 0.5})
        line.transition(run.id, RunState.RUNNING)
        done = line.transition(run.id, RunState.FINISHED, frames=9, points=1234,
                               metrics={"R_eff": 0.875, "R_in": 0.5})
    finally:
        line.close()
    desk = ServerProcess(tmp_path / "desk", log, STRIPESCAN_DATABASE_URL=url,
                         STRIPESCAN_STATION="desk").start()
    try:
        with desk_page(desk) as page:
            assert page.locator("[data-testid=history-status]").is_hidden()
            page.click("#tab-history")
            row = page.locator(f'#history tr[data-scan-id="{run.id}"]')
            row.wait_for()
            assert row.locator(".run-name").inner_text() == run_name(
                {"label": done.label, "part": done.part, "mode": done.mode,
                 "controller": done.controller, "exposure_ms": done.exposure_ms,
                 "config": done.config})
            assert "0.875" in row.inner_text() and "1,234" in row.inner_text()
            assert row.locator("[data-station]").inner_text() == "on line-1"
            assert row.locator("[data-action=delete]").count() == 0
            assert row.locator("a[data-file]").count() == 0  # its files are on the line
            own_pg.stop()
            notice = page.locator("[data-testid=history-status]")
            notice.wait_for(state="visible", timeout=10_000)
            assert notice.inner_text().startswith("history unreachable: scans go on")
            assert page.locator("#rig-status").get_attribute("data-state") == "idle"
            own_pg.start()
            notice.wait_for(state="hidden", timeout=10_000)
    finally:
        desk.kill()


def test_another_stations_run_arrives_live_in_history(
        own_pg: PgServer, tmp_path: Path, log: IO[bytes]) -> None:
    """Issue 27's runs feed across stations: the desk's History open, the line's run
    shows without a Refresh as it is queued, runs, finishes and is deleted, marked as
    the line's; the page's feed stays up (no poll)."""
    url = own_pg.url(own_pg.create_database())
    desk = ServerProcess(tmp_path / "desk", log, STRIPESCAN_DATABASE_URL=url,
                         STRIPESCAN_STATION="desk").start()
    line = Store(tmp_path / "line-1", url, station="line-1")
    try:
        with desk_page(desk) as page:
            page.wait_for_function("() => window.stripescan.runs.connected")
            page.click("#tab-history")
            run = line.create(part="plate_matt_ceramic", mode="adaptive", controller="linear",
                              exposure_ms=2.0, label="live from the line",
                              config={"step_mm": 0.5})
            row = page.locator(f'#history tr[data-scan-id="{run.id}"]')
            row.wait_for(timeout=10_000)
            assert row.locator("[data-station]").inner_text() == "on line-1"
            status = row.locator(".badge[data-status]").first
            assert status.get_attribute("data-status") == "queued"
            line.transition(run.id, RunState.RUNNING)
            line.update(run.id, progress=0.5, frames=4, points=400)
            page.wait_for_function(
                "(id) => { const s = window.stripescan.runs.get(id);"
                " return s && s.status === 'running' && s.progress === 0.5; }", arg=run.id,
                timeout=10_000)
            page.locator(f'#history tr[data-scan-id="{run.id}"] '
                         '.badge[data-status="running"]').wait_for(timeout=10_000)
            assert "50 %" in row.inner_text()
            line.transition(run.id, RunState.FINISHED, frames=9, points=1234,
                            metrics={"R_eff": 0.875, "R_in": 0.5})
            page.locator(f'#history tr[data-scan-id="{run.id}"] '
                         '.badge[data-status="finished"]').wait_for(timeout=10_000)
            assert "0.875" in row.inner_text() and "1,234" in row.inner_text()
            assert row.locator("[data-action=delete]").count() == 0  # the line's, not ours
            line.delete(run.id)
            row.wait_for(state="detached", timeout=10_000)
            assert page.evaluate("() => window.stripescan.runs.polls") == 0
            assert page.evaluate("() => window.stripescan.runs.connected") is True
    finally:
        line.close()
        desk.kill()
