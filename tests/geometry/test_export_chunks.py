"""A cloud exported chunk by chunk from its memory-mapped PLY is the same text as the
whole cloud exported at once (the workstation streams ``cloud.csv`` this way)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stripescan.geometry.export import chunked_points_csv, points_csv
from stripescan.geometry.ply import iter_ply_points, read_ply_points, write_ply_points


@pytest.mark.parametrize("n", [0, 1, 99_999, 250_001])
def test_chunks_give_the_whole_export(tmp_path: Path, n: int) -> None:
    rng = np.random.default_rng(n)
    path = write_ply_points(tmp_path / "cloud.ply", rng.uniform(-50, 50, (n, 3)),
                            properties={"asw_px": rng.uniform(8, 12, n).astype(np.float32),
                                        "frame": rng.integers(0, 900, n).astype(np.int32)})
    whole = "".join(points_csv(*read_ply_points(path)))
    chunks = list(iter_ply_points(path, rows=100_000))
    assert len(chunks) == max(1, -(-n // 100_000))
    assert "".join(chunked_points_csv(iter(chunks))) == whole
    assert whole.count("\n") == n + 2  # the units line, the header, a row a point


class _Run:
    """What ExportSlots.export asks of the manager: the path of a run's file."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def file(self, _run_id: str, _name: str) -> tuple[None, Path]:
        return None, self.path


def test_the_stl_export_is_made_a_chunk_at_a_time(tmp_path: Path) -> None:
    """mesh.stl of a 400,000-face mesh: read back by trimesh as the mesh, and made in
    chunks: the export's allocations (the mesh read from its PLY included) peak under
    twice the file's size (before: the whole file, its facets and its triangles at once,
    5.8 times the file; now 1.27)."""
    import tracemalloc

    import trimesh

    from stripescan.geometry.ply import write_ply_mesh
    from stripescan.service.heavy import ExportSlots

    rng = np.random.default_rng(3)
    side = 448  # a 448 x 448 vertex grid: 2 x 447 x 447 = 399,618 faces
    xs, ys = np.meshgrid(np.arange(side, dtype=float), np.arange(side, dtype=float))
    vertices = np.stack([xs.ravel(), ys.ravel(), rng.uniform(0, 1, side * side)], axis=1)
    i = (np.arange(side - 1)[:, None] * side + np.arange(side - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + side], 1),
                            np.stack([i + 1, i + side + 1, i + side], 1)])
    path = write_ply_mesh(tmp_path / "mesh.ply", vertices, faces)
    size = 84 + 50 * len(faces)

    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        body = ExportSlots().export(_Run(path), "run", "mesh.ply", "mesh.stl")  # type: ignore[arg-type]
        out = tmp_path / "mesh.stl"
        with out.open("wb") as f:
            for chunk in ([body] if isinstance(body, bytes) else body):
                f.write(chunk if isinstance(chunk, bytes) else chunk.encode())
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert out.stat().st_size == size
    mesh = trimesh.load(out, file_type="stl", process=False)
    assert len(mesh.faces) == len(faces)
    assert np.allclose(np.sort(mesh.vertices[:, 2])[[0, -1]], np.sort(vertices[:, 2])[[0, -1]],
                       atol=1e-6)
    print(f"export peak {peak / size:.2f} x the file ({size / 1e6:.1f} MB)")
    assert peak < 2.0 * size, (peak, size)
