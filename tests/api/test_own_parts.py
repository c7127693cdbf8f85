"""Own parts (issue 15, point 8): an STL or a height map uploaded with a material preset
becomes a part of the workstation: listed as the user's, scanned and judged against its
own height grid, deletable (but not a sample part, nor one a scan uses).

The shapes are written here with ``struct`` (binary STL) and by hand (ASCII STL); the
expected heights are the shapes' formulas, not the code's output."""

from __future__ import annotations

import io
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import make_settings, start, wait_status

from stripescan.api import create_app
from stripescan.cli import main
from stripescan.parts import load_part

Tri = tuple[tuple[float, float, float], ...]

# A frustum (truncated pyramid), open at the bottom (not watertight): base 60 x 40 mm on
# z = 0, top 30 x 20 mm at z = 6 mm, centred on (0, 20).
BASE = [(-30.0, 0.0), (30.0, 0.0), (30.0, 40.0), (-30.0, 40.0)]
TOP = [(-15.0, 10.0), (15.0, 10.0), (15.0, 30.0), (-15.0, 30.0)]
H_MM = 6.0


def frustum_height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The frustum's top surface: the lowest of its face planes, capped by the top."""
    hx = H_MM * (30.0 - np.abs(x)) / 15.0
    hy = H_MM * (20.0 - np.abs(y - 20.0)) / 10.0
    return np.minimum(H_MM, np.minimum(hx, hy))


def frustum(offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> list[Tri]:
    ox, oy, oz = offset
    b = [(x + ox, y + oy, oz) for x, y in BASE]
    t = [(x + ox, y + oy, H_MM + oz) for x, y in TOP]
    tris: list[Tri] = [(t[0], t[1], t[2]), (t[0], t[2], t[3])]
    for k in range(4):
        k2 = (k + 1) % 4
        tris += [(b[k], b[k2], t[k2]), (b[k], t[k2], t[k])]
    return tris


def box(sx: float, sy: float, sz: float) -> list[Tri]:
    """The top and four sides of a box on z = 0 (no bottom)."""
    c = [(0.0, 0.0), (sx, 0.0), (sx, sy), (0.0, sy)]
    top = [(x, y, sz) for x, y in c]
    low = [(x, y, 0.0) for x, y in c]
    tris: list[Tri] = [(top[0], top[1], top[2]), (top[0], top[2], top[3])]
    for k in range(4):
        k2 = (k + 1) % 4
        tris += [(low[k], low[k2], top[k2]), (low[k], top[k2], top[k])]
    return tris


def _camera() -> tuple[np.ndarray, np.ndarray, np.ndarray, float, Any]:
    """The simulated sensor's pinhole camera from its parameters: centre, axes, focal (px)."""
    from stripescan.sim import Optics, RigGeometry, SensorModel

    geo, sensor = RigGeometry(), SensorModel()
    th = np.radians(geo.triangulation_deg)
    aim = np.array([0.0, 0.0, geo.aim_z_mm])
    centre = aim + geo.standoff_mm * np.array([0.0, -np.sin(th), np.cos(th)])
    z_c = (aim - centre) / np.linalg.norm(aim - centre)
    y_c = np.cross(z_c, [1.0, 0.0, 0.0])
    return centre, y_c, z_c, Optics().focal_mm / (sensor.pixel_um * 1e-3), sensor


def line_mm(z_mm: float) -> float:
    """Length of the laser line (plane y = 0) between the image's first and last columns
    at height z: 2 x (half the image width / f) x the depth of the line's points."""
    centre, _, z_c, f_px, sensor = _camera()
    depth = float((np.array([0.0, 0.0, z_mm]) - centre) @ z_c)
    return 2 * ((sensor.width - 1) / 2) / f_px * depth


def top_mm() -> float:
    """Height at which the image's first row meets the laser plane."""
    centre, y_c, z_c, f_px, sensor = _camera()
    ray = z_c - y_c * ((sensor.height - 1) / 2) / f_px
    return float(centre[2] - centre[1] / ray[1] * ray[2])


def binary_stl(tris: list[Tri]) -> bytes:
    out = io.BytesIO()
    out.write(b"binary STL written by test_own_parts".ljust(80, b" "))
    out.write(struct.pack("<I", len(tris)))
    for tri in tris:
        out.write(struct.pack("<3f", 0.0, 0.0, 0.0))
        for v in tri:
            out.write(struct.pack("<3f", *v))
        out.write(b"\0\0")
    return out.getvalue()


def ascii_stl(tris: list[Tri]) -> bytes:
    lines = ["solid frustum"]
    for tri in tris:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {x:.6e} {y:.6e} {z:.6e}" for x, y, z in tri]
        lines += ["    endloop", "  endfacet"]
    lines.append("endsolid frustum")
    return "\n".join(lines).encode()


def upload(client: TestClient, name: str, data: bytes, file_name: str = "part.stl",
           **fields: Any) -> Any:
    form = {"name": name, "material": "matt_ceramic", **{k: str(v) for k, v in fields.items()}}
    return client.post("/api/parts", data=form,
                       files={"file": (file_name, data, "application/octet-stream")})


def grid_of(data_dir: Path, name: str) -> np.ndarray:
    return np.load(data_dir / "parts" / f"{name}.npy").astype(np.float64)


@pytest.mark.parametrize("kind", ["binary", "ascii"])
def test_an_stl_becomes_a_heightfield_of_its_shape(client: TestClient, data_dir: Path,
                                                   kind: str) -> None:
    # Placed anywhere in the file: the part is centred on x = 0, starts at y = 0 and
    # stands on the stage (z = 0).
    tris = frustum(offset=(100.0, -7.0, 3.5))
    data = binary_stl(tris) if kind == "binary" else ascii_stl(tris)
    r = upload(client, "frustum", data, pitch_mm=0.5, start_mm=12, stop_mm=28)
    assert r.status_code == 201, r.text
    part = r.json()
    assert part["user"] is True
    assert part["size_mm"] == [60.0, 40.0]
    assert part["height_mm"] == pytest.approx(H_MM, abs=1e-4)
    assert part["material"] == "matt ceramic"
    assert part["scan_range_mm"] == [12.0, 28.0]
    z = grid_of(data_dir, "frustum")
    assert z.shape == (81, 121)  # 40 / 0.5 + 1 rows (y), 60 / 0.5 + 1 columns (x)
    y, x = np.mgrid[0:81, 0:121] * 0.5
    np.testing.assert_allclose(z, frustum_height(x - 30.0, y), atol=1e-4)
    # And the part the scans use interpolates it between grid points.
    loaded = load_part("frustum", parts_dir=data_dir / "parts")
    xs, ys = np.array([-22.3, 0.1, 17.7]), np.array([3.3, 20.0, 33.1])
    np.testing.assert_allclose(loaded.height(xs, ys), frustum_height(xs, ys), atol=1e-3)


def test_an_own_part_is_listed_as_the_users_and_scanned_against_its_heights(
        client: TestClient) -> None:
    assert upload(client, "frustum", binary_stl(frustum()), pitch_mm=0.25).status_code == 201
    listed = {p["name"]: p for p in client.get("/api/parts").json()["data"]}
    assert listed["frustum"]["user"] is True
    assert listed["plate_matt_ceramic"]["user"] is False
    assert client.get(listed["frustum"]["thumbnail_url"]).headers["content-type"] == "image/png"
    scan = start(client, {"part": "frustum", "start_mm": 14.0, "stop_mm": 26.0, "step_mm": 0.5})
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished", done
    metrics = done["metrics"]
    assert metrics["points"] > 5000
    # The same scan of the analytic plate of the same material: the own part's truth
    # error is of the sensor's order, not of a misplaced or rescaled truth (a part 1 mm
    # off in z would read about 1 mm).
    plate = wait_status(client, start(client, {"part": "plate_matt_ceramic", "start_mm": 14.0,
                                               "stop_mm": 26.0, "step_mm": 0.5})["id"])
    assert metrics["truth_rmse_mm"] < 0.05
    assert metrics["truth_rmse_mm"] < 3 * plate["metrics"]["truth_rmse_mm"] + 0.01


def test_a_height_map_npy_and_png_become_parts(client: TestClient, data_dir: Path) -> None:
    rows, cols = np.mgrid[0:41, 0:161]
    heights = 2.0 + 3.0 * np.sin(cols / 20.0) ** 2 + rows / 40.0  # mm
    buf = io.BytesIO()
    np.save(buf, heights)
    r = upload(client, "wave_npy", buf.getvalue(), "wave.npy", pitch_mm=0.5)
    assert r.status_code == 201, r.text
    assert r.json()["size_mm"] == [80.0, 20.0]
    np.testing.assert_allclose(grid_of(data_dir, "wave_npy"), heights, atol=1e-5)

    import cv2

    counts = np.round(heights / 10.0 * 65535).astype(np.uint16)
    ok, png = cv2.imencode(".png", counts)
    assert ok
    r = upload(client, "wave_png", png.tobytes(), "wave.png", pitch_mm=0.5, height_mm=10)
    assert r.status_code == 201, r.text
    np.testing.assert_allclose(grid_of(data_dir, "wave_png"), heights, atol=10 / 65535)
    r = upload(client, "wave_png2", png.tobytes(), "wave.png", pitch_mm=0.5)
    assert r.status_code == 422
    assert r.json()["detail"] == "height_mm: a PNG height map needs its full-scale height, mm (> 0)"
    r = upload(client, "wave_npy2", buf.getvalue(), "wave.npy")
    assert r.json()["detail"] == "pitch_mm: a height map needs its pixel pitch, mm"


def test_bad_files_are_refused_with_what_is_wrong(client: TestClient, data_dir: Path) -> None:
    cases = [
        (b"", "file: the file is empty"),
        (b"\x00garbage" * 20, "file: not an STL file: not ASCII (no 'solid' at its start) and "
                              "its size, 160 bytes, is not a binary STL's 84 + 50 bytes per "
                              "declared triangle"),
        (b"solid x\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n endloop\n endfacet\n",
         "file: not a valid ASCII STL: 1 facets but 1 vertices (3 per facet expected)"),
        (binary_stl([]), "file: the STL holds no triangles"),
        (binary_stl(box(130.0, 40.0, 5.0)), "file: the part is 130.0 mm wide (x, along the "
                                            "laser line): at its height of 5.0 mm the "
                                            f"sensor sees {line_mm(5.0):.1f} mm"),
        (binary_stl(box(40.0, 40.0, 95.0)), "file: the part is 95.0 mm high: the sensor sees "
                                            f"up to {top_mm():.1f} mm above the stage"),
    ]
    for data, detail in cases:
        r = upload(client, "bad", data)
        assert r.status_code == 422, (detail, r.text)
        assert r.json()["detail"] == detail
    r = upload(client, "bad", binary_stl(frustum()), material="wood")
    assert r.json()["detail"].startswith("material: unknown preset 'wood' (known: aluminum,")
    r = upload(client, "Bad-Name", binary_stl(frustum()))
    assert r.status_code == 422 and r.json()["detail"].startswith("name: String should match")
    r = upload(client, "sphere", binary_stl(frustum()))
    assert r.status_code == 409
    assert r.json()["detail"].startswith("part 'sphere' exists")
    r = upload(client, "fine", binary_stl(frustum()), pitch_mm=0.02)
    assert r.status_code == 422 and "grid points: at most 4000000" in r.json()["detail"]
    assert not list((data_dir / "parts").glob("*"))  # nothing kept of a refused upload


def test_too_many_triangles_and_too_large_a_file_are_refused(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "d", max_part_triangles=9, max_upload_bytes=4096)
    with TestClient(create_app(settings)) as client:
        r = upload(client, "many", binary_stl(frustum()))  # 10 triangles
        assert r.status_code == 422
        assert r.json()["detail"] == "file: the STL has 10 triangles: at most 9 accepted"
        r = upload(client, "many", ascii_stl(frustum())[:3000])
        assert r.status_code == 422
        r = upload(client, "large", binary_stl(frustum() * 10))  # 100 triangles: 5084 bytes
        assert r.status_code == 413
        assert r.json()["detail"] == "request body larger than the 4096 bytes accepted"


def test_deletion_rules(client: TestClient, data_dir: Path) -> None:
    assert upload(client, "frustum", binary_stl(frustum())).status_code == 201
    r = client.delete("/api/parts/sphere")
    assert r.status_code == 409
    assert r.json()["detail"] == ("part 'sphere' is one of the workstation's parts: only parts "
                                  "the operator added can be deleted")
    assert client.delete("/api/parts/nothing_here").status_code == 404
    scan = start(client, {"part": "frustum", "step_mm": 0.05})  # 800 frames: still running
    r = client.delete("/api/parts/frustum")
    assert r.status_code == 409
    assert r.json()["detail"] == (f"part 'frustum' is used by scan {scan['id']}, queued or "
                                  "running: delete it when the scan has ended")
    assert client.post(f"/api/scans/{scan['id']}/abort").status_code == 202
    wait_status(client, scan["id"])
    assert client.delete("/api/parts/frustum").status_code == 204
    assert client.get("/api/parts/frustum").status_code == 404
    assert "frustum" not in {p["name"] for p in client.get("/api/parts").json()["data"]}
    assert not list((data_dir / "parts").glob("frustum*"))
    # The name is free again.
    assert upload(client, "frustum", binary_stl(box(20.0, 20.0, 2.0))).status_code == 201


def test_the_cli_adds_and_lists_own_parts(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    stl = tmp_path / "frustum.stl"
    stl.write_bytes(ascii_stl(frustum()))
    data = tmp_path / "data"

    def add(name: str = "frustum", material: str = "pink_resin", scan: str = "5:35") -> list[str]:
        return ["parts", "add", str(stl), "--name", name, "--material", material,
                "--pitch-mm", "0.5", "--range", scan, "--data-dir", str(data)]

    args = add()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("added frustum: 60 x 40 mm, 6 mm high, pink resin")
    z = grid_of(data, "frustum")
    y, x = np.mgrid[0:81, 0:121] * 0.5
    np.testing.assert_allclose(z, frustum_height(x - 30.0, y), atol=1e-4)
    assert main(["parts", "--data-dir", str(data)]) == 0
    listing = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("frustum ")]
    assert listing and listing[0].endswith("5-35  (own)")
    # Bad input: exit 2, one line.
    for bad, message in [
        (args, "frustum.stl: part 'frustum' exists: choose another name (or delete the own "
               "part of that name first)"),
        (add("other", material="wood"), "frustum.stl: material: unknown preset 'wood'"),
        (add("other", scan="5"), "--range 5: must be START:STOP in mm, e.g. 5:45"),
        (add("other", scan="30:50"), "frustum.stl: scan.start_mm/stop_mm: need 0 <= start < "
         "stop <= size_mm[1], got 30.0, 50.0"),
        (["parts", "add", str(tmp_path / "missing.stl"), "--name", "m", "--material",
          "matt_ceramic", "--data-dir", str(data)], "missing.stl: cannot read"),
    ]:
        assert main(bad) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert message in err, err


def test_an_own_parts_height_map_has_its_nominal_heights(client: TestClient) -> None:
    """GET /heightmap of a scan of an own part: the nominal grid is the part's own (it was
    null when the route looked for parts in the sample folder only)."""
    assert upload(client, "frustum", binary_stl(frustum()), pitch_mm=0.25).status_code == 201
    done = wait_status(client, start(client, {"part": "frustum", "start_mm": 14.0,
                                              "stop_mm": 26.0, "step_mm": 0.5})["id"])
    assert done["status"] == "finished", done
    m = client.get(f"/api/scans/{done['id']}/heightmap").json()
    assert m["nominal_z_mm"] is not None and m["deviation_rmse_mm"] is not None
    # the deviation is the sensor's error, not a missing or misplaced truth
    assert m["deviation_rmse_mm"] < 0.05


def test_a_description_with_an_emoji_is_kept_and_read_back(client: TestClient,
                                                            data_dir: Path) -> None:
    """Issue 21, finding 11: the manifest is TOML written and read as UTF-8 (an emoji was
    escaped as a JSON surrogate pair, which TOML refuses: 422 'file: not valid TOML')."""
    text = "Gehäuse 🔩 \"quoted\" back\\slash tab\t del\x7f end"
    r = upload(client, "emoji", binary_stl(frustum()), description=text)
    assert r.status_code == 201, r.text
    listed = {p["name"]: p for p in client.get("/api/parts").json()["data"]}
    assert listed["emoji"]["description"] == text
    assert load_part("emoji", parts_dir=data_dir / "parts").description == text
    import tomllib

    raw = (data_dir / "parts" / "emoji.toml").read_bytes()
    assert "🔩".encode() in raw  # written as UTF-8, not escaped
    assert tomllib.loads(raw.decode("utf-8"))["description"] == text


def overlapping_stl(count: int = 300) -> bytes:
    """``count`` triangles, each across the whole 60 x 80 mm footprint at a different
    height (1 to 4 mm), as a binary STL built with numpy (about 15 KB)."""
    corners = np.array([[-30.0, 0.0], [30.0, 0.0], [30.0, 80.0], [-30.0, 80.0]])
    tri = np.zeros((count, 3, 3), np.float32)
    for k in range(count):
        pick = [k % 4, (k + 1) % 4, (k + 2) % 4]
        tri[k, :, :2] = corners[pick]
        tri[k, :, 2] = 1.0 + 3.0 * k / count
    records = np.zeros(count, [("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    records["v"] = tri
    return bytes(80) + struct.pack("<I", count) + records.tobytes()


def test_large_overlapping_triangles_are_refused_within_5_s(client: TestClient,
                                                            data_dir: Path) -> None:
    """Issue 21, finding 5: 300 full-footprint triangles (15 KB) took 52 s of CPU."""
    data = overlapping_stl()
    assert len(data) < 16_000
    cpu = time.process_time()
    r = upload(client, "overlap", data, pitch_mm=0.05)
    assert time.process_time() - cpu < 5.0
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("file: the STL's 300 triangles cover ")
    assert "grid points in all" in r.json()["detail"]
    # Four of them are measured and kept: the highest, 2.25 mm above the lowest (z = 0).
    r = upload(client, "overlap", overlapping_stl(4), pitch_mm=0.05)
    assert r.status_code == 201, r.text
    np.testing.assert_allclose(np.nanmax(grid_of(data_dir, "overlap")), 3.0 * 3 / 4,
                               atol=1e-4)


def test_parts_add_refuses_large_overlapping_triangles(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    path = tmp_path / "overlap.stl"
    path.write_bytes(overlapping_stl())
    cpu = time.process_time()
    code = main(["parts", "add", str(path), "--name", "overlap", "--material", "matt_ceramic",
                 "--pitch-mm", "0.05", "--data-dir", str(tmp_path / "d")])
    assert time.process_time() - cpu < 5.0
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "grid points in all" in err, err
