"""The rig factory: the one place where a device class is chosen.

Everything above ``hardware/`` gets its rig from a :data:`RigFactory`, chosen once
from the workstation's settings (``Settings.rig`` and the device settings) or the
command line, and never names a device class itself.

Kinds (:data:`RIG_KINDS`):

- ``simulated``: the physical simulator of camera, laser and stage.
- ``grbl_simulated``: a GRBL stage on a serial port carries the (simulated) part;
  the simulator renders each frame at the position the stage confirmed.
- ``v4l2_grbl``: a V4L2 camera and a GRBL stage, with a measured calibration.
- ``replay``: a recorded run folder (kept frames) played back
  (:class:`~stripescan.hardware.replay.ReplayRig`): each request is answered with
  the nearest recorded frame, and the run's report says how near.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stripescan.geometry.calibration import Calibration
from stripescan.hardware.devicerig import DeviceRig, SimulatorCamera
from stripescan.hardware.devices import DeviceError, Frame, Rig
from stripescan.hardware.grbl import GrblStage, GrblTimeouts
from stripescan.hardware.replay import ReplayError, ReplayRig, recorded_part
from stripescan.hardware.rig import Faults, SimulatedRig
from stripescan.hardware.v4l2 import LaserChannel, V4l2Camera
from stripescan.parts.manifest import Part

RigFactory = Callable[[Part, int, Faults | None], Rig]
"""``factory(part, seed, faults) -> Rig``: the sensor and stage for a run on ``part``
(``seed``: noise seed of a simulated rig; ``faults``: fault injection, simulator only)."""

RIG_KINDS = ("simulated", "grbl_simulated", "v4l2_grbl", "replay")
"""The rigs this workstation can drive."""


@dataclass(frozen=True)
class DeviceConfig:
    """How the real devices are connected (``Settings`` holds the same fields).

    Attributes:
        serial_port: the GRBL controller's serial device.
        serial_baud: its speed (GRBL 1.1: 115200).
        stage_axis: the GRBL axis of the stage (X, Y or Z).
        stage_feed_mm_min: feed rate of every stage move, mm/min.
        stage_limits_mm: soft limits of the stage, mm (work coordinates).
        stage_home: home the stage ($H) when a rig is made.
        stage_mm_per_unit: stage mm per GRBL unit (negative: reversed).
        camera_device: V4L2 device path or index.
        camera_discard_frames: frames dropped after an exposure change (None: 2 + buffer).
        laser_channel: colour channel of a colour camera (red, green, gray).
        calibration_path: the sensor's calibration.json (needed by v4l2_grbl; for
            grbl_simulated, None uses the simulator's true calibration).
        grbl_timeouts: the GRBL driver's waiting times (None: its defaults).
        replay_dir: the recorded run the ``replay`` rig plays back.
    """

    serial_port: str = "/dev/ttyUSB0"
    serial_baud: int = 115200
    stage_axis: str = "X"
    stage_feed_mm_min: float = 600.0
    stage_limits_mm: tuple[float, float] = (0.0, 200.0)
    stage_home: bool = False
    stage_mm_per_unit: float = 1.0
    camera_device: int | str = 0
    camera_discard_frames: int | None = None
    laser_channel: LaserChannel = "red"
    calibration_path: Path | None = None
    grbl_timeouts: GrblTimeouts | None = None
    replay_dir: Path | None = None


def simulated_rig(part: Part, seed: int = 0, faults: Faults | None = None) -> Rig:
    """The physical simulator of the sensor with the part on its stage."""
    return SimulatedRig(part, seed=seed, faults=faults)


def load_calibration(path: Path) -> Calibration:
    """A calibration file, or ValueError with one line saying what is wrong with it."""
    try:
        return Calibration.load(path)
    except FileNotFoundError:
        raise ValueError(f"calibration {path}: no such file") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"calibration {path}: not a calibration file ({type(exc).__name__}: "
                         f"{exc})") from None


def _grbl_stage(cfg: DeviceConfig) -> GrblStage:
    return GrblStage(cfg.serial_port, baud=cfg.serial_baud, axis=cfg.stage_axis,
                     feed_mm_min=cfg.stage_feed_mm_min, limits_mm=cfg.stage_limits_mm,
                     home=cfg.stage_home, mm_per_unit=cfg.stage_mm_per_unit,
                     timeouts=cfg.grbl_timeouts)


def _refuse_faults(kind: str, faults: Faults | None) -> None:
    if faults is not None and faults != Faults():
        raise DeviceError(f"rig {kind}: fault injection is for the simulated rig only")


def grbl_simulated_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs of a GRBL stage and the simulator rendering at its confirmed positions."""
    calibration = load_calibration(cfg.calibration_path) if cfg.calibration_path else None

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        _refuse_faults("grbl_simulated", faults)
        simulator = SimulatedRig(part, seed=seed)
        stage = _grbl_stage(cfg)
        try:
            return DeviceRig(SimulatorCamera(simulator, stage), stage,
                             calibration or simulator.calibration)
        except BaseException:
            stage.close()
            raise

    return make


def v4l2_grbl_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs of a V4L2 camera and a GRBL stage (the seed is ignored)."""
    if cfg.calibration_path is None:
        raise ValueError("rig v4l2_grbl needs a calibration file: set calibration_path "
                         "(STRIPESCAN_CALIBRATION_PATH) to a calibration.json")
    calibration = load_calibration(cfg.calibration_path)

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        _refuse_faults("v4l2_grbl", faults)
        camera = V4l2Camera(cfg.camera_device, discard_frames=cfg.camera_discard_frames,
                            laser_channel=cfg.laser_channel,
                            resolution=(calibration.height, calibration.width))
        try:
            stage = _grbl_stage(cfg)
        except BaseException:
            camera.close()
            raise
        try:
            return DeviceRig(camera, stage, calibration)
        except BaseException:
            camera.close()
            stage.close()
            raise

    return make


def replay_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs that play back the recorded run ``cfg.replay_dir`` (its own calibration,
    or ``cfg.calibration_path``'s: a recording triangulated with another calibration)."""
    if cfg.replay_dir is None:
        raise ValueError("rig replay needs a recorded run: set replay_dir "
                         "(STRIPESCAN_REPLAY_DIR) to a run folder that kept its frames")
    calibration = load_calibration(cfg.calibration_path) if cfg.calibration_path else None
    run_dir = cfg.replay_dir

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        _refuse_faults("replay", faults)
        recorded = recorded_part(run_dir)
        if recorded is not None and recorded != part.name:
            raise DeviceError(f"rig replay: {run_dir} recorded {recorded!r}, not {part.name!r}")
        try:
            return ReplayRig(run_dir, calibration)
        except ReplayError as exc:
            raise DeviceError(f"rig replay: {exc}") from None

    return make


def rig_factory(kind: str = "simulated", devices: DeviceConfig | None = None) -> RigFactory:
    """The factory of a rig kind (one of :data:`RIG_KINDS`).

    Args:
        kind: the rig kind.
        devices: how the real devices are connected (None: :class:`DeviceConfig`'s defaults).

    Raises:
        ValueError: an unknown kind, a missing or unreadable calibration file.
    """
    cfg = devices or DeviceConfig()
    if kind == "simulated":
        return simulated_rig
    if kind == "grbl_simulated":
        return grbl_simulated_factory(cfg)
    if kind == "v4l2_grbl":
        return v4l2_grbl_factory(cfg)
    if kind == "replay":
        return replay_factory(cfg)
    raise ValueError(f"unknown rig {kind!r} (known: {', '.join(RIG_KINDS)})")


class CalibratedRig:
    """A rig that triangulates with another calibration than its own: a measured
    one on the simulator (which renders with its truth), or a newer file for a
    real sensor. Everything else is the wrapped rig's (the Rig protocol).

    Args:
        rig: the rig.
        calibration: what the pipeline triangulates with.
        name: how the run's report names it (``calibration_used``; None: "rig").
    """

    def __init__(self, rig: Rig, calibration: Calibration, *, name: Any = None) -> None:
        self.rig = rig
        self.calibration = calibration
        self.calibration_used = name
        height, width = rig.camera.resolution
        if (calibration.height, calibration.width) != (height, width):
            raise DeviceError(f"calibration for {calibration.width}x{calibration.height} px, "
                              f"the camera gives {width}x{height} px")

    @property
    def camera(self) -> Any:
        return self.rig.camera

    @property
    def stage(self) -> Any:
        return self.rig.stage

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        return self.rig.capture(exposure_ms, stage_mm)

    def truth(self, frame: Frame) -> Any:
        """The wrapped simulator's ground truth of a frame (AttributeError on a real rig)."""
        return self.rig.truth(frame)  # type: ignore[attr-defined]

    def close(self) -> None:
        close = getattr(self.rig, "close", None)
        if callable(close):
            close()


def with_calibration(factory: RigFactory, calibration: Calibration, *,
                     name: Any = None) -> RigFactory:
    """Rigs of ``factory`` that triangulate with ``calibration`` (:class:`CalibratedRig`);
    ``name`` is how their runs' reports name it (e.g. ``{"id", "rms_px", ...}``)."""

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        rig = factory(part, seed, faults)
        try:
            return CalibratedRig(rig, calibration, name=name)
        except BaseException:
            close = getattr(rig, "close", None)
            if callable(close):
                close()
            raise

    return make
