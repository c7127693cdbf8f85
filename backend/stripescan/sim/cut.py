"""The laser plane's cut through a part: the one interface between a part's geometry
and the image formation of :mod:`stripescan.sim.render` (steps 1-5 ask it for the
profile's points, normals, shadow and occlusion, and where the speckle field lies).
A height field's cut is :func:`height_cut`; a turntable part's is in
:mod:`stripescan.sim.turntable_render`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part
from stripescan.sim.occlusion import camera_visible, laser_lit

Array = npt.NDArray[np.float64]


FieldUV = Callable[[Array], tuple[Array, Array]]
"""(..., 3) sensor-frame surface points -> (u, v) their coordinates in the part's
speckle field, mm (a height field's part x, y; a turntable part's unrolled surface)."""


@dataclass(frozen=True)
class Cut:
    """The laser plane's cut through the part at one stage position: all that steps 1-8
    need from the part's geometry (a height field's, :func:`height_cut`; a turntable
    part's, :mod:`stripescan.sim.turntable_render`).

    Attributes:
        along_mm: (M,) samples of the line's parameter (ascending image column), mm.
        point_at: (K,) line parameters -> (K, 3) the surface point there in the laser
            plane, sensor frame, mm (NaN where the line misses the part).
        normal_at: (K, 3) surface points, sensor frame -> (K, 3) unit outward normals.
        lit: (M, 3) the samples' points (NaN off the part) -> (M,) bool, lit by the
            fan's apex (in-plane shadow, step 2).
        seen: (N, 3) lit points -> (N,) bool, their ray to the camera centre is clear
            (step 3).
        field_uv: where the part's speckle field is sampled (:data:`FieldUV`).
    """

    along_mm: Array
    point_at: Callable[[Array], Array]
    normal_at: Callable[[Array], Array]
    lit: Callable[[Array], npt.NDArray[np.bool_]]
    seen: Callable[[Array], npt.NDArray[np.bool_]]
    field_uv: FieldUV


def height_cut(part: Part, cal: Calibration, along_mm: Array, stage_mm: float,
               apex: Array) -> Cut:
    """The cut of a height field part at stage position ``stage_mm``: the line runs
    along sensor x (samples ``along_mm``), the laser crosses the part at part
    y = ``stage_mm``; ``apex`` (3,) the fan's apex, sensor frame, mm."""

    def point_at(x: Array) -> Array:
        return np.stack([x, np.zeros_like(x), part.height(x, np.full_like(x, stage_mm))], -1)

    def field_uv(points_s: Array) -> tuple[Array, Array]:
        p = cal.sensor_to_part(points_s, stage_mm)
        return p[..., 0], p[..., 1]

    return Cut(
        along_mm=along_mm, point_at=point_at,
        normal_at=lambda P: part.normal(P[:, 0], np.full(len(P), stage_mm)),
        lit=lambda P: laser_lit(P[:, 0], P[:, 2], apex),
        seen=lambda P: camera_visible(part, cal, P, stage_mm), field_uv=field_uv)
