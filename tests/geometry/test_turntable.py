"""Turntable geometry against closed forms: a synthetic off-axis cylinder seen through a
distorted camera comes back on the cylinder, and the closed zipper of a turn."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stripescan.geometry import Calibration, triangulate
from stripescan.geometry.turntable import (
    Turntable,
    object_to_turntable,
    reoriented_camera,
    turn_surface,
    turntable_calibration,
    turntable_to_object,
)

# FabScanPi's calibration of a real scanner (tests/data/real_turntable).
K = np.array([[1319.597, 0.0, 625.54], [0.0, 1322.35, 808.36], [0.0, 0.0, 1.0]])
DIST = np.array([0.145, 0.154, -0.006, 0.009, -1.15])
R = np.array([[0.0, 0.9999798704209543, -0.0063449785572158215],
              [0.024104996893862654, -0.006343134911691879, -0.9996893086175519],
              [-0.9997094323475931, -0.00015294568841331253, -0.024104511670422282]])
T = np.array([-5.430927137402857, 43.62788603762748, 135.60691021341583])
N_C = np.array([0.7881946354869301, -0.025908523675560024, 0.6148804477218134])
D_MM = 77.47936416348523
W_DEC, H_DEC = 1232, 1640  # the decoded (portrait) image

CENTRE = np.array([8.0, -5.0])  # the cylinder's axis in the object frame, mm
RADIUS = 20.0


def _table() -> Turntable:
    return Turntable(R_camera_turntable=tuple(tuple(r) for r in R),
                     t_camera_turntable_mm=tuple(T))  # type: ignore[arg-type]


def _seen(angle_deg: float, z: np.ndarray) -> np.ndarray:
    """Turntable-frame points where the laser plane meets the off-axis cylinder turned by
    angle_deg (the root nearer the camera), at heights z."""
    n_t = R.T @ N_C
    d_t = D_MM - N_C @ T
    u = np.cross(n_t, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    # a point of the plane at height z: p0 = w * n_xy direction + z e_z
    n_xy = n_t[:2] / np.linalg.norm(n_t[:2])
    w = (d_t - n_t[2] * z) / np.linalg.norm(n_t[:2])
    p0 = np.c_[w * n_xy[0], w * n_xy[1], z]
    # the object turned by a (FabScanPi: x' = x cos a - y sin a, y' = x sin a + y cos a)
    # puts the object's axis at Rz(-a) CENTRE in the turntable frame
    ca, sa = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    c = np.array([CENTRE[0] * ca + CENTRE[1] * sa, -CENTRE[0] * sa + CENTRE[1] * ca])
    q = p0[:, :2] - c
    b = q @ u[:2]
    disc = b**2 - (q * q).sum(axis=1) + RADIUS**2
    camera = -R.T @ T
    roots = [(-b + sgn * np.sqrt(disc)) for sgn in (-1.0, 1.0)]
    pts = [p0 + r[:, None] * u for r in roots]
    near = np.linalg.norm(pts[0] - camera, axis=1) < np.linalg.norm(pts[1] - camera, axis=1)
    return np.where(near[:, None], pts[0], pts[1])


def _project(points_t: np.ndarray) -> np.ndarray:
    """(N, 2) decoded-image pixels (u, v) of turntable points, with the distortion."""
    X_c = _table().turntable_to_camera(points_t)
    uv, _ = cv2.projectPoints(X_c.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, DIST)
    return uv.reshape(-1, 2)


def test_rotation_sense_is_fabscanpi_s() -> None:
    p = np.array([[10.0, 0.0, 5.0]])
    assert np.allclose(turntable_to_object(p, 90.0), [[0.0, 10.0, 5.0]])
    assert np.allclose(object_to_turntable(turntable_to_object(p, 37.0), 37.0), p)


@pytest.mark.parametrize("angle_deg", [0.0, 50.0, 130.0, 275.0])
def test_off_axis_cylinder_comes_back_on_the_cylinder(angle_deg: float) -> None:
    z = np.linspace(2.0, 60.0, 40)
    seen = _seen(angle_deg, z)
    uv = _project(seen)
    # the kept image: the decoded one turned 90 degrees counter-clockwise
    A = np.array([[0.0, -1.0], [1.0, 0.0]])
    b = np.array([W_DEC - 1.0, 0.0])
    cam, dist, M = reoriented_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], DIST, A, b)
    cal = turntable_calibration(cam, dist, width=H_DEC, height=W_DEC, laser_normal_c=N_C,
                                laser_d_mm=D_MM, turntable=_table(), M=M)
    col_row = (uv - b) @ A  # A^T ((u, v) - b), row vectors
    assert 0 < col_row[:, 0].min() and col_row[:, 0].max() < H_DEC
    assert 0 < col_row[:, 1].min() and col_row[:, 1].max() < W_DEC
    pts = triangulate(col_row[:, 0], col_row[:, 1], cal, angle_deg)
    radius = np.hypot(pts[:, 0] - CENTRE[0], pts[:, 1] - CENTRE[1])
    assert np.max(np.abs(radius - RADIUS)) < 1e-4
    assert np.allclose(pts[:, 2], z, atol=1e-4)
    # and the turntable-frame points themselves (sensor frame of the calibration)
    assert np.allclose(cal.pixel_to_laser_plane(col_row[:, 1], col_row[:, 0]), seen, atol=1e-4)


def test_without_the_tangential_turn_the_points_miss() -> None:
    """The reoriented distortion matters: keeping (p1, p2) as they were misplaces points."""
    z = np.linspace(2.0, 60.0, 40)
    uv = _project(_seen(0.0, z))
    A = np.array([[0.0, -1.0], [1.0, 0.0]])
    b = np.array([W_DEC - 1.0, 0.0])
    cam, _, M = reoriented_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], DIST, A, b)
    cal = turntable_calibration(cam, tuple(DIST), width=H_DEC, height=W_DEC,
                                laser_normal_c=N_C, laser_d_mm=D_MM, turntable=_table(), M=M)
    col_row = (uv - b) @ A
    pts = triangulate(col_row[:, 0], col_row[:, 1], cal, 0.0)
    radius = np.hypot(pts[:, 0] - CENTRE[0], pts[:, 1] - CENTRE[1])
    assert np.max(np.abs(radius - RADIUS)) > 1e-2


def test_rotary_calibration_round_trips_and_linear_files_stay() -> None:
    cal = turntable_calibration((1000.0, 1000.0, 600.0, 400.0), (0.0,) * 5, width=1200,
                                height=800, laser_normal_c=N_C, laser_d_mm=D_MM,
                                turntable=_table())
    back = Calibration.from_dict(cal.to_dict())
    assert back == cal and back.motion == "rotary"
    linear = Calibration.from_dict({**cal.to_dict(), "motion": "linear"})
    assert "motion" not in linear.to_dict()
    x = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(linear.sensor_to_part(x, 2.0), x + 2.0 * linear.scan_dir)


def _tube(n_profiles: int, n_points: int, radius: float = 10.0) -> tuple[np.ndarray, ...]:
    """Vertical profiles of a cylinder of ``radius`` at equal angles: points, frame, along."""
    angles = np.repeat(np.arange(n_profiles) * 360.0 / n_profiles, n_points)
    z = np.tile(np.linspace(0.0, 10.0, n_points), n_profiles)
    a = np.deg2rad(angles)
    pts = np.c_[radius * np.cos(a), radius * np.sin(a), z]
    frame = np.repeat(np.arange(n_profiles), n_points)
    along = np.tile(np.arange(n_points), n_profiles).astype(float)
    return pts, frame, along


def _edges(faces: np.ndarray) -> dict[tuple[int, int], int]:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    keys, counts = np.unique(e, axis=0, return_counts=True)
    return {(int(a), int(b)): int(c) for (a, b), c in zip(keys, counts, strict=True)}


def test_turn_surface_is_a_closed_tube_with_outward_normals() -> None:
    n_prof, n_pts = 36, 21
    pts, frame, along = _tube(n_prof, n_pts)
    s = turn_surface(pts, frame, along, profiles_per_turn=n_prof)
    assert s.n_faces == n_prof * (2 * n_pts - 2)  # every pair, the last to the first too
    edges = _edges(s.faces)
    boundary = [e for e, c in edges.items() if c == 1]
    assert all(c in (1, 2) for c in edges.values())
    z = s.vertices[:, 2]
    # only the bottom and top rings are open
    assert len(boundary) == 2 * n_prof
    assert all(z[a] == z[b] and z[a] in (0.0, 10.0) for a, b in boundary)
    centroid = s.vertices[s.faces].mean(axis=1)
    assert np.all((s.face_normals[:, :2] * centroid[:, :2]).sum(axis=1) > 0)
    # the input order does not matter
    order = np.random.default_rng(1).permutation(len(pts))
    s2 = turn_surface(pts[order], frame[order], along[order], profiles_per_turn=n_prof)
    assert s2.n_faces == s.n_faces


def test_no_triangle_across_a_missing_profile_or_a_hole() -> None:
    n_prof, n_pts = 36, 21
    pts, frame, along = _tube(n_prof, n_pts)
    keep = (frame != 7) & ~((frame == 20) & (along >= 4) & (along <= 16))
    s = turn_surface(pts[keep], frame[keep], along[keep], profiles_per_turn=n_prof)
    frames_of = frame[keep][s.point_index]
    f = frames_of[s.faces]
    spans = {tuple(sorted(set(row))) for row in f.tolist()}
    assert all(len(sp) == 2 for sp in spans)
    assert (6, 8) not in spans and (0, 35) in spans
    # no edge longer than the limit: the 7 mm hole in profile 20 is not bridged
    assert s.max_edge_mm < 7.0
    v = s.vertices[s.faces]
    longest = np.max(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2))
    assert longest <= s.max_edge_mm
    hole = (frames_of == 20) & (along[keep][s.point_index] == 3)
    nxt = (frames_of == 20) & (along[keep][s.point_index] == 17)
    a, b = np.flatnonzero(hole)[0], np.flatnonzero(nxt)[0]
    assert not any({a, b} <= set(row) for row in s.faces.tolist())
