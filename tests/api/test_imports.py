"""``POST /api/imports``: a real FabScanPi turn (tests/data/real_turntable, every 5th frame)
uploaded as a zip becomes a finished run, the same as ``stripescan import fabscan`` of the
same frames; every bad input is a 422 that leaves no run row and no folder; zips that
declare 10 GB or a million members are refused in under a second."""

from __future__ import annotations

import io
import json
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import make_settings
from tests.api.importzips import (
    CONFIG,
    FRAMES,
    bomb_zip,
    declaring_bytes,
    declaring_members,
    many_members,
    resized,
    symlink_zip,
    turntable_zip,
    without_calibration,
)

from stripescan.api import create_app
from stripescan.cli import main

NAME = "imported: real_turntable"


def upload(client: TestClient, data: bytes, name: str = "turn.zip", **form: str) -> Any:
    return client.post("/api/imports", files={"file": (name, data, "application/zip")},
                       data=form)


def _xyz(data: bytes) -> np.ndarray:
    v = PlyData.read(io.BytesIO(data))["vertex"]
    return np.stack([v["x"], v["y"], v["z"]], axis=1)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The CLI import of the same frames: what the upload must give."""
    out = tmp_path_factory.mktemp("cli") / "run"
    assert main(["import", "fabscan", str(FRAMES), "--config", str(CONFIG), "--out",
                 str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Any:
    data_dir = tmp_path_factory.mktemp("served") / "data"
    with TestClient(create_app(make_settings(data_dir))) as client:
        # as a Mac zips a folder: its resource forks beside the frames are left alone
        fork = {"__MACOSX/real_turntable/frames_every5/._20210213-230202_000.jpg": b"\0\5\26\7"}
        r = upload(client, turntable_zip(extra=fork))
        assert r.status_code == 201, r.text
        yield client, r.json(), data_dir


def test_the_upload_is_a_finished_run_listed_with_its_name(served: Any, cli_run: Path) -> None:
    client, run, data_dir = served
    assert (run["status"], run["part"], run["mode"]) == ("finished", NAME, "fixed")
    assert run["config"]["motion"] == "rotary" and run["config"]["step_deg"] == 18.0
    assert run["files"] == ["cloud.ply", "mesh.ply", "report.json", "frames.csv"]
    listed = client.get("/api/scans").json()
    assert [(s["id"], s["part"]) for s in listed["data"]] == [(run["id"], NAME)]
    cloud = client.get(f"/api/scans/{run['id']}/files/cloud.ply")
    assert cloud.status_code == 200
    ours = _xyz(cloud.content)
    theirs = _xyz((cli_run / "cloud.ply").read_bytes())
    assert len(ours) == run["points"] == len(theirs) > 15_000
    np.testing.assert_allclose(ours, theirs)  # the same frames, the same pipeline
    report = client.get(f"/api/scans/{run['id']}/files/report.json").json()
    assert report["import"]["file_name"] == "turn.zip" and report["metrics"]["closed"]
    assert report["import"]["config"] == "real_turntable/fabscan.config.json"
    assert not list((data_dir / ".imports").iterdir())  # the working folder is emptied


def test_its_downloads_and_exports(served: Any, cli_run: Path) -> None:
    client, run, _ = served
    base = f"/api/scans/{run['id']}"
    mesh = PlyData.read(io.BytesIO(client.get(f"{base}/files/mesh.ply").content))
    faces = len(mesh["face"].data)
    assert faces == len(PlyData.read(str(cli_run / "mesh.ply"))["face"].data) > 0
    stl = client.get(f"{base}/export/mesh.stl")
    assert stl.status_code == 200
    assert struct.unpack("<I", stl.content[80:84])[0] == faces
    assert len(stl.content) == 84 + 50 * faces
    csv_lines = client.get(f"{base}/export/cloud.csv").text.splitlines()
    assert sum(1 for line in csv_lines if line and line[0] in "-0123456789") == run["points"]
    frames_csv = client.get(f"{base}/files/frames.csv").text.splitlines()
    assert len(frames_csv) == 1 + 20


def test_its_kept_frames_and_their_pictures(served: Any) -> None:
    client, run, _ = served
    base = f"/api/scans/{run['id']}"
    frames = client.get(f"{base}/frames").json()
    assert frames["count"] == 20 and frames["stage_unit"] == "deg"
    assert [f["stage"] for f in frames["data"]] == pytest.approx([18.0 * i for i in range(20)])
    png = client.get(f"{base}/frames/3.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(png.content, np.uint8), cv2.IMREAD_UNCHANGED)
    meta = client.get(f"{base}/frames/3").json()
    assert image.shape == (meta["height"], meta["width"]) == (616, 820)  # 1232 x 1640 / 2
    # the centres lie on the stripe: each on a bright pixel of the shrunk picture
    cols = np.array([c for c, _ in meta["centers"]]).round().astype(int)
    rows = np.array([r for _, r in meta["centers"]]).round().astype(int)
    assert len(cols) > 300 and np.median(image[rows, cols]) > 100
    assert client.get(f"{base}/frames/20.png").status_code == 404
    assert client.get(f"{base}/preview").json()["index"] == 19  # its last frame, as a scan's


def test_reprocess_of_the_imported_run(served: Any, cli_run: Path, tmp_path: Path) -> None:
    client, run, _ = served
    r = client.post(f"/api/scans/{run['id']}/reprocess", json={"centres": "steger"})
    assert r.status_code == 202, r.text
    again = r.json()
    assert again["status"] == "finished" and again["config"]["centres"] == "steger"
    assert again["config"]["reprocess"]["source_id"] == run["id"]
    out = tmp_path / "steger"
    assert main(["reprocess", str(cli_run), "--centres", "steger", "--out", str(out)]) == 0
    want = json.loads((out / "report.json").read_text())["metrics"]["points"]
    cloud = client.get(f"/api/scans/{again['id']}/files/cloud.ply").content
    assert len(_xyz(cloud)) == again["points"] == want
    assert client.delete(f"/api/scans/{again['id']}").status_code == 204


def _crop(rows: int) -> Callable[[str, bytes], bytes | None]:
    def edit(name: str, data: bytes) -> bytes | None:
        if not name.endswith("_002.jpg"):
            return data
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        return bytes(cv2.imencode(".jpg", image[:rows])[1].tobytes())
    return edit


BAD: dict[str, tuple[Callable[[], bytes], str]] = {
    "no frames": (lambda: turntable_zip(edit=lambda n, d: None if n.endswith(".jpg") else d),
                  "file: no frames in the zip"),
    "no configuration": (lambda: turntable_zip(frames=4, edit=lambda n, d: None
                                               if n.endswith(".json") else d),
                         "file: no configuration in the zip"),
    "no calibration": (lambda: turntable_zip(frames=4, edit=lambda n, d: without_calibration(d)
                                             if n.endswith(".json") else d),
                       "no calibration"),
    "camera matrix": (lambda: turntable_zip(frames=4, edit=lambda n, d: resized(n, d, (820, 616))
                                            if n.endswith(".jpg") else d),
                      "its camera matrix does not fit"),
    "mixed sizes": (lambda: turntable_zip(frames=4, edit=_crop(1200)),
                    "the frames must share one size"),
    "corrupt jpeg": (lambda: turntable_zip(frames=4, edit=lambda n, d: d[:20000]
                                           if n.endswith("_002.jpg") else d),
                     "20210213-230202_002.jpg: corrupt or truncated JPEG"),
    "zip bomb": (bomb_zip, "expands"),
    "traversal": (lambda: turntable_zip(frames=3, extra={"../evil_000.jpg": b"x"}),
                  "leaves the folder"),
    "absolute": (lambda: turntable_zip(frames=3, extra={"/etc/evil_000.jpg": b"x"}),
                 "an absolute path"),
    "symlink": (symlink_zip, "is a symbolic link"),
    "not a zip": (lambda: FRAMES.joinpath("20210213-230202_000.jpg").read_bytes(),
                  "file: not a zip file"),
}


@pytest.fixture
def empty(tmp_path: Path) -> Any:
    data_dir = tmp_path / "data"
    with TestClient(create_app(make_settings(data_dir))) as client:
        yield client, data_dir


def _nothing_written(client: TestClient, data_dir: Path) -> None:
    assert client.get("/api/scans").json()["count"] == 0
    assert not list((data_dir / "runs").iterdir())
    assert not list((data_dir / ".imports").glob("*"))


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_422_and_writes_nothing(empty: Any, case: str) -> None:
    client, data_dir = empty
    make, want = BAD[case]
    stale = data_dir / ".imports" / "import-killed"  # what a killed import left
    stale.mkdir(parents=True)
    (stale / "20210213-230202_000.jpg").write_bytes(b"left behind")
    r = upload(client, make())
    assert r.status_code == 422, r.text
    assert want in r.json()["detail"], r.json()
    _nothing_written(client, data_dir)


def test_an_unknown_format_is_422(empty: Any) -> None:
    client, data_dir = empty
    r = upload(client, turntable_zip(frames=3), format="horus")
    assert r.status_code == 422 and r.json()["detail"].startswith("format:")
    _nothing_written(client, data_dir)


@pytest.mark.parametrize(("make", "want"), [
    (declaring_bytes, "the zip declares 12079595520 bytes uncompressed; at most 2147483648 are "
                     "accepted"),
    (declaring_members, "the zip declares 1000000 members; at most 5000 are accepted"),
    (lambda: many_members(5001), "the zip declares 5001 members; at most 5000 are accepted"),
    (lambda: declaring_members(10, directory=10**9),
     "the zip's central directory declares 1000000000 bytes; at most 5120000 are accepted"),
])
def test_huge_declarations_are_refused_in_under_a_second(empty: Any, make: Callable[[], bytes],
                                                         want: str) -> None:
    client, data_dir = empty
    body = make()
    t0 = time.process_time()  # CPU time, not wall time: the box may be loaded
    r = upload(client, body)
    took = time.process_time() - t0
    assert r.status_code == 422 and r.json()["detail"] == f"file: {want}", r.text
    assert took < 1.0, took  # what refusing it cost this process (the app runs in it)
    _nothing_written(client, data_dir)


def test_the_3d_view_shows_the_turn_without_a_reference(tmp_path: Path) -> None:
    """A turn has no part: the 3D view shows its cloud and surface, no reference surface,
    moved to where a part lies (x centred, y from 0)."""
    from tests.api.conftest import wait_for

    from stripescan.runnames import run_name

    app = create_app(make_settings(tmp_path / "data", viewer=True))
    with TestClient(app) as client:
        run = upload(client, turntable_zip(frames=6)).json()
        r = client.post("/api/viewer/show", json={"ids": [run["id"]], "layout": "overlay"})
        assert r.status_code == 200 and r.json() == {"shown": [run["id"]], "missing": []}
        viewer = app.state.viewer
        wait_for(lambda: viewer.stats()["runs"][run["id"]]["ended"], 10, "the run's end")
        shown = viewer.stats()["runs"][run["id"]]
        assert shown["points"] == run["points"] > 0 and shown["reference"] is False
        assert shown["surface_faces_in"] == run["metrics"]["surface_faces"] > 0
        assert shown["name"] == run_name(run) == f"{NAME} · turntable · 72.00°"
        cloud = _xyz(client.get(f"/api/scans/{run['id']}/files/cloud.ply").content)
        centre_x = (cloud[:, 0].min() + cloud[:, 0].max()) / 2
        assert shown["offset_mm"] == pytest.approx(-centre_x)


def test_one_import_at_a_time(empty: Any) -> None:
    """While an import runs (its lock held here), another is 503 with Retry-After."""
    client, data_dir = empty
    busy = client.app.state.manager.importing
    assert busy.acquire(blocking=False)
    try:
        r = upload(client, turntable_zip(frames=3))
    finally:
        busy.release()
    assert r.status_code == 503 and r.headers["retry-after"] == "5"
    assert r.json()["detail"] == "an import is running: try again when it has ended"
    _nothing_written(client, data_dir)


def test_a_body_over_max_import_bytes_is_413(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    with TestClient(create_app(make_settings(data_dir, max_import_bytes=100_000))) as client:
        r = upload(client, turntable_zip(frames=3))
        assert r.status_code == 413
        assert r.json()["detail"] == "request body larger than the 100000 bytes accepted"
        assert client.get("/api/scans").json()["count"] == 0
