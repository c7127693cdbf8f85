"""Sensor calibration: pinhole camera, its pose on the sensor frame, the laser plane.

Frames (names follow ``T_target_source``: it maps source coordinates to target):

- camera frame ``c``: OpenCV convention, x to the right of the image (growing
  column), y down (growing row), z along the optical axis.
- sensor frame ``s``: fixed to the sensor head. x runs along the laser line, y is
  the scan direction, z points up from the stage top (z = 0 on the stage).
  The laser plane is (nearly) y = 0.
- part frame ``p``: the part's own coordinates, as the manifest gives them. The
  stage carries the part so that at stage position ``stage_mm`` a part point
  ``X_p`` is at ``X_s = X_p - stage_mm * scan_dir_s``: the laser crosses the part at
  part y = stage_mm.

Images are indexed (row, col); pixel centres are at integer indices.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan.geometry.sensorprofile import DEFAULT_PROFILE, SensorProfile

FloatArray = npt.NDArray[np.float64]
Motion = Literal["linear", "rotary"]
"""How the stage moves the part: along ``scan_dir_s`` (mm) or about the sensor frame's
z axis (a turntable, degrees; :mod:`stripescan.geometry.turntable`)."""


@dataclass(frozen=True)
class Calibration:
    """What a calibrated line structured light sensor knows about itself.

    Attributes:
        fx, fy: focal lengths, px.
        cx, cy: principal point (col, row), px.
        width, height: image size, px (columns, rows).
        R_sensor_camera: (3, 3) rotation, camera frame -> sensor frame.
        t_sensor_camera: (3,) camera centre in the sensor frame, mm.
        laser_normal_s: (3,) unit normal of the laser plane, sensor frame.
        laser_d_mm: plane offset: points X_s on the plane satisfy n . X_s = d.
        scan_dir_s: (3,) unit direction in which the stage moves the part, sensor frame.
        dist_coeffs: OpenCV (k1, k2, p1, p2, k3); zeros for the simulated rig.
        motion: "linear" (the stage position is mm along ``scan_dir_s``) or "rotary"
            (a turntable: the sensor frame is the turntable frame, z its axis, and the
            stage position is its angle in degrees; the part frame is the object
            frame, :func:`stripescan.geometry.turntable.turntable_to_object`).
        sensor_profile: the sensor's measured profile (calibration.json's
            ``sensor_profile``), None when it has none (:attr:`profile` then reads
            the default, today's constants).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    R_sensor_camera: tuple[tuple[float, float, float], ...]
    t_sensor_camera: tuple[float, float, float]
    laser_normal_s: tuple[float, float, float]
    laser_d_mm: float
    scan_dir_s: tuple[float, float, float] = (0.0, 1.0, 0.0)
    dist_coeffs: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    motion: Motion = "linear"
    sensor_profile: SensorProfile | None = None

    @property
    def profile(self) -> SensorProfile:
        """The sensor profile in force: the measured one, else :data:`DEFAULT_PROFILE`."""
        return self.sensor_profile if self.sensor_profile is not None else DEFAULT_PROFILE

    # -- arrays -------------------------------------------------------------
    @property
    def K(self) -> FloatArray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def R(self) -> FloatArray:
        """(3, 3) rotation camera -> sensor."""
        return np.asarray(self.R_sensor_camera, dtype=np.float64)

    @property
    def t(self) -> FloatArray:
        """(3,) camera centre in the sensor frame, mm."""
        return np.asarray(self.t_sensor_camera, dtype=np.float64)

    @property
    def scan_dir(self) -> FloatArray:
        return np.asarray(self.scan_dir_s, dtype=np.float64)

    # -- projections --------------------------------------------------------
    def project_sensor(self, X_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Project sensor-frame points into the image.

        Args:
            X_s: (..., 3) points in the sensor frame, mm.

        Returns:
            (row, col, depth_mm), each of shape (...); depth is the camera z.
        """
        X_c = (np.asarray(X_s, dtype=np.float64) - self.t) @ self.R  # R^T (X - t)
        z = X_c[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            col = self.fx * X_c[..., 0] / z + self.cx
            row = self.fy * X_c[..., 1] / z + self.cy
        return row, col, z

    def rays_sensor(self, row: npt.ArrayLike, col: npt.ArrayLike) -> FloatArray:
        """Unit viewing rays through pixels, in the sensor frame.

        Args:
            row, col: pixel coordinates (sub-pixel allowed), same shape (...).

        Returns:
            (..., 3) unit directions from the camera centre, sensor frame; pixels
            are undistorted first (``cv2.undistortPoints``) when any of
            ``dist_coeffs`` is non-zero, the plain pinhole formula otherwise.
        """
        row = np.asarray(row, dtype=np.float64)
        col = np.asarray(col, dtype=np.float64)
        if any(self.dist_coeffs):
            from stripescan.geometry.chessboard import normalized_rays

            row, col = np.broadcast_arrays(row, col)
            d_c = normalized_rays(col, row, self.K, np.asarray(self.dist_coeffs))
            d_c = d_c.reshape(*row.shape, 3)
        else:
            d_c = np.stack(
                [(col - self.cx) / self.fx, (row - self.cy) / self.fy, np.ones_like(col)],
                axis=-1,
            )
        d_s = d_c @ self.R.T
        return d_s / np.linalg.norm(d_s, axis=-1, keepdims=True)

    def pixel_to_laser_plane(self, row: npt.ArrayLike, col: npt.ArrayLike) -> FloatArray:
        """Triangulate pixels on the laser stripe: the viewing ray meets the laser plane.

        Args:
            row, col: sub-pixel stripe centres, same shape (...).

        Returns:
            (..., 3) points in the sensor frame, mm; NaN where the ray is parallel to
            the plane or meets it behind the camera.
        """
        d = self.rays_sensor(row, col)
        n = np.asarray(self.laser_normal_s, dtype=np.float64)
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.laser_d_mm - self.t @ n) / denom
        s = np.where((np.abs(denom) > 1e-12) & (s > 0), s, np.nan)
        return self.t + s[..., None] * d

    def sensor_to_part(self, X_s: FloatArray, stage_mm: Any) -> FloatArray:
        """Sensor-frame points to part coordinates at a stage position (mm; a rotary
        stage's angle in degrees): a scalar, or (N,) one per point."""
        stage = np.asarray(stage_mm, dtype=np.float64)
        if self.motion == "rotary":
            from stripescan.geometry.turntable import turntable_to_object

            return turntable_to_object(X_s, stage)
        X = np.asarray(X_s, dtype=np.float64)
        return X + (stage[..., None] if stage.ndim else stage) * self.scan_dir

    def part_to_sensor(self, X_p: FloatArray, stage_mm: Any) -> FloatArray:
        """Part coordinates to the sensor frame at a stage position (see
        :meth:`sensor_to_part`)."""
        stage = np.asarray(stage_mm, dtype=np.float64)
        if self.motion == "rotary":
            from stripescan.geometry.turntable import object_to_turntable

            return object_to_turntable(X_p, stage)
        X = np.asarray(X_p, dtype=np.float64)
        return X - (stage[..., None] if stage.ndim else stage) * self.scan_dir

    # -- files --------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": "stripescan-calibration/1",
            "camera": {
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height,
                "dist_coeffs": list(self.dist_coeffs),
            },
            "R_sensor_camera": [list(r) for r in self.R_sensor_camera],
            "t_sensor_camera_mm": list(self.t_sensor_camera),
            "laser_plane": {"normal_s": list(self.laser_normal_s), "d_mm": self.laser_d_mm},
            "scan_dir_s": list(self.scan_dir_s),
        }
        if self.motion != "linear":  # linear files stay as they were
            out["motion"] = self.motion
        if self.sensor_profile is not None:
            out["sensor_profile"] = self.sensor_profile.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Calibration:
        """A calibration from :meth:`to_dict`'s dict, or from a measured
        calibration.json (``stripescan calibrate``), whose ``camera`` also has ``dist``.

        Raises:
            ValueError: a camera-only calibration (no laser plane): it cannot
                triangulate; a ``sensor_profile`` that is not a profile.
        """
        cam = data["camera"]
        if "R_sensor_camera" not in data and data.get("laser_plane_camera", 0) is None:
            raise ValueError("a camera-only calibration (no laser plane) cannot triangulate")
        dist = cam.get("dist_coeffs", cam.get("dist", [0.0] * 5))
        return cls(
            fx=float(cam["fx"]), fy=float(cam["fy"]), cx=float(cam["cx"]), cy=float(cam["cy"]),
            width=int(cam["width"]), height=int(cam["height"]),
            dist_coeffs=tuple(float(v) for v in dist),
            R_sensor_camera=tuple(_vec3(r) for r in data["R_sensor_camera"]),
            t_sensor_camera=_vec3(data["t_sensor_camera_mm"]),
            laser_normal_s=_vec3(data["laser_plane"]["normal_s"]),
            laser_d_mm=float(data["laser_plane"]["d_mm"]),
            scan_dir_s=_vec3(data.get("scan_dir_s", [0.0, 1.0, 0.0])),
            motion=_motion(data.get("motion", "linear")),
            sensor_profile=(None if data.get("sensor_profile") is None
                            else SensorProfile.from_dict(data["sensor_profile"])),
        )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        return cls.from_dict(json.loads(Path(path).read_text()))


def _motion(value: Any) -> Motion:
    if value not in ("linear", "rotary"):
        raise ValueError(f"motion must be 'linear' or 'rotary', got {value!r}")
    return "rotary" if value == "rotary" else "linear"


def _vec3(values: Any) -> tuple[float, float, float]:
    a, b, c = (float(v) for v in values)
    return (a, b, c)


def look_at_rotation(camera_s: FloatArray, target_s: FloatArray, up_s: FloatArray) -> FloatArray:
    """R_sensor_camera for a camera at ``camera_s`` looking at ``target_s``.

    The camera's x axis is ``z x (-up_s)`` and its y axis (growing row) is
    ``z x x``: ``up_s`` appears toward the bottom of the image. The simulated rig
    builds its own rotation (see ``sim.rig.make_calibration``).
    """
    z = np.asarray(target_s, float) - np.asarray(camera_s, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, -np.asarray(up_s, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)
