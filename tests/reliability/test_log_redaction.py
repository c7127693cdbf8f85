"""The token in no log line, at any level (issue 21, finding 12): a real ``stripescan
serve`` at ``--log-level debug`` with a token, reached over HTTP and websockets with the
token in every form it takes (Authorization, the X header, the websocket subprotocol,
``?token=``, a percent-encoded name ``?to%6Ben=``, a percent-encoded value); the token,
its base64url form and its percent-encoded form appear in no line of the output."""

from __future__ import annotations

import base64
import secrets
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import pytest
from tests.api.conftest import wait_for
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

UNKNOWN = "0" * 32


def test_no_log_line_at_debug_level_holds_the_token(spawn: Any, tmp_path: Path) -> None:
    token = "tok-" + secrets.token_urlsafe(18) + "/+="  # characters that get encoded
    server = spawn(log_level="debug", STRIPESCAN_TOKEN=token)
    encoded = base64.urlsafe_b64encode(token.encode()).decode().rstrip("=")
    forms = [token, quote(token, safe=""), encoded]
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        assert http.get("/api/health", headers={"x-stripescan-token": token}).status_code == 200
        http.get("/api/scans", headers={"authorization": f"Bearer {token}"})
        http.get(f"/api/scans?token={quote(token, safe='')}")
        r = http.post(f"/api/scans/{UNKNOWN}/abort?to%6Ben={quote(token, safe='')}")
        assert r.status_code == 404, r.text  # the percent-encoded name is the token
        http.post(f"/api/scans/{UNKNOWN}/abort?%74%6F%6B%65%6E={token}")
        http.get("/viewer/", params={"websocket": f"ws://x/viewer?to%6Ben={token}"})
    ws = f"{server.ws_url}/ws/scans/{UNKNOWN}"
    for options in ({"additional_headers": {"x-stripescan-token": token}},
                    {"subprotocols": [f"stripescan-token.{encoded}"]},
                    {"additional_headers": {"authorization": f"Bearer {token}"}}):
        with pytest.raises(InvalidStatus):  # no such run: the handshake's log is what counts
            connect(ws, open_timeout=10, **options)  # type: ignore[arg-type]
    for query in (f"?to%6Ben={quote(token, safe='')}", f"?token={token}"):
        with pytest.raises(InvalidStatus):
            connect(ws + query, open_timeout=10)
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        http.get("/api/health?marker=done")
    log = tmp_path / "server.log"
    wait_for(lambda: "marker=done" in log.read_text(errors="replace"), 30, "the last line")
    server.kill()
    text = log.read_text(errors="replace")
    assert "x-stripescan-token" in text.lower(), text[-3000:]  # debug lines are there ...
    assert "to%6Ben=" in text, text[-3000:]
    for line in text.splitlines():
        for form in forms:
            assert form not in line, line  # ... without the token
