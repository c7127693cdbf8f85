"""Turntable scans through the API (issue 25): a mesh part turned a step per profile,
its report a turn's, its cloud and mesh read back by plyfile; requests that do not fit
where the part sits are 422 naming the field."""

from __future__ import annotations

import io

import numpy as np
import pytest
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import start, wait_status


def test_parts_say_which_can_turn(client: TestClient) -> None:
    parts = {p["name"]: p for p in client.get("/api/parts").json()["data"]}
    assert parts["vase_thread"]["mesh"] is True
    assert parts["vase_thread"]["turntable"]["step_deg"] == 1.8
    assert parts["mickey_mouse"]["mesh"] is True and parts["mickey_mouse"]["turntable"] is None
    assert parts["sphere"]["mesh"] is False


def test_a_turn_of_the_vase_is_closed_and_its_files_parse(client: TestClient) -> None:
    scan = start(client, {"part": "vase_thread", "mode": "fixed", "exposure_ms": 2.0,
                          "step_deg": 7.2})
    done = wait_status(client, scan["id"], timeout_s=240.0)
    assert done["status"] == "finished", done
    m = done["metrics"]
    assert m["motion"] == "rotary" and m["stage_unit"] == "deg"
    assert m["profiles_per_turn"] == 50 and done["frames"] == 50
    assert m["closed"] is True and m["joined_share"] == 1.0
    assert m["truth_rmse_mm"] < 0.03
    cloud = PlyData.read(io.BytesIO(client.get(f"/api/scans/{scan['id']}/files/cloud.ply").content))
    v = cloud["vertex"]
    assert v.count == done["points"]
    radius = np.hypot(np.asarray(v["x"]), np.asarray(v["y"]))
    assert 7.0 < radius.min() and radius.max() < 22.5  # round the axis, on the vase
    mesh = PlyData.read(io.BytesIO(client.get(f"/api/scans/{scan['id']}/files/mesh.ply").content))
    assert mesh["face"].count == m["mesh_faces"] > 1000


def test_the_vase_top_on_the_linear_stage(client: TestClient) -> None:
    scan = start(client, {"part": "vase_thread", "mode": "fixed", "exposure_ms": 2.0,
                          "stage": "linear", "step_mm": 2.0})
    done = wait_status(client, scan["id"], timeout_s=240.0)
    assert done["status"] == "finished", done
    assert "motion" not in done["metrics"] and done["metrics"]["points"] > 0


@pytest.mark.parametrize(("body", "field"), [
    ({"part": "vase_thread", "step_mm": 0.5}, "step_mm"),
    ({"part": "vase_thread", "stage": "linear", "step_deg": 2.0}, "step_deg"),
    ({"part": "sphere", "step_deg": 2.0}, "step_deg"),
    ({"part": "sphere", "stage": "turntable"}, "stage"),
    ({"part": "vase_thread", "start_deg": 10.0, "stop_deg": 5.0}, "stop_deg"),
    ({"part": "vase_thread", "step_deg": 0.0}, "step_deg"),
])
def test_requests_that_do_not_fit_where_the_part_sits_are_422(
        client: TestClient, body: dict, field: str) -> None:
    r = client.post("/api/scans", json=body)
    assert r.status_code == 422, r.text
    assert field in r.text, r.text


def test_a_comparison_on_the_turntable_settles_on_plate_angles_and_queues_turns(
        client: TestClient) -> None:
    r = client.post("/api/compare", json={"part": "vase_thread", "step_deg": 12.0,
                                          "runs": ["Ta", "Tb", "clip_share", "fixed_oracle"]})
    assert r.status_code == 202, r.text
    body = r.json()
    assert 0 < body["ta_ms"] <= body["tb_ms"]
    for scan in body["scans"]:
        done = wait_status(client, scan["id"], timeout_s=240.0)
        assert done["status"] == "finished", done
        assert done["metrics"]["motion"] == "rotary" and done["frames"] >= 30
        assert done["metrics"]["closed"] is True
    sweep = body["best_fixed_sweep"]  # judged against the mesh: a truth on every angle
    assert all(r is not None and r < 0.05 for r in sweep["truth_rmse_mm"]), sweep
    assert min(sweep["exposures_ms"]) <= sweep["oracle_ms"] <= max(sweep["exposures_ms"])


def test_a_turntable_calibration_serves_turns_and_not_linear_scans(
        client: TestClient, tmp_path) -> None:
    """A rotary calibration (the simulated turntable's axis from board views at 12 plate
    angles, uploaded as a real set would be) is used by the turns it fits: the active
    one triangulates turntable scans and a linear scan keeps the rig's own; named for a
    linear scan it is 422."""
    import json

    from stripescan.calibrate.turntableset import render_turntable_set

    manifest = render_turntable_set(tmp_path / "set", seed=0)
    names = json.loads(manifest.read_text())
    parts = [("manifest", ("manifest.json", manifest.read_bytes(), "application/json"))]
    parts += [("images", (p.name, p.read_bytes(), "image/png"))
              for p in sorted(manifest.parent.glob("*.png"))]
    r = client.post("/api/calibrations", files=parts)
    assert r.status_code == 201, r.text[:400]
    cal = r.json()
    detail = client.get(f"/api/calibrations/{cal['id']}").json()
    assert names["views"] and detail["result"]["motion"] == "rotary"
    assert detail["result"]["turntable"]["view_count"] == 12
    r = client.post(f"/api/calibrations/{cal['id']}/activate")
    assert r.status_code == 200, r.text
    turn = start(client, {"part": "vase_thread", "mode": "fixed", "step_deg": 12.0})
    line = start(client, {"part": "sphere", "mode": "fixed", "step_mm": 4.0})
    done = wait_status(client, turn["id"], timeout_s=240.0)
    assert done["status"] == "finished" and done["metrics"]["closed"] is True
    assert done["metrics"]["calibration"]["id"] == cal["id"]
    assert done["metrics"]["truth_rmse_mm"] < 0.03
    done = wait_status(client, line["id"], timeout_s=240.0)
    assert done["status"] == "finished" and done["metrics"]["calibration"] == "rig"
    r = client.post("/api/scans", json={"part": "sphere", "calibration": cal["id"]})
    assert r.status_code == 422 and "is rotary" in r.text, r.text


def test_an_own_stl_part_keeps_its_mesh_and_turns(client: TestClient, settings) -> None:
    """An uploaded STL is rasterised for the linear stage and kept (in the part's frame)
    so that it can turn: a turn of it is closed and its points lie on the mesh."""
    from tests.api.test_own_parts import binary_stl, frustum, upload

    r = upload(client, "frustum", binary_stl(frustum()), pitch_mm=0.5)
    assert r.status_code == 201, r.text
    part = r.json()
    assert part["mesh"] is True and part["turntable"] is None
    stl = settings.own_parts_dir / "frustum.stl"
    assert stl.is_file()
    scan = start(client, {"part": "frustum", "mode": "fixed", "exposure_ms": 2.0,
                          "stage": "turntable", "step_deg": 12.0})
    done = wait_status(client, scan["id"], timeout_s=240.0)
    assert done["status"] == "finished", done
    m = done["metrics"]
    assert m["motion"] == "rotary" and m["closed"] is True
    assert m["points"] > 1000 and m["truth_rmse_mm"] < 0.05
    assert client.delete("/api/parts/frustum").status_code == 204
    assert not stl.exists()
