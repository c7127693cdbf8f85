"""Faults injected into the simulated devices: each run ends in a defined state with
the fault recorded and its data kept, and the workstation goes on serving.

- a dropped frame (camera timeout) or a stalled stage: the run is ``failed``, its
  ``error`` is the device's message, its partial files are served;
- a corrupted frame (random noise): the run recovers: the frame is recorded as
  invalid, gives no points, is not shown to the controller, and is counted in the
  metric ``corrupt_frames``.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import LONG, SHORT, make_settings, start, wait_status

from stripescan.api import create_app
from stripescan.parts import load_part
from stripescan.scan import FrameRecord, ScanConfig, run_scan
from stripescan.scan.pipeline import is_corrupt
from stripescan.sim import Faults, SimulatedRig
from stripescan.sim.rig import SimulatedStage


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = make_settings(tmp_path / "data", allow_fault_injection=True)
    with TestClient(create_app(settings)) as c:
        yield c


def _files(client: TestClient, scan: dict[str, Any]) -> dict[str, bytes]:
    out = {}
    for name in scan["files"]:
        r = client.get(f"/api/scans/{scan['id']}/files/{name}")
        assert r.status_code == 200, name
        out[name] = r.content
    return out


def _next_scan_runs(client: TestClient) -> None:
    assert client.get("/api/health").json()["scan_running"] is False
    done = wait_status(client, start(client, SHORT)["id"])
    assert done["status"] == "finished" and done["error"] is None


@pytest.mark.parametrize(
    ("faults", "error", "frames"),
    [
        ({"stage_stall_at_mm": 12.0}, "stage: stalled at 12.000 mm", 5),
        ({"drop_frame_every": 4}, "camera: frame 4 dropped (transfer timeout)", 3),
    ],
)
def test_a_device_fault_fails_the_run_keeps_its_data_and_the_next_runs(
    client: TestClient, faults: dict[str, Any], error: str, frames: int
) -> None:
    scan = start(client, {**SHORT, "faults": faults})
    assert scan["config"]["faults"] == {"drop_frame_every": 0, "corrupt_frame_every": 0,
                                        "stage_stall_at_mm": None, **faults}
    done = wait_status(client, scan["id"])
    assert done["status"] == "failed"
    assert done["error"] == error
    assert done["frames"] == frames and done["points"] > 0
    assert done["files"] == ["cloud.ply", "mesh.ply", "report.json", "frames.csv"]
    files = _files(client, done)
    assert PlyData.read(io.BytesIO(files["cloud.ply"]))["vertex"].count == done["points"]
    rows = list(csv.DictReader(io.StringIO(files["frames.csv"].decode())))
    assert [int(r["index"]) for r in rows] == list(range(frames))
    report = json.loads(files["report.json"])
    assert (report["status"], report["error"], report["points"]) == ("failed", error,
                                                                    done["points"])
    assert len(client.get(f"/api/scans/{scan['id']}/trace").json()["frames"]) == frames
    _next_scan_runs(client)


def test_a_watching_websocket_gets_the_failed_end(client: TestClient) -> None:
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    scan = start(client, {**SHORT, "faults": {"drop_frame_every": 2}})
    with client.websocket_connect(f"/ws/scans/{scan['id']}") as ws:
        assert ws.receive_json()["type"] == "state"
        client.post(f"/api/scans/{blocker['id']}/abort")
        while True:
            text = ws.receive().get("text")  # previews' JPEGs come as bytes
            if text is not None and (message := json.loads(text))["type"] == "end":
                break
    assert message["scan"]["status"] == "failed"
    assert message["scan"]["error"] == "camera: frame 2 dropped (transfer timeout)"


def test_corrupted_frames_are_left_out_and_the_run_recovers(client: TestClient) -> None:
    done = wait_status(client, start(client, {**SHORT, "mode": "fixed",
                                              "faults": {"corrupt_frame_every": 3}})["id"])
    assert done["status"] == "finished" and done["error"] is None
    assert done["metrics"]["corrupt_frames"] == 3
    trace = client.get(f"/api/scans/{done['id']}/trace").json()["frames"]
    bad = [f["index"] for f in trace if not f["used"]]
    assert bad == [2, 5, 8]  # captures 3, 6 and 9
    assert all(trace[i]["asw_px"] is None and trace[i]["points"] == 0 for i in bad)
    cloud = PlyData.read(io.BytesIO(client.get(f"/api/scans/{done['id']}/files/cloud.ply")
                                    .content))["vertex"]
    assert cloud.count == done["points"] == sum(f["points"] for f in trace)
    assert not set(np.unique(cloud["frame"]).tolist()) & set(bad)


@pytest.mark.parametrize("mode", ["adaptive", "fixed"])
def test_the_engine_does_not_use_or_control_on_a_corrupted_frame(tmp_path: Path,
                                                                 mode: str) -> None:
    part = load_part("plate_matt_ceramic")
    rig = SimulatedRig(part, faults=Faults(corrupt_frame_every=3))
    result = run_scan(ScanConfig(part=part.name, mode=mode, exposure_ms=2.0, start_mm=10,
                                 stop_mm=14, step_mm=0.5), rig=rig, out_dir=tmp_path)
    assert result.status == "finished"
    records = result.records
    bad = {r.index for r in records if (r.index + 1) % 3 == 0}  # every third capture
    assert result.metrics["corrupt_frames"] == len(bad) >= 3
    for r in records:
        corrupt = r.index in bad
        assert r.used is not corrupt, r
        if corrupt:
            assert (r.asw_px, r.points, r.valid, r.in_band) == (None, 0, False, False)
            assert r.next_exposure_ms == r.exposure_ms  # the controller did not see it
        else:
            assert r.exposure_ms == pytest.approx(2.0, rel=0.1)  # not thrown off by it
    if mode == "adaptive":
        # an operator's adaptive scan takes a corrupted profile again where it was
        # (issue 23): every stage position has a used frame
        for r in records:
            if r.index in bad and r.index + 1 < len(records):
                assert records[r.index + 1].stage_mm == r.stage_mm
        assert {r.stage_mm for r in records if r.used} == {r.stage_mm for r in records}
    frames = np.unique(PlyData.read(str(tmp_path / "cloud.ply"))["vertex"]["frame"])
    assert not set(frames.tolist()) & bad


def test_only_noise_counts_as_corrupt() -> None:
    rig = SimulatedRig(load_part("plate_stainless"))
    bright = rig.capture(50.0, 30.0).image  # the longest exposure on a glossy part
    assert not is_corrupt(bright) and not is_corrupt(np.zeros_like(bright))
    noise = np.random.default_rng(0).integers(0, 256, bright.shape, dtype=np.uint8)
    assert is_corrupt(noise)


def test_a_stage_at_its_limit_fails_the_run_and_keeps_its_data(tmp_path: Path) -> None:
    part = load_part("plate_matt_ceramic")
    rig = SimulatedRig(part)
    rig.stage = SimulatedStage((0.0, 12.2))  # a limit switch short of the scan range
    result = run_scan(ScanConfig(part=part.name, start_mm=10, stop_mm=14, step_mm=0.5),
                      rig=rig, out_dir=tmp_path)
    assert result.status == "failed"
    assert result.error == "stage: 12.500 mm is outside the soft limits [0.0, 12.2] mm"
    assert len(result.records) == 5
    assert PlyData.read(str(tmp_path / "cloud.ply"))["vertex"].count == len(result.points) > 0
    assert json.loads((tmp_path / "report.json").read_text())["status"] == "failed"


def test_faults_are_refused_unless_the_workstation_allows_them(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as plain:
        r = plain.post("/api/scans", json={**SHORT, "faults": {"drop_frame_every": 2}})
        assert r.status_code == 422
        assert r.json() == {
            "detail": "faults: fault injection is off on this workstation (allow_fault_injection)"
        }
        assert plain.get("/api/scans").json()["count"] == 0


@pytest.mark.parametrize(
    ("faults", "field"),
    [({"drop_frame_every": -1}, "faults.drop_frame_every"),
     ({"stage_stall_at_mm": "soon"}, "faults.stage_stall_at_mm"),
     ({"lose_power": True}, "faults.lose_power")],
)
def test_bad_faults_are_422_naming_the_field(client: TestClient, faults: dict[str, Any],
                                             field: str) -> None:
    r = client.post("/api/scans", json={**SHORT, "faults": faults})
    assert r.status_code == 422
    assert r.json()["detail"].startswith(f"{field}: ")


def test_a_stage_that_stalls_before_the_first_frame_fails_the_run_with_its_files(
        client: TestClient) -> None:
    """The rig fails while it is set up (the stage cannot reach the first profile):
    the run fails with the device's own message, and its files say so."""
    done = wait_status(client, start(client, {**SHORT, "faults": {"stage_stall_at_mm": 0.0}})["id"])
    assert (done["status"], done["error"]) == ("failed", "stage: stalled at 0.000 mm")
    assert done["frames"] == 0 and done["points"] == 0
    assert done["files"] == ["cloud.ply", "report.json", "frames.csv"]
    files = _files(client, done)
    report = json.loads(files["report.json"])
    assert (report["status"], report["error"]) == ("failed", "stage: stalled at 0.000 mm")
    assert files["frames.csv"].decode().splitlines() == [",".join(FrameRecord.CSV_FIELDS)]
    assert PlyData.read(io.BytesIO(files["cloud.ply"]))["vertex"].count == 0
    _next_scan_runs(client)
