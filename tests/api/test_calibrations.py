"""``/api/calibrations``: a simulated capture against the rig's truth, uploads, the
active calibration, scans that use it, and every bad input refused with nothing kept."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, make_settings, wait_status
from tests.calibrate.conftest import pose, render, rotation

from stripescan.api import create_app
from stripescan.geometry.ply import read_ply_points
from stripescan.parts import load_part
from stripescan.service import calibrating
from stripescan.sim import SimulatedRig

REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
FRAMES = [f"frame{i}.jpg" for i in range(16)]
LASER, LASER_OFF = "pattern_laser-0-255-255-8.png", "pattern_laser-background-0-255-255-8.png"
CICLOP = {"columns": 11, "rows": 6, "square_mm": 13.0}
SYNTH = {"columns": 9, "rows": 6, "square_mm": 10.0}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("calibrations") / "data"


@pytest.fixture(scope="module")
def client(data_dir: Path) -> Iterator[TestClient]:
    """One workstation for the module: a simulated capture takes seconds."""
    with TestClient(create_app(make_settings(data_dir))) as c:
        yield c


@pytest.fixture(scope="module")
def simulated(client: TestClient) -> dict[str, Any]:
    r = client.post("/api/calibrations", json={"simulated": {"seed": 0}})
    assert r.status_code == 201, r.text
    body: dict[str, Any] = r.json()
    return body


def _stored(data_dir: Path) -> list[str]:
    return sorted(p.name for p in (data_dir / "calibrations").iterdir()
                  if p.name != "active.json")


def _upload(client: TestClient, manifest: dict[str, Any] | bytes,
            files: dict[str, bytes]) -> Any:
    text = manifest if isinstance(manifest, bytes) else json.dumps(manifest).encode()
    parts = [("manifest", ("manifest.json", text, "application/json"))]
    parts += [("images", (name, data, "application/octet-stream")) for name, data in files.items()]
    return client.post("/api/calibrations", files=parts)


def _real(*names: str) -> dict[str, bytes]:
    return {n: (REAL / n).read_bytes() for n in names}


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    assert ok
    return bytes(data.tobytes())


def test_a_simulated_capture_matches_the_rig_truth(client: TestClient,
                                                   simulated: dict[str, Any]) -> None:
    truth = SimulatedRig(load_part("plate_matt_ceramic")).calibration
    camera = simulated["result"]["camera"]
    assert camera["fx"] == pytest.approx(truth.fx, rel=0.005)
    assert camera["fy"] == pytest.approx(truth.fy, rel=0.005)
    assert abs(camera["cx"] - truth.cx) < 2 and abs(camera["cy"] - truth.cy) < 2
    assert simulated["source"] == "simulated" and simulated["laser_plane"]
    assert simulated["views"] == 18 and 0 < simulated["rms_px"] < 0.2
    assert 0 < simulated["plane_sigma_mm"] < 0.1
    # the residuals are the points' distances from the plane (recomputed here)
    plane = simulated["result"]["laser_plane_camera"]
    points = np.asarray(simulated["laser_points_mm"])
    assert points.shape == (simulated["result"]["laser_point_count"], 3)
    expected = points @ np.asarray(plane["normal"]) - plane["d_mm"]
    assert np.abs(expected - np.asarray(simulated["residuals_mm"])).max() < 1e-3
    assert np.sqrt(np.mean(expected**2)) == pytest.approx(simulated["plane_sigma_mm"], rel=0.05)
    views = simulated["per_view"]
    assert [v["used"] for v in views] == [True] * 18 and all(v["corners"] == 54 for v in views)
    assert [v["laser"] is not None for v in views] == [False] * 12 + [True] * 6
    assert all(v["stripe_points"] > 50 for v in views[12:])
    assert client.get("/api/calibrations").json()["data"][0]["id"] == simulated["id"]
    assert client.get(f"/api/calibrations/{simulated['id']}").json() == simulated


def test_a_view_image_shows_its_corners_and_stripe(client: TestClient, data_dir: Path,
                                                   simulated: dict[str, Any]) -> None:
    view = simulated["per_view"][12]
    r = client.get(view["image_url"])
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    drawn = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    raw = cv2.imread(str(data_dir / "calibrations" / simulated["id"] / view["laser"]))
    assert drawn.shape == raw.shape == (960, 1280, 3)
    changed = np.any(drawn != raw, axis=2)
    magenta = (drawn[..., 0] == 255) & (drawn[..., 1] == 0) & (drawn[..., 2] == 255)
    assert changed.sum() > 1000 and magenta.sum() >= view["stripe_points"]
    assert client.get(f"/api/calibrations/{simulated['id']}/views/18.png").status_code == 404
    assert client.get(f"/api/calibrations/{'f' * 32}/views/0.png").status_code == 404


def test_a_scan_after_activation_uses_it(client: TestClient, simulated: dict[str, Any]) -> None:
    cal_id = simulated["id"]
    listed = client.post(f"/api/calibrations/{cal_id}/activate").json()
    ref = {"id": cal_id, "rms_px": simulated["rms_px"],
           "plane_sigma_mm": simulated["plane_sigma_mm"]}
    assert listed["active"] == ref and listed["data"][0]["active"]
    runs = {}
    for name, body in (("measured", SHORT), ("truth", {**SHORT, "calibration": "rig"})):
        r = client.post("/api/scans", json=body)
        assert r.status_code == 202, r.text
        runs[name] = wait_status(client, r.json()["id"])
        assert runs[name]["status"] == "finished"
    assert runs["measured"]["config"]["calibration"] == cal_id
    assert runs["truth"]["config"]["calibration"] == "rig"
    assert runs["measured"]["metrics"]["calibration"] == ref
    assert runs["truth"]["metrics"]["calibration"] == "rig"
    report = client.get(f"/api/scans/{runs['measured']['id']}/files/report.json").json()
    assert report["calibration"] == ref
    clouds = {}
    for name, run in runs.items():
        data = client.get(f"/api/scans/{run['id']}/files/cloud.ply").content
        path = Path(client.app.state.settings.data_dir) / f"{name}.ply"  # type: ignore[attr-defined]
        path.write_bytes(data)
        clouds[name] = read_ply_points(path)[0]
        path.unlink()
    assert clouds["measured"].shape == clouds["truth"].shape  # the same pixels, triangulated
    moved = np.linalg.norm(clouds["measured"] - clouds["truth"], axis=1)
    assert 1e-4 < np.median(moved) and moved.max() < 0.5, (np.median(moved), moved.max())
    r = client.post("/api/scans", json={**SHORT, "calibration": "0" * 32})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("calibration: unknown calibration '" + "0" * 32)


def test_delete_refuses_the_active_one(client: TestClient, data_dir: Path,
                                       simulated: dict[str, Any]) -> None:
    cal_id = simulated["id"]
    client.post(f"/api/calibrations/{cal_id}/activate")
    r = client.delete(f"/api/calibrations/{cal_id}")
    assert r.status_code == 409 and "is the active one" in r.json()["detail"]
    assert client.post("/api/calibrations/rig/activate").json()["active"] is None
    state = json.loads((data_dir / "calibrations" / "active.json").read_text())
    assert state == {"id": None}
    assert client.post(f"/api/calibrations/{'e' * 32}/activate").status_code == 404


def test_a_camera_only_upload_of_real_images(client: TestClient, data_dir: Path) -> None:
    r = _upload(client, {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES]},
                _real(*FRAMES))
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["source"] == "upload" and not body["laser_plane"] and body["rms_px"] < 0.4
    assert body["result"]["camera"]["fx"] == pytest.approx(1430, rel=0.03)
    assert body["plane_sigma_mm"] is None and body["residuals_mm"] == []
    r = client.post(f"/api/calibrations/{body['id']}/activate")
    assert r.status_code == 409 and "no laser plane" in r.json()["detail"]
    r = client.post("/api/scans", json={**SHORT, "calibration": body["id"]})
    assert r.status_code == 422 and "no laser plane" in r.json()["detail"]
    assert client.delete(f"/api/calibrations/{body['id']}").status_code == 204
    assert body["id"] not in _stored(data_dir)
    assert client.get(f"/api/calibrations/{body['id']}").status_code == 404


def _blank(shape: tuple[int, int] = (480, 640)) -> bytes:
    return _png(np.full(shape, 128, np.uint8))


def _parallel() -> tuple[dict[str, Any], dict[str, bytes]]:
    files = {f"p{k}.png": _png(render(*pose(rotation(10.0, 5.0, 0.0), np.array(c, float)),
                                      laser=False, seed=k))
             for k, c in enumerate([(-20, -10, 200), (20, 10, 215), (0, 15, 230), (15, -15, 205)])}
    return {"pattern": SYNTH, "views": [{"board": n} for n in files]}, files


def _bad_inputs() -> list[tuple[str, dict[str, Any], dict[str, bytes], str]]:
    cut = (REAL / FRAMES[0]).read_bytes()
    laser_view = {"board": "gone.png", "laser": LASER, "laser_off": LASER_OFF}
    return [
        ("no board", {"pattern": CICLOP, "views": [{"board": f"b{i}.png"} for i in range(3)]},
         {f"b{i}.png": _blank() for i in range(3)},
         "no chessboard of 11 x 6 inner corners found in any of the 3 views"),
        ("two views", {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES[:2]]},
         _real(*FRAMES[:2]), "only 2 board views with a chessboard found; the intrinsics "
         "need at least 3"),
        ("laser board", {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES[:4]]
                         + [laser_view]},
         {**_real(*FRAMES[:4], LASER, LASER_OFF), "gone.png": _blank((1280, 960))},
         "laser view gone.png: no chessboard of 11 x 6"),
        ("parallel", *_parallel(), "board views are parallel"),
        ("corrupt", {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES[1:4]]
                     + [{"board": "cut.jpg"}]},
         {**_real(*FRAMES[1:4]), "cut.jpg": cut[: len(cut) // 2]},
         "board image cut.jpg: corrupt or truncated JPEG"),
        ("missing", {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES[:3]]
                     + [{"board": FRAMES[3], "laser": "nope.png"}]},
         _real(*FRAMES[:4]), "views[3].laser: nope.png: no such file among the uploaded images"),
        ("escape", {"pattern": CICLOP, "views": [{"board": "../../etc/x.png"}]}, {},
         "views[0].board: ../../etc/x.png: no such file among the uploaded images"),
        ("extra", {"pattern": CICLOP, "views": [{"board": f} for f in FRAMES[:3]]},
         _real(*FRAMES[:4]), "images: frame3.jpg is not named by the manifest"),
        ("not json", b"{views", {}, "manifest.json: not JSON"),
    ]


@pytest.mark.parametrize(("case", "manifest", "files", "message"), _bad_inputs(),
                         ids=[c[0] for c in _bad_inputs()])
def test_bad_uploads_are_refused_and_nothing_is_kept(
        client: TestClient, data_dir: Path, case: str, manifest: dict[str, Any],
        files: dict[str, bytes], message: str) -> None:
    before = _stored(data_dir)
    count = client.get("/api/calibrations").json()["count"]
    r = _upload(client, manifest, files)
    assert r.status_code == 422, r.text
    assert message in r.json()["detail"], r.json()["detail"]
    assert _stored(data_dir) == before
    assert client.get("/api/calibrations").json()["count"] == count


def test_bad_requests(client: TestClient, data_dir: Path) -> None:
    r = client.post("/api/calibrations", json={"simulated": {"laser_views": 3}})
    assert r.status_code == 422 and r.json()["detail"].startswith("simulated.laser_views:")
    r = client.post("/api/calibrations", content=b"x", headers={"Content-Type": "text/plain"})
    assert r.status_code == 415 and "multipart/form-data" in r.json()["detail"]
    r = client.post("/api/calibrations", files=[("images", ("a.png", _blank(), "image/png"))])
    assert r.status_code == 422 and r.json()["detail"].startswith("manifest: missing")
    before = _stored(data_dir)
    store = client.app.state.manager.calibrations  # type: ignore[attr-defined]
    with calibrating._exclusive(store):  # another calibration is being made
        r = client.post("/api/calibrations", json={"simulated": {}})
    assert r.status_code == 503 and r.headers["retry-after"] == "5"
    assert _stored(data_dir) == before


def test_a_real_camera_cannot_capture_simulated_targets(tmp_path: Path) -> None:
    calibration = tmp_path / "calibration.json"
    SimulatedRig(load_part("plate_matt_ceramic")).calibration.save(calibration)
    settings = make_settings(tmp_path / "data", rig="v4l2_grbl", calibration_path=calibration)
    with TestClient(create_app(settings)) as c:
        r = c.post("/api/calibrations", json={"simulated": {}})
        assert r.status_code == 409 and r.json()["detail"].startswith("rig v4l2_grbl has a "
                                                                      "real camera")
        assert _stored(tmp_path / "data") == []


def test_a_left_over_incoming_folder_is_removed_at_start(tmp_path: Path) -> None:
    left = tmp_path / "data" / "calibrations" / ".incoming-abc"
    left.mkdir(parents=True)
    (left / "x.png").write_bytes(b"x")
    with TestClient(create_app(make_settings(tmp_path / "data", station="vm"))) as c:
        assert c.get("/api/calibrations").json() == {"data": [], "count": 0, "active": None,
                                                     "station": "vm"}
    assert not left.exists()


def test_a_text_manifest_reads_like_a_file() -> None:
    """The manifest may come as a form field (text) as well as a file part."""
    from stripescan.api.routes.calibrations import _Text

    text = _Text('{"a": 1}')
    assert text.read(3) == b'{"a' and text.read() == b'": 1}' and text.read() == b""


def test_the_first_calibration_becomes_the_default_until_the_operator_chooses(
        tmp_path: Path) -> None:
    """A workstation that has a calibration scans with it (issue 12); an operator's
    choice, the rig's own included, is not overridden by a newer calibration."""
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        first = c.post("/api/calibrations", json={"simulated": {"seed": 1}})
        assert first.status_code == 201, first.text
        listed = c.get("/api/calibrations").json()
        assert listed["active"]["id"] == first.json()["id"] and listed["data"][0]["active"]
        scan = wait_status(c, c.post("/api/scans", json=SHORT).json()["id"])
        assert scan["config"]["calibration"] == first.json()["id"]
        assert c.post("/api/calibrations/rig/activate").json()["active"] is None
        second = c.post("/api/calibrations", json={"simulated": {"seed": 2}})
        assert second.status_code == 201
        assert c.get("/api/calibrations").json()["active"] is None  # the choice stands
