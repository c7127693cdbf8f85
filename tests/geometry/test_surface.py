"""Delaunay surface: holes stay open, normals face +z, degenerate input is empty."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry import Surface, coverage, coverage_grid, delaunay_surface, holes


def _grid(nx: int, ny: int, step_x: float, step_y: float, *, jitter: float = 0.0,
          seed: int = 0) -> np.ndarray:
    """(ny * nx, 3) points of a flat scan: ny profiles of nx points, z = 0."""
    rng = np.random.default_rng(seed)
    x = np.arange(nx) * step_x + rng.uniform(-jitter, jitter, (ny, nx)) * step_x
    y = np.repeat(np.arange(ny)[:, None] * step_y, nx, axis=1)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def _inside_any(surface: Surface, xy: np.ndarray) -> np.ndarray:
    """(P,) bool: point inside some face (brute force barycentric test)."""
    tri = surface.vertices[surface.faces][:, :, :2]  # (M, 3, 2)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    p = xy[:, None, :]

    def cross(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (
            v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    inside = (cross(a, b, p) >= 0) & (cross(b, c, p) >= 0) & (cross(c, a, p) >= 0)
    return np.asarray(inside.any(axis=1))


@pytest.fixture
def holed() -> tuple[np.ndarray, Surface]:
    """A 40 x 30 grid, step 0.5 mm along x and 1 mm along y, minus a 6 x 6 mm square."""
    pts = _grid(81, 31, 0.5, 1.0, jitter=0.1)
    in_hole = (pts[:, 0] > 17.0) & (pts[:, 0] < 23.0) & (pts[:, 1] > 12.0) & (pts[:, 1] < 18.0)
    return pts[~in_hole], delaunay_surface(pts[~in_hole], step_x_mm=0.5, step_y_mm=1.0)


def test_no_triangle_crosses_the_hole(holed: tuple[np.ndarray, Surface]) -> None:
    _, surface = holed
    assert surface.max_edge_mm == pytest.approx(3.0)
    # A triangle with edges up to 3 mm may cut a corner of the gap, but no point of it
    # is farther than 3 / sqrt(3) mm from its nearest vertex: the gap's core stays open.
    reach = 3.0 / np.sqrt(3.0)
    gx, gy = np.meshgrid(np.linspace(17.0 + reach, 23.0 - reach, 25),
                         np.linspace(12.0 + reach, 18.0 - reach, 20))
    assert not _inside_any(surface, np.column_stack([gx.ravel(), gy.ravel()])).any()
    # ... while the rest of the grid is covered.
    gx, gy = np.meshgrid(np.linspace(0.3, 39.7, 40), np.linspace(0.2, 10.8, 12))
    assert _inside_any(surface, np.column_stack([gx.ravel(), gy.ravel()])).all()


def test_coverage_and_hole_count(holed: tuple[np.ndarray, Surface]) -> None:
    _, surface = holed
    cov = coverage(surface, (0.0, 40.0), (0.0, 30.0), 0.5)
    core = (6.0 - 2.0 * 3.0 / np.sqrt(3.0)) ** 2  # the gap's core (see above), mm^2
    assert 1.0 - (7.0 * 8.0) / 1200.0 < cov < 1.0 - core / 1200.0
    assert holes(surface, (0.0, 40.0), (0.0, 30.0), 0.5) == 1
    grid = coverage_grid(surface, (0.0, 40.0), (0.0, 30.0), 0.5)
    assert grid.shape == (60, 80)
    assert not grid[30, 40]  # the cell at (20.25, 15.25) mm is in the hole


def test_complete_grid_has_full_coverage_and_no_hole() -> None:
    surface = delaunay_surface(_grid(41, 21, 0.5, 1.0, jitter=0.1), step_x_mm=0.5, step_y_mm=1.0)
    assert coverage(surface, (0.5, 19.5), (0.0, 20.0), 0.25) == 1.0
    assert holes(surface, (-5.0, 25.0), (-5.0, 25.0), 0.25) == 0  # the outside is open


def test_flat_grid_normals_are_plus_z() -> None:
    surface = delaunay_surface(_grid(30, 20, 0.2, 0.5, jitter=0.2))
    assert surface.n_faces > 2 * 28 * 18 * 0.9
    assert np.allclose(surface.face_normals, [0.0, 0.0, 1.0])
    assert np.allclose(surface.vertex_normals, [0.0, 0.0, 1.0])


def test_tilted_plane_normals() -> None:
    pts = _grid(30, 20, 0.2, 0.5, jitter=0.2)
    pts[:, 2] = 0.5 * pts[:, 0] - 0.25 * pts[:, 1] + 3.0
    surface = delaunay_surface(pts)
    expected = np.array([-0.5, 0.25, 1.0]) / np.linalg.norm([-0.5, 0.25, 1.0])
    assert np.allclose(surface.face_normals, expected)
    assert np.allclose(surface.vertex_normals, expected)
    v = surface.vertices[surface.faces]
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    flat_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert surface.area_mm2 == pytest.approx(flat_area * np.linalg.norm([-0.5, 0.25, 1.0]))


def test_faces_are_counter_clockwise_and_vertices_trace_back() -> None:
    pts = _grid(20, 10, 0.3, 0.6, jitter=0.3, seed=4)
    pts[:, 2] = np.sin(pts[:, 0])
    shuffled = pts[np.random.default_rng(1).permutation(len(pts))]
    surface = delaunay_surface(shuffled)
    assert np.array_equal(surface.vertices, shuffled[surface.point_index])
    v = surface.vertices[surface.faces]
    area2 = (v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1]) - (
        v[:, 1, 1] - v[:, 0, 1]) * (v[:, 2, 0] - v[:, 0, 0])
    assert (area2 > 0).all()
    assert (surface.face_normals[:, 2] > 0).all() and (surface.vertex_normals[:, 2] > 0).all()
    assert surface.faces.dtype == np.int64 and surface.faces.max() < surface.n_vertices


def test_estimated_steps_match_given_steps() -> None:
    """Profiles 1 mm apart, 0.25 mm along each: the estimate keeps the same triangles."""
    pts = _grid(60, 25, 0.25, 1.0, jitter=0.1, seed=2)
    keep = ~((np.abs(pts[:, 0] - 7.0) < 2.0) & (np.abs(pts[:, 1] - 12.0) < 2.5))
    given = delaunay_surface(pts[keep], step_x_mm=0.25, step_y_mm=1.0)
    estimated = delaunay_surface(pts[keep])
    assert estimated.max_edge_mm == pytest.approx(3.0, rel=0.1)
    assert estimated.n_faces == pytest.approx(given.n_faces, rel=0.01)
    assert holes(estimated, (0.0, 15.0), (0.0, 24.0), 0.25) == 1


def test_3d_edge_check_opens_a_steep_wall() -> None:
    pts = _grid(40, 20, 0.5, 0.5)
    pts[:, 2] = np.where(pts[:, 0] < 10.0, 0.0, 20.0)  # a 20 mm step between two columns
    flat_check = delaunay_surface(pts, step_x_mm=0.5, step_y_mm=0.5)
    space_check = delaunay_surface(pts, step_x_mm=0.5, step_y_mm=0.5, edge_check="3d")
    walls = np.abs(flat_check.face_normals[:, 2]) < 0.5
    assert walls.sum() == 2 * 19  # one strip of wall triangles
    assert space_check.n_faces == flat_check.n_faces - walls.sum()
    assert holes(space_check, (0.0, 19.5), (0.0, 9.5), 0.1) == 0  # the gap is open at the border
    assert coverage(space_check, (0.0, 19.5), (0.0, 9.5), 0.1) < 1.0


def test_max_edge_override() -> None:
    pts = _grid(10, 10, 1.0, 1.0)
    assert delaunay_surface(pts, max_edge_mm=0.9).is_empty
    assert delaunay_surface(pts, max_edge_mm=1.5).n_faces == 2 * 9 * 9


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((0, 3)),
        np.array([[0.0, 0.0, 0.0]]),
        np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
        np.column_stack([np.arange(50.0), 2.0 * np.arange(50.0), np.zeros(50)]),  # one line
        np.tile([[1.0, 2.0, 3.0]], (10, 1)),  # one point, repeated
        np.full((5, 3), np.nan),
    ],
    ids=["none", "one", "two", "collinear", "repeated", "nan"],
)
def test_degenerate_input_gives_an_empty_surface(points: np.ndarray) -> None:
    surface = delaunay_surface(points)
    assert surface.is_empty and surface.n_vertices == 0
    assert surface.vertices.shape == (0, 3) and surface.faces.shape == (0, 3)
    assert coverage(surface, (0.0, 1.0), (0.0, 1.0), 0.1) == 0.0
    assert holes(surface, (0.0, 1.0), (0.0, 1.0), 0.1) == 0


def test_nan_rows_are_ignored() -> None:
    pts = _grid(10, 10, 1.0, 1.0)
    with_nan = np.vstack([pts, np.full((3, 3), np.nan)])
    surface = delaunay_surface(with_nan)
    assert surface.n_faces == 2 * 9 * 9 and surface.point_index.max() < len(pts)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\), got \(4, 2\)"):
        delaunay_surface(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="edge_check must be '2d' or '3d'"):
        delaunay_surface(_grid(3, 3, 1, 1), edge_check="xy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="cell_mm must be positive"):
        coverage(Surface.empty(), (0.0, 1.0), (0.0, 1.0), 0.0)
    with pytest.raises(ValueError, match="the rectangle is empty"):
        coverage(Surface.empty(), (1.0, 1.0), (0.0, 1.0), 0.1)
