"""The simulated turntable's geometry: a plate turning about a vertical axis, a laser
plane through the axis, the camera beside the laser, turned on its side.

The frames are those of :mod:`stripescan.geometry.turntable`: the turntable frame
``t`` (origin on the axis at the plate's top, z up the axis, mm) is the sensor frame
of the rig's rotary :class:`~stripescan.geometry.calibration.Calibration`, and the
object frame turns with the plate (an object point ``X_o`` is at ``Rz(-a) X_o`` when
the plate is at ``a`` degrees).

The layout is a FabScanPi's or a Ciclop's: the laser plane is the vertical plane
``y_t = 0`` (it holds the axis), the laser's apex out along +x_t; the camera looks at
the axis from ``camera_azimuth_deg`` beside the laser, a little from above. A
vertical laser line would run down the image's rows; the camera lies on its side
(image columns run up the axis) so that the stripe runs along the rows, one centre
per column, as the frame pipeline reads it (a FabScanPi recording is turned the same
way when it comes in, :func:`~stripescan.geometry.turntable.reoriented_camera`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stripescan.geometry.calibration import Calibration
from stripescan.sim.render import Optics
from stripescan.sim.sensor import SensorModel


@dataclass(frozen=True)
class TurntableGeometry:
    """Where the laser and the camera sit around the turntable (turntable frame, mm).

    Attributes:
        laser_distance_mm: the laser's apex, this far from the axis along +x_t.
        laser_height_mm: the apex's height above the plate.
        camera_azimuth_deg: the camera's azimuth from the laser about the axis (the
            triangulation angle seen from above).
        camera_elevation_deg: the camera looks down at the aim point by this angle.
        standoff_mm: distance from the camera centre to the aim point.
        aim_radius_mm: the aim point lies in the laser plane this far from the axis
            (where the surface of a part of the plate's size is).
        aim_height_mm: the aim point's height above the plate.
        plate_radius_mm: the plate's radius (a part must fit on it).
    """

    laser_distance_mm: float = 250.0
    laser_height_mm: float = 40.0
    camera_azimuth_deg: float = 30.0
    camera_elevation_deg: float = 12.0
    standoff_mm: float = 300.0
    aim_radius_mm: float = 20.0
    aim_height_mm: float = 40.0
    plate_radius_mm: float = 60.0

    @property
    def laser_apex_t(self) -> tuple[float, float, float]:
        """(3,) the laser fan's apex in the turntable frame, mm."""
        return (self.laser_distance_mm, 0.0, self.laser_height_mm)


def turntable_camera_pose(geometry: TurntableGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The camera's pose in the turntable frame: ``(R, C)``, R (3, 3) the camera's axes
    (columns x, y, z) in the turntable frame and C (3,) its centre, mm.

    The optical axis points at the aim point; the camera's x axis (image columns) is
    the turntable's z axis as the camera sees it, so columns grow up the axis.
    """
    g = geometry
    az, el = np.radians(g.camera_azimuth_deg), np.radians(g.camera_elevation_deg)
    aim = np.array([g.aim_radius_mm, 0.0, g.aim_height_mm])
    centre = aim + g.standoff_mm * np.array([np.cos(el) * np.cos(az),
                                             np.cos(el) * np.sin(az), np.sin(el)])
    z_c = (aim - centre) / np.linalg.norm(aim - centre)
    up = np.array([0.0, 0.0, 1.0])
    x_c = up - (up @ z_c) * z_c
    x_c /= np.linalg.norm(x_c)
    y_c = np.cross(z_c, x_c)
    return np.stack([x_c, y_c, z_c], axis=1), centre


def make_turntable_calibration(sensor: SensorModel, optics: Optics,
                               geometry: TurntableGeometry) -> Calibration:
    """The simulated turntable's true calibration: rotary, its sensor frame the
    turntable frame, the laser plane ``y_t = 0``."""
    R, centre = turntable_camera_pose(geometry)
    f_px = optics.focal_mm / (sensor.pixel_um * 1e-3)
    return Calibration(
        fx=f_px, fy=f_px, cx=(sensor.width - 1) / 2.0, cy=(sensor.height - 1) / 2.0,
        width=sensor.width, height=sensor.height,
        R_sensor_camera=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
        t_sensor_camera=(float(centre[0]), float(centre[1]), float(centre[2])),
        laser_normal_s=(0.0, 1.0, 0.0), laser_d_mm=0.0, scan_dir_s=(0.0, 0.0, 1.0),
        motion="rotary",
    )
