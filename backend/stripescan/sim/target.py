"""Simulated calibration targets: a chessboard at several poses, laser on and off.

:func:`render_calibration_set` writes what a person calibrating a real sensor
would capture, through the simulated rig's own sensor, optics, laser and
geometry (``sim.rig`` defaults): board-only views (tilted up to 35 deg,
rotated, shifted) and laser views (the board fixed on the stage, flat or on a
wedge, at two stage positions each), with a calibration manifest
(docs/calibration.md's format) and the truth to check a calibration against.

Light: a lamp of :data:`LAMP_W_M2` lights the board; board images are exposed
so that white paper reads :data:`BOARD_WHITE_DN`; the laser pairs use one
shorter exposure that puts the stripe on white paper at :data:`LASER_PEAK_DN`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration
from stripescan.sim import board as bd
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics, Scene, band_electrons, lit_stripe
from stripescan.sim.rig import RigGeometry, line_samples, make_calibration
from stripescan.sim.sensor import SensorModel
from stripescan.sim.speckle import part_seed, rig_speckle

Array = npt.NDArray[np.float64]

LAMP_W_M2 = 40.0
"""Uniform irradiance of the lamp on the board, W/m^2 in band (an LED panel near the
board): bright enough that the board shows in the laser pairs too, under the stripe."""
BOARD_WHITE_DN = 180.0
LASER_PEAK_DN = 130.0
"""The stripe's own share on white paper; the lamp adds about 25 DN there."""
CORNER_MARGIN_PX = 40.0
"""Every inner corner of a view lies at least this far inside the image."""
FIELD_MARGIN_PX = 12.0
"""The outer squares (the field findChessboardCorners needs) lie this far inside."""


@dataclass(frozen=True)
class Placement:
    """How the board sits on the stage for the laser views.

    Attributes:
        name: the manifest's placement name.
        wedge_deg: tilt of the wedge under the board (0: flat on the stage top).
        hinge_deg: azimuth of the wedge's hinge in the stage plane, from x_s, deg.
        spin_deg: rotation of the board on the stage about z_s, deg.
        centre_mm: (x, y, z) of the pattern's centre in the part frame at stage 0, mm
            (z: its height above the stage top; for a flat board, the board's thickness).
    """

    name: str
    wedge_deg: float
    hinge_deg: float
    spin_deg: float
    centre_mm: tuple[float, float, float]


PLACEMENTS = (
    Placement("flat", 0.0, 0.0, 6.0, (2.0, 50.0, bd.Chessboard().thickness_mm)),
    Placement("wedge_a", 20.0, 0.0, -8.0, (-3.0, 50.0, 16.0)),
    Placement("wedge_b", 18.0, 70.0, 12.0, (4.0, 50.0, 32.0)),
    Placement("wedge_c", 24.0, -55.0, -4.0, (0.0, 50.0, 22.0)),
)
MARGIN_PLACEMENT = Placement("margin", 0.0, 0.0, 0.0, (2.0, 50.0, bd.Chessboard().thickness_mm))
"""The board flat and square to the laser line, for the view whose line lies on the
white margin beyond the outer squares (:func:`margin_pose`)."""
MAX_BOARD_VIEWS = 16
"""The generated board-only poses that all pass :func:`check_board_view`."""
STAGE_OFFSETS_MM = (-10.0, 10.0)
"""Stage positions of each placement around its centre's y: the laser crosses there."""


def axis_rotation(axis: Array, angle_deg: float) -> Array:
    """(3, 3) rotation by ``angle_deg`` about the unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    t = np.radians(angle_deg)
    return np.eye(3) + np.sin(t) * k + (1.0 - np.cos(t)) * (k @ k)


def _pattern_centre(board: bd.Chessboard) -> Array:
    return np.array([(board.columns - 1) / 2.0, (board.rows - 1) / 2.0, 0.0]) * board.square_mm


def board_view_pose(cal: Calibration, board: bd.Chessboard, k: int) -> tuple[Array, Array]:
    """Pose of board-only view ``k``: (R_sb (3, 3), t_sb (3,) mm), board -> sensor.

    Tilts of 19-35 deg about axes spread by the golden angle, in-plane rotations
    within +-20 deg, shifts of the pattern's centre, distances 235-265 mm.
    """
    phi = np.radians(k * 137.508)
    tilt = 35.0 * (0.55 + 0.45 * ((k * 0.618034 + 0.5) % 1.0))
    spin = 20.0 * np.sin(2.1 * k + 0.3)
    depth = 250.0 + 15.0 * np.cos(1.3 * k)
    centre_c = np.array([10.0 * np.cos(2.7 * k), 7.0 * np.sin(1.9 * k), depth])
    R_cb = axis_rotation(np.array([np.cos(phi), np.sin(phi), 0.0]), tilt) @ axis_rotation(
        np.array([0.0, 0.0, 1.0]), spin)
    t_cb = centre_c - R_cb @ _pattern_centre(board)
    return cal.R @ R_cb, cal.R @ t_cb + cal.t


def placement_pose(board: bd.Chessboard, placement: Placement) -> tuple[Array, Array]:
    """The board on the stage: (R_pb (3, 3), t_pb (3,) mm), board -> part frame.

    Flat, the printed face looks up (z_b = -z_s) and the board's x runs along x_s; the
    wedge then turns it about its hinge, about the pattern's centre.
    """
    R_flat = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    hinge = np.radians(placement.hinge_deg)
    R = (axis_rotation(np.array([np.cos(hinge), np.sin(hinge), 0.0]), placement.wedge_deg)
         @ axis_rotation(np.array([0.0, 0.0, 1.0]), placement.spin_deg) @ R_flat)
    return R, np.asarray(placement.centre_mm, dtype=np.float64) - R @ _pattern_centre(board)


def check_board_view(cal: Calibration, board: bd.Chessboard, R_sb: Array, t_sb: Array,
                     name: str) -> None:
    """Refuse a pose whose board the camera would not fully see (ValueError, one line)."""
    R_cb, t_cb = cal.R.T @ R_sb, cal.R.T @ (t_sb - cal.t)
    centre_c = R_cb @ _pattern_centre(board) + t_cb
    if R_cb[:, 2] @ centre_c <= 0:
        raise ValueError(f"{name}: the board's printed face turns away from the camera")
    sheet_s = board.outline() @ R_sb.T + t_sb
    if sheet_s[:, 2].min() < -1e-9:
        raise ValueError(f"{name}: the board dips {-sheet_s[:, 2].min():.1f} mm below the stage top")
    for points, margin, what in ((board.object_points(), CORNER_MARGIN_PX, "an inner corner"),
                                 (board.outline(pattern=True), FIELD_MARGIN_PX, "the squares' field")):
        row, col, depth = cal.project_sensor(points @ R_sb.T + t_sb)
        inside = ((depth > 0) & (col >= margin) & (col <= cal.width - 1 - margin)
                  & (row >= margin) & (row <= cal.height - 1 - margin))
        if not inside.all():
            raise ValueError(f"{name}: {what} falls within {margin:g} px of the image border "
                             "or outside it")


def laser_crossing_mm(board: bd.Chessboard, R_sb: Array, t_sb: Array) -> float:
    """Length of the laser line (plane y_s = 0) inside the board's inner-corner field, mm."""
    a, b, c = R_sb[1, 0], R_sb[1, 1], t_sb[1]  # y_s of board point (u, v): a u + b v + c
    u1, v1 = (board.columns - 1) * board.square_mm, (board.rows - 1) * board.square_mm
    if abs(a) < 1e-12 and abs(b) < 1e-12:
        return 0.0
    # Clip the line a u + b v + c = 0 against [0, u1] x [0, v1] by sampling along it.
    direction = np.array([-b, a]) / np.hypot(a, b)
    foot = -c * np.array([a, b]) / (a * a + b * b)
    s = np.linspace(-2.0 * (u1 + v1), 2.0 * (u1 + v1), 4001)
    uv = foot[None, :] + s[:, None] * direction[None, :]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= u1) & (uv[:, 1] >= 0) & (uv[:, 1] <= v1)
    return float(inside.sum() * (s[1] - s[0]))


@dataclass(frozen=True)
class TargetRig:
    """The simulated rig's models (sim.rig defaults) and its true calibration."""

    sensor: SensorModel
    laser: LaserModel
    optics: Optics
    calibration: Calibration

    @classmethod
    def default(cls) -> TargetRig:
        sensor, optics = SensorModel(), Optics()
        return cls(sensor, LaserModel(), optics, make_calibration(sensor, optics, RigGeometry()))

    def scene(self, part: Any) -> Scene:
        """A scene with the laser line sampled as SimulatedRig samples it, and the
        part's static speckle (the same sheet: seed 0); ``part`` None for the
        lamp-only views."""
        geometry = RigGeometry()
        speckle = None if part is None else rig_speckle(
            part.material.speckle_contrast, wavelength_nm=self.laser.wavelength_nm,
            f_number=self.optics.f_number, focal_mm=self.optics.focal_mm,
            standoff_mm=geometry.standoff_mm, view_deg=geometry.triangulation_deg,
            seed=part_seed(part.name, 0))
        return Scene(part, self.calibration, self.laser, self.sensor, self.optics,
                     line_samples(self.calibration), speckle)


def laser_exposure_ms(scene: Scene, *, stage_mm: float, peak_dn: float) -> float:
    """Exposure that puts the stripe's core on white paper at ``peak_dn``, ms."""
    lit, shape, e0, _ = lit_stripe(scene, exposure_ms=1.0, stage_mm=stage_mm)
    if lit.columns.size == 0:
        raise ValueError("laser exposure: the laser line misses the board")
    _, signal = band_electrons(scene, lit.row_px, e0 * shape.sigma_row_px / shape.sigma_px, shape)
    sensor = scene.sensor
    target_e = (peak_dn - 0.5 - sensor.black_level_dn + sensor.black_clamp_dn) / sensor.gain_dn_per_e
    return float(target_e / np.median(signal.max(axis=0)))


def _pose_dict(cal: Calibration, R_sb: Array, t_sb: Array) -> dict[str, Any]:
    R_cb, t_cb = cal.R.T @ R_sb, cal.R.T @ (t_sb - cal.t)
    return {"R_cb": R_cb.tolist(), "t_cb_mm": t_cb.tolist()}


def _write_png(path: Path, image: npt.NDArray[np.uint8]) -> None:
    if not cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
        raise OSError(f"{path}: cannot write")


def _board_views(out: Path, rig: TargetRig, board: bd.Chessboard, count: int,
                 rng: np.random.Generator) -> tuple[list[dict[str, Any]], list[dict[str, Any]], float]:
    """Render the board-only views: (manifest views, truth views, exposure ms)."""
    cal = rig.calibration
    scene = rig.scene(None)
    exposure = bd.exposure_for_white_ms(scene, board, irradiance_w_m2=LAMP_W_M2,
                                        white_dn=BOARD_WHITE_DN)
    views, truths = [], []
    for k in range(count):
        name = f"board_{k:02d}.png"
        R_sb, t_sb = board_view_pose(cal, board, k)
        check_board_view(cal, board, R_sb, t_sb, name)
        albedo = bd.albedo_image(cal, board, R_sb, t_sb)
        ambient = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2, exposure_ms=exposure)
        _write_png(out / name, bd.expose(rig.sensor, ambient, None, exposure_ms=exposure, rng=rng))
        views.append({"board": name})
        truths.append({"board": name, **_pose_dict(cal, R_sb, t_sb)})
    return views, truths, exposure


def laser_poses(rig: TargetRig, board: bd.Chessboard, count: int) -> list[
        tuple[Placement, float, Array, Array]]:
    """(placement, stage_mm, R_pb, t_pb) of each laser view, checked; 2 stage positions each."""
    if count % 2 or not 0 <= count <= 2 * len(PLACEMENTS):
        raise ValueError(f"laser_views must be even and within [0, {2 * len(PLACEMENTS)}], got {count}")
    poses = []
    for placement in PLACEMENTS[:count // 2]:
        R_pb, t_pb = placement_pose(board, placement)
        for offset in STAGE_OFFSETS_MM:
            stage = placement.centre_mm[1] + offset
            t_sb = t_pb - stage * rig.calibration.scan_dir
            name = f"{placement.name} at {stage:g} mm"
            check_board_view(rig.calibration, board, R_pb, t_sb, name)
            crossing = laser_crossing_mm(board, R_pb, t_sb)
            if crossing < 3.0 * board.square_mm:
                raise ValueError(f"{name}: the laser line crosses the board's corners' field over "
                                 f"{crossing:.1f} mm only (needs {3 * board.square_mm:g} mm)")
            poses.append((placement, stage, R_pb, t_pb))
    return poses


def margin_pose(rig: TargetRig, board: bd.Chessboard) -> tuple[Placement, float, Array, Array]:
    """(placement, stage_mm, R_pb, t_pb) of a laser view whose line runs along the middle of
    the white margin past the last row of squares: on the paper, off the squares."""
    R_pb, t_pb = placement_pose(board, MARGIN_PLACEMENT)
    v = board.rows * board.square_mm + board.margin_mm / 2.0  # board v of the line
    scan = rig.calibration.scan_dir
    stage = float((R_pb[1, 1] * v + t_pb[1]) / scan[1])  # y_s = 0 there (R_pb[1, 0] = 0)
    check_board_view(rig.calibration, board, R_pb, t_pb - stage * scan, "the margin view")
    return MARGIN_PLACEMENT, stage, R_pb, t_pb


def _laser_views(out: Path, rig: TargetRig, board: bd.Chessboard,
                 poses: list[tuple[Placement, float, Array, Array]], board_exposure_ms: float,
                 rng: np.random.Generator, *, exposure_scale: float = 1.0
                 ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], float]:
    """Render the laser views (board, laser on, laser off): manifest views, truth views, exposure."""
    cal = rig.calibration
    views: list[dict[str, Any]] = []
    truths: list[dict[str, Any]] = []
    exposure = 0.0
    for k, (placement, stage, R_pb, t_pb) in enumerate(poses):
        scene = rig.scene(bd.board_part(board, R_pb, t_pb))
        if k == 0:
            exposure = exposure_scale * laser_exposure_ms(scene, stage_mm=stage,
                                                          peak_dn=LASER_PEAK_DN)
        t_sb = t_pb - stage * cal.scan_dir
        albedo = bd.albedo_image(cal, board, R_pb, t_sb)
        names = [f"laser_{k:02d}_{kind}.png" for kind in ("board", "on", "off")]
        lamp = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2,
                                    exposure_ms=board_exposure_ms)
        _write_png(out / names[0], bd.expose(rig.sensor, lamp, None, exposure_ms=board_exposure_ms,
                                             rng=rng))
        # the room light as at the unscaled exposure: the laser alone is over-exposed
        lamp = bd.ambient_electrons(scene, albedo, irradiance_w_m2=LAMP_W_M2 / exposure_scale,
                                    exposure_ms=exposure)
        stripe = bd.stripe_on_board(scene, albedo, exposure_ms=exposure, stage_mm=stage)
        if stripe.columns.size < 100:
            raise ValueError(f"{names[1]}: the laser line shows in {stripe.columns.size} columns only")
        _write_png(out / names[1], bd.expose(rig.sensor, lamp, stripe, exposure_ms=exposure, rng=rng))
        _write_png(out / names[2], bd.expose(rig.sensor, lamp, None, exposure_ms=exposure, rng=rng))
        views.append({"board": names[0], "laser": names[1], "laser_off": names[2],
                      "stage_mm": stage, "reference": k == 0 and placement.wedge_deg == 0.0,
                      "placement": placement.name})
        truths.append({"board": names[0], "stage_mm": stage, "placement": placement.name,
                       "lit_columns": int(stripe.columns.size),
                       "on_margin": placement is MARGIN_PLACEMENT, **_pose_dict(cal, R_pb, t_sb)})
    return views, truths, exposure


def truth_dict(cal: Calibration) -> dict[str, Any]:
    """The rig's true calibration in the camera frame (truth.json's fixed part).

    The laser plane n_c . X_c = d_mm (d > 0); scan_dir_camera = R_sensor_camera^T
    scan_dir_s (a point fixed on the stage moves along -scan_dir as stage_mm grows:
    X_s = X_p - stage_mm * scan_dir_s).
    """
    n_s = np.asarray(cal.laser_normal_s, dtype=np.float64)
    n_c, d_c = cal.R.T @ n_s, cal.laser_d_mm - n_s @ cal.t
    if d_c < 0:
        n_c, d_c = -n_c, -d_c
    return {"fx": cal.fx, "fy": cal.fy, "cx": cal.cx, "cy": cal.cy,
            "width": cal.width, "height": cal.height, "dist": list(cal.dist_coeffs),
            "laser_plane_camera": {"normal": n_c.tolist(), "d_mm": float(d_c)},
            "scan_dir_camera": (cal.R.T @ cal.scan_dir).tolist(),
            "R_sensor_camera": cal.R.tolist(), "t_sensor_camera_mm": cal.t.tolist(),
            "calibration": cal.to_dict()}


def render_calibration_set(out_dir: Path, *, seed: int = 0, board_views: int = 12,
                           laser_views: int = 6, margin_view: bool = False,
                           laser_exposure_scale: float = 1.0) -> Path:
    """Write a simulated calibration set: PNG images, manifest.json and truth.json.

    Args:
        out_dir: folder to write into (created).
        seed: noise seed; the same seed writes identical files.
        board_views: board-only views, at most :data:`MAX_BOARD_VIEWS`.
        laser_views: laser views, even: 2 stage positions per placement, the first
            placement flat on the stage (its first view is the reference), at most 8.
        margin_view: one more laser view, last, whose line lies on the board's white
            margin, off its squares (:func:`margin_pose`; truth.json's ``on_margin``).
        laser_exposure_scale: the laser views' exposure times this, the lamp dimmed as
            much (> 1: the laser over-exposed, wide stripes; the room as before).

    Returns:
        The manifest's path.

    Raises:
        ValueError: a count out of range, or a pose the camera or laser would miss.
    """
    if not 0 <= board_views <= MAX_BOARD_VIEWS:
        raise ValueError(f"board_views must be within [0, {MAX_BOARD_VIEWS}], got {board_views}")
    rig, board = TargetRig.default(), bd.Chessboard()
    for k in range(board_views):  # refuse bad counts or poses before writing anything
        check_board_view(rig.calibration, board, *board_view_pose(rig.calibration, board, k),
                         f"board_{k:02d}.png")
    poses = laser_poses(rig, board, laser_views)
    if margin_view:
        poses.append(margin_pose(rig, board))
    if not 0.0 < laser_exposure_scale <= 100.0:
        raise ValueError(f"laser_exposure_scale must be within (0, 100], got {laser_exposure_scale}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    views, truths, board_ms = _board_views(out, rig, board, board_views, rng)
    l_views, l_truths, laser_ms = _laser_views(out, rig, board, poses, board_ms, rng,
                                               exposure_scale=laser_exposure_scale)
    manifest = {"pattern": {"columns": board.columns, "rows": board.rows,
                            "square_mm": board.square_mm, "board_thickness_mm": board.thickness_mm},
                "laser_channel": "gray", "views": views + l_views}
    truth = {**truth_dict(rig.calibration), "seed": seed, "lamp_irradiance_w_m2": LAMP_W_M2,
             "exposure_board_ms": board_ms, "exposure_laser_ms": laser_ms,
             "albedo": {"white": board.white_albedo, "black": board.black_albedo},
             "views": truths + l_truths}
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    path = out / "manifest.json"
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return path
