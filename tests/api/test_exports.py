"""STL and CSV exports of a run, read back by other readers (trimesh, csv) against
the run's own PLY files read by plyfile."""

from __future__ import annotations

import csv
import io

import numpy as np
import trimesh
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import SHORT, start, wait_status


def _ply(client: TestClient, scan_id: str, name: str) -> PlyData:
    r = client.get(f"/api/scans/{scan_id}/files/{name}")
    assert r.status_code == 200
    return PlyData.read(io.BytesIO(r.content))


def test_a_run_exports_its_mesh_as_stl_and_its_cloud_as_csv(client: TestClient) -> None:
    scan = wait_status(client, start(client, SHORT)["id"])
    assert scan["status"] == "finished"

    r = client.get(f"/api/scans/{scan['id']}/export/mesh.stl")
    assert r.status_code == 200 and r.headers["content-type"] == "model/stl"
    assert r.content[:80].startswith(b"stripescan mesh; units mm")
    mesh = _ply(client, scan["id"], "mesh.ply")
    v = np.stack([mesh["vertex"][c] for c in "xyz"], axis=1)
    f = np.stack(mesh["face"]["vertex_indices"]).astype(np.int64)
    stl = trimesh.load(io.BytesIO(r.content), file_type="stl", process=False)
    assert len(stl.faces) == len(f) > 0
    np.testing.assert_allclose(stl.vertices[stl.faces], v[f], atol=1e-4)  # float32 in STL
    # facet normals point the way the vertex order turns (right hand), unit length
    expected = np.cross(v[f][:, 1] - v[f][:, 0], v[f][:, 2] - v[f][:, 0])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    raw = np.frombuffer(r.content[84:], dtype=[("n", "<f4", (3,)), ("v", "<f4", (9,)),
                                               ("a", "<u2")])
    np.testing.assert_allclose(raw["n"], expected, atol=1e-3)

    r = client.get(f"/api/scans/{scan['id']}/export/cloud.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    lines = r.text.splitlines()
    assert lines[0].startswith("# stripescan point cloud; x_mm, y_mm, z_mm in mm")
    rows = list(csv.DictReader(lines[1:]))
    cloud = _ply(client, scan["id"], "cloud.ply")["vertex"]
    assert len(rows) == cloud.count == scan["points"] > 0
    xyz = np.array([[float(row[k]) for k in ("x_mm", "y_mm", "z_mm")] for row in rows])
    np.testing.assert_allclose(xyz, np.stack([cloud[c] for c in "xyz"], axis=1), atol=1e-6)
    assert [int(row["frame"]) for row in rows] == list(cloud["frame"])

    missing = client.get(f"/api/scans/{scan['id']}/export/mesh.obj")
    assert missing.status_code == 404 and "mesh.stl" in missing.json()["detail"]
    assert client.get(f"/api/scans/{'0' * 32}/export/mesh.stl").status_code == 404
