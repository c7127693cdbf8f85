"""PLY reading (read_ply_points, read_ply_mesh) and the appendable cloud, checked with
plyfile and trimesh as the independent readers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import plyfile
import pytest
import trimesh

from stripescan.geometry import (
    PlyPointAppender,
    read_ply_mesh,
    read_ply_points,
    write_ply_mesh,
    write_ply_points,
)

SCHEMA = {"asw_px": np.float32, "intensity": np.uint8, "frame": np.int32}


def _chunk(k: int, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(k)
    return rng.normal(0.0, 30.0, (n, 3)), {
        "asw_px": rng.uniform(8.0, 12.0, n).astype(np.float32),
        "intensity": rng.integers(0, 256, n).astype(np.uint8),
        "frame": np.full(n, k, dtype=np.int64),  # int64 in, int32 in the file
    }


def _plyfile_cloud(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = plyfile.PlyData.read(str(path))["vertex"]
    return np.column_stack([v["x"], v["y"], v["z"]]), np.asarray(v["asw_px"]), np.asarray(v["frame"])


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_read_ply_points_gives_what_was_written(tmp_path: Path, binary: bool) -> None:
    pts, props = _chunk(3, 101)
    path = write_ply_points(tmp_path / "c.ply", pts, properties=props, binary=binary)
    points, read = read_ply_points(path)
    assert points.dtype == np.float64 and np.array_equal(points, pts)
    assert list(read) == list(props)
    assert read["asw_px"].dtype == np.float32 and np.array_equal(read["asw_px"], props["asw_px"])
    assert read["frame"].dtype == np.int32 and np.array_equal(read["frame"], props["frame"])
    assert plyfile.PlyData.read(str(path)).comments[0] == "units mm"


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_read_ply_mesh_gives_what_was_written(tmp_path: Path, binary: bool) -> None:
    rng = np.random.default_rng(0)
    vertices = rng.normal(size=(50, 3))
    faces = rng.integers(0, 50, (80, 3))
    path = write_ply_mesh(tmp_path / "m.ply", vertices, faces, normals=vertices, binary=binary)
    v, f = read_ply_mesh(path)
    assert np.array_equal(v, vertices) and f.dtype == np.int64 and np.array_equal(f, faces)
    mesh = trimesh.load(path, process=False)
    assert np.array_equal(mesh.faces, faces)


def test_read_ply_mesh_of_another_writer_and_of_no_faces(tmp_path: Path) -> None:
    box = trimesh.creation.box()
    (tmp_path / "box.ply").write_bytes(box.export(file_type="ply"))
    v, f = read_ply_mesh(tmp_path / "box.ply")
    assert np.allclose(v, box.vertices) and np.array_equal(f, box.faces)
    write_ply_points(tmp_path / "c.ply", np.ones((4, 3)))
    v, f = read_ply_mesh(tmp_path / "c.ply")
    assert v.shape == (4, 3) and f.shape == (0, 3)


def test_reading_bad_files_is_a_value_error(tmp_path: Path) -> None:
    (tmp_path / "junk.ply").write_bytes(b"not a ply file\n")
    with pytest.raises(ValueError, match="not a readable PLY file"):
        read_ply_points(tmp_path / "junk.ply")
    quad = plyfile.PlyData([
        plyfile.PlyElement.describe(np.zeros(4, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")]),
                                    "vertex"),
        plyfile.PlyElement.describe(np.array([([0, 1, 2, 3],)], dtype=[("vertex_indices", "i4",
                                                                         (4,))]), "face"),
    ])
    quad.write(str(tmp_path / "quad.ply"))
    with pytest.raises(ValueError, match="not a readable PLY file"):
        read_ply_mesh(tmp_path / "quad.ply")
    path = write_ply_points(tmp_path / "t.ply", np.ones((100, 3)))
    os.truncate(path, path.stat().st_size - 10)
    with pytest.raises(ValueError, match="not a readable PLY file"):
        read_ply_points(path)
    with pytest.raises(FileNotFoundError):
        read_ply_points(tmp_path / "missing.ply")


def test_the_appended_cloud_parses_after_every_flush(tmp_path: Path) -> None:
    path = tmp_path / "cloud.ply"
    sent_pts: list[np.ndarray] = []
    sent_asw: list[np.ndarray] = []
    with PlyPointAppender(path, SCHEMA, comments=("run r1",)) as cloud:
        ply = plyfile.PlyData.read(str(path))  # a whole, empty cloud before any point
        assert ply["vertex"].count == 0 and ply.comments == ["units mm", "run r1"]
        assert [p.name for p in ply["vertex"].properties] == ["x", "y", "z", *SCHEMA]
        for k, n in enumerate([1, 700, 0, 33, 2048]):
            pts, props = _chunk(k, n)
            cloud.append(pts, props)
            sent_pts.append(pts)
            sent_asw.append(props["asw_px"])
            if k % 2 == 0:
                continue  # two appends, then one flush
            cloud.flush()
            xyz, asw, frame = _plyfile_cloud(path)
            assert cloud.count == len(xyz) == sum(map(len, sent_pts))
            assert np.array_equal(xyz, np.concatenate(sent_pts))
            assert np.array_equal(asw, np.concatenate(sent_asw))
            assert frame.dtype == np.int32
    xyz, _, frame = _plyfile_cloud(path)  # close() flushed the last append
    assert np.array_equal(xyz, np.concatenate(sent_pts))
    assert np.array_equal(frame, np.repeat(np.arange(5), [1, 700, 0, 33, 2048]))
    assert np.array_equal(trimesh.load(path).vertices, xyz)
    assert os.listdir(tmp_path) == ["cloud.ply"]
    points, props = read_ply_points(path)
    assert np.array_equal(points, xyz) and list(props) == list(SCHEMA)


_KILLED_WRITER = """
import os, signal, sys
import numpy as np
from stripescan.geometry import PlyPointAppender
rng = np.random.default_rng(0)
cloud = PlyPointAppender(sys.argv[1], {"asw_px": np.float32, "intensity": np.uint8,
                                       "frame": np.int32})
cloud.append(np.arange(1500.0).reshape(500, 3), {"asw_px": np.full(500, 9.5, np.float32),
             "intensity": np.full(500, 7, np.uint8), "frame": np.zeros(500, np.int32)})
cloud.flush()
cloud.append(-np.ones((300, 3)), {"asw_px": np.ones(300, np.float32),
             "intensity": np.ones(300, np.uint8), "frame": np.ones(300, np.int32)})
os.kill(os.getpid(), signal.SIGKILL)  # kill -9 before the second flush
"""
RECORD_BYTES = 3 * 8 + 4 + 1 + 4


@pytest.fixture(scope="module")
def killed_cloud(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The cloud.ply a writer killed with SIGKILL left behind (one run for all tails)."""
    path = tmp_path_factory.mktemp("killed") / "cloud.ply"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(path)], env=env,
                          capture_output=True, check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()
    return path.read_bytes()


@pytest.mark.parametrize("tail", ["as left", "torn", "garbage"])
def test_a_kill_9_loses_at_most_the_unflushed_points(tmp_path: Path, killed_cloud: bytes,
                                                     tail: str) -> None:
    path = tmp_path / "cloud.ply"
    path.write_bytes(killed_cloud)
    size = path.stat().st_size
    assert size > 800 * RECORD_BYTES  # the unflushed points reached the file, uncounted
    if tail == "torn":
        os.truncate(path, size - 100 * RECORD_BYTES - 7)  # the tail ends mid-record
    elif tail == "garbage":
        with open(path, "ab") as f:
            f.write(os.urandom(1001))
    xyz, asw, frame = _plyfile_cloud(path)
    assert np.array_equal(xyz, np.arange(1500.0).reshape(500, 3))
    assert (asw == np.float32(9.5)).all() and (frame == 0).all()
    points, read = read_ply_points(path)
    assert len(points) == 500 and (read["intensity"] == 7).all()


def test_the_count_field_keeps_its_width(tmp_path: Path) -> None:
    path = tmp_path / "c.ply"
    with PlyPointAppender(path) as cloud:
        header_before = path.read_bytes()
        for k in range(3):
            cloud.append(*_chunk(k, 4000)[:1])
            cloud.flush()
        data = path.read_bytes()
    end = header_before.index(b"end_header\n") + len(b"end_header\n")
    assert data.index(b"end_header\n") + len(b"end_header\n") == end
    line = next(x for x in data[:end].split(b"\n") if x.startswith(b"element vertex"))
    assert line == b"element vertex 12000".ljust(len(b"element vertex ") + 12)
    assert len(data) == end + 12000 * 24


def test_bad_appends_are_refused(tmp_path: Path) -> None:
    cloud = PlyPointAppender(tmp_path / "c.ply", SCHEMA)
    pts, props = _chunk(0, 5)
    with pytest.raises(ValueError, match=r"properties must be \['asw_px', 'intensity', 'frame'\]"):
        cloud.append(pts, {"asw_px": props["asw_px"]})
    with pytest.raises(ValueError, match="property 'intensity' does not fit its type uint8"):
        cloud.append(pts, {**props, "intensity": np.full(5, 300)})
    with pytest.raises(ValueError, match="property 'frame' must be integers"):
        cloud.append(pts, {**props, "frame": np.full(5, 1.5)})
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        cloud.append(np.zeros((5, 2)), props)
    assert cloud.appended == 0
    cloud.close()
    cloud.close()
    with pytest.raises(ValueError, match="the appender is closed"):
        cloud.append(pts, props)
    with pytest.raises(ValueError, match="points_dtype must be float64 or float32"):
        PlyPointAppender(tmp_path / "d.ply", points_dtype=np.int32)
