"""Meshes of the 3D view: the reference grid mesh, vertex clustering, growing strips."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry import cluster_mesh, grid_mesh, live_grid_mm, strip_surface
from stripescan.parts import load_part


def test_grid_mesh_of_a_plate() -> None:
    vertices, faces = grid_mesh(lambda x, y: np.full(np.shape(x), 4.0), (100.0, 70.0), cell_mm=2.0)
    assert vertices.shape == (51 * 36, 3)
    assert faces.shape == (2 * 50 * 35, 3)
    assert np.all(vertices[:, 2] == 4.0)
    assert vertices[:, 0].min() == -50.0 and vertices[:, 0].max() == 50.0
    # Counter-clockwise seen from +z: every face normal points up.
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    assert np.all(np.cross(b - a, c - a)[:, 2] > 0)


def test_grid_mesh_leaves_holes_open() -> None:
    def height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.where((np.abs(x) < 5) & (np.abs(y - 10) < 5), np.nan, 1.0)

    vertices, faces = grid_mesh(height, (40.0, 20.0), cell_mm=2.0)
    assert np.isfinite(vertices).all()
    assert faces.max() < len(vertices)
    full = 2 * 20 * 10
    assert len(faces) < full


def test_grid_mesh_of_a_sample_part_matches_its_height() -> None:
    part = load_part("sphere")
    vertices, faces = grid_mesh(part.height, part.size_mm, cell_mm=2.0)
    assert len(faces) > 0
    expected = part.height(vertices[:, 0], vertices[:, 1])
    assert vertices[:, 2] == pytest.approx(expected)
    assert vertices[:, 2].max() == pytest.approx(part.z_max_mm, abs=0.5)


def test_grid_mesh_refuses_a_bad_cell() -> None:
    with pytest.raises(ValueError, match="cell_mm: must be > 0"):
        grid_mesh(lambda x, y: np.zeros(np.shape(x)), (10.0, 10.0), cell_mm=0.0)


def _wavy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 3.0 + np.sin(x / 7.0) * np.cos(y / 5.0)


def test_cluster_mesh_thins_and_keeps_the_surface() -> None:
    vertices, faces = grid_mesh(_wavy, (60.0, 40.0), cell_mm=0.25)
    v, f = cluster_mesh(vertices, faces, cell_mm=1.0)
    assert len(f) < len(faces) / 8 and len(v) < len(vertices) / 8
    assert f.min() >= 0 and f.max() < len(v)
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)  # no face twice
    a, b, c = (v[f[:, i]] for i in range(3))
    # Clustering may fold a few faces where cells cut the slope; nearly all face up.
    assert (np.cross(b - a, c - a)[:, 2] > 0).mean() > 0.99
    # The thinned vertices stay on the surface (within the cell's sag).
    assert np.abs(v[:, 2] - _wavy(v[:, 0], v[:, 1])).max() < 0.1


def test_cluster_mesh_with_cells_finer_than_the_mesh_changes_nothing() -> None:
    vertices, faces = grid_mesh(_wavy, (20.0, 10.0), cell_mm=2.0)
    v, f = cluster_mesh(vertices, faces, cell_mm=0.01)
    assert len(v) == len(vertices) and len(f) == len(faces)
    assert np.allclose(np.sort(v, axis=0), np.sort(vertices, axis=0))


def test_cluster_mesh_refuses_a_bad_cell() -> None:
    with pytest.raises(ValueError, match="cell_mm: must be > 0"):
        cluster_mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), cell_mm=-1.0)


def test_strip_surface_thins_to_its_grid_and_leaves_a_gap_of_profiles_open() -> None:
    # Profiles 0.1 mm apart with 0.1 mm between points; those from 8 to 10 mm missing.
    ys = [y for y in np.round(np.arange(0.0, 20.01, 0.1), 6) if not 8.0 < y < 10.0]
    profiles = [np.c_[np.linspace(0.0, 40.0, 401), np.full(401, y), np.zeros(401)] for y in ys]
    strip = strip_surface(profiles, grid_mm=0.5)
    assert strip is not None
    vertices, faces = strip
    # Thinned to the 0.5 mm grid both ways: 81 points a kept profile.
    assert len(np.unique(vertices[:, 0])) == 81
    assert 0.45 <= np.median(np.diff(np.unique(vertices[:, 1]))) <= 0.55
    y = vertices[faces][:, :, 1]
    assert not ((y.min(axis=1) < 8.0) & (y.max(axis=1) > 10.0)).any()
    assert y.min() == 0.0 and y.max() == 20.0  # the end profiles are kept (shared)
    assert strip_surface(profiles[:1], grid_mm=0.5) is None
    assert live_grid_mm((100.0, 50.0), max_faces=10_000) == pytest.approx(1.0)
