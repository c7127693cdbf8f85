"""Signed distances to a mesh against a brute-force search and a cube's exact distances."""

from __future__ import annotations

import numpy as np
import trimesh

from stripescan.parts.meshdistance import MeshDistance, closest_on_triangles


def _brute(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Unsigned distance to the nearest of every triangle."""
    out = np.empty(len(points))
    for i, p in enumerate(points):
        rep = np.repeat(p[None], len(tri), axis=0)
        q = closest_on_triangles(rep, tri[:, 0], tri[:, 1], tri[:, 2])
        out[i] = np.sqrt(np.min(np.sum((rep - q) ** 2, axis=1)))
    return out


def test_signed_distance_equals_a_brute_force_search_on_a_sphere_mesh() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    tri = mesh.vertices[mesh.faces]
    rng = np.random.default_rng(3)
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    offsets = rng.uniform(-0.5, 0.5, 400)
    pts = d * (20.0 + offsets)[:, None]
    got = MeshDistance(tri).signed(pts)
    np.testing.assert_allclose(np.abs(got), _brute(pts, tri), atol=1e-9)
    # the polyhedron lies within 0.02 mm inside the sphere of radius 20 (subdivision 4)
    far = np.abs(offsets) > 0.05
    assert np.all(np.sign(got[far]) == np.sign(offsets[far]))


def test_a_cube_gives_its_exact_distances_inside_outside_and_by_its_edges() -> None:
    mesh = trimesh.creation.box(extents=(10.0, 10.0, 10.0))
    md = MeshDistance(mesh.vertices[mesh.faces])
    pts = np.array([[0, 0, 6.0], [0, 0, 4.0], [6, 6, 0], [6, 6, 6], [0, -5.25, 1.0],
                    [np.nan, 0, 0]])
    want = [1.0, -1.0, np.sqrt(2.0), np.sqrt(3.0), 0.25, np.nan]
    np.testing.assert_allclose(md.signed(pts), want, atol=1e-12)
