"""The surface by profiles: the whole-cloud Delaunay's surface, holes and gaps open,
two profiles per triangle (so the work grows linearly with the points)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry import (
    coverage,
    coverage_grid,
    delaunay_surface,
    final_surface,
    holes,
    profile_surface,
)


def _profiles(nx: int, ny: int, step_x: float = 0.5, step_y: float = 1.0, *,
              jitter: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(ny * nx, 3) points of ny profiles of nx points (z a gentle wave) and their
    (ny * nx,) profile index."""
    rng = np.random.default_rng(seed)
    x = np.arange(nx) * step_x + rng.uniform(-jitter, jitter, (ny, nx)) * step_x
    y = np.repeat(np.arange(ny)[:, None] * step_y, nx, axis=1)
    z = 0.3 * np.sin(x / 3.0) * np.cos(y / 4.0)
    frame = np.repeat(np.arange(ny), nx)
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()]), frame


def _triangles(surface) -> set[tuple[int, ...]]:  # type: ignore[no-untyped-def]
    """The faces as sets of indices of the input points."""
    return {tuple(sorted(t)) for t in surface.point_index[surface.faces].tolist()}


def test_same_area_and_coverage_as_the_whole_cloud_delaunay() -> None:
    pts, frame = _profiles(121, 61, jitter=0.15)
    strips = profile_surface(pts, frame, step_y_mm=1.0)
    whole = delaunay_surface(pts, step_y_mm=1.0)
    assert strips.max_edge_mm == pytest.approx(whole.max_edge_mm)
    assert strips.area_mm2 == pytest.approx(whole.area_mm2, rel=2e-3)
    box = ((0.0, 60.0), (0.0, 60.0), 0.25)
    assert coverage(strips, *box) == pytest.approx(coverage(whole, *box), abs=0.005)
    # The zipper's faces tile the strip between two profiles exactly once.
    v = strips.vertices[strips.faces]
    flat = 0.5 * np.abs((v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1])
                        - (v[:, 1, 1] - v[:, 0, 1]) * (v[:, 2, 0] - v[:, 0, 0])).sum()
    span = pts[:, 0].reshape(61, 121)
    expected = sum(0.5 * (min(span[j, -1], span[j + 1, -1]) - max(span[j, 0], span[j + 1, 0])
                          + span[j:j + 2, -1].max() - span[j:j + 2, 0].min())
                   for j in range(60))
    assert flat == pytest.approx(expected, rel=1e-9)


def test_a_hole_stays_open() -> None:
    pts, frame = _profiles(81, 31, jitter=0.1)
    in_hole = (pts[:, 0] > 17.0) & (pts[:, 0] < 23.0) & (pts[:, 1] > 12.0) & (pts[:, 1] < 18.0)
    surface = profile_surface(pts[~in_hole], frame[~in_hole], step_y_mm=1.0)
    assert surface.max_edge_mm == pytest.approx(3.0)
    grid = coverage_grid(surface, (0.0, 40.0), (0.0, 30.0), 0.5)
    # No face reaches the hole's core: 3 / sqrt(3) mm in from its edges (see test_surface).
    reach = 3.0 / np.sqrt(3.0)
    cx = (np.arange(80) + 0.5) * 0.5
    cy = (np.arange(60) + 0.5) * 0.5
    core = (((cx > 17.0 + reach) & (cx < 23.0 - reach))[None, :]
            & ((cy > 12.0 + reach) & (cy < 18.0 - reach))[:, None])
    assert not grid[core].any()
    assert holes(surface, (0.0, 40.0), (0.0, 30.0), 0.5) == 1
    whole = delaunay_surface(pts[~in_hole], step_y_mm=1.0)
    assert coverage(surface, (0.0, 40.0), (0.0, 30.0), 0.5) == pytest.approx(
        coverage(whole, (0.0, 40.0), (0.0, 30.0), 0.5), abs=0.01)


def test_a_gap_of_missing_profiles_stays_open() -> None:
    """Profiles 10..13 missing (invalid frames): 5 mm between profiles 9 and 14,
    beyond the 3 mm edge limit; one missing profile (2 mm) is bridged, as by the
    whole-cloud Delaunay."""
    pts, frame = _profiles(81, 31)
    gap = (frame >= 10) & (frame <= 13) | (frame == 20)
    surface = profile_surface(pts[~gap], frame[~gap], step_y_mm=1.0)
    y = surface.vertices[surface.faces][:, :, 1]
    assert not ((y.min(axis=1) < 10.0) & (y.max(axis=1) > 13.0)).any()
    grid = coverage_grid(surface, (0.0, 40.0), (0.0, 30.0), 0.5)
    cy = (np.arange(60) + 0.5) * 0.5
    assert not grid[(cy > 9.0) & (cy < 14.0)].any()  # open across the whole part
    assert grid[(cy > 19.0) & (cy < 21.0)].all()  # the single missing profile is bridged
    whole = delaunay_surface(pts[~gap], step_y_mm=1.0)
    assert np.array_equal(grid, coverage_grid(whole, (0.0, 40.0), (0.0, 30.0), 0.5))


@pytest.mark.parametrize("ny", [2, 5, 20, 80])
def test_faces_grow_linearly_with_the_profiles(ny: int) -> None:
    pts, frame = _profiles(50, ny)
    surface = profile_surface(pts, frame, step_y_mm=1.0)
    assert surface.n_faces == 2 * 49 * (ny - 1)


def test_each_face_depends_on_its_two_profiles_only() -> None:
    """The surface is the union of the surfaces of consecutive pairs of profiles: the
    work per pair does not depend on the rest of the scan."""
    pts, frame = _profiles(60, 12, jitter=0.3, seed=5)
    drop = np.random.default_rng(2).random(len(pts)) < 0.1  # scattered missing points
    pts, frame = pts[~drop], frame[~drop]
    whole = _triangles(profile_surface(pts, frame, step_x_mm=0.5, step_y_mm=1.0))
    union: set[tuple[int, ...]] = set()
    for j in range(11):
        pair = np.flatnonzero((frame == j) | (frame == j + 1))
        part = profile_surface(pts[pair], frame[pair], step_x_mm=0.5, step_y_mm=1.0)
        union |= {tuple(sorted(pair[list(t)])) for t in _triangles(part)}
    assert whole == union


def test_shuffled_input_traces_back_and_faces_point_up() -> None:
    pts, frame = _profiles(30, 15, 0.3, 0.6, jitter=0.3, seed=4)
    perm = np.random.default_rng(1).permutation(len(pts))
    surface = profile_surface(pts[perm], frame[perm] * 7 + 3)  # any increasing index
    assert np.array_equal(surface.vertices, pts[perm][surface.point_index])
    v = surface.vertices[surface.faces]
    area2 = (v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1]) - (
        v[:, 1, 1] - v[:, 0, 1]) * (v[:, 2, 0] - v[:, 0, 0])
    assert (area2 > 0).all() and (surface.vertex_normals[:, 2] > 0).all()
    assert surface.max_edge_mm == pytest.approx(3.0 * 0.6, rel=0.05)  # steps estimated
    assert surface.n_faces == 2 * 29 * 14


def test_3d_edge_check_opens_a_steep_wall() -> None:
    pts, frame = _profiles(40, 20, 0.5, 0.5)
    pts[:, 2] = np.where(pts[:, 0] < 10.0, 0.0, 20.0)
    flat_check = profile_surface(pts, frame, step_x_mm=0.5, step_y_mm=0.5)
    space_check = profile_surface(pts, frame, step_x_mm=0.5, step_y_mm=0.5, edge_check="3d")
    walls = np.abs(flat_check.face_normals[:, 2]) < 0.5
    assert walls.sum() == 2 * 19
    assert space_check.n_faces == flat_check.n_faces - walls.sum()


def test_final_surface_picks_the_method() -> None:
    pts, frame = _profiles(30, 10, jitter=0.2)
    delaunay = final_surface(pts, frame, step_y_mm=1.0, method="delaunay")
    reference = delaunay_surface(pts, step_y_mm=1.0)
    assert np.array_equal(delaunay.faces, reference.faces)
    assert np.array_equal(delaunay.point_index, reference.point_index)
    strips = final_surface(pts, frame, step_y_mm=1.0)
    assert _triangles(strips) == _triangles(profile_surface(pts, frame, step_y_mm=1.0))
    with pytest.raises(ValueError, match="method must be 'strips' or 'delaunay', got 'qhull'"):
        final_surface(pts, frame, method="qhull")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("points", "frame"),
    [
        (np.zeros((0, 3)), np.zeros(0, dtype=int)),
        (np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), np.array([0, 1])),
        (np.column_stack([np.arange(50.0), np.zeros(50), np.zeros(50)]), np.zeros(50, int)),
        (np.full((6, 3), np.nan), np.array([0, 0, 1, 1, 2, 2])),
    ],
    ids=["none", "two", "one profile", "nan"],
)
def test_degenerate_input_gives_an_empty_surface(points: np.ndarray, frame: np.ndarray) -> None:
    surface = profile_surface(points, frame, step_y_mm=1.0)
    assert surface.is_empty and surface.vertices.shape == (0, 3)


def test_bad_arguments() -> None:
    pts, frame = _profiles(3, 3)
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\), got \(4, 2\)"):
        profile_surface(np.zeros((4, 2)), np.zeros(4, int))
    with pytest.raises(ValueError, match=r"profile_index must be \(9,\) integers, got \(8,\)"):
        profile_surface(pts, frame[:8])
    with pytest.raises(ValueError, match=r"profile_index must be \(9,\) integers"):
        profile_surface(pts, frame.astype(float))
    with pytest.raises(ValueError, match="edge_check must be '2d' or '3d'"):
        profile_surface(pts, frame, edge_check="xy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_edge_factor must be positive"):
        profile_surface(pts, frame, max_edge_factor=0.0)
