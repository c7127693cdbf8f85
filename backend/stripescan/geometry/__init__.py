"""Geometry: calibration, triangulation, surfaces, meshes and PLY files (paper sec. 2, 6.3)."""

from stripescan.geometry.calibration import Calibration, look_at_rotation
from stripescan.geometry.mesh import (
    cluster_mesh,
    grid_mesh,
    live_grid_mm,
    ring_strip,
    strip_surface,
)
from stripescan.geometry.ply import (
    PlyPointAppender,
    read_ply_mesh,
    read_ply_points,
    write_ply_mesh,
    write_ply_points,
)
from stripescan.geometry.sensorprofile import DEFAULT_PROFILE, SensorProfile
from stripescan.geometry.strips import SurfaceMethod, final_surface, profile_surface
from stripescan.geometry.surface import (
    Surface,
    coverage,
    coverage_grid,
    delaunay_surface,
    holes,
)
from stripescan.geometry.triangulate import triangulate, triangulate_sensor

__all__ = [
    "DEFAULT_PROFILE",
    "SensorProfile",
    "Calibration",
    "PlyPointAppender",
    "Surface",
    "SurfaceMethod",
    "cluster_mesh",
    "coverage",
    "coverage_grid",
    "delaunay_surface",
    "final_surface",
    "grid_mesh",
    "holes",
    "live_grid_mm",
    "look_at_rotation",
    "profile_surface",
    "read_ply_mesh",
    "read_ply_points",
    "ring_strip",
    "strip_surface",
    "triangulate",
    "triangulate_sensor",
    "write_ply_mesh",
    "write_ply_points",
]
