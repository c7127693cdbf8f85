"""The turntable step of a calibration: the manifest's turntable views -> the axis.

The views with ``turntable_deg`` whose board was found and kept by the intrinsics fit
give their board poses (solvePnP with the fitted camera); :func:`.axis.circle_fit`
starts :func:`.axis.joint_axis`, and :func:`.axis.turntable_frame` places the frame
(x along the laser line on the plate, origin at the plate's top).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.calibrate.axis import AxisFit, Poses, circle_fit, joint_axis, turntable_frame
from stripescan.calibrate.manifest import MIN_TURNTABLE_VIEWS, CalibrationError, Manifest
from stripescan.geometry.chessboard import board_points_mm, board_pose
from stripescan.geometry.turntable import Turntable

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TurntableViewFit:
    """One turntable view's residuals under the axis fit.

    Attributes:
        view: its index in the manifest.
        image: its board image's name.
        turntable_deg: the plate's angle.
        placement: the board's placement on the plate.
        rms_px: RMS reprojection error of its corners by the axis model, px.
        rms_mm: RMS distance of its corners by the axis model from those by its own
            pose, mm.
    """

    view: int
    image: str
    turntable_deg: float
    placement: str
    rms_px: float
    rms_mm: float


@dataclass(frozen=True)
class TurntableResult:
    """The measured turntable.

    Attributes:
        turntable: the turntable frame in the camera frame (geometry.turntable).
        board_origin_height_mm: the manifest's height of the board origin above the plate.
        placements: per placement, (name, R_tb (3, 3), t_tb (3,) mm): the board's pose
            on the plate at 0 deg, turntable frame.
        views: the turntable views the fit used, with their residuals.
        circle: the circle fit (the joint fit's start), camera frame: (axis (3,),
            its point at the plate's top (3,) mm, RMS residual px, RMS mm).
        rms_px, rms_mm: the joint fit's RMS residuals over its views.
        span_deg: the used views' angle span.
    """

    turntable: Turntable
    board_origin_height_mm: float
    placements: tuple[tuple[str, FloatArray, FloatArray], ...]
    views: tuple[TurntableViewFit, ...]
    circle: tuple[FloatArray, FloatArray, float, float]
    rms_px: float
    rms_mm: float
    span_deg: float

    @property
    def axis_camera(self) -> FloatArray:
        """(3,) unit axis direction (up), camera frame."""
        return self.turntable.R[:, 2]

    def to_dict(self) -> dict[str, Any]:
        """calibration.json's ``turntable`` block."""
        axis, point, c_px, c_mm = self.circle
        return {
            **self.turntable.to_dict(),
            "method": "joint least squares",
            "board_origin_height_mm": self.board_origin_height_mm,
            "rms_px": self.rms_px, "rms_mm": self.rms_mm, "span_deg": self.span_deg,
            "view_count": len(self.views),
            "circle_fit": {"axis_camera": [float(v) for v in axis],
                           "origin_camera_mm": [float(v) for v in point],
                           "rms_px": c_px, "rms_mm": c_mm},
            "board_on_plate": [{"placement": name, "R_turntable_board": R.tolist(),
                                "t_turntable_board_mm": t.tolist()}
                               for name, R, t in self.placements],
            "per_view": [{"view": v.view, "image": v.image, "turntable_deg": v.turntable_deg,
                          "placement": v.placement, "rms_px": v.rms_px, "rms_mm": v.rms_mm}
                         for v in self.views],
        }


def turntable_poses(m: Manifest, corners: list[FloatArray | None], K: FloatArray,
                    dist: FloatArray, used: list[bool]) -> tuple[Poses, list[int], list[str]]:
    """The poses of the turntable views with a board found and used: (poses, their
    view indices, the placement names by group index).

    Raises:
        CalibrationError: fewer than three such views.
    """
    p = m.pattern
    obj = board_points_mm(p.columns, p.rows, p.square_mm)
    views = [i for i in m.turntable_views if corners[i] is not None and used[i]]
    if len(views) < MIN_TURNTABLE_VIEWS:
        raise CalibrationError(
            f"{len(views)} turntable views with a chessboard found and used; the axis needs "
            f"at least {MIN_TURNTABLE_VIEWS}")
    names = sorted({m.views[i].placement for i in views})
    Rs, ts, found = [], [], []
    for i in views:
        corner = corners[i]
        assert corner is not None
        rvec, tvec = board_pose(obj, corner, K, dist)
        Rs.append(cv2.Rodrigues(rvec)[0])
        ts.append(np.asarray(tvec, dtype=np.float64).ravel())
        found.append(corner.reshape(-1, 2))
    angles = np.array([m.views[i].turntable_deg for i in views], dtype=np.float64)
    group = np.array([names.index(m.views[i].placement) for i in views], dtype=np.int64)
    return (Poses(R=np.array(Rs), t=np.array(ts), angles_deg=angles, group=group, obj=obj,
                  corners_px=np.array(found, dtype=np.float64), K=K,
                  dist=np.asarray(dist, dtype=np.float64).ravel()), views, names)


def _circle_summary(circle: AxisFit, height_mm: float,
                    laser_plane_c: tuple[FloatArray, float] | None) -> tuple[
                        FloatArray, FloatArray, float, float]:
    table, _ = turntable_frame(circle, board_origin_height_mm=height_mm,
                               laser_plane_c=laser_plane_c)
    return table.R[:, 2], table.t, circle.rms_px, circle.rms_mm


def fit_turntable(m: Manifest, corners: list[FloatArray | None], K: FloatArray,
                  dist: FloatArray, used: list[bool],
                  laser_plane_c: tuple[FloatArray, float] | None) -> TurntableResult:
    """The turntable's axis and frame from the manifest's turntable views.

    Args:
        used: per manifest view, the intrinsics fit kept its board.
        laser_plane_c: the fitted laser plane (normal, d_mm), camera frame, or None.

    Raises:
        CalibrationError: too few usable views, or a laser plane across the axis.
    """
    assert m.turntable is not None
    poses, views, names = turntable_poses(m, corners, K, dist, used)
    height = m.turntable.board_origin_height_mm
    span = float(np.ptp(poses.angles_deg))
    try:
        circle = circle_fit(poses)
        joint = joint_axis(poses, (circle.direction_c, circle.point_c))
        table, plates = turntable_frame(joint, board_origin_height_mm=height,
                                        laser_plane_c=laser_plane_c)
        summary = _circle_summary(circle, height, laser_plane_c)
    except ValueError as exc:
        raise CalibrationError(f"turntable axis: {exc}") from None
    fits = tuple(TurntableViewFit(view=i, image=m.views[i].name,
                                  turntable_deg=float(poses.angles_deg[k]),
                                  placement=m.views[i].placement,
                                  rms_px=float(joint.view_rms_px[k]),
                                  rms_mm=float(joint.view_rms_mm[k]))
                 for k, i in enumerate(views))
    return TurntableResult(
        turntable=table, board_origin_height_mm=height,
        placements=tuple((names[g], R, t) for g, (R, t) in enumerate(plates)), views=fits,
        circle=summary, rms_px=joint.rms_px, rms_mm=joint.rms_mm, span_deg=span)
