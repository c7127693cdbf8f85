from __future__ import annotations

import json
import time
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect
from tests.api.conftest import LONG, SHORT, start, wait_status


def read_all(ws: Any, limit: int = 10_000) -> list[str | bytes]:
    """Every message until the server closes the socket."""
    out: list[str | bytes] = []
    for _ in range(limit):
        message = ws.receive()
        if message["type"] == "websocket.close":
            return out
        out.append(message["text"] if message.get("text") is not None else message["bytes"])
    raise AssertionError("the socket did not close")


def test_live_scan_stream(client: TestClient) -> None:
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    scan = start(client, SHORT)
    assert scan["status"] == "queued"
    with client.websocket_connect(f"/ws/scans/{scan['id']}") as ws:
        first = ws.receive_json()
        assert first["type"] == "state"
        assert first["scan"]["id"] == scan["id"] and first["scan"]["status"] == "queued"
        assert first["trace"] == []
        client.post(f"/api/scans/{blocker['id']}/abort")
        messages = read_all(ws)

    texts = [json.loads(m) for m in messages if isinstance(m, str)]
    kinds = [t["type"] for t in texts]
    assert kinds[0] == "state" and texts[0]["scan"]["status"] == "running"
    assert kinds[-1] == "end"
    end = texts[-1]["scan"]
    assert end["status"] == "finished" and end["frames"] == 9

    frames = []
    for t in texts:
        if t["type"] == "frame":
            frames.append(t)
        elif t["type"] == "frames":
            frames.extend(t["frames"])
    assert [f["index"] for f in frames] == list(range(9))  # every frame, in order, once
    assert set(frames[0]) == {"type", "index", "stage_mm", "exposure_ms", "asw_px", "valid",
                              "effective_columns", "points", "total_points", "progress",
                              "time_s", "next_exposure_ms", "in_band", "used",
                              "kept_out_of_band"}
    assert frames[-1]["total_points"] == end["points"]
    assert frames[-1]["progress"] == pytest.approx(1.0)

    # Each preview announcement is followed by exactly one binary JPEG.
    previews = 0
    for i, m in enumerate(messages):
        if isinstance(m, str) and json.loads(m)["type"] == "preview":
            meta = json.loads(m)
            jpeg = messages[i + 1]
            assert isinstance(jpeg, bytes)
            image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
            assert image is not None
            assert image.shape == (meta["height"], meta["width"]) == (480, 640)
            assert 0 <= meta["index"] < 9
            if meta["centers"]:
                col, row = meta["centers"][0]
                assert 0 <= col < 640 and 0 <= row < 480
                assert image[int(round(row)), int(round(col))] > 60  # on the stripe
            previews += 1
        elif isinstance(m, bytes):
            assert isinstance(messages[i - 1], str)
            assert json.loads(messages[i - 1])["type"] == "preview"
    assert previews >= 1


def test_finished_scan_sends_state_then_end(
    client: TestClient, finished_scan: dict[str, Any]
) -> None:
    with client.websocket_connect(f"/ws/scans/{finished_scan['id']}") as ws:
        messages = [json.loads(m) for m in read_all(ws) if isinstance(m, str)]
    assert [m["type"] for m in messages] == ["state", "end"]
    assert len(messages[0]["trace"]) == finished_scan["frames"]
    assert messages[1]["scan"]["status"] == "finished"


def test_joining_a_running_scan_gets_its_trace_so_far(client: TestClient) -> None:
    blocker = start(client, LONG)
    sid = blocker["id"]
    wait_status(client, sid, {"running"})
    with client.websocket_connect(f"/ws/scans/{sid}") as ws:
        state = ws.receive_json()
        assert state["type"] == "state"
        seen = [f["index"] for f in state["trace"]]
        client.post(f"/api/scans/{sid}/abort")
        for m in read_all(ws):
            if isinstance(m, str):
                t = json.loads(m)
                if t["type"] == "frame":
                    seen.append(t["index"])
                elif t["type"] == "frames":
                    seen.extend(f["index"] for f in t["frames"])
    assert seen == list(range(len(seen)))  # no frame missed or repeated around the join
    assert len(seen) == wait_status(client, sid)["frames"]


def test_unknown_scan_socket_is_refused_404(client: TestClient) -> None:
    with pytest.raises(WebSocketDenialResponse) as denied:
        with client.websocket_connect(f"/ws/scans/{'0' * 32}"):
            pass
    assert denied.value.status_code == 404
    with pytest.raises((WebSocketDenialResponse, WebSocketDisconnect)):
        with client.websocket_connect("/ws/scans/..%2Fetc"):
            pass


def test_a_client_that_does_not_read_never_stalls_the_scan(live_server: int) -> None:
    import httpx
    from websockets.sync.client import connect

    base = f"127.0.0.1:{live_server}"
    with httpx.Client(base_url=f"http://{base}", timeout=10) as http:
        blocker = http.post("/api/scans", json=LONG).json()
        body = {**SHORT, "stop_mm": 20.0}
        scan = http.post("/api/scans", json=body).json()
        assert scan["status"] == "queued"
        # Two clients: one never reads until the end, one leaves at once.
        with connect(f"ws://{base}/ws/scans/{scan['id']}", max_size=None) as lazy:
            gone = connect(f"ws://{base}/ws/scans/{scan['id']}")
            gone.close()
            http.post(f"/api/scans/{blocker['id']}/abort")
            t0 = time.monotonic()
            while http.get(f"/api/scans/{scan['id']}").json()["status"] != "finished":
                assert time.monotonic() - t0 < 60, "the scan stalled"
                time.sleep(0.1)
            seen: list[int] = []
            kinds: list[str] = []
            for message in lazy:
                if isinstance(message, bytes):
                    continue
                t = json.loads(message)
                kinds.append(t["type"])
                if t["type"] == "frame":
                    seen.append(t["index"])
                elif t["type"] == "frames":
                    seen.extend(f["index"] for f in t["frames"])
    assert seen == list(range(21))
    assert kinds[0] == "state" and kinds[-1] == "end"


def test_a_real_server_refuses_an_unknown_run_at_the_handshake(live_server: int) -> None:
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    with pytest.raises(InvalidStatus) as refused:
        connect(f"ws://127.0.0.1:{live_server}/ws/scans/{'0' * 32}")
    assert refused.value.response.status_code == 404
    assert json.loads(refused.value.response.body or b"{}") == {
        "detail": f"scan '{'0' * 32}' not found"
    }
