"""The viser server answers the workstation's proxy only (issue 14, finding 4): a local
process that connects to viser's own port gets no scene, whatever it offers; the proxy
(with the token, from the workstation's origin) still passes the view through."""

from __future__ import annotations

from pathlib import Path

import pytest
import viser
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from tests.api.conftest import make_settings
from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.sync.client import connect

from stripescan.api import create_app

PROTOCOL = f"viser-v{viser.__version__}"


def _direct_messages(port: int, **headers: str) -> list[bytes | str]:
    """What a direct connection to viser's port receives in 2 s (nothing when refused)."""
    got: list[bytes | str] = []
    try:
        with connect(f"ws://127.0.0.1:{port}/", subprotocols=[PROTOCOL],  # type: ignore[list-item]
                     additional_headers=headers, open_timeout=5, max_size=None) as ws:
            while True:
                got.append(ws.recv(timeout=2))
    except (TimeoutError, ConnectionClosed, InvalidHandshake, OSError):
        pass
    return got


def test_viser_port_gives_nothing_without_the_proxy(tmp_path: Path) -> None:
    app = create_app(make_settings(tmp_path / "data", viewer=True))
    with TestClient(app) as client:
        port = app.state.viewer.port
        assert _direct_messages(port) == []
        assert _direct_messages(port, **{"X-Stripescan-Viewer": "guess"}) == []
        assert _direct_messages(port, Origin="http://testserver") == []
        with client.websocket_connect("/viewer", subprotocols=[PROTOCOL]) as ws:
            assert ws.accepted_subprotocol == PROTOCOL
            first = ws.receive()
            assert first.get("bytes") or first.get("text")
        with pytest.raises(WebSocketDenialResponse) as denied:
            with client.websocket_connect("/viewer", subprotocols=[PROTOCOL],
                                          headers={"Origin": "http://evil.example"}):
                pass
        assert denied.value.status_code == 403
