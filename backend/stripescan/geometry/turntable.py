"""Turntable geometry: a rotary stage, the turntable frame, and the surface of one turn.

Frames (``T_target_source`` maps source coordinates to target):

- camera frame ``c``: as in :mod:`stripescan.geometry.calibration`.
- turntable frame ``t``: fixed to the scanner (it does not turn), origin on the
  rotation axis at the plate's top, z along the axis pointing up from the plate, mm.
  FabScanPi's calibration gives it as ``platform_rotation`` R and
  ``platform_translation`` t: ``X_c = R X_t + t``, so ``X_t = R^T (X_c - t)``.
- object frame: the frame turning with the plate. A point seen at ``X_t`` while the
  stage is at ``angle_deg`` a is the object point ``Rz(a) X_t`` (FabScanPi's sense of
  rotation: ``x' = x cos a - y sin a``, ``y' = x sin a + y cos a``).

A rotary run's :class:`~stripescan.geometry.calibration.Calibration` has
``motion="rotary"``: its sensor frame is the turntable frame, its stage position the
angle in degrees, and its part frame the object frame (:func:`turntable_calibration`).

:func:`turn_surface` meshes the profiles of one turn with the zipper of
:mod:`stripescan.geometry.strips`, closed from the last profile to the first;
:func:`turn_coverage` says which share of its (angle x height) cells hold points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration
from stripescan.geometry.strips import zipper_triangles
from stripescan.geometry.surface import FloatArray, IndexArray, Surface

__all__ = ["Turntable", "object_to_turntable", "reoriented_camera", "turn_coverage",
           "turn_surface", "turntable_calibration", "turntable_to_object"]


def _rz(angle_deg: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = np.deg2rad(np.asarray(angle_deg, dtype=np.float64))
    return np.cos(a), np.sin(a)


def turntable_to_object(points_t: npt.ArrayLike, angle_deg: npt.ArrayLike) -> FloatArray:
    """Turntable-frame points seen at a stage angle, in the object frame: ``Rz(a) X_t``.

    Args:
        points_t: (N, 3) points, turntable frame, mm.
        angle_deg: the stage angle, degrees: a scalar, or (N,) one per point.

    Returns:
        (N, 3) float64 points, object frame, mm.
    """
    p = np.asarray(points_t, dtype=np.float64)
    c, s = _rz(angle_deg)
    if c.ndim and c.shape != p.shape[:1]:
        raise ValueError(f"angle_deg must be a scalar or have shape ({p.shape[0]},), "
                         f"got {c.shape}")
    x, y = p[..., 0], p[..., 1]
    return np.stack([x * c - y * s, x * s + y * c, p[..., 2]], axis=-1)


def object_to_turntable(points_o: npt.ArrayLike, angle_deg: npt.ArrayLike) -> FloatArray:
    """The inverse of :func:`turntable_to_object`: ``Rz(-a) X_o``."""
    return turntable_to_object(points_o, -np.asarray(angle_deg, dtype=np.float64))


@dataclass(frozen=True)
class Turntable:
    """Where the turntable lies in the camera frame.

    Attributes:
        R_camera_turntable: (3, 3) the turntable's axes in the camera frame
            (FabScanPi's ``platform_rotation``); its third column is the rotation axis.
        t_camera_turntable_mm: (3,) the turntable frame's origin in the camera frame, mm
            (FabScanPi's ``platform_translation``).
    """

    R_camera_turntable: tuple[tuple[float, float, float], ...]
    t_camera_turntable_mm: tuple[float, float, float]

    @property
    def R(self) -> FloatArray:
        """(3, 3) rotation turntable -> camera."""
        return np.asarray(self.R_camera_turntable, dtype=np.float64)

    @property
    def t(self) -> FloatArray:
        """(3,) turntable origin in the camera frame, mm."""
        return np.asarray(self.t_camera_turntable_mm, dtype=np.float64)

    def camera_to_turntable(self, points_c: npt.ArrayLike) -> FloatArray:
        """(N, 3) camera-frame points to the turntable frame: ``R^T (X_c - t)``."""
        return (np.asarray(points_c, dtype=np.float64) - self.t) @ self.R

    def turntable_to_camera(self, points_t: npt.ArrayLike) -> FloatArray:
        """(N, 3) turntable-frame points to the camera frame: ``R X_t + t``."""
        return np.asarray(points_t, dtype=np.float64) @ self.R.T + self.t

    def to_dict(self) -> dict[str, object]:
        return {"R_camera_turntable": [list(r) for r in self.R_camera_turntable],
                "t_camera_turntable_mm": list(self.t_camera_turntable_mm),
                "axis_camera": [float(v) for v in self.R[:, 2]]}


def reoriented_camera(
    fx: float, fy: float, cx: float, cy: float, dist: npt.ArrayLike,
    A: npt.ArrayLike, b: npt.ArrayLike,
) -> tuple[tuple[float, float, float, float], tuple[float, ...], FloatArray]:
    """The pinhole camera of an image turned or mirrored by a multiple of 90 degrees.

    The calibration's pixels ``(u, v)`` (column, row) and the kept image's pixels
    ``(col, row)`` are related by ``(u, v) = A (col, row) + b``, ``A`` a signed 2 x 2
    permutation. In the camera frame ``c' = M c``, ``M = diag(A^T, 1)``, the kept image
    is an ordinary pinhole image: focal lengths ``|A^T diag(fx, fy) A|``, principal
    point ``A^T ((cx, cy) - b)``; the radial terms stay, the tangential ones turn with
    the image (``(p2, p1)`` transforms like a point: ``A^T (p2, p1)``).

    Args:
        fx, fy, cx, cy: the calibration's camera matrix, px.
        dist: OpenCV (k1, k2, p1, p2[, k3, ...]).
        A: (2, 2) signed permutation; b: (2,) offset, px.

    Returns:
        ((fx', fy', cx', cy'), dist', M): the kept image's camera, its distortion, and
        the (3, 3) matrix M taking camera-frame vectors to the new camera frame.
    """
    A = np.asarray(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if A.shape != (2, 2) or not np.allclose(np.abs(A).sum(axis=0), 1) or not np.allclose(
            np.abs(A).sum(axis=1), 1) or not np.all(np.isin(A, (-1.0, 0.0, 1.0))):
        raise ValueError(f"A must be a signed 2 x 2 permutation, got {A.tolist()}")
    f = np.abs(A.T @ np.diag([fx, fy]) @ A).diagonal()
    c = A.T @ (np.array([cx, cy]) - b)
    d = [float(v) for v in np.asarray(dist, dtype=np.float64).ravel()]
    if len(d) >= 4:
        p2, p1 = A.T @ np.array([d[3], d[2]])
        d[2], d[3] = float(p1), float(p2)
    M = np.eye(3)
    M[:2, :2] = A.T
    return (float(f[0]), float(f[1]), float(c[0]), float(c[1])), tuple(d), M


def turntable_calibration(
    camera: tuple[float, float, float, float], dist: tuple[float, ...], *,
    width: int, height: int, laser_normal_c: npt.ArrayLike, laser_d_mm: float,
    turntable: Turntable, M: npt.ArrayLike | None = None,
) -> Calibration:
    """A rotary :class:`Calibration` whose sensor frame is the turntable frame.

    Args:
        camera: (fx, fy, cx, cy) of the image the pipeline reads, px.
        dist: its OpenCV distortion coefficients.
        width, height: that image's size, px.
        laser_normal_c: (3,) unit normal of the laser plane in the calibration's camera
            frame (points ``X_c`` with ``n . X_c = laser_d_mm``).
        laser_d_mm: the plane's distance, mm.
        turntable: the turntable in the calibration's camera frame.
        M: (3, 3) calibration camera frame -> the image's camera frame
            (:func:`reoriented_camera`); None: the same frame.

    Returns:
        The calibration: ``pixel_to_laser_plane`` gives turntable-frame points, and
        its part frame at a stage angle is the object frame (module doc).
    """
    M = np.eye(3) if M is None else np.asarray(M, dtype=np.float64)
    n_c = np.asarray(laser_normal_c, dtype=np.float64)
    norm = float(np.linalg.norm(n_c))
    if not norm > 0:
        raise ValueError("the laser plane's normal is zero")
    n_c, d = n_c / norm, float(laser_d_mm) / norm
    R, t = turntable.R, turntable.t
    # X_t = R^T (X_c - t), X_c = M^T X_c': camera' -> turntable is R^T M^T, the camera
    # centre (X_c = 0) lies at -R^T t; the plane n . (R X_t + t) = d in turntable terms.
    R_tc = R.T @ M.T
    normal_t = R.T @ n_c
    fx, fy, cx, cy = camera
    return Calibration(
        fx=fx, fy=fy, cx=cx, cy=cy, width=int(width), height=int(height),
        R_sensor_camera=tuple(_vec(row) for row in R_tc),
        t_sensor_camera=_vec(-R.T @ t), laser_normal_s=_vec(normal_t),
        laser_d_mm=float(d - n_c @ t), scan_dir_s=(0.0, 0.0, 1.0),
        dist_coeffs=tuple(float(v) for v in dist), motion="rotary")


def _vec(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def turn_surface(
    points: npt.ArrayLike, profile_index: npt.ArrayLike, along: npt.ArrayLike, *,
    profiles_per_turn: int, max_edge_factor: float = 3.0, max_edge_mm: float | None = None,
) -> Surface:
    """The surface of one turn: a zipper between consecutive angular profiles, closed.

    Each profile (the points of one frame) is ordered by ``along`` (its position along
    the laser line: the image column of each centre) and zipped to the next profile
    (:func:`~stripescan.geometry.strips.zipper_triangles`); the last profile of the
    turn is zipped to the first. Only profiles of consecutive frames are joined (frame
    ``profiles_per_turn - 1`` to frame 0 closes the turn): a frame without points is a
    gap, and no triangle crosses it. A triangle is kept when each edge is at most
    ``max_edge_mm`` long in space (default ``max_edge_factor`` times the larger of the
    median spacing along a profile and the median spacing between profiles), so holes
    within a profile stay open too.

    Faces are oriented consistently over the turn, their normals pointing away from
    the axis on the whole (the sign is chosen so that the area-weighted radial
    component of the face normals is positive).

    Args:
        points: (N, 3) points, object frame, mm; rows with NaN are ignored.
        profile_index: (N,) integer frame of each point, 0 .. profiles_per_turn - 1.
        along: (N,) the point's position along its profile (image column), any unit.
        profiles_per_turn: frames in one full turn.
        max_edge_factor: the edge limit in sampling steps.
        max_edge_mm: the edge limit itself, mm; overrides the factor.

    Returns:
        The kept triangles; ``point_index`` indexes ``points``; ``max_edge_mm`` the
        limit used. Fewer than two joinable profiles give an empty surface.
    """
    pts, prof, key = _turn_inputs(points, profile_index, along, profiles_per_turn)
    finite = np.flatnonzero(np.isfinite(pts).all(axis=1) & np.isfinite(key))
    order = finite[np.lexsort((key[finite], prof[finite]))]
    if order.size < 3:
        return Surface.empty()
    starts = np.flatnonzero(np.r_[True, prof[order][1:] != prof[order][:-1]])
    if starts.size < 2:
        return Surface.empty()
    # The turn closed: the first profile once more after the last.
    first = order[starts[0]:starts[1]]
    ring = np.concatenate([order, first])
    ring_starts = np.r_[starts, order.size]
    frames = np.r_[prof[order][starts], prof[first[0]] + profiles_per_turn]
    tri_local = zipper_triangles(key[ring].astype(np.float64), ring_starts)
    rank = np.repeat(np.arange(ring_starts.size), np.diff(np.r_[ring_starts, ring.size]))
    pair = rank[tri_local].min(axis=1)  # each triangle joins profiles pair, pair + 1
    joined = np.diff(frames) == 1
    tri_local = tri_local[joined[pair]]
    pair = pair[joined[pair]]
    # zipper triangles whose two corners lie on the upper profile turn the other way
    upper = (rank[tri_local] > pair[:, None]).sum(axis=1) == 2
    tri_local[upper] = tri_local[upper][:, [0, 2, 1]]
    triangles = ring[tri_local]
    if max_edge_mm is None:
        max_edge_mm = max_edge_factor * _turn_step(pts, ring, ring_starts, tri_local)
    if not max_edge_mm > 0:
        raise ValueError(f"the edge limit must be positive, got {max_edge_mm} mm")
    return _oriented_surface(pts, triangles, float(max_edge_mm))


def _turn_inputs(points: npt.ArrayLike, profile_index: npt.ArrayLike, along: npt.ArrayLike,
                 profiles_per_turn: int) -> tuple[FloatArray, IndexArray, FloatArray]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    prof = np.asarray(profile_index)
    key = np.asarray(along, dtype=np.float64)
    if prof.shape != (pts.shape[0],) or key.shape != prof.shape:
        raise ValueError(f"profile_index and along must have shape ({pts.shape[0]},), got "
                         f"{prof.shape} and {key.shape}")
    if prof.size and not np.issubdtype(prof.dtype, np.integer):
        raise ValueError(f"profile_index must be integers, got {prof.dtype}")
    if profiles_per_turn < 2:
        raise ValueError(f"profiles_per_turn must be at least 2, got {profiles_per_turn}")
    prof = prof.astype(np.int64)
    if prof.size and (prof.min() < 0 or prof.max() >= profiles_per_turn):
        raise ValueError(f"profile_index must lie in 0 .. {profiles_per_turn - 1}")
    return pts, prof, key


def _turn_step(pts: FloatArray, ring: IndexArray, starts: IndexArray,
               tri_local: IndexArray) -> float:
    """The larger of the median neighbour spacing along the profiles and the median
    length of the zipper's edges between profiles, mm."""
    xyz = pts[ring]
    along = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    same = np.ones(along.size, dtype=bool)
    same[starts[1:] - 1] = False
    along = along[same & (along > 0)]
    across = np.linalg.norm(xyz[tri_local[:, 2]] - xyz[tri_local[:, 1]], axis=1)
    steps = [float(np.median(v)) for v in (along, across) if v.size]
    return max(steps) if steps else 1.0


def _oriented_surface(pts: FloatArray, triangles: IndexArray, max_edge_mm: float) -> Surface:
    """The triangles with every edge at most ``max_edge_mm`` (in space) and an area,
    turned so that their normals point away from the axis on the whole."""
    a, b, c = (pts[triangles[:, k]] for k in range(3))
    longest = np.maximum(np.maximum(np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1)),
                         np.linalg.norm(c - b, axis=1))
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    keep = (longest <= max_edge_mm) & (area2 > 1e-12 * max_edge_mm**2)
    triangles, cross, area2 = triangles[keep], cross[keep], area2[keep]
    if not triangles.shape[0]:
        return Surface.empty(max_edge_mm)
    centroid = pts[triangles].mean(axis=1)
    radial = centroid[:, :2] / np.maximum(np.linalg.norm(centroid[:, :2], axis=1), 1e-12)[:, None]
    if float(np.sum(cross[:, 0] * radial[:, 0] + cross[:, 1] * radial[:, 1])) < 0:
        triangles, cross = triangles[:, [0, 2, 1]], -cross
    used = np.unique(triangles)
    remap = np.full(pts.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    faces = remap[triangles]
    face_normals = cross / area2[:, None]
    summed = np.zeros((used.size, 3))
    for k in range(3):
        np.add.at(summed, faces[:, k], cross)
    vertex_normals = summed / np.maximum(np.linalg.norm(summed, axis=1), 1e-300)[:, None]
    return Surface(vertices=pts[used], faces=faces, vertex_normals=vertex_normals,
                   face_normals=face_normals, point_index=used.astype(np.int64),
                   max_edge_mm=max_edge_mm)


TURN_HEIGHT_BIN_MM = 1.0
"""Height of a turn's coverage cell, mm (:func:`turn_coverage`)."""


def turn_coverage(points: npt.ArrayLike, profile_index: npt.ArrayLike, profiles_per_turn: int,
                  *, height_bin_mm: float = TURN_HEIGHT_BIN_MM) -> float | None:
    """The share of a turn's (angle x height) cells that hold a point, 0 to 1: the turn's
    counterpart of the linear scans' :func:`~stripescan.geometry.surface.coverage`.

    The cells: one angle bin per profile of the turn (``profile_index`` mod
    ``profiles_per_turn``, the frames' angles) by height bins of ``height_bin_mm`` over
    the points' z range (object frame, z along the axis). A sector the turn did not see
    (frames without points) leaves its share of the cells empty.

    Returns:
        The share, or None for no point.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if pts.shape[0] == 0:
        return None
    if profiles_per_turn < 1 or not height_bin_mm > 0:
        raise ValueError(f"need profiles_per_turn >= 1 and height_bin_mm > 0, got "
                         f"{profiles_per_turn}, {height_bin_mm}")
    angle = np.asarray(profile_index, dtype=np.int64).reshape(-1) % profiles_per_turn
    z = pts[:, 2]
    heights = max(1, int(np.ceil((z.max() - z.min()) / height_bin_mm)))
    row = np.minimum(((z - z.min()) / height_bin_mm).astype(np.int64), heights - 1)
    filled = np.zeros((profiles_per_turn, heights), dtype=bool)
    filled[angle, row] = True
    return float(filled.mean())
