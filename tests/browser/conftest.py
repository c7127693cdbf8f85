"""Fixtures of the browser tests: the real workstation in a subprocess, Debian's chromium.

The server runs ``python -m stripescan serve --fast`` on two free ports with a fresh data
directory; its log and the tests' screenshots go to ``test-artifacts/browser/``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import pytest
from playwright.sync_api import ViewportSize, sync_playwright
from tests.browser import cpuhogs

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts" / "browser"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT: ViewportSize = {"width": 1280, "height": 800}
START_TIMEOUT_S = 90.0
FINAL = frozenset({"finished", "aborted", "failed", "interrupted"})
VIEWER_ON_SCRIPT = ("try { if (!localStorage.getItem('stripescan.viewer3d'))"
                    " localStorage.setItem('stripescan.viewer3d', 'on'); } catch (e) {}")
"""Switches the 3D view on in a browser that has no choice kept (frontend/viewerswitch.js)."""


T = TypeVar("T")
POLL_S = 0.1


def wait_until(condition: Callable[[], T], *, timeout_s: float,
               what: str | Callable[[], str], page: Any = None,
               each: Callable[[], object] | None = None, poll_s: float = POLL_S) -> T:
    """Check ``condition`` (server state, a count the page's websockets feed) until it
    returns something truthy, and return that; fail saying ``what`` after ``timeout_s``.

    The only place the browser tests pause (tests/browser/test_waits.py holds it): every
    wait is on a condition, and the timeout is a bound for a loaded box, never a delay.
    With ``page``, the pause between checks is the page's (Playwright runs the handlers
    that count the 3D view's websocket frames only while a call on the page waits).
    ``each`` runs before every check (an operator's click on the 3D view's Resume).
    ``what`` may be a function, called only on failure (a log's tail then)."""
    deadline = time.monotonic() + timeout_s
    while True:
        if each is not None:
            each()
        got = condition()
        if got:
            return got
        if time.monotonic() > deadline:
            said = what() if callable(what) else what
            pytest.fail(f"{said}: not within {timeout_s:.0f} s (last: {got!r})")
        if page is None:
            time.sleep(poll_s)
        else:
            page.wait_for_timeout(1000 * poll_s)


def resume_view(page: Any) -> None:
    """Press the 3D view's Resume if its guard paused it (software WebGL on a loaded box
    stalls the page), as the operator would."""
    if page.locator("#viewer-resume").is_visible():
        page.click("#viewer-resume")


@pytest.fixture(scope="session", autouse=True)
def cpu_hogs() -> Iterator[cpuhogs.CpuHogs | None]:
    """With ``STRIPESCAN_CPU_HOGS=1`` (``make test-browser-loaded``), one CPU-bound process
    a core for the whole session, seen running before the first test and killed and reaped
    at its end, failed or not (tests/browser/cpuhogs.py); None otherwise."""
    if not cpuhogs.enabled():
        yield None
        return
    with cpuhogs.running(os.cpu_count() or 1) as hogs:
        yield hogs


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Workstation:
    """The server under test."""

    base_url: str
    port: int
    viser_port: int
    data_dir: Path
    process: subprocess.Popen[bytes]
    log_path: Path

    def get(self, path: str) -> Any:
        with urllib.request.urlopen(f"{self.base_url}{path}", timeout=10) as resp:
            return json.loads(resp.read())

    def post(self, path: str, body: Any = None, *, timeout_s: float = 60.0) -> Any:
        """POST ``body`` as JSON (none when None); the answer's JSON (None when empty)."""
        req = urllib.request.Request(
            f"{self.base_url}{path}", method="POST",
            data=None if body is None else json.dumps(body).encode(),
            headers={} if body is None else {"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            raw = resp.read()
        return json.loads(raw) if raw else None

    def until(self, path: str, pred: Callable[[Any], object], *, timeout_s: float) -> Any:
        """GET ``path`` until ``pred(answer)`` holds; that answer."""
        got: list[Any] = []

        def holds() -> bool:
            got[:] = [self.get(path)]
            return bool(pred(got[0]))

        wait_until(holds, timeout_s=timeout_s, what=lambda: f"{path}: {got[0] if got else None}")
        return got[0]

    def ended(self, scan_id: str, *, timeout_s: float = 120.0) -> dict[str, Any]:
        """The run once it has ended (finished, aborted, failed or interrupted)."""
        scan: dict[str, Any] = self.until(f"/api/scans/{scan_id}",
                                          lambda s: s["status"] in FINAL, timeout_s=timeout_s)
        return scan

    def status_of(self, path: str) -> int:
        try:
            with urllib.request.urlopen(f"{self.base_url}{path}", timeout=10) as resp:
                return int(resp.status)
        except urllib.error.HTTPError as exc:
            return int(exc.code)

    def log_tail(self, n: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return "(no log)"


def up(ws: Workstation) -> dict[str, Any] | None:
    """The workstation's health once it answers ok; None before; fails if it exited."""
    if ws.process.poll() is not None:
        pytest.fail(f"stripescan serve exited with {ws.process.returncode}:\n{ws.log_tail()}")
    try:
        health = ws.get("/api/health")
    except (OSError, ValueError):
        return None
    return dict(health) if health.get("status") == "ok" else None


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@contextmanager
def serving(data_dir: Path, log_path: Path, *, fast: bool = True) -> Iterator[Workstation]:
    """``stripescan serve`` on two free ports with ``data_dir``, up; stopped after.
    ``fast``: scans as fast as they go (``--fast``); else at the camera's frame rate."""
    port, viser_port = free_port(), free_port()
    while viser_port == port:
        viser_port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "stripescan", "serve", "--port", str(port),
             "--viser-port", str(viser_port), "--data-dir", str(data_dir),
             *(["--fast"] if fast else []), "--log-level", "warning"],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env,
        )
        ws = Workstation(f"http://127.0.0.1:{port}", port, viser_port, data_dir, process,
                         log_path)
        try:
            health = wait_until(lambda: up(ws), timeout_s=START_TIMEOUT_S,
                                what=lambda: f"stripescan serve up\n{ws.log_tail()}")
            assert health["viser_port"] == viser_port
            yield ws
        finally:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=10)


@pytest.fixture(scope="module")
def workstation(tmp_path_factory: pytest.TempPathFactory, artifacts: Path) -> Iterator[Workstation]:
    with serving(tmp_path_factory.mktemp("stripescan-data"), artifacts / "server.log") as ws:
        yield ws


@dataclass
class Browser:
    """A chromium page on the operator UI, with what it saw."""

    page: Any
    errors: list[str] = field(default_factory=list)
    viser_bytes: list[int] = field(default_factory=lambda: [0])
    viser_sockets: list[str] = field(default_factory=list)


@pytest.fixture(scope="module")
def browser(workstation: Workstation) -> Iterator[Browser]:
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (make chromium)")
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                     args=CHROMIUM_ARGS)
        context = chromium.new_context(viewport=VIEWPORT, accept_downloads=True)
        # These tests drive the 3D view: switched on unless a test chose (headless chromium
        # renders WebGL in software, where the page leaves it off by default).
        context.add_init_script(VIEWER_ON_SCRIPT)
        page = context.new_page()
        page.set_default_timeout(30_000)
        b = Browser(page=page)
        page.on("pageerror", lambda exc: b.errors.append(f"pageerror: {exc}"))
        page.on("console", lambda msg: b.errors.append(f"console: {msg.text}")
                if msg.type == "error" else None)

        def on_socket(ws: Any) -> None:
            # The 3D view's websocket, through the workstation's /viewer (not /ws/...).
            if not ws.url.split("?")[0].endswith("/viewer"):
                return
            b.viser_sockets.append(ws.url)

            def count(payload: str | bytes) -> None:
                b.viser_bytes[0] += len(payload)

            ws.on("framereceived", count)

        page.on("websocket", on_socket)
        try:
            yield b
        finally:
            context.close()
            chromium.close()


def viewer_received(browser: Browser, at_least: int, *, timeout_s: float,
                    resume: bool = True) -> int:
    """Wait until the 3D view's websockets have brought ``at_least`` bytes since the page
    opened (``browser.viser_bytes``); the count then. With ``resume``, its Resume is
    pressed whenever its guard paused it (the operator's way on a loaded box)."""
    page = browser.page
    got: int = wait_until(
        lambda: browser.viser_bytes[0] if browser.viser_bytes[0] >= at_least else 0,
        timeout_s=timeout_s, page=page, each=(lambda: resume_view(page)) if resume else None,
        what=lambda: f"the 3D view's bytes: {browser.viser_bytes[0]:,} of {at_least:,}")
    return got


def start_from_page(page: Any) -> str:
    """Press *Start scan* and wait for the live view to follow the run it started (the
    page may already show an older run); that run's id."""
    before = page.evaluate("() => window.stripescan.live.scanId")
    page.click("#start")
    page.wait_for_function("b => window.stripescan.live.scanId !== null"
                           " && window.stripescan.live.scanId !== b", arg=before)
    return str(page.evaluate("() => window.stripescan.live.scanId"))
