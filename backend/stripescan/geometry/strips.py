"""The final surface of a scan in linear time: a zipper between consecutive profiles.

A scan's points come as profiles, one per valid frame, in scan order. Instead of a
Delaunay triangulation of the whole cloud (Qhull: seconds for half a million
points), :func:`profile_surface` stitches each profile to the next one: the points
of the two are merged by x and every point closes one triangle with the last point
of the other profile before it (the classic zipper of contour stitching). A pair of
profiles gives ``n_a + n_b - 2`` candidate triangles, so the work grows with the
points, and a triangle depends on its two profiles only. The edge rule is the
Delaunay surface's (:func:`~stripescan.geometry.surface.delaunay_surface`): a
triangle with an edge longer than ``max_edge_factor * max(step_x, step_y)`` is
dropped, so holes within a profile and gaps of missing profiles stay open.

:func:`final_surface` picks this or the whole-cloud Delaunay (for comparison).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from stripescan.geometry.surface import (
    EdgeCheck,
    FloatArray,
    IndexArray,
    Surface,
    delaunay_surface,
    surface_from_triangles,
)

SurfaceMethod = Literal["strips", "delaunay"]


def profile_surface(
    points: npt.ArrayLike,
    profile_index: npt.ArrayLike,
    *,
    step_y_mm: float | None = None,
    step_x_mm: float | None = None,
    max_edge_factor: float = 3.0,
    max_edge_mm: float | None = None,
    edge_check: EdgeCheck = "2d",
    on_progress: Callable[[float], None] | None = None,
) -> Surface:
    """Triangulate a scan profile by profile, holes and gaps left open.

    Profiles are taken in the order of their index (the frame number); each one is
    joined to the next by a zipper over x. A step that is not given is estimated: x
    as the median spacing of neighbouring points of a profile, y as the median
    distance between the mean y of consecutive profiles.

    Args:
        points: (N, 3) points, part frame, mm; rows with NaN are ignored.
        profile_index: (N,) integer profile (frame) of each point.
        step_y_mm: the nominal spacing of the profiles (the stage step), mm.
        step_x_mm: the sampling step along a profile, mm.
        max_edge_factor: the edge limit in sampling steps.
        max_edge_mm: the edge limit itself, mm; overrides the steps and the factor.
        edge_check: measure edges in the scan plane ("2d") or in space ("3d").
        on_progress: called with the fraction of the candidate triangles examined.

    Returns:
        The kept triangles; ``point_index`` indexes ``points``. Fewer than two
        profiles give an empty surface.
    """
    pts, prof = _checked(points, profile_index, max_edge_factor, edge_check)
    finite = np.flatnonzero(np.isfinite(pts).all(axis=1))
    order = finite[_grouped_order(prof[finite], pts[finite, 0])]
    if len(order) < 3:
        return Surface.empty()
    xyz = pts[order]
    starts = np.flatnonzero(np.r_[True, prof[order][1:] != prof[order][:-1]])
    if len(starts) < 2:
        return Surface.empty()
    if max_edge_mm is None:
        sx = _step_x(xyz, starts) if step_x_mm is None else float(step_x_mm)
        sy = _step_y(xyz, starts) if step_y_mm is None else float(step_y_mm)
        max_edge_mm = max_edge_factor * max(sx, sy)
    if not max_edge_mm > 0:
        raise ValueError(f"the edge limit must be positive, got {max_edge_mm} mm")
    triangles = zipper_triangles(xyz[:, 0], starts)
    surface = surface_from_triangles(xyz, triangles, max_edge_mm=float(max_edge_mm),
                                     edge_check=edge_check, on_progress=on_progress)
    return replace(surface, point_index=order[surface.point_index].astype(np.int64))


def final_surface(
    points: npt.ArrayLike,
    profile_index: npt.ArrayLike,
    *,
    step_y_mm: float | None = None,
    method: SurfaceMethod = "strips",
    step_x_mm: float | None = None,
    max_edge_factor: float = 3.0,
    edge_check: EdgeCheck = "2d",
    on_progress: Callable[[float], None] | None = None,
) -> Surface:
    """A scan's final surface: by profiles (linear time) or one Delaunay of all points.

    Args:
        points: (N, 3) points, part frame, mm.
        profile_index: (N,) integer profile (frame) of each point.
        step_y_mm: the nominal spacing of the profiles, mm (None: estimated).
        method: "strips" (:func:`profile_surface`) or "delaunay"
            (:func:`~stripescan.geometry.surface.delaunay_surface`, the whole cloud).
        step_x_mm: the sampling step along a profile, mm (None: estimated).
        max_edge_factor: the edge limit in sampling steps.
        edge_check: measure edges in the scan plane ("2d") or in space ("3d").
        on_progress: "strips" only: called with the fraction of the candidate triangles
            examined (0..1), a few times.

    Returns:
        The surface, with the same edge rule either way.
    """
    if method == "strips":
        return profile_surface(points, profile_index, step_y_mm=step_y_mm, step_x_mm=step_x_mm,
                               max_edge_factor=max_edge_factor, edge_check=edge_check,
                               on_progress=on_progress)
    if method == "delaunay":
        _checked(points, profile_index, max_edge_factor, edge_check)
        return delaunay_surface(points, step_x_mm=step_x_mm, step_y_mm=step_y_mm,
                                max_edge_factor=max_edge_factor, edge_check=edge_check)
    raise ValueError(f"method must be 'strips' or 'delaunay', got {method!r}")


def zipper_triangles(x_mm: FloatArray, starts: IndexArray) -> IndexArray:
    """Candidate triangles between each profile and the next, by a zipper over x.

    Walking the points of profiles j and j + 1 merged by x (on equal x the point of
    profile j first), every point but the first of its profile closes a triangle
    with its predecessor and with the last point of the other profile before it (the
    other profile's first point, while none came yet).

    Args:
        x_mm: (N,) x of the points, grouped by profile (in scan order) and sorted by
            x within each profile, mm.
        starts: (P,) index of each profile's first point in ``x_mm``, increasing.

    Returns:
        (T, 3) int64 point indices, ``T = sum(n_j + n_{j+1} - 2)`` over consecutive
        profiles j, j + 1; orientation is not fixed.
    """
    n = len(x_mm)
    rank = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, n]))
    # One increasing key per side of each pair: pair index * span + x.
    x0 = float(x_mm.min())
    span = float(x_mm.max()) - x0 + 1.0
    key = rank * span + (x_mm - x0)
    lower = slice(0, int(starts[-1]))  # profiles 0..P-2: pair j's first profile
    upper = slice(int(starts[1]), n)  # profiles 1..P-1: pair j's second profile
    key_lo, key_up = key[lower], key[upper] - span
    first = np.zeros(n, dtype=bool)
    first[starts] = True
    # A lower point: the last upper point strictly before it, else the pair's first.
    i = np.flatnonzero(~first[lower])
    other_up = np.maximum(np.searchsorted(key_up, key_lo[i], side="left") - 1,
                          starts[rank[i] + 1] - starts[1]) + starts[1]
    # An upper point: the last lower point at or before it, else the pair's first.
    u = np.flatnonzero(~first[upper]) + starts[1]
    other_lo = np.maximum(np.searchsorted(key_lo, key_up[u - starts[1]], side="right") - 1,
                          starts[rank[u] - 1])
    return np.concatenate([np.stack([i - 1, i, other_up], axis=1),
                           np.stack([u - 1, u, other_lo], axis=1)]).astype(np.int64)


def _grouped_order(group: npt.NDArray[np.int64], x_mm: FloatArray) -> IndexArray:
    """Indices that sort by group, then by x (stable): one key, so input that is
    sorted already, or a few sorted runs of it, sorts in linear time."""
    if not len(group):
        return np.zeros(0, dtype=np.int64)
    x0 = float(x_mm.min())
    span = float(x_mm.max()) - x0 + 1.0
    key = (group - group.min()).astype(np.float64) * span + (x_mm - x0)
    return np.argsort(key, kind="stable").astype(np.int64)


def _checked(
    points: npt.ArrayLike, profile_index: npt.ArrayLike, max_edge_factor: float,
    edge_check: str,
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    prof = np.asarray(profile_index)
    if prof.shape != (pts.shape[0],) or (prof.size and not np.issubdtype(prof.dtype, np.integer)):
        raise ValueError(f"profile_index must be ({pts.shape[0]},) integers, got {prof.shape} "
                         f"{prof.dtype}")
    if max_edge_factor <= 0:
        raise ValueError(f"max_edge_factor must be positive, got {max_edge_factor}")
    if edge_check not in ("2d", "3d"):
        raise ValueError(f"edge_check must be '2d' or '3d', got {edge_check!r}")
    return pts, prof.astype(np.int64)


def _step_x(xyz: FloatArray, starts: IndexArray) -> float:
    """Median spacing of neighbouring points along the profiles, mm."""
    dx = np.diff(xyz[:, 0])
    same = np.ones(len(dx), dtype=bool)
    same[starts[1:] - 1] = False
    dx = dx[same & (dx > 0)]
    return float(np.median(dx)) if dx.size else _step_y(xyz, starts)


def _step_y(xyz: FloatArray, starts: IndexArray) -> float:
    """Median distance between the mean y of consecutive profiles, mm."""
    counts = np.diff(np.r_[starts, len(xyz)])
    mean_y = np.add.reduceat(xyz[:, 1], starts) / counts
    dy = np.abs(np.diff(mean_y))
    dy = dy[dy > 0]
    return float(np.median(dy)) if dy.size else _step_x_only(xyz, starts)


def _step_x_only(xyz: FloatArray, starts: IndexArray) -> float:
    dx = np.diff(xyz[:, 0])
    dx = dx[dx > 0]
    return float(np.median(dx)) if dx.size else 1.0
