"""Does an embedded page get a thread of its own in Chromium? (issue 24, docs/benchmarks.md)

The question behind the 3D view's iframe: viser's client, rendering WebGL in software,
takes the main thread it runs on. If the iframe ran on a thread of its own, the page
would not wait on it. Measured here with a stand-in for the busy client: an iframe page
that keeps its thread busy 400 ms of every 500 ms, embedded four ways:

- same origin (as the workstation's /viewer/ is now);
- another port of the same host (viser's own port: another origin, the same site);
- another port with ``Origin-Agent-Cluster: ?1`` on both pages (an origin-keyed agent
  cluster: Chromium gives it a process of its own where it can);
- another site (``localhost`` against ``127.0.0.1``): site isolation puts it in another
  renderer process.

The top page's own 50 ms timer measures how late it fires (its lag) while the iframe is
busy, and Chromium's DevTools protocol says whether the iframe is an out-of-process frame
(a target of its own). Headless Debian chromium, --no-sandbox, as the other tests.
"""

from __future__ import annotations

import http.server
import json
import socket
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import sync_playwright
from tests.browser.conftest import CHROMIUM, CHROMIUM_ARGS, VIEWPORT, free_port

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

HOG = b"""<!doctype html><title>hog</title><script>
setInterval(() => { const t = performance.now(); while (performance.now() - t < 400) {} }, 500);
</script>"""

TOP = """<!doctype html><title>top</title><iframe src="{src}"></iframe><script>
window.lags = [];
let last = performance.now();
setInterval(() => {{ const now = performance.now(); window.lags.push(now - last - 50); last = now; }}, 50);
</script>"""


LATE_MS = 250.0
"""A tick of the top page's timer this late waited out most of one of the iframe's 400 ms
tasks. Sharing the thread, about one tick in three is (one per 500 ms cycle); with a
thread of its own, only where the box's load delays the top page itself (under a CPU hog
on every core, load 10: one tick 247 ms late, which failed the old bound of 150 ms on the
worst tick; none of 40 over 250 ms in three runs)."""


class Pages(http.server.BaseHTTPRequestHandler):
    """/top?src=URL embeds URL; /hog is the busy page; ?oac=1 adds Origin-Agent-Cluster."""

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        path, _, query = self.path.partition("?")
        args = dict(kv.split("=", 1) for kv in query.split("&") if "=" in kv)
        from urllib.parse import unquote
        body = (TOP.format(src=unquote(args["src"])).encode() if path == "/top" else HOG)
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        if args.get("oac") == "1":
            self.send_header("Origin-Agent-Cluster", "?1")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *_: Any) -> None:
        pass


@pytest.fixture(scope="module")
def two_servers() -> Iterator[tuple[int, int]]:
    servers = []
    ports = (free_port(), free_port())
    for port in ports:
        server = http.server.ThreadingHTTPServer(("127.0.0.1", port), Pages)
        server.address_family = socket.AF_INET
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
    try:
        yield ports
    finally:
        for server in servers:
            server.shutdown()
            server.server_close()


def _measure(page: Any, top_url: str) -> dict[str, Any]:
    page.goto(top_url)
    page.frame_locator("iframe").locator("body").wait_for(state="attached")
    page.evaluate("window.lags = []")
    page.wait_for_function("() => window.lags.length >= 40", timeout=60_000, polling=100)
    lags = sorted(page.evaluate("window.lags"))
    cdp = page.context.new_cdp_session(page)
    targets = cdp.send("Target.getTargets")["targetInfos"]
    cdp.detach()
    return {"median_lag_ms": round(lags[len(lags) // 2], 1), "max_lag_ms": round(lags[-1], 1),
            "late_share": round(sum(lag >= LATE_MS for lag in lags) / len(lags), 3),
            "own_process": any(t["type"] == "iframe" for t in targets)}


def test_another_site_or_an_origin_keyed_port_gives_the_iframe_its_own_thread(
    two_servers: tuple[int, int],
) -> None:
    a, b = two_servers
    cases = {
        "same origin": f"http://127.0.0.1:{a}/top?src=/hog",
        "another port": f"http://127.0.0.1:{a}/top?src=http://127.0.0.1:{b}/hog",
        "another port + Origin-Agent-Cluster": (
            f"http://127.0.0.1:{a}/top?oac=1&src=http://127.0.0.1:{b}/hog%3Foac=1"),
        "another site": f"http://127.0.0.1:{a}/top?src=http://localhost:{b}/hog",
    }
    found: dict[str, Any] = {}
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                     args=CHROMIUM_ARGS)
        found["chromium"] = chromium.version
        try:
            for name, url in cases.items():
                context = chromium.new_context(viewport=VIEWPORT)
                found[name] = _measure(context.new_page(), url)
                context.close()
        finally:
            chromium.close()
    print(json.dumps(found, indent=2))
    # Sharing the thread: the top page's timer waits out the iframe's 400 ms tasks.
    for name in ("same origin", "another port"):
        assert not found[name]["own_process"], found
        assert found[name]["late_share"] >= 0.15, found
    # Another site, or another port whose pages ask for an origin-keyed agent cluster:
    # a renderer process of its own, so a main thread of its own: its timer is late only
    # as the box's load makes any page late, far less often than a page that shares.
    shared = min(found[name]["late_share"] for name in ("same origin", "another port"))
    for name in ("another site", "another port + Origin-Agent-Cluster"):
        assert found[name]["own_process"], found
        assert found[name]["late_share"] <= shared / 3, found
