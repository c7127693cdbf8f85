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
