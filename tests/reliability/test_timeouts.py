"""Connections that hold the server without finishing (issue 14, finding 8): half-sent
headers, sockets that send nothing, websockets that never read. Each is dropped within
its stated time by ``stripescan serve`` as deployed (short timeouts set for the test).
Loopback only, bounded loops."""

from __future__ import annotations

import base64
import os
import socket
import time
from typing import Any

import httpx
from tests.api.conftest import LONG
from tests.reliability.conftest import wait_frames

from stripescan.api.serving import CLOSE_GRACE_S, MAX_HEADER_BYTES

HEADER_TIMEOUT_S = 1.0
SEND_TIMEOUT_S = 1.0
ESTABLISHED = 1
SHORT_TIMEOUTS = {"STRIPESCAN_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
                  "STRIPESCAN_WS_SEND_TIMEOUT_S": str(SEND_TIMEOUT_S)}


def _closed_within(sock: socket.socket, timeout_s: float) -> float | None:
    """Seconds until the server closed ``sock`` (EOF or reset), or None if it is still
    open after ``timeout_s``; what the server sent before closing is read and dropped."""
    t0 = time.monotonic()
    sock.settimeout(0.2)
    while time.monotonic() - t0 < timeout_s:
        try:
            if sock.recv(65536) == b"":
                return time.monotonic() - t0
        except TimeoutError:
            continue
        except ConnectionResetError:
            return time.monotonic() - t0
    return None


def test_slow_silent_or_oversized_headers_are_closed(spawn: Any) -> None:
    server = spawn(**SHORT_TIMEOUTS)
    socks = []
    for payload in (b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n", b"", b"GE"):
        sock = socket.create_connection(("127.0.0.1", server.port), timeout=5)
        sock.sendall(payload)
        socks.append(sock)
    try:
        for sock in socks:
            took = _closed_within(sock, HEADER_TIMEOUT_S + 4)
            assert took is not None, "the half-sent request is still open"
        with httpx.Client(base_url=server.base_url, timeout=5) as http:
            assert http.get("/api/health").status_code == 200
        big = socket.create_connection(("127.0.0.1", server.port), timeout=5)
        socks.append(big)
        big.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: "
                    + b"a" * (MAX_HEADER_BYTES + 1024))
        assert big.recv(64).startswith(b"HTTP/1.1 431 ")
        assert _closed_within(big, 5) is not None
    finally:
        for sock in socks:
            sock.close()


def _raw_websocket(port: int, path: str) -> socket.socket:
    """A websocket handshake on a socket that will never read (tiny receive buffer)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    return sock


def _tcp_state(sock: socket.socket) -> int:
    """The socket's TCP state (1 established, 7 closed, 8 close-wait), read without
    reading its data (Linux TCP_INFO: its first byte)."""
    return sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 104)[0]


def test_a_websocket_that_never_reads_is_dropped(spawn: Any) -> None:
    server = spawn(fast=False, STRIPESCAN_PREVIEW_FPS="60", **SHORT_TIMEOUTS)
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        # 3000 frames: still running when the socket is dropped, however slow the machine
        # (the run is aborted at the end).
        scan = http.post("/api/scans", json={**LONG, "step_mm": 0.02}).json()
        wait_frames(http, scan["id"], 1)
        sock = _raw_websocket(server.port, f"/ws/scans/{scan['id']}")
        try:
            # Previews (20 a second) fill the socket's buffers within seconds; then a
            # send waits, the server gives up after its send timeout, and aborts the
            # connection once its buffer has not moved for CLOSE_GRACE_S.
            limit_s = 30 + SEND_TIMEOUT_S + CLOSE_GRACE_S
            t0 = time.monotonic()
            while _tcp_state(sock) == ESTABLISHED and time.monotonic() - t0 < limit_s:
                time.sleep(0.2)
            assert _tcp_state(sock) != ESTABLISHED, (
                f"the websocket that never read is still connected after {limit_s} s")
            assert http.get(f"/api/scans/{scan['id']}").json()["status"] == "running"
        finally:
            sock.close()
            http.post(f"/api/scans/{scan['id']}/abort")


def test_a_large_body_is_not_taken_for_large_headers(spawn: Any) -> None:
    """Small headers with a body of 200 kB sent in one piece (as a browser uploads an
    image): the header limit counts the headers only, so the answer is the body's own
    (422 for bytes that are no image), never 431."""
    server = spawn(**SHORT_TIMEOUTS)
    boundary = "x" * 16
    body = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; "
            f"filename=\"s.png\"\r\nContent-Type: image/png\r\n\r\n").encode() + \
        b"\x00" * 200_000 + f"\r\n--{boundary}--\r\n".encode()
    head = (f"POST /api/asw HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
            f"Content-Type: multipart/form-data; boundary={boundary}\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode()
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(head + body)
        answer = sock.recv(64)
    assert answer.startswith(b"HTTP/1.1 422 "), answer
