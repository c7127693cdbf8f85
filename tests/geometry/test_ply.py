"""PLY export read back with two standard readers (plyfile and trimesh)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import plyfile
import pytest
import trimesh

from stripescan.geometry import delaunay_surface, write_ply_mesh, write_ply_points


@pytest.fixture
def cloud() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(3)
    n = 257
    points = rng.normal(0.0, 40.0, (n, 3))
    properties: dict[str, np.ndarray] = {
        "asw_px": rng.uniform(8.0, 12.0, n),
        "exposure_ms": rng.uniform(0.05, 50.0, n).astype(np.float32),
        "intensity": rng.integers(0, 256, n).astype(np.uint8),
        "frame": np.repeat(np.arange(n // 4 + 1), 4)[:n].astype(np.int64),
        "valid": rng.random(n) > 0.5,
    }
    return points, properties


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_points_round_trip_plyfile(tmp_path: Path, cloud, binary: bool) -> None:
    points, props = cloud
    path = write_ply_points(tmp_path / "cloud.ply", points, properties=props, binary=binary,
                            comments=("stripescan test",))
    ply = plyfile.PlyData.read(str(path))
    assert ply.text is (not binary)
    assert ply.comments == ["units mm", "stripescan test"]
    v = ply["vertex"]
    assert v.count == len(points)
    assert [p.name for p in v.properties] == ["x", "y", "z", *props]
    assert np.array_equal(np.column_stack([v["x"], v["y"], v["z"]]), points)  # exact doubles
    assert np.array_equal(v["asw_px"], props["asw_px"])
    assert v["exposure_ms"].dtype == np.float32
    assert np.array_equal(v["exposure_ms"], props["exposure_ms"])
    assert v["intensity"].dtype == np.uint8 and np.array_equal(v["intensity"], props["intensity"])
    assert v["frame"].dtype == np.int32 and np.array_equal(v["frame"], props["frame"])
    assert np.array_equal(v["valid"], props["valid"].astype(np.uint8))


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_points_round_trip_trimesh(tmp_path: Path, cloud, binary: bool) -> None:
    points, props = cloud
    path = write_ply_points(tmp_path / "cloud.ply", points, properties=props, binary=binary)
    pc = trimesh.load(path)
    assert isinstance(pc, trimesh.PointCloud)
    assert np.array_equal(pc.vertices, points)
    raw = pc.metadata["_ply_raw"]["vertex"]["data"]
    assert np.array_equal(raw["asw_px"].ravel(), props["asw_px"])
    assert np.array_equal(raw["frame"].ravel(), props["frame"])


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_mesh_round_trip(tmp_path: Path, binary: bool) -> None:
    x, y = np.meshgrid(np.arange(12.0), np.arange(9.0))
    pts = np.column_stack([x.ravel(), y.ravel(), 0.1 * x.ravel() ** 2])
    surface = delaunay_surface(pts, step_x_mm=1.0, step_y_mm=1.0)
    path = write_ply_mesh(tmp_path / "mesh.ply", surface.vertices, surface.faces,
                          normals=surface.vertex_normals,
                          properties={"point": surface.point_index}, binary=binary)

    ply = plyfile.PlyData.read(str(path))
    assert ply["vertex"].count == surface.n_vertices and ply["face"].count == surface.n_faces
    faces = np.vstack(ply["face"]["vertex_indices"])
    assert np.array_equal(faces, surface.faces)
    v = ply["vertex"]
    assert np.array_equal(np.column_stack([v["nx"], v["ny"], v["nz"]]), surface.vertex_normals)
    assert np.array_equal(v["point"], surface.point_index)

    mesh = trimesh.load(path, process=False)
    assert isinstance(mesh, trimesh.Trimesh)
    assert np.array_equal(mesh.vertices, surface.vertices)
    assert np.array_equal(mesh.faces, surface.faces)
    assert np.allclose(mesh.vertex_normals, surface.vertex_normals)
    assert np.allclose(mesh.face_normals, surface.face_normals)  # same winding: +z
    assert mesh.area == pytest.approx(surface.area_mm2)


def test_empty_cloud_and_mesh(tmp_path: Path) -> None:
    path = write_ply_points(tmp_path / "empty.ply", np.zeros((0, 3)), binary=False)
    assert plyfile.PlyData.read(str(path))["vertex"].count == 0
    path = write_ply_mesh(tmp_path / "empty_mesh.ply", np.zeros((0, 3)), np.zeros((0, 3), int))
    ply = plyfile.PlyData.read(str(path))
    assert ply["vertex"].count == 0 and ply["face"].count == 0


def test_float32_points_stay_float(tmp_path: Path) -> None:
    pts = np.arange(12, dtype=np.float32).reshape(4, 3) / 3
    v = plyfile.PlyData.read(str(write_ply_points(tmp_path / "f.ply", pts)))["vertex"]
    assert v["x"].dtype == np.float32 and np.array_equal(v["x"], pts[:, 0])


def test_atomic_replace_leaves_no_temporary_file(tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "cloud.ply"
    write_ply_points(target, np.ones((3, 3)))
    before = target.read_bytes()
    write_ply_points(target, np.zeros((5, 3)))
    assert plyfile.PlyData.read(str(target))["vertex"].count == 5
    assert os.listdir(tmp_path) == ["cloud.ply"]

    # A failure while writing leaves the previous file whole and no temporary file.
    write_ply_points(target, np.ones((3, 3)))

    def failing_fsync(fd: int) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="disk full"):
        write_ply_points(target, np.zeros((1000, 3)))
    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["cloud.ply"]


def test_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        write_ply_points(tmp_path / "a.ply", np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"property 'asw_px' must have shape \(3,\), got \(2,\)"):
        write_ply_points(tmp_path / "a.ply", np.zeros((3, 3)), properties={"asw_px": [1.0, 2.0]})
    with pytest.raises(ValueError, match="does not fit a 32-bit PLY integer"):
        write_ply_points(tmp_path / "a.ply", np.zeros((1, 3)), properties={"t": [2**40]})
    with pytest.raises(ValueError, match="faces index vertices outside 0..2"):
        write_ply_mesh(tmp_path / "m.ply", np.zeros((3, 3)), [[0, 1, 3]])
    assert not list(tmp_path.iterdir())


def test_binary_files_are_what_plyfile_writes(tmp_path: Path, cloud) -> None:
    """The mesh's face list is packed with numpy for speed: the same bytes as plyfile's."""
    points, props = cloud
    faces = np.random.default_rng(0).integers(0, len(points), (300, 3))
    ours = write_ply_mesh(tmp_path / "m.ply", points, faces, normals=points,
                          properties={"asw_px": props["asw_px"]}, comments=("c",))
    vertex = np.empty(len(points), dtype=[(n, "<f8") for n in ("x", "y", "z", "nx", "ny", "nz",
                                                                "asw_px")])
    for k, n in enumerate("xyz"):
        vertex[n] = points[:, k]
        vertex["n" + n] = points[:, k]
    vertex["asw_px"] = props["asw_px"]
    face = np.empty(len(faces), dtype=[("vertex_indices", "<i4", (3,))])
    face["vertex_indices"] = faces
    theirs = tmp_path / "theirs.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex"),
                     plyfile.PlyElement.describe(face, "face")],
                    byte_order="<", comments=["units mm", "c"]).write(str(theirs))
    assert ours.read_bytes() == theirs.read_bytes()
