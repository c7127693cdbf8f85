"""Issue 24, acceptance 2's process: the scan loop (rig, pipeline, recorder) in a
process of its own (``scan_process``), the service only publishing.

- A scan there streams every frame, its previews and its end, and records the same
  frames as the same scan run in this process (``run_scan``): two paths that agree.
- An abort reaches it (the run ends aborted after a few frames).
- A scan process killed during a run ends that run failed with a message; the
  workstation goes on and its next run finishes (in a new process).
- SIGTERM to the server and to its scan process (as systemd stops a service's
  cgroup): the run ends aborted, recorded, and the server exits 0
  (``test_signals.py`` runs that with ``STRIPESCAN_SCAN_PROCESS=1`` too).
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.api.conftest import LONG, SHORT, make_settings, wait_for
from tests.reliability.conftest import serving, wait_ended, wait_frames
from websockets.sync.client import connect

from stripescan.api import create_app
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, read_frames_csv, run_scan


@pytest.fixture
def workstation(tmp_path: Path) -> Any:
    app = create_app(make_settings(tmp_path / "data", scan_process=True))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        yield http, app, url


def _messages(url: str) -> list[Any]:
    out: list[Any] = []
    with connect(url, max_size=None, open_timeout=30) as ws:
        for message in ws:
            out.append(message)
    return out


def test_a_scan_in_its_own_process_streams_every_frame_and_agrees_with_run_scan(
        workstation: Any, tmp_path: Path) -> None:
    http, app, url = workstation
    blocker = http.post("/api/scans", json=LONG).json()  # the first run starts the process
    wait_frames(http, blocker["id"], 1, timeout_s=120)
    scan = http.post("/api/scans", json=SHORT).json()
    ws_url = f"{url.replace('http', 'ws')}/ws/scans/{scan['id']}"
    got: dict[str, list[Any]] = {}
    import threading

    reader = threading.Thread(target=lambda: got.setdefault("m", _messages(ws_url)))
    reader.start()
    wait_for(lambda: app.state.manager.bus.has_subscribers(scan["id"]), 30, "the viewer")
    http.post(f"/api/scans/{blocker['id']}/abort")
    reader.join(120)
    host = app.state.manager.queue.host
    assert host is not None and host._proc.pid != os.getpid() and host._proc.is_alive()

    texts = [json.loads(m) for m in got["m"] if isinstance(m, str)]
    frames = [f for t in texts if t["type"] in ("frame", "frames")
              for f in (t["frames"] if t["type"] == "frames" else [t])]
    assert [f["index"] for f in frames] == list(range(9))
    assert texts[-1]["type"] == "end" and texts[-1]["scan"]["status"] == "finished"
    assert any(isinstance(m, bytes) for m in got["m"]), "no preview picture"
    assert http.get(f"/api/scans/{scan['id']}/files/cloud.ply").status_code == 200

    stored = read_frames_csv(http.get(f"/api/scans/{scan['id']}/files/frames.csv").content)
    config = ScanConfig(**{k: v for k, v in http.get(f"/api/scans/{scan['id']}").json()[
        "config"].items() if k in ScanConfig.__dataclass_fields__})
    here = run_scan(config, part=load_part(SHORT["part"]))
    assert [(r["exposure_ms"], r["asw_px"], r["points"]) for r in stored] == [
        (r.exposure_ms, r.asw_px, r.points) for r in here.records]


def test_an_abort_reaches_it_and_a_killed_scan_process_fails_only_its_run(
        workstation: Any) -> None:
    http, app, _ = workstation
    first = http.post("/api/scans", json=LONG).json()
    wait_frames(http, first["id"], 5, timeout_s=120)
    assert http.post(f"/api/scans/{first['id']}/abort").status_code == 202
    ended = wait_ended(http, first["id"])
    assert ended["status"] == "aborted" and 5 <= ended["frames"] < 300, ended

    second = http.post("/api/scans", json=LONG).json()
    wait_frames(http, second["id"], 5)
    host = app.state.manager.queue.host
    os.kill(host._proc.pid, signal.SIGKILL)  # a crash of the scan process
    crashed = wait_ended(http, second["id"])
    assert crashed["status"] == "failed", crashed
    assert "the scan process ended during the run (exit code -9)" in crashed["error"]
    assert http.get("/api/health").status_code == 200

    third = http.post("/api/scans", json=SHORT).json()  # a new process takes it
    assert wait_ended(http, third["id"], timeout_s=120)["status"] == "finished"
