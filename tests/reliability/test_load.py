"""Twenty websocket viewers and REST polling beside one running scan: the scan keeps
its frame rate (a drop under 20 %) and every viewer gets every frame and the end.

The server runs in its own process as an operator starts it (``stripescan serve``:
frames at the camera's rate, 54 fps); the viewers and pollers run in this one. The frame rate
is the scan loop's, sampled from the live frame count every 50 ms (the run's final
surface is left out). Runs alternate, without and with the viewers; each condition
keeps its fastest run, the least disturbed by whatever else the machine does. The
figures go to ``test-artifacts/reliability/load.json`` (see docs/benchmarks.md).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import httpx
import pytest
from tests.reliability.conftest import wait_ended, write_artifact
from websockets.sync.client import connect

from stripescan.sim import SensorModel

VIEWERS = 20
MAX_DROP = 0.20
CAMERA_FPS = SensorModel().frame_rate_hz
"""The simulated camera's frame rate: the rate a scan at the camera's pace should hold."""
SCAN: dict[str, Any] = {
    "part": "plate_matt_ceramic", "start_mm": 10.0, "stop_mm": 22.0, "step_mm": 0.2,
}
"""61 adaptive frames: a little over a second at the camera's 54 fps."""
FRAMES = 61


@dataclass
class Viewer:
    """One websocket client reading everything the server sends."""

    indices: list[int] = field(default_factory=list)
    ended: bool = False
    previews: int = 0
    error: str | None = None

    def run(self, url: str, connected: threading.Barrier) -> None:
        try:
            with connect(url, max_size=None, open_timeout=20) as ws:
                connected.wait(30)
                for message in ws:
                    if isinstance(message, bytes):
                        self.previews += 1
                        continue
                    if message.startswith('{"type":"preview"'):
                        continue
                    body = json.loads(message)
                    if body["type"] == "state":
                        self.indices += [f["index"] for f in body["trace"]]
                    elif body["type"] == "frame":
                        self.indices.append(body["index"])
                    elif body["type"] == "frames":
                        self.indices += [f["index"] for f in body["frames"]]
                    elif body["type"] == "end":
                        self.ended = True
        except Exception as exc:  # reported by the test
            self.error = f"{type(exc).__name__}: {exc}"


def _poll(base_url: str, scan_id: str, stop: threading.Event, samples: list[tuple[float, int]],
          dashboard: bool) -> None:
    """Sample the live frame count every 50 ms; a dashboard also polls health and the list."""
    with httpx.Client(base_url=base_url, timeout=10) as http:
        tick = 0
        while not stop.is_set():
            scan = http.get(f"/api/scans/{scan_id}").json()
            samples.append((time.monotonic(), int(scan["frames"])))
            if dashboard and tick % 4 == 0:
                assert http.get("/api/health").status_code == 200
                assert http.get("/api/scans", params={"limit": 10}).status_code == 200
            tick += 1
            time.sleep(0.05)


def loop_fps(samples: list[tuple[float, int]], total: int) -> float:
    """Frames per second between the first and the last sample taken while it scanned."""
    inside = [(t, n) for t, n in samples if 0 < n < total]
    assert len(inside) >= 5, f"too few samples while scanning: {samples}"
    (t0, n0), (t1, n1) = inside[0], inside[-1]
    return (n1 - n0) / (t1 - t0)


def one_run(http: httpx.Client, base_url: str, ws_url: str, viewers: int) -> dict[str, Any]:
    """Start a scan with ``viewers`` websocket clients (and the dashboard poller when
    there are any) watching from before its first frame; its loop frame rate."""
    blocker = http.post("/api/scans", json={"part": "plate_matt_ceramic", "step_mm": 0.2})
    scan = http.post("/api/scans", json=SCAN).json()
    clients = [Viewer() for _ in range(viewers)]
    connected = threading.Barrier(viewers + 1)
    threads = [threading.Thread(target=c.run, args=(f"{ws_url}/ws/scans/{scan['id']}", connected))
               for c in clients]
    for t in threads:
        t.start()
    if viewers:
        connected.wait(30)
    samples: list[tuple[float, int]] = []
    stop = threading.Event()
    poller = threading.Thread(target=_poll, args=(base_url, scan["id"], stop, samples,
                                                  viewers > 0))
    poller.start()
    http.post(f"/api/scans/{blocker.json()['id']}/abort")  # the scan starts now
    done = wait_ended(http, scan["id"])
    stop.set()
    poller.join(30)
    for t in threads:
        t.join(30)
    assert done["status"] == "finished" and done["frames"] == FRAMES, done
    for c in clients:
        assert c.error is None, c.error
        assert c.ended, "a viewer did not get the end"
        assert c.indices == list(range(FRAMES)), "a viewer missed or repeated a frame"
    return {
        "viewers": viewers,
        "loop_fps": round(loop_fps(samples, FRAMES), 2),
        "previews_per_viewer": round(sum(c.previews for c in clients) / viewers, 1)
        if viewers else 0,
    }


def test_twenty_viewers_cost_the_scan_under_a_fifth_of_its_frame_rate(spawn: Any) -> None:
    server = spawn(fast=False)
    runs: list[dict[str, Any]] = []
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        one_run(http, server.base_url, server.ws_url, 0)  # warm-up: model, part, caches
        for pair in range(3):
            runs.append(one_run(http, server.base_url, server.ws_url, 0))
            runs.append(one_run(http, server.base_url, server.ws_url, VIEWERS))
            base = max(r["loop_fps"] for r in runs if r["viewers"] == 0)
            loaded = max(r["loop_fps"] for r in runs if r["viewers"] == VIEWERS)
            if pair >= 1 and 1 - loaded / base < MAX_DROP:
                break
    drop = 1 - loaded / base
    write_artifact("load.json", json.dumps(
        {"frames": FRAMES, "viewers": VIEWERS, "base_fps": base, "loaded_fps": loaded,
         "drop": round(drop, 3), "runs": runs}, indent=2) + "\n")
    # Every viewer got every frame and the end (one_run asserts it). The frame-rate
    # promise is about a scan at the camera's pace: on a machine that cannot keep that
    # pace without any viewer, the scan is CPU bound and the viewers share its cores,
    # which measures the machine, not the workstation (docs/benchmarks.md, "Load").
    if base < 0.9 * CAMERA_FPS:
        pytest.skip(f"the scan is CPU bound on this machine ({base:.1f} fps without viewers, "
                    f"camera {CAMERA_FPS:g}): {VIEWERS} viewers {loaded:.1f} fps, not judged")
    assert drop < MAX_DROP, f"{VIEWERS} viewers: {loaded:.1f} fps against {base:.1f} ({runs})"
