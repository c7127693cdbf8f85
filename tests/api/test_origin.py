"""Cross-site requests and DNS rebinding (issue 14, finding 3): a page in the operator's
browser on another site cannot act on the workstation or read it through a name of its
own; the UI, served from the workstation's own origin, and clients without a browser
(no ``Origin``) go on working."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from tests.api.conftest import LONG, make_settings, start, wait_status

from stripescan.api import create_app

EVIL = "http://evil.example"
SAME = "http://testserver"
"""The origin of a page the workstation served to the test client (its Host)."""


@pytest.fixture
def open_client(tmp_path: Path) -> Iterator[TestClient]:
    """The default set-up: loopback, no token."""
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        yield c


def test_a_cross_site_post_is_refused_403_and_does_nothing(open_client: TestClient) -> None:
    scan = start(open_client, LONG)
    r = open_client.post(f"/api/scans/{scan['id']}/abort", headers={"Origin": EVIL})
    assert r.status_code == 403
    assert r.json() == {"detail": (
        "cross-origin request refused: Origin 'http://evil.example' is not this "
        "workstation's (add it to allowed_origins to allow it)")}
    for origin in ("null", "http://testserver.evil.example", "https://evil.example"):
        assert open_client.post(f"/api/scans/{scan['id']}/abort",
                                headers={"Origin": origin}).status_code == 403
    assert open_client.get(f"/api/scans/{scan['id']}").json()["status"] in ("queued", "running")
    # The UI's own page (same origin) and a client without a browser may act.
    r = open_client.post(f"/api/scans/{scan['id']}/abort", headers={"Origin": SAME})
    assert r.status_code == 202, r.text
    assert wait_status(open_client, scan["id"])["status"] == "aborted"
    assert open_client.delete(f"/api/scans/{scan['id']}", headers={"Origin": EVIL}
                              ).status_code == 403
    assert open_client.delete(f"/api/scans/{scan['id']}").status_code == 204


def test_a_cross_site_upload_without_preflight_is_refused(open_client: TestClient) -> None:
    files = {"file": ("a.png", b"not an image", "image/png")}
    r = open_client.post("/api/asw", files=files, headers={"Origin": EVIL})
    assert r.status_code == 403
    r = open_client.post("/api/asw", files=files, headers={"Origin": SAME})
    assert r.status_code == 422  # reached the route, which refuses the non-image


def test_a_cross_site_websocket_is_refused_403(open_client: TestClient) -> None:
    scan = start(open_client, LONG)
    url = f"/ws/scans/{scan['id']}"
    with pytest.raises(WebSocketDenialResponse) as denied:
        with open_client.websocket_connect(url, headers={"Origin": EVIL}):
            pass
    assert denied.value.status_code == 403
    for headers in ({"Origin": SAME}, {}):
        with open_client.websocket_connect(url, headers=headers) as ws:
            assert ws.receive_json()["type"] == "state"
    open_client.post(f"/api/scans/{scan['id']}/abort")
    wait_status(open_client, scan["id"])


def test_a_foreign_host_is_refused_400(open_client: TestClient) -> None:
    for path in ("/api/scans", "/api/health", "/"):
        r = open_client.get(path, headers={"Host": "evil.example"})
        assert r.status_code == 400, path
        assert r.json() == {"detail": (
            "Host 'evil.example' is not a name of this workstation "
            "(add it to allowed_hosts to serve it)")}
    with pytest.raises(WebSocketDenialResponse) as denied:
        with open_client.websocket_connect(f"/ws/scans/{'0' * 32}",
                                           headers={"Host": "evil.example:8000"}):
            pass
    assert denied.value.status_code == 400
    # Loopback names and IP literals (a browser sends those only to the address they name).
    for host in ("localhost:8000", "127.0.0.1:8000", "[::1]:8000", "192.168.1.20", "LOCALHOST"):
        assert open_client.get("/api/health", headers={"Host": host}).status_code == 200, host


def test_allowed_hosts_and_origins_are_configured(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", allowed_hosts=["testserver", "scanner.lab"],
                             allowed_origins=["https://scanner.lab"])
    with TestClient(create_app(settings)) as c:
        assert c.get("/api/health", headers={"Host": "scanner.lab"}).status_code == 200
        assert c.get("/api/health", headers={"Host": "other.lab"}).status_code == 400
        # Behind a TLS proxy that passes Host 127.0.0.1: the proxy's origin is allowed.
        r = c.post("/api/asw", files={"file": ("a.png", b"x", "image/png")},
                   headers={"Origin": "https://scanner.lab", "Host": "127.0.0.1:8000"})
        assert r.status_code == 422
        r = c.post("/api/asw", files={"file": ("a.png", b"x", "image/png")},
                   headers={"Origin": EVIL})
        assert r.status_code == 403
