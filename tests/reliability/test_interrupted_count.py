"""The interrupted run's point count is its file's (issue 21, finding 12): after a kill
-9 during a scan and a restart, the API reported about 3 % more points than the run's
cloud.ply holds (the count came from frames.csv, flushed every frame, while the cloud is
made durable once a second)."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import httpx
from plyfile import PlyData
from tests.api.conftest import LONG, wait_for


def test_the_interrupted_runs_points_are_those_of_its_cloud(spawn: Any,
                                                             tmp_path: Path) -> None:
    server = spawn()
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        sid = http.post("/api/scans", json=LONG).json()["id"]

        def many_points() -> bool:
            scan = http.get(f"/api/scans/{sid}").json()
            assert scan["status"] in ("queued", "running"), scan
            return bool(scan["points"] > 20_000)

        wait_for(many_points, 60, "points of the scan")
        server.signal(signal.SIGKILL)
        server.wait(10)
        cloud = tmp_path / "data" / "runs" / sid / "cloud.ply"
        held = len(PlyData.read(str(cloud))["vertex"].data)
        assert held > 0
    server = spawn()  # on another port
    with httpx.Client(base_url=server.base_url, timeout=10) as http:
        scan = http.get(f"/api/scans/{sid}").json()
    assert scan["status"] == "interrupted"
    assert scan["points"] == held, (scan["points"], held)
