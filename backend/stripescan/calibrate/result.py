"""A measured calibration and its calibration.json file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan import atomic
from stripescan.calibrate.turntablefit import TurntableResult
from stripescan.geometry.calibration import Calibration

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ViewReport:
    """What one view of the manifest gave.

    Attributes:
        image: the board image's name in the manifest.
        rms_px: RMS reprojection error of its corners, px (None: board not found).
        used: the intrinsics fit used it.
        reason: why it was not used ("" when used).
        laser_points: board points of its laser line the plane used (None: no laser
            image; 0: its line dropped).
        stripe: "horizontal" or "vertical" (how the stripe ran), or None.
        laser_reason: why its laser line was dropped from the plane ("" when used).
        width_limit_px: the stripe-width limit (theta_w) of its centres, px, or None.
        turntable_deg: the plate's angle of a turntable view, or None.
        axis_rms_px, axis_rms_mm: a turntable view's residuals under the axis fit (px:
            reprojection; mm: its corners by the axis model against its own pose), or
            None (not a turntable view, or not used by the fit).
    """

    image: str
    rms_px: float | None
    used: bool
    reason: str = ""
    laser_points: int | None = None
    stripe: str | None = None
    laser_reason: str = ""
    width_limit_px: float | None = None
    turntable_deg: float | None = None
    axis_rms_px: float | None = None
    axis_rms_mm: float | None = None

    @property
    def laser_used(self) -> bool | None:
        """The laser plane used its line (None: no laser image)."""
        return None if self.laser_points is None else not self.laser_reason

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"image": self.image, "rms_px": self.rms_px, "used": self.used,
                               "reason": self.reason}
        if self.laser_points is not None:
            out["laser_points"] = self.laser_points
            out["stripe"] = self.stripe
            out["laser_used"] = self.laser_used
            out["laser_reason"] = self.laser_reason
            out["width_limit_px"] = self.width_limit_px
        if self.turntable_deg is not None:
            out["turntable_deg"] = self.turntable_deg
            out["axis_rms_px"] = self.axis_rms_px
            out["axis_rms_mm"] = self.axis_rms_mm
        return out


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration measured from a manifest's images.

    Attributes:
        calibration: the sensor calibration, None for a camera-only manifest.
        K: (3, 3) camera matrix; dist: (5,) OpenCV distortion.
        size_wh: image (width, height), px.
        std_intrinsics: (4,) standard deviations of fx, fy, cx, cy, px.
        rms_px: RMS reprojection error over the used views' corners, px.
        views: one :class:`ViewReport` per manifest view, in order.
        laser_plane_camera: (normal (3,), d_mm) in the camera frame, or None.
        plane_sigma_mm: RMS distance of the laser points from the plane, mm.
        laser_points: (N, 3) camera-frame laser points the plane used, mm.
        scan_dir_camera: (3,) scan direction in the camera frame, or None.
        stage_top: "reference view", "first laser view" or "turntable" (a rotary
            calibration: the sensor frame is the turntable frame); None: camera only.
        manifest: the manifest's file name.
        created: ISO 8601 date and time (UTC) of the calibration.
        corners_px: per manifest view, (columns x rows, 2) pixel (col, row) corners
            of its board (None: not found); not in :meth:`to_dict`.
        stripes_px: laser view index -> (N, 2) pixel (col, row) stripe centres on its
            board; not in :meth:`to_dict`.
    """

    calibration: Calibration | None
    K: FloatArray
    dist: FloatArray
    size_wh: tuple[int, int]
    std_intrinsics: FloatArray
    rms_px: float
    views: tuple[ViewReport, ...]
    laser_plane_camera: tuple[FloatArray, float] | None
    plane_sigma_mm: float | None
    laser_points: FloatArray = field(repr=False)
    scan_dir_camera: FloatArray | None
    stage_top: str | None
    manifest: str
    created: str
    corners_px: tuple[FloatArray | None, ...] = field(default=(), repr=False)
    stripes_px: dict[int, FloatArray] = field(default_factory=dict, repr=False)
    turntable: TurntableResult | None = None

    @property
    def views_used(self) -> int:
        return sum(v.used for v in self.views)

    def to_dict(self) -> dict[str, Any]:
        """The calibration.json dict: :meth:`Calibration.to_dict`'s fields and the rest."""
        out: dict[str, Any] = (self.calibration.to_dict() if self.calibration is not None
                               else {"format": "stripescan-calibration/1"})
        fx, fy, cx, cy = (float(self.K[0, 0]), float(self.K[1, 1]), float(self.K[0, 2]),
                          float(self.K[1, 2]))
        dist = [float(v) for v in self.dist]
        out["camera"] = {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": self.size_wh[0],
                         "height": self.size_wh[1], "dist": dist, "dist_coeffs": dist}
        plane = self.laser_plane_camera
        out["laser_plane_camera"] = (None if plane is None else
                                     {"normal": [float(v) for v in plane[0]],
                                      "d_mm": float(plane[1])})
        out["scan_dir_camera"] = (None if self.scan_dir_camera is None
                                  else [float(v) for v in self.scan_dir_camera])
        out["stage_top"] = self.stage_top
        out["rms_px"] = self.rms_px
        out["per_view"] = [v.to_dict() for v in self.views]
        out["plane_sigma_mm"] = self.plane_sigma_mm
        out["laser_point_count"] = int(self.laser_points.shape[0])
        out["views_used"] = self.views_used
        out["uncertainties"] = {f"{k}_std_px": float(v) for k, v in
                                zip(("fx", "fy", "cx", "cy"), self.std_intrinsics, strict=True)}
        out["created"] = self.created
        out["manifest"] = self.manifest
        if self.turntable is not None:
            out["turntable"] = self.turntable.to_dict()
        return out


def write_calibration(result: CalibrationResult, path: str | Path) -> None:
    """Write ``result.to_dict()`` as JSON, atomically (a temporary file renamed over it)."""
    path = Path(path)
    atomic.write_json(path, result.to_dict())
