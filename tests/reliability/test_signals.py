"""SIGTERM (``docker stop``, systemd) stops a scanning server cleanly: the scan ends
``aborted`` with the reason, its files are complete, the process exits 0."""

from __future__ import annotations

import io
import json
import os
import signal
import time
from pathlib import Path
from typing import IO, Any

import httpx
import pytest
from plyfile import PlyData
from tests.api.conftest import LONG
from tests.reliability.conftest import wait_frames
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from stripescan.scan import read_frames_csv
from stripescan.scan.engine import SURFACE_SKIPPED_SHUTDOWN
from stripescan.service.manager import SHUTDOWN_ERROR
from stripescan.store import RunState, Store


def _children(pid: int) -> list[int]:
    """The processes ``pid`` started (Linux /proc)."""
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


@pytest.mark.parametrize("scan_process", ["0", "1"])
def test_sigterm_aborts_the_scan_marks_it_and_exits_0(spawn: Any, server_log: IO[bytes],
                                                      tmp_path: Path, scan_process: str) -> None:
    server = spawn(STRIPESCAN_SCAN_PROCESS=scan_process)
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        sid = http.post("/api/scans", json=LONG).json()["id"]
        wait_frames(http, sid, 5)
        with connect(f"{server.ws_url}/ws/scans/{sid}", max_size=None) as viewer:
            assert json.loads(viewer.recv(timeout=10))["type"] == "state"
            server.signal(signal.SIGTERM)
            for child in _children(server.pid):  # as systemd stops the whole cgroup
                os.kill(child, signal.SIGTERM)
            try:
                while True:
                    viewer.recv(timeout=30)
            except ConnectionClosed as closed:
                assert closed.rcvd is not None and closed.rcvd.code in (1001, 1012)
        assert server.wait(30) == 0
    server_log.flush()
    assert (tmp_path / "server.log").read_text().rstrip().endswith(
        "stripescan serve: stopped (SIGTERM)")

    store = Store(server.data_dir)  # the stop released the data directory
    try:
        row = store.get(sid)
        assert row is not None
        assert (row.status, row.error) == (RunState.ABORTED, SHUTDOWN_ERROR)
        assert row.ended_at is not None and 5 <= row.frames < 300
        run_dir = store.run_dir(sid)
        # No time for a surface at shutdown: the report says so, and there is no mesh.ply.
        assert store.files(sid) == ["cloud.ply", "report.json", "frames.csv"]
    finally:
        store.close()
    records = read_frames_csv((run_dir / "frames.csv").read_bytes())
    assert [r["index"] for r in records] == list(range(row.frames))
    report = json.loads((run_dir / "report.json").read_text())
    assert (report["status"], report["error"]) == ("aborted", SHUTDOWN_ERROR)
    assert report["metrics"]["frames"] == row.frames
    assert report["surface"] == SURFACE_SKIPPED_SHUTDOWN
    cloud = PlyData.read(io.BytesIO((run_dir / "cloud.ply").read_bytes()))
    assert cloud["vertex"].count == row.points == sum(r["points"] for r in records)


BIG = {"part": "plate_matt_ceramic", "mode": "fixed", "exposure_ms": 2.5, "start_mm": 5.0,
       "stop_mm": 35.0, "step_mm": 0.02}
"""A run of 1501 frames and about 1.5 M points (the red team's 1503-frame run)."""


def test_sigterm_after_a_big_runs_acquisition_records_its_end_within_the_grace(
        spawn: Any, tmp_path: Path) -> None:
    grace_s = 10.0
    server = spawn(STRIPESCAN_SHUTDOWN_GRACE_S=str(grace_s))
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        sid = http.post("/api/scans", json=BIG).json()["id"]
        # Every frame taken: the run is building its surface of 1.5 M points.
        scan = wait_frames(http, sid, 1501, timeout_s=240)
        assert scan["status"] == "running"
        t = time.monotonic()
        server.signal(signal.SIGTERM)
        assert server.wait(grace_s) == 0
        assert time.monotonic() - t < grace_s
    store = Store(server.data_dir)
    try:
        row = store.get(sid)
        assert row is not None
        assert (row.status, row.error, row.frames) == (RunState.ABORTED, SHUTDOWN_ERROR, 1501)
        run_dir = store.run_dir(sid)
    finally:
        store.close()
    report = json.loads((run_dir / "report.json").read_text())
    assert (report["status"], report["error"]) == ("aborted", SHUTDOWN_ERROR)
    assert report["surface"] == SURFACE_SKIPPED_SHUTDOWN
    cloud = PlyData.read(str(run_dir / "cloud.ply"))
    assert cloud["vertex"].count == report["points"] == row.points > 1_000_000
