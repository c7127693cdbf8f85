"""Geometry: calibration, triangulation, the Delaunay surface and PLY export (paper sec. 2, 6.3)."""

from stripescan.geometry.calibration import Calibration, look_at_rotation
from stripescan.geometry.ply import write_ply_mesh, write_ply_points
from stripescan.geometry.surface import (
    Surface,
    coverage,
    coverage_grid,
    delaunay_surface,
    holes,
)
from stripescan.geometry.triangulate import triangulate, triangulate_sensor

__all__ = [
    "Calibration",
    "Surface",
    "coverage",
    "coverage_grid",
    "delaunay_surface",
    "holes",
    "look_at_rotation",
    "triangulate",
    "triangulate_sensor",
    "write_ply_mesh",
    "write_ply_points",
]
