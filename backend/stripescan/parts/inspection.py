"""The inspection sample part's height field: a groove, a gap with flush, a hole and a
slope on a plate (docs/parts.md, docs/measure.md).

Its features lie along the part's u (across the laser line) and run along v (the
scan); the whole part can be placed moved by (``shift_x_mm``, ``shift_y_mm``) and turned
by ``rotate_deg`` about its centre (0, 35 mm), to test the anchoring of measurement
tools. Every wall is sloped, so the simulated laser and camera see all of it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

CENTRE_Y_MM = 35.0
"""The part turns about (0, CENTRE_Y_MM) of its own frame."""


def inspection_block(x: Array, y: Array, *, base_mm: float = 5.0,
                     groove_u_mm: float = -30.0, groove_width_mm: float = 8.0,
                     groove_depth_mm: float = 2.0, groove_wall_deg: float = 45.0,
                     gap_u_mm: float = -12.0, gap_mm: float = 2.0, gap_floor_mm: float = 4.0,
                     gap_wall_deg: float = 60.0, flush_mm: float = 0.4,
                     pad_end_u_mm: float = 12.0, hole_u_mm: float = 0.0,
                     hole_v_mm: float = 35.0, hole_diameter_mm: float = 10.0,
                     hole_depth_mm: float = 2.0, hole_wall_deg: float = 45.0,
                     slope_u_mm: float = 14.0, slope_run_mm: float = 20.0,
                     slope_deg: float = 8.0, shift_x_mm: float = 0.0, shift_y_mm: float = 0.0,
                     rotate_deg: float = 0.0) -> Array:
    """The top surface z (mm) at part-frame (x, y).

    Across u, from low to high: the plate at ``base_mm``; a groove of top width
    ``groove_width_mm`` (between its corners), ``groove_depth_mm`` deep, flat-bottomed,
    walls at ``groove_wall_deg`` from the horizontal, centred on ``groove_u_mm``; at
    ``gap_u_mm`` (the left corner) a gap of ``gap_mm`` to a pad ``flush_mm`` higher
    than the plate, its floor at ``gap_floor_mm``, walls at ``gap_wall_deg``; the pad
    ends at ``pad_end_u_mm`` (a small step down) and holds a conical hole (top
    diameter ``hole_diameter_mm``, ``hole_depth_mm`` deep, walls at ``hole_wall_deg``,
    centre (``hole_u_mm``, ``hole_v_mm``)); from ``slope_u_mm`` the plate rises at
    ``slope_deg`` for ``slope_run_mm``, then stays flat.
    """
    th = np.radians(rotate_deg)
    dx = np.asarray(x, np.float64) - shift_x_mm
    dy = np.asarray(y, np.float64) - shift_y_mm - CENTRE_Y_MM
    u = np.cos(th) * dx + np.sin(th) * dy
    v = -np.sin(th) * dx + np.cos(th) * dy + CENTRE_Y_MM
    z = np.full(np.broadcast(u, v).shape, base_mm)
    # the groove: max(bottom, left wall, right wall) inside its corners
    tg = np.tan(np.radians(groove_wall_deg))
    gl, gr = groove_u_mm - groove_width_mm / 2, groove_u_mm + groove_width_mm / 2
    groove = np.maximum.reduce([np.full_like(u, base_mm - groove_depth_mm),
                                base_mm - (u - gl) * tg, base_mm - (gr - u) * tg])
    z = np.where((u > gl) & (u < gr), groove, z)
    # the gap and the pad
    tw = np.tan(np.radians(gap_wall_deg))
    pl, pr = gap_u_mm, gap_u_mm + gap_mm
    top = base_mm + flush_mm
    gap = np.maximum.reduce([np.full_like(u, gap_floor_mm), base_mm - (u - pl) * tw,
                             top - (pr - u) * tw])
    z = np.where((u > pl) & (u < pr), gap, z)
    z = np.where((u >= pr) & (u <= pad_end_u_mm), top, z)
    # the hole in the pad
    r = np.hypot(u - hole_u_mm, v - hole_v_mm)
    th_h = np.tan(np.radians(hole_wall_deg))
    hole = np.maximum(top - hole_depth_mm, top - (hole_diameter_mm / 2 - r) * th_h)
    z = np.where(r < hole_diameter_mm / 2, hole, z)
    # the slope
    rise = np.clip(u - slope_u_mm, 0.0, slope_run_mm) * np.tan(np.radians(slope_deg))
    return np.where(u > pad_end_u_mm, z + rise, z)
