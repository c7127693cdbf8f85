"""A simulated turntable calibration set: a chessboard standing on the plate.

:func:`render_turntable_set` writes what a person calibrating a FabScanPi- or
Ciclop-like scanner captures, through the simulated turntable's camera
(``sim.turntable``: the camera on its side at 30 deg from the laser, the laser plane
``y_t = 0`` through the axis) and the board physics of :mod:`stripescan.sim.board`
(lamp, paper, laser stripe, speckle, sensor noise, 8 bits):

- board-only views held in front of the camera for the intrinsics
  (``sim.target.board_view_pose``);
- the turntable views: the board standing upright on the plate (its sheet's lower
  edge on the plate, so its origin, the first inner corner, lies
  ``rows * square + margin`` above it) at ``poses`` plate angles over ``span_deg``;
  beyond 100 deg of span the board is turned on the plate halfway (two placements),
  so the camera sees its face within 45 deg or so at every angle. Each turntable view
  has its laser pair (on, off): the laser line runs down the standing board.

The laser on a standing board is rendered by :func:`stripescan.sim.render.lit_stripe`
in a frame ``L`` where the board is a height field: ``x_L = z_t``, ``y_L = -y_t`` (the
laser plane stays ``y_L = 0``), ``z_L = x_t`` (toward the laser), its origin
``(-100, 0, 0)`` in the turntable frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan.calibrate.axis import rz
from stripescan.geometry.calibration import Calibration
from stripescan.sim import board as bd
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics, Scene
from stripescan.sim.rig import line_samples
from stripescan.sim.sensor import SensorModel
from stripescan.sim.speckle import part_seed, rig_speckle
from stripescan.sim.target import (
    BOARD_WHITE_DN,
    LAMP_W_M2,
    LASER_PEAK_DN,
    board_view_pose,
    check_board_view,
    laser_exposure_ms,
)
from stripescan.sim.turntable import TurntableGeometry, make_turntable_calibration

Array = npt.NDArray[np.float64]

M_TL = np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
"""(3, 3) the L frame's axes in the turntable frame (module doc)."""
O_TL = np.array([-100.0, 0.0, 0.0])
"""The L frame's origin in the turntable frame, mm (behind every board)."""
PLACEMENTS = (("A", 0.0, 4.0, 0.0), ("B", -8.0, 10.0, -6.0))
"""The board's placements on the plate: (name, its face's turn from the camera at the
placement's middle angle (deg), the face's distance in front of the axis (mm), the
pattern's shift sideways (mm)): the second differs from the first, so its corners
trace other circles."""
TWO_PLACEMENTS_DEG = 100.0
"""Beyond this span the board is turned on the plate halfway through the angles."""


@dataclass(frozen=True)
class TurntableRig:
    """The simulated turntable's models and its true (rotary) calibration."""

    sensor: SensorModel
    optics: Optics
    geometry: TurntableGeometry
    calibration: Calibration

    @classmethod
    def default(cls) -> TurntableRig:
        sensor, optics, geometry = SensorModel(), Optics(), TurntableGeometry()
        return cls(sensor, optics, geometry, make_turntable_calibration(sensor, optics, geometry))

    def laser_frame(self) -> tuple[Calibration, LaserModel]:
        """The calibration and the laser in the L frame (module doc)."""
        cal = self.calibration
        apex = M_TL.T @ (np.asarray(self.geometry.laser_apex_t) - O_TL)
        focus = float(self.geometry.laser_distance_mm)
        R = M_TL.T @ cal.R
        t = M_TL.T @ (cal.t - O_TL)
        cal_l = Calibration(fx=cal.fx, fy=cal.fy, cx=cal.cx, cy=cal.cy, width=cal.width,
                            height=cal.height,
                            R_sensor_camera=tuple((float(r[0]), float(r[1]), float(r[2]))
                                                  for r in R),
                            t_sensor_camera=(float(t[0]), float(t[1]), float(t[2])),
                            laser_normal_s=(0.0, 1.0, 0.0), laser_d_mm=0.0)
        laser = LaserModel(position_s=(float(apex[0]), float(apex[1]), float(apex[2])),
                           focus_mm=focus)
        return cal_l, laser

    def scene(self, part: Any) -> Scene:
        """The lamp-only scene (``part`` None) or the laser on a board part, L frame."""
        cal_l, laser = self.laser_frame()
        speckle = None if part is None else rig_speckle(
            part.material.speckle_contrast, wavelength_nm=laser.wavelength_nm,
            f_number=self.optics.f_number, focal_mm=self.optics.focal_mm,
            standoff_mm=self.geometry.standoff_mm, view_deg=self.geometry.camera_azimuth_deg,
            seed=part_seed(part.name, 0))
        return Scene(part, cal_l, laser, self.sensor, self.optics, line_samples(cal_l), speckle)


def board_origin_height_mm(board: bd.Chessboard) -> float:
    """Height above the plate of a standing board's origin (its sheet's edge on the
    plate), mm."""
    return board.rows * board.square_mm + board.margin_mm


def plate_pose(board: bd.Chessboard, face_deg: float, *, offset_mm: float = 4.0,
               side_mm: float = 0.0) -> tuple[Array, Array]:
    """The board standing on the plate at 0 deg, its face toward azimuth ``face_deg``
    (object frame), ``offset_mm`` in front of the axis, its pattern ``side_mm`` to the
    side: (R_ob (3, 3), t_ob (3,) mm), board -> object frame."""
    phi = np.radians(face_deg)
    f = np.array([np.cos(phi), np.sin(phi), 0.0])
    y_b = np.array([0.0, 0.0, -1.0])
    R = np.column_stack([np.cross(y_b, -f), y_b, -f])
    middle = np.array([(board.columns - 1) / 2.0, (board.rows - 1) / 2.0, 0.0]) * board.square_mm
    centre = offset_mm * f + side_mm * R[:, 0] + np.array(
        [0.0, 0.0, board_origin_height_mm(board) - middle[1]])
    return R, centre - R @ middle


def turntable_poses(rig: TurntableRig, board: bd.Chessboard, poses: int, span_deg: float
                    ) -> list[tuple[float, str, Array, Array]]:
    """(angle_deg, placement, R_ob, t_ob) of each turntable view, checked in view.

    Raises:
        ValueError: a count or span out of range, or a view the camera would miss.
    """
    if not 3 <= poses <= 60 or not 30.0 <= span_deg <= 360.0:
        raise ValueError(f"need 3..60 poses over 30..360 deg, got {poses} over {span_deg:g}")
    angles = np.linspace(0.0, span_deg, poses)
    halves = 2 if span_deg > TWO_PLACEMENTS_DEG else 1
    out = []
    camera_deg = rig.geometry.camera_azimuth_deg
    for h, chunk in enumerate(np.array_split(angles, halves)):
        placement, turn_deg, offset_mm, side_mm = PLACEMENTS[h]
        R_ob, t_ob = plate_pose(board, camera_deg + float(np.mean(chunk)) + turn_deg,
                                offset_mm=offset_mm, side_mm=side_mm)
        for a in chunk:
            Rz = rz(-float(a))
            check_board_view(rig.calibration, board, Rz @ R_ob, Rz @ t_ob,
                             f"turntable view at {a:g} deg")
            out.append((float(a), placement, R_ob, t_ob))
    return out


def _png(path: Path, image: npt.NDArray[np.uint8]) -> None:
    import cv2

    if not cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
        raise OSError(f"{path}: cannot write")


def board_only_poses(rig: TurntableRig, board: bd.Chessboard, count: int) -> list[int]:
    """The first ``count`` of ``sim.target``'s board-only poses that the turntable's
    camera sees whole and that stay above the plate's height."""
    good = []
    for k in range(16):
        try:
            check_board_view(rig.calibration, board, *board_view_pose(rig.calibration, board, k),
                             f"board_{k:02d}.png")
        except ValueError:
            continue
        good.append(k)
    if count > len(good):
        raise ValueError(f"board_views must be at most {len(good)}, got {count}")
    return good[:count]


def _board_only(out: Path, rig: TurntableRig, board: bd.Chessboard, count: int,
                exposure_ms: float, rng: np.random.Generator) -> list[dict[str, Any]]:
    scene = rig.scene(None)
    cal_l = scene.calibration
    views = []
    for k in board_only_poses(rig, board, count):
        name = f"board_{k:02d}.png"
        R_tb, t_tb = board_view_pose(rig.calibration, board, k)
        albedo = bd.albedo_image(cal_l, board, M_TL.T @ R_tb, M_TL.T @ (t_tb - O_TL))
        lamp = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2,
                                    exposure_ms=exposure_ms)
        _png(out / name, bd.expose(rig.sensor, lamp, None, exposure_ms=exposure_ms, rng=rng))
        views.append({"board": name})
    return views


def _turntable_views(out: Path, rig: TurntableRig, board: bd.Chessboard,
                     poses: list[tuple[float, str, Array, Array]], board_ms: float,
                     rng: np.random.Generator) -> tuple[list[dict[str, Any]], float]:
    views: list[dict[str, Any]] = []
    laser_ms = 0.0
    for k, (angle, placement, R_ob, t_ob) in enumerate(poses):
        Rz = rz(-angle)
        R_lb, t_lb = M_TL.T @ Rz @ R_ob, M_TL.T @ (Rz @ t_ob - O_TL)
        scene = rig.scene(bd.board_part(board, R_lb, t_lb))
        if k == 0:
            laser_ms = laser_exposure_ms(scene, stage_mm=0.0, peak_dn=LASER_PEAK_DN)
        albedo = bd.albedo_image(scene.calibration, board, R_lb, t_lb)
        names = [f"turn_{k:02d}_{kind}.png" for kind in ("board", "on", "off")]
        lamp = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2,
                                    exposure_ms=board_ms)
        _png(out / names[0], bd.expose(rig.sensor, lamp, None, exposure_ms=board_ms, rng=rng))
        lamp = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2,
                                    exposure_ms=laser_ms)
        stripe = bd.stripe_on_board(scene, albedo, exposure_ms=laser_ms, stage_mm=0.0)
        if stripe.columns.size < 100:
            raise ValueError(f"{names[1]}: the laser line shows in {stripe.columns.size} "
                             "columns only")
        _png(out / names[1], bd.expose(rig.sensor, lamp, stripe, exposure_ms=laser_ms, rng=rng))
        _png(out / names[2], bd.expose(rig.sensor, lamp, None, exposure_ms=laser_ms, rng=rng))
        views.append({"board": names[0], "laser": names[1], "laser_off": names[2],
                      "turntable_deg": angle, "placement": placement})
    return views, laser_ms


def render_turntable_set(out_dir: Path, *, seed: int = 0, poses: int = 12,
                         span_deg: float = 180.0, board_views: int = 12,
                         distortion: str = "radial") -> Path:
    """Write a simulated turntable calibration set: PNGs, manifest.json, truth.json.

    Args:
        out_dir: folder to write into (created).
        seed: noise seed; the same seed writes identical files.
        poses: turntable views (plate angles evenly over ``span_deg``, from 0).
        span_deg: the plate angles' span, deg.
        board_views: board-only views for the intrinsics (at most 13).
        distortion: the manifest's lens model ("radial": the simulated lens has none,
            and a 12 mm lens's tangential terms trade with the principal point).

    Returns:
        The manifest's path. truth.json holds the true rotary ``calibration``, the
        turntable (``Turntable.to_dict``) and each view's board-on-plate pose.

    Raises:
        ValueError: counts out of range, or a pose the camera or the laser would miss.
    """
    rig, board = TurntableRig.default(), bd.Chessboard()
    if board_views < 0:
        raise ValueError(f"board_views must be >= 0, got {board_views}")
    board_only_poses(rig, board, board_views)
    plate = turntable_poses(rig, board, poses, span_deg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    board_ms = bd.exposure_for_white_ms(rig.scene(None), board, irradiance_w_m2=LAMP_W_M2,
                                        white_dn=BOARD_WHITE_DN)
    views = _board_only(out, rig, board, board_views, board_ms, rng)
    turn, laser_ms = _turntable_views(out, rig, board, plate, board_ms, rng)
    height = board_origin_height_mm(board)
    manifest = {"pattern": {"columns": board.columns, "rows": board.rows,
                            "square_mm": board.square_mm, "board_thickness_mm": board.thickness_mm,
                            "board_margin_mm": board.margin_mm},
                "laser_channel": "gray", "turntable": {"board_origin_height_mm": height},
                "distortion": distortion,
                "views": views + turn}
    cal = rig.calibration
    truth = {"calibration": cal.to_dict(), "seed": seed,
             "turntable": {"R_camera_turntable": cal.R.T.tolist(),
                           "t_camera_turntable_mm": (-cal.R.T @ cal.t).tolist()},
             "board_origin_height_mm": height, "exposure_board_ms": board_ms,
             "exposure_laser_ms": laser_ms,
             "views": [{"turntable_deg": a, "placement": p, "R_ob": R.tolist(),
                        "t_ob_mm": t.tolist()} for a, p, R, t in plate]}
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    path = out / "manifest.json"
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return path
