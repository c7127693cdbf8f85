"""Token hygiene and response headers (issue 14, finding 9): the token stays out of
logs and URLs, a weak token is refused for an open host, an ambiguous one is refused,
every response carries the security headers, redirects name no host."""

from __future__ import annotations

import base64
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr
from starlette.testclient import WebSocketDenialResponse
from tests.api.conftest import LONG, free_port, make_settings, start, wait_for, wait_status

from stripescan.api import create_app
from stripescan.cli import main
from stripescan.settings import Settings

TOKEN = "s3cret-token-of-22-chars"
REPO = Path(__file__).resolve().parents[2]


def token_subprotocol(token: str) -> str:
    """How the operator UI offers the token on a websocket (frontend/api.js)."""
    return "stripescan-token." + base64.urlsafe_b64encode(token.encode()).decode().rstrip("=")


@pytest.fixture
def guarded(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data", token=TOKEN))) as c:
        yield c


def test_a_websocket_takes_the_token_as_a_subprotocol(guarded: TestClient) -> None:
    scan = start(guarded, LONG, **{"X-Stripescan-Token": TOKEN})
    url = f"/ws/scans/{scan['id']}"
    with guarded.websocket_connect(url, subprotocols=["stripescan", token_subprotocol(TOKEN)]
                                   ) as ws:
        assert ws.accepted_subprotocol == "stripescan"  # never the token back
        assert ws.receive_json()["type"] == "state"
    for wrong in (token_subprotocol(TOKEN[:-1]), "stripescan-token.!!", "stripescan-token."):
        with pytest.raises(WebSocketDenialResponse) as denied:
            with guarded.websocket_connect(url, subprotocols=["stripescan", wrong]):
                pass
        assert denied.value.status_code == 401
    guarded.post(f"/api/scans/{scan['id']}/abort", headers={"X-Stripescan-Token": TOKEN})
    wait_status(guarded, scan["id"])


def test_a_repeated_token_is_refused(guarded: TestClient) -> None:
    for query in (f"token=wrong&token={TOKEN}", f"token={TOKEN}&token={TOKEN}"):
        r = guarded.post(f"/api/compare?{query}", json={"part": "sphere"})
        assert r.status_code == 401, query
        with pytest.raises(WebSocketDenialResponse) as denied:
            with guarded.websocket_connect(f"/ws/scans/{'0' * 32}?{query}"):
                pass
        assert denied.value.status_code == 401


@pytest.mark.parametrize("token", [" ", "        ", "a", "short-token-15c", "x" * 15 + " "])
def test_a_weak_token_is_refused_for_an_open_host(token: str, capsys: pytest.CaptureFixture[str]
                                                  ) -> None:
    with pytest.raises(ValueError, match="at least 16 characters"):
        Settings(host="0.0.0.0", token=SecretStr(token))
    assert main(["serve", "--host", "0.0.0.0", "--token", token]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "token: the token for an open host must be" in err[0], err
    assert Settings(host="127.0.0.1", token=SecretStr("a")).token is not None  # loopback


def test_every_response_carries_the_security_headers(guarded: TestClient) -> None:
    for path in ("/", "/api/health", "/api/scans/" + "0" * 32, "/app.js"):
        r = guarded.get(path)
        assert r.headers["x-content-type-options"] == "nosniff", path
        assert r.headers["referrer-policy"] == "no-referrer", path
        assert r.headers["x-frame-options"] == "SAMEORIGIN", path
        csp = r.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "frame-ancestors 'self'" in csp, path
        assert "unsafe" not in csp, path  # the UI needs no inline script or eval


def test_the_trailing_slash_redirect_names_no_host(guarded: TestClient) -> None:
    r = guarded.get("/api/scans/?limit=5", headers={"Host": "127.0.0.1:8000"},
                    follow_redirects=False)
    assert r.status_code == 307
    assert r.headers["location"] == "/api/scans?limit=5"


def test_the_access_log_never_shows_the_token(tmp_path: Path) -> None:
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    port = free_port()
    log = tmp_path / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "stripescan", "serve", "--port", str(port), "--viser-port",
             str(free_port()), "--data-dir", str(tmp_path / "data"), "--token", TOKEN,
             "--log-level", "info"],
            cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
            env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO / "backend"),
                 "STRIPESCAN_VIEWER": "false"})
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5) as http:
            def up() -> bool:
                try:
                    return http.get("/api/health").status_code == 200
                except httpx.TransportError:
                    return False

            wait_for(up, 60, "the server")
            http.get(f"/api/scans?token={TOKEN}")
            http.get("/viewer/", params={"websocket": f"ws://x/viewer?token={TOKEN}"})
            http.post(f"/api/scans/{'0' * 32}/abort?x=1&token={TOKEN}")
        with pytest.raises(InvalidStatus):  # no such run: its log line is what counts
            connect(f"ws://127.0.0.1:{port}/ws/scans/{'0' * 32}?token={TOKEN}")
    finally:
        time.sleep(0.5)
        proc.terminate()
        proc.wait(30)
    text = log.read_text()
    assert "/api/scans?token=" in text, text  # the lines are there ...
    assert TOKEN not in text, text  # ... without the token
    assert text.count("token=[redacted]") >= 3, text
