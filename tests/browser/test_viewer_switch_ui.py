"""The 3D view's switch (issue 24): off by default where WebGL renders in software, and
then the page loads no viser code at all; on, the view loads; off again, it goes.

A browser context of its own, without the suite's init script that switches the view on
(tests/browser/conftest.py), so the page's own default is what is tested.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any
from urllib.parse import urlparse

import pytest
from playwright.sync_api import sync_playwright
from tests.browser.conftest import CHROMIUM, CHROMIUM_ARGS, VIEWPORT, Workstation, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]


class Seen:
    """Every request and websocket the page made, and which websockets closed."""

    def __init__(self, page: Any) -> None:
        self.paths: list[str] = []
        self.sockets: list[Any] = []
        self.closed: list[str] = []
        page.on("request", lambda req: self.paths.append(urlparse(req.url).path))
        page.on("websocket", self._socket)

    def _socket(self, ws: Any) -> None:
        self.sockets.append(ws)
        ws.on("close", lambda _ws: self.closed.append(ws.url))

    def viser(self) -> tuple[list[str], list[str]]:
        """The requests for viser's page (/viewer/...) and the viser websockets (/viewer)."""
        pages = [p for p in self.paths if p == "/viewer" or p.startswith("/viewer/")]
        sockets = [ws.url for ws in self.sockets if urlparse(ws.url).path == "/viewer"]
        return pages, sockets


@pytest.fixture(scope="module")
def plain_page(workstation: Workstation) -> Iterator[Any]:
    """A chromium page in a fresh context: no 3D view choice kept."""
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                     args=CHROMIUM_ARGS)
        context = chromium.new_context(viewport=VIEWPORT)
        page = context.new_page()
        page.set_default_timeout(30_000)
        try:
            yield page
        finally:
            context.close()
            chromium.close()


def _loaded(page: Any, seen: Seen, workstation: Workstation) -> None:
    """The page is up and has polled the workstation's health twice since (setViewer ran
    on both answers: whatever it would load, it has asked for)."""
    page.goto(f"{workstation.base_url}/")
    page.wait_for_selector('#part-list [data-part="sphere"]')
    page.wait_for_function(
        "() => performance.getEntriesByType('resource')"
        ".filter(e => new URL(e.name).pathname === '/api/health').length >= 2", timeout=15_000)


def test_off_by_default_on_software_webgl_and_no_viser_code_is_loaded(
    workstation: Workstation, plain_page: Any
) -> None:
    page = plain_page
    seen = Seen(page)
    _loaded(page, seen, workstation)
    renderer = page.evaluate("async () => (await import('/viewerswitch.js')).webglRenderer()")
    assert renderer["software"] is True and "SwiftShader" in renderer["renderer"], renderer
    switch = page.locator("#viewer-switch")
    assert not switch.is_checked()
    assert switch.get_attribute("data-default") == "software"
    assert page.locator("#viewer-off").is_visible()
    assert page.locator("#viewer iframe").count() == 0
    pages, sockets = seen.viser()
    assert pages == [] and sockets == [], (pages, sockets)
    assert page.evaluate("localStorage.getItem('stripescan.viewer3d')") is None

    # On: the view loads (viser's page and its websocket through /viewer).
    page.check("#viewer-switch")
    page.frame_locator("#viewer iframe").locator("canvas").first.wait_for(state="attached")
    pages, sockets = seen.viser()
    assert pages and pages[0] == "/viewer/", pages
    assert page.evaluate("localStorage.getItem('stripescan.viewer3d')") == "on"
    assert page.locator("#viewer-off").is_hidden()

    # Off: the iframe goes, and with it the viser websocket.
    _wait(lambda: bool(seen.viser()[1]), page, "no viser websocket after switching on")
    page.uncheck("#viewer-switch")
    assert page.locator("#viewer iframe").count() == 0
    viser_socket = seen.viser()[1][-1]
    _wait(lambda: viser_socket in seen.closed, page, "the viser websocket stayed open")
    assert page.evaluate("localStorage.getItem('stripescan.viewer3d')") == "off"

    # Remembered in this browser: a reload loads no viser code.
    seen.paths.clear()
    seen.sockets.clear()
    _loaded(page, seen, workstation)
    assert not page.locator("#viewer-switch").is_checked()
    assert page.locator("#viewer-switch").get_attribute("data-default") == "kept"
    assert seen.viser() == ([], [])
    assert page.locator("#viewer iframe").count() == 0


def _wait(cond: Any, page: Any, message: str, timeout_s: float = 60.0) -> None:
    """Wait on a condition the test sees (Playwright's events), letting the page run."""
    wait_until(cond, timeout_s=timeout_s, what=message, page=page, poll_s=0.05)
