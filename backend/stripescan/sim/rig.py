"""The simulated sensor head with its stage: camera, laser, stage, calibration.

:class:`SimulatedRig` implements the :class:`stripescan.devices.protocols.Rig`
protocol. Fault injection (for reliability tests, the knobs of
:class:`~stripescan.devices.protocols.Faults`) is honoured here, at the lowest
layer, so everything above runs unchanged against a real device.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from stripescan.devices.protocols import DeviceError, Faults, Frame, FrameTruth, RigLifecycle
from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics, Scene, render
from stripescan.sim.sensor import SensorModel
from stripescan.sim.speckle import part_seed, rig_speckle


@dataclass(frozen=True)
class RigGeometry:
    """Where the camera sits relative to the laser plane.

    Attributes:
        triangulation_deg: angle between the camera's optical axis and the laser plane.
        standoff_mm: distance from the camera centre to the aim point.
        aim_z_mm: height above the stage top of the point the camera looks at.
    """

    triangulation_deg: float = 30.0
    standoff_mm: float = 300.0
    aim_z_mm: float = 8.0


def make_calibration(sensor: SensorModel, optics: Optics, geometry: RigGeometry) -> Calibration:
    """The rig's true calibration (what a calibrated real sensor would store)."""
    th = np.radians(geometry.triangulation_deg)
    aim = np.array([0.0, 0.0, geometry.aim_z_mm])
    centre = aim + geometry.standoff_mm * np.array([0.0, -np.sin(th), np.cos(th)])
    z_c = (aim - centre) / np.linalg.norm(aim - centre)
    x_c = np.array([1.0, 0.0, 0.0])
    y_c = np.cross(z_c, x_c)
    R = np.stack([x_c, y_c, z_c], axis=1)
    f_px = optics.focal_mm / (sensor.pixel_um * 1e-3)
    return Calibration(
        fx=f_px, fy=f_px, cx=(sensor.width - 1) / 2.0, cy=(sensor.height - 1) / 2.0,
        width=sensor.width, height=sensor.height,
        R_sensor_camera=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
        t_sensor_camera=(float(centre[0]), float(centre[1]), float(centre[2])),
        laser_normal_s=(0.0, 1.0, 0.0), laser_d_mm=0.0,
    )


def line_samples(cal: Calibration) -> np.ndarray:
    """(2W + 1,) sensor x of the laser line's samples, mm: the line across the image's
    width (the plane's points seen by the image's side columns) with a 10 % margin."""
    rows = np.array([0.0, cal.height / 2, cal.height - 1.0] * 2)
    cols = np.array([-2.0] * 3 + [cal.width + 1.0] * 3)
    pts = cal.pixel_to_laser_plane(rows, cols)
    x0, x1 = float(np.nanmin(pts[:, 0])), float(np.nanmax(pts[:, 0]))
    pad = 0.1 * (x1 - x0)
    return np.linspace(x0 - pad, x1 + pad, 2 * cal.width + 1)


class SimulatedStage:
    """A linear stage: position, speed, soft limits; moves are instantaneous in
    wall time but advance the rig's clock by distance / speed."""

    def __init__(self, limits_mm: tuple[float, float], max_speed_mm_s: float = 100.0,
                 faults: Faults | None = None) -> None:
        self._limits = limits_mm
        self._max_speed = max_speed_mm_s
        self._position = limits_mm[0]
        self._faults = faults or Faults()
        self.speed_mm_s = max_speed_mm_s / 2

    @property
    def position_mm(self) -> float:
        return self._position

    @property
    def limits_mm(self) -> tuple[float, float]:
        return self._limits

    @property
    def max_speed_mm_s(self) -> float:
        return self._max_speed

    def move_to(self, position_mm: float) -> float:
        lo, hi = self._limits
        if not lo - 1e-9 <= position_mm <= hi + 1e-9:
            raise DeviceError(f"stage: {position_mm:.3f} mm is outside the soft limits [{lo}, {hi}] mm")
        stall = self._faults.stage_stall_at_mm
        if stall is not None and position_mm > stall:
            self._position = stall
            raise DeviceError(f"stage: stalled at {stall:.3f} mm")
        travelled = abs(position_mm - self._position)
        self._position = float(position_mm)
        return travelled


class SimulatedCamera:
    """The camera's public face: resolution, exposure limits, frame rate."""

    def __init__(self, sensor: SensorModel) -> None:
        self.sensor = sensor

    @property
    def resolution(self) -> tuple[int, int]:
        return (self.sensor.height, self.sensor.width)

    @property
    def exposure_limits_ms(self) -> tuple[float, float]:
        return self.sensor.exposure_limits_ms

    @property
    def frame_rate_hz(self) -> float:
        return self.sensor.frame_rate_hz


@dataclass
class _Clock:
    now_s: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock)


class SimulatedRig(RigLifecycle):
    """A line structured light sensor and a linear stage, simulated from physics
    (the Rig protocol, with ground truth: a :class:`~stripescan.devices.protocols.TruthSource`).

    Args:
        part: the part on the stage.
        seed: noise seed; the same seed and calls give the same frames. With the
            part's name it also seeds the part's static speckle field.
        sensor, laser, optics, geometry: device models (defaults: see their modules).
        faults: fault injection.
    """

    kind = "simulated"

    def __init__(self, part: Part, *, seed: int = 0, sensor: SensorModel | None = None,
                 laser: LaserModel | None = None, optics: Optics | None = None,
                 geometry: RigGeometry | None = None, faults: Faults | None = None) -> None:
        self.part = part
        self.sensor = sensor or SensorModel()
        self.laser = laser or LaserModel()
        self.optics = optics or Optics()
        self.geometry = geometry or RigGeometry()
        self.faults = faults or Faults()
        self.calibration = make_calibration(self.sensor, self.optics, self.geometry)
        self.camera = SimulatedCamera(self.sensor)
        self.stage = SimulatedStage((0.0, part.size_mm[1]), faults=self.faults)
        self.stage.move_to(part.scan_range_mm[0])
        self._start(seed)
        speckle = rig_speckle(part.material.speckle_contrast,
                              wavelength_nm=self.laser.wavelength_nm,
                              f_number=self.optics.f_number, focal_mm=self.optics.focal_mm,
                              standoff_mm=self.geometry.standoff_mm,
                              view_deg=self.geometry.triangulation_deg,
                              seed=part_seed(part.name, seed))
        self._scene = Scene(part, self.calibration, self.laser, self.sensor, self.optics,
                            line_samples(self.calibration), speckle)
        self._backgrounds = self._dark_frames(3)

    def _start(self, seed: int) -> None:
        """The noise source, the clock and the kept truths of a new rig."""
        self._rng = np.random.default_rng(seed)
        self._clock = _Clock()
        self._index = 0
        self._truths: OrderedDict[int, FrameTruth] = OrderedDict()

    def _render(self, exposure_ms: float, position: float,
                background: np.ndarray) -> tuple[np.ndarray, FrameTruth]:
        """One frame and its truth at a stage position (the linear stage's, mm)."""
        return render(self._scene, exposure_ms=exposure_ms, stage_mm=position, rng=self._rng,
                      background=background)

    def _dark_frames(self, count: int) -> list[np.ndarray]:
        """Dark frames with the sensor's noise, reused (with a random pick) as the base
        of every capture: away from the stripe the sensor sees only its dark level."""
        s = self.sensor
        mean_dark = np.float32(s.dark_current_e_s * 10e-3)
        return [s.digitize(np.full((s.height, s.width), mean_dark, dtype=np.float32), self._rng)
                for _ in range(count)]

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        """Take one frame (moving the stage first when ``stage_mm`` is given).

        The exposure is clamped to the camera's limits; the frame records the
        exposure actually used.

        Raises:
            DeviceError: a stage move outside its limits, a stall, a dropped frame.
        """
        lo, hi = self.camera.exposure_limits_ms
        if not np.isfinite(exposure_ms):
            raise ValueError(f"exposure_ms must be finite, got {exposure_ms}")
        exposure_ms = float(min(max(exposure_ms, lo), hi))
        travel = self.stage.move_to(stage_mm) if stage_mm is not None else 0.0
        with self._clock.lock:
            self._index += 1
            index = self._index
            self._clock.now_s += max(1.0 / self.camera.frame_rate_hz, exposure_ms * 1e-3,
                                     travel / self.stage.speed_mm_s)
            now = self._clock.now_s
        f = self.faults
        if f.drop_frame_every and index % f.drop_frame_every == 0:
            raise DeviceError(f"camera: frame {index} dropped (transfer timeout)")
        position = self.stage.position_mm
        bg = self._backgrounds[int(self._rng.integers(len(self._backgrounds)))]
        image, truth = self._render(exposure_ms, position, bg)
        if f.corrupt_frame_every and index % f.corrupt_frame_every == 0:
            image = self._rng.integers(0, 256, image.shape, dtype=np.uint8)
        image.setflags(write=False)
        self._truths[index] = truth
        while len(self._truths) > 16:
            self._truths.popitem(last=False)
        return Frame(image=image, exposure_ms=exposure_ms, stage_mm=position, timestamp_s=now,
                     index=index)

    def truth(self, frame: Frame) -> FrameTruth:
        """Ground truth of one of the last 16 frames of this rig."""
        try:
            return self._truths[frame.index]
        except KeyError:
            raise KeyError(f"no ground truth kept for frame {frame.index}") from None
