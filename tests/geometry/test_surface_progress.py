"""The surface step reports its progress (issue 15): per chunk of candidate triangles,
and the chunked surface is the one-piece surface."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from tests.geometry.test_strips import _profiles, _triangles

from stripescan.geometry import final_surface, surface
from stripescan.recording.records import ScanConfig
from stripescan.scan import engine


def test_progress_per_chunk_and_the_same_surface_as_one_chunk(
        monkeypatch: pytest.MonkeyPatch) -> None:
    nx, ny = 60, 40
    points, frame = _profiles(nx, ny)
    whole = final_surface(points, frame)
    chunk = 500
    monkeypatch.setattr(surface, "TRIANGLES_PER_CHUNK", chunk)
    seen: list[float] = []
    chunked = final_surface(points, frame, on_progress=seen.append)
    # The zipper's candidates: n_j + n_{j+1} - 2 per pair of consecutive profiles.
    candidates = (ny - 1) * (2 * nx - 2)
    assert len(seen) == math.ceil(candidates / chunk)
    assert seen == [min((k + 1) * chunk, candidates) / candidates for k in range(len(seen))]
    assert seen[-1] == 1.0
    assert _triangles(chunked) == _triangles(whole)
    np.testing.assert_allclose(chunked.vertex_normals, whole.vertex_normals)


def test_a_scan_reports_its_surface_step_from_0_to_1(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(surface, "TRIANGLES_PER_CHUNK", 2000)
    seen: list[float] = []
    result = engine.run_scan(ScanConfig(part="plate_matt_ceramic", mode="fixed",
                                        exposure_ms=2.5, start_mm=10, stop_mm=14, step_mm=0.5),
                             out_dir=tmp_path, on_surface=seen.append)
    assert result.metrics["surface"] == "built"
    mesh_end, metrics_end = engine.SURFACE_STEPS
    assert seen[0] == 0.0 and seen[-1] == 1.0
    assert seen == sorted(seen)
    triangulation = [f for f in seen[1:] if f <= mesh_end]
    assert len(triangulation) >= 2 and triangulation[-1] == pytest.approx(mesh_end)
    assert metrics_end in seen
