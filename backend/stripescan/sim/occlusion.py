"""Shadow and occlusion of the laser profile (render steps 2 and 3).

Pure functions over the in-plane profile's samples, used by
:mod:`stripescan.sim.render`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part

Array = npt.NDArray[np.float64]


def laser_lit(x: Array, z: Array, apex: Array) -> npt.NDArray[np.bool_]:
    """Samples of the in-plane profile that the fan's apex sees (no shadow).

    ``x`` ascends. Walking outward from the apex on each side, a sample is lit
    when its angle from the apex's downward axis is not smaller than that of any
    sample before it: an earlier, larger angle means a surface in between.
    """
    lit = np.zeros(x.shape, dtype=bool)
    finite = np.isfinite(z)
    dz = np.where(finite, apex[2] - z, 1.0)
    right = np.nonzero(x >= apex[0])[0]
    left = np.nonzero(x < apex[0])[0][::-1]
    for idx in (right, left):
        if idx.size == 0:
            continue
        ang = np.where(finite[idx], np.arctan2(np.abs(x[idx] - apex[0]), dz[idx]), -np.inf)
        lit[idx] = finite[idx] & (ang >= np.maximum.accumulate(ang) - 1e-12)
    return lit


def camera_visible(part: Part, calibration: Calibration, P_s: Array,
                   stage_mm: float) -> npt.NDArray[np.bool_]:
    """Samples whose ray to the camera centre stays above the part (no self-block).

    Args:
        part: the part (its height field).
        calibration: gives the camera centre ``t``, sensor frame, mm.
        P_s: (N, 3) sample points, sensor frame, mm.
        stage_mm: stage position, mm.
    """
    C = calibration.t
    z_top = part.z_max_mm + 0.05
    dz = C[2] - P_s[:, 2]
    t_top = np.clip((z_top - P_s[:, 2]) / dz, 0.0, 1.0)
    # Geometric spacing: dense next to the point, where grazing rays decide.
    frac = np.geomspace(0.004, 1.0, 24)
    t = frac[:, None] * t_top[None, :]
    ray = P_s[None, :, :] + t[..., None] * (C - P_s)[None, :, :]
    h = part.height(ray[..., 0], ray[..., 1] + stage_mm)
    blocked = np.any(np.nan_to_num(h, nan=-np.inf) > ray[..., 2] + 1e-3, axis=0)
    return ~blocked
