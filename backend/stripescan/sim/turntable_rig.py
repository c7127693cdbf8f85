"""The simulated turntable: a mesh part on a rotating plate, the laser plane through
the axis, the camera beside the laser (:mod:`stripescan.sim.turntable`'s geometry),
through the linear simulator's sensor physics (:mod:`stripescan.sim.turntable_render`).

:class:`SimulatedTurntableRig` is a :class:`~stripescan.sim.rig.SimulatedRig` (the Rig
protocol with ground truth, fault injection, the clock) whose stage turns: a rotary
stage's position is the plate's angle in degrees, and its calibration is rotary (the
object frame turns with the plate, ``cal.sensor_to_part(X_t, angle_deg)``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from stripescan.devices.protocols import DeviceError, Faults, FrameTruth
from stripescan.parts.manifest import Part
from stripescan.parts.radial import part_radial_map
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics, Scene, render_cut
from stripescan.sim.rig import SimulatedCamera, SimulatedRig
from stripescan.sim.sensor import SensorModel
from stripescan.sim.speckle import SpeckleField, image_grain_um, part_seed, speckle_field
from stripescan.sim.turntable import TurntableGeometry, make_turntable_calibration
from stripescan.sim.turntable_render import along_samples, radial_cut

FULL_TURN_DEG = 360.0


def turntable_laser(geometry: TurntableGeometry) -> LaserModel:
    """The turntable's default laser: the linear rig's, its apex the geometry's, focused
    at the aim point (the axis' distance less the aim radius)."""
    return LaserModel(focus_mm=geometry.laser_distance_mm - geometry.aim_radius_mm,
                      position_s=geometry.laser_apex_t)


class SimulatedTurntable:
    """A turntable: the plate's angle, its speed, its (wrap-around) range.

    The Stage protocol's names hold degrees on a rotary stage: ``position_mm`` is the
    angle (deg, in [0, 360)), ``limits_mm`` is (0, 360) deg, ``max_speed_mm_s`` and
    ``speed_mm_s`` are deg/s; ``move_to(angle_deg)`` takes any finite angle, read
    modulo 360, turns the shortest way (a half turn the positive way) and returns the
    angle turned (the rig's clock advances by it over the speed). A stall
    (``Faults.stage_stall_at_mm``, deg) stops the plate there when a move's target
    (modulo 360) lies past it, as the linear stage's does.
    """

    def __init__(self, max_speed_deg_s: float = 90.0, faults: Faults | None = None) -> None:
        self._max_speed = max_speed_deg_s
        self._position = 0.0
        self._faults = faults or Faults()
        self.speed_mm_s = max_speed_deg_s / 2
        """The scan speed, deg/s (the protocol's name)."""

    @property
    def position_mm(self) -> float:
        """The plate's angle, deg, in [0, 360)."""
        return self._position

    @property
    def limits_mm(self) -> tuple[float, float]:
        """(0, 360) deg: every angle is reachable (moves wrap)."""
        return (0.0, FULL_TURN_DEG)

    @property
    def max_speed_mm_s(self) -> float:
        """The fastest turn, deg/s."""
        return self._max_speed

    def move_to(self, position_mm: float) -> float:
        """Turn to ``position_mm`` degrees (modulo 360); returns the angle turned, deg.

        Raises:
            DeviceError: a non-finite angle, a stall.
        """
        if not math.isfinite(position_mm):
            raise DeviceError(f"turntable: angle {position_mm} deg is not finite")
        target = math.fmod(position_mm, FULL_TURN_DEG)
        target = target + FULL_TURN_DEG if target < 0 else target
        target = 0.0 if target >= FULL_TURN_DEG - 1e-9 else target
        stall = self._faults.stage_stall_at_mm
        if stall is not None and target > stall:
            self._position = float(stall)
            raise DeviceError(f"turntable: stalled at {stall:.3f} deg")
        ahead = (target - self._position) % FULL_TURN_DEG
        self._position = target
        return min(ahead, FULL_TURN_DEG - ahead)


class SimulatedTurntableRig(SimulatedRig):
    """A line structured light sensor over a turntable, simulated from physics.

    ``capture(exposure_ms, stage_mm=angle_deg)`` turns the plate (degrees) and renders
    the mesh part there; ``truth(frame)`` gives each column's truth (``point_sensor``
    in the turntable frame, ``point_part`` in the object frame) for the last 16 frames.

    Args:
        part: a mesh part (its STL, ``Part.mesh_path``; standing on the plate at its
            ``turntable.axis_mm``, or its footprint's centre).
        seed: noise seed (and, with the part's name, its speckle field's).
        sensor, optics: device models (defaults: see their modules).
        laser: the laser's model; its apex is the geometry's (``position_s`` replaced;
            the default focuses at the axis' distance minus the aim radius).
        geometry: where the laser and the camera sit around the plate.
        faults: fault injection (a stall angle in degrees).

    Raises:
        ValueError: the part has no mesh (the turntable needs a mesh part).
    """

    kind = "simulated_turntable"
    geometry: TurntableGeometry  # type: ignore[assignment]
    stage: SimulatedTurntable  # type: ignore[assignment]

    def __init__(self, part: Part, *, seed: int = 0, sensor: SensorModel | None = None,
                 laser: LaserModel | None = None, optics: Optics | None = None,
                 geometry: TurntableGeometry | None = None,  # type: ignore[override]
                 faults: Faults | None = None) -> None:
        self.part = part
        self.radial = part_radial_map(part)  # ValueError: not a mesh part
        self.sensor = sensor or SensorModel()
        self.optics = optics or Optics()
        self.geometry = geometry or TurntableGeometry()
        g = self.geometry
        self.laser = replace(laser or turntable_laser(g), position_s=g.laser_apex_t)
        self.faults = faults or Faults()
        self.calibration = make_turntable_calibration(self.sensor, self.optics, g)
        self.camera = SimulatedCamera(self.sensor)
        self.stage = SimulatedTurntable(faults=self.faults)
        self._start(seed)
        self._apex = np.asarray(g.laser_apex_t, dtype=np.float64)
        self._scene = Scene(part, self.calibration, self.laser, self.sensor, self.optics,
                            along_samples(self.calibration, samples=2 * self.sensor.width + 1),
                            self._speckle(seed))
        self._backgrounds = self._dark_frames(3)

    def _speckle(self, seed: int) -> SpeckleField | None:
        """The part's speckle on its unrolled surface (u across the line: stretched by
        the camera's view from the normal of a surface facing the laser)."""
        g, o = self.geometry, self.optics
        m = o.focal_mm / (g.standoff_mm - o.focal_mm)
        grain = (image_grain_um(self.laser.wavelength_nm, o.f_number, m) * 1e-3
                 * g.standoff_mm / o.focal_mm)
        cos_view = (math.cos(math.radians(g.camera_elevation_deg))
                    * math.cos(math.radians(g.camera_azimuth_deg)))
        return speckle_field(grain_x_mm=grain / cos_view, grain_y_mm=grain,
                             contrast=self.part.material.speckle_contrast,
                             seed=part_seed(self.part.name, seed))

    def _render(self, exposure_ms: float, position: float,
                background: np.ndarray) -> tuple[np.ndarray, FrameTruth]:
        """One frame and its truth at a plate angle, deg."""
        cut = radial_cut(self.radial, self.calibration, self._scene.x_samples_mm, position,
                         self._apex)
        return render_cut(self._scene, cut, exposure_ms=exposure_ms, stage_mm=position,
                          rng=self._rng, background=background)
