"""Websocket clients that vanish mid-scan (a TCP reset, no closing handshake) or read
slowly never stall or stop the scan: mailboxes are bounded, a slow client gets fewer
previews but every frame, and a vanished one is dropped.

A client that never reads until the end is tests/api/test_ws.py
(``test_a_client_that_does_not_read_never_stalls_the_scan``); the mailbox rules are
tests/api/test_events.py; twenty viewers at once are test_load.py.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.api.conftest import LONG, SHORT, make_settings, wait_for
from tests.reliability.conftest import serving, wait_ended
from websockets.sync.client import connect

from stripescan.api import create_app

FRAMES = 21
BODY: dict[str, Any] = {**SHORT, "stop_mm": 20.0}


def _raw_websocket(port: int, path: str) -> socket.socket:
    """A websocket opened by hand, so that it can vanish without a closing handshake."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def _reset(sock: socket.socket) -> None:
    """Vanish: close with a TCP reset (SO_LINGER 0), as a crashed browser would."""
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    sock.close()


@pytest.fixture
def app(tmp_path: Path) -> Any:
    return create_app(make_settings(tmp_path / "data"))


@pytest.fixture
def base_url(app: Any) -> Iterator[str]:
    with serving(app) as url:
        yield url


def test_clients_that_vanish_or_read_slowly_do_not_stall_the_scan(app: Any,
                                                                  base_url: str) -> None:
    port = app.state.settings.port
    with httpx.Client(base_url=base_url, timeout=10) as http:
        blocker = http.post("/api/scans", json=LONG).json()
        scan = http.post("/api/scans", json=BODY).json()
        assert scan["status"] == "queued"
        path = f"/ws/scans/{scan['id']}"
        vanishing = [_raw_websocket(port, path) for _ in range(3)]
        slow: dict[str, Any] = {"frames": [], "previews": 0, "end": None}

        def read_slowly() -> None:
            with connect(f"ws://127.0.0.1:{port}{path}", max_size=None) as ws:
                for message in ws:
                    time.sleep(0.05)  # a viewer on a slow link
                    if isinstance(message, bytes):
                        slow["previews"] += 1
                        continue
                    body = json.loads(message)
                    if body["type"] == "frame":
                        slow["frames"].append(body["index"])
                    elif body["type"] == "frames":
                        slow["frames"] += [f["index"] for f in body["frames"]]
                    elif body["type"] == "end":
                        slow["end"] = body["scan"]["status"]

        reader = threading.Thread(target=read_slowly)
        reader.start()
        wait_for(lambda: len(app.state.manager.bus._of(scan["id"])) == 4, 10, "4 subscribers")
        http.post(f"/api/scans/{blocker['id']}/abort")
        wait_for(lambda: http.get(f"/api/scans/{scan['id']}").json()["frames"] >= 3, 30,
                 "the scan under way")
        for sock in vanishing:
            _reset(sock)
        done = wait_ended(http, scan["id"], 30)
        reader.join(30)
        assert done["status"] == "finished" and done["frames"] == FRAMES
        assert slow["frames"] == list(range(FRAMES)) and slow["end"] == "finished"
        assert slow["previews"] <= FRAMES
        wait_for(lambda: not app.state.manager.bus.has_subscribers(scan["id"]), 10,
                 "every subscription dropped")
        assert http.get("/api/health").json()["scan_running"] is False
        after = http.post("/api/scans", json=SHORT).json()
        assert wait_ended(http, after["id"], 30)["status"] == "finished"
