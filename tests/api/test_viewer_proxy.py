"""The 3D view through the workstation's port: viser's client at ``/viewer/``, its
websocket passed through ``/viewer`` with the token; viser itself on loopback only."""

from __future__ import annotations

from pathlib import Path

import pytest
import viser
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from tests.api.conftest import make_settings

from stripescan.api import create_app
from stripescan.api.viewer_page import DISMISS_SCRIPT
from stripescan.viewer import client_index_path

TOKEN = "s3cret-token-of-22-chars"
PROTOCOL = f"viser-v{viser.__version__}"


def test_the_view_needs_the_token_and_passes_viser_through(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", viewer=True, token=TOKEN, host="0.0.0.0")
    app = create_app(settings)
    with TestClient(app) as client:
        assert app.state.viewer.host == "127.0.0.1"  # never the open host itself
        page = client.get("/viewer/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        # viser's client, with only the script that hides its software-WebGL notice added
        original = client_index_path().read_bytes()
        script = DISMISS_SCRIPT.encode()
        assert script in page.content and page.content.count(script) == 1
        assert page.content.replace(b"\n" + script, b"", 1) == original

        for url in ("/viewer", "/viewer?token=wrong"):
            with pytest.raises(WebSocketDenialResponse) as denied:
                with client.websocket_connect(url, subprotocols=[PROTOCOL]):
                    pass
            assert denied.value.status_code == 401

        with client.websocket_connect(f"/viewer?token={TOKEN}", subprotocols=[PROTOCOL]) as ws:
            assert ws.accepted_subprotocol == PROTOCOL
            first = ws.receive()  # viser sends its scene and panel state on connect
            assert first.get("bytes") or first.get("text")
        stats = app.state.viewer.stats()
        assert stats["running"]


def test_without_the_viewer_there_is_no_view(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path / "data", viewer=False))) as client:
        r = client.get("/viewer/")
        assert r.status_code == 404 and r.json()["detail"].startswith("the 3D viewer is off")
        with pytest.raises(WebSocketDenialResponse) as denied:
            with client.websocket_connect("/viewer", subprotocols=[PROTOCOL]):
                pass
        assert denied.value.status_code == 503
