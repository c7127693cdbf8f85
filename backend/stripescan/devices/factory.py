"""The rig factory: the one place where a device class is chosen.

Everything above ``devices/`` gets its rig from a :data:`RigFactory`, chosen once
from the workstation's settings (``Settings.rig`` and the device settings,
:func:`device_config`) or the command line, and never names a device class itself.

The registry of kinds (:func:`rig_kinds`, :func:`register_rig_kind`) holds each
kind's builder, keyed by name: one entry per :class:`~stripescan.rigkinds.RigKind`
(see there for what each is), and whatever a test registers. A rig the factory
makes is open (its devices connected); the caller closes it (``with factory(part,
seed, faults) as rig:``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stripescan.devices.devicerig import DeviceRig
from stripescan.devices.genicam import GenicamCamera, GenicamRig, PixelFormat
from stripescan.devices.grbl import GrblStage, GrblTimeouts
from stripescan.devices.grbl_rotary import Direction, GrblTurntable, TurntableStage
from stripescan.devices.protocols import (
    DeviceError,
    Faults,
    Frame,
    FrameTruth,
    Rig,
    RigLifecycle,
    TruthSource,
)
from stripescan.devices.v4l2 import LaserChannel, V4l2Camera
from stripescan.geometry.calibration import Calibration
from stripescan.parts.manifest import Part
from stripescan.recording.replay import ReplayError, ReplayRig, recorded_part
from stripescan.rigkinds import RigKind, check_needs
from stripescan.sim import (
    LaserModel,
    Optics,
    RigGeometry,
    SensorModel,
    SimulatedRig,
    SimulatorCamera,
    make_calibration,
)
from stripescan.sim.rig import SimulatedStage
from stripescan.sim.turntable import TurntableGeometry
from stripescan.sim.turntable_rig import SimulatedTurntableRig, turntable_laser

if TYPE_CHECKING:
    from stripescan.settings import Settings

RigFactory = Callable[[Part, int, Faults | None], Rig]
"""``factory(part, seed, faults) -> Rig``: the sensor and stage for a run on ``part``
(``seed``: noise seed of a simulated rig; ``faults``: fault injection, simulator only)."""

SIMULATED_EXPOSURE_LIMITS_MS: tuple[float, float] = SensorModel().exposure_limits_ms
"""The simulated camera's (shortest, longest) exposure, ms."""

SIMULATED_CALIBRATION: Calibration = make_calibration(SensorModel(), Optics(), RigGeometry())
"""The simulated rig's true calibration (its default models)."""


@dataclass(frozen=True)
class DeviceConfig:
    """How the real devices are connected: built from the settings by :func:`device_config`
    (``Settings`` declares and validates the same fields, from the environment).

    Attributes:
        serial_port: the GRBL controller's serial device.
        serial_baud: its speed (GRBL 1.1: 115200).
        stage_axis: the GRBL axis of the stage (X, Y or Z).
        stage_feed_mm_min: feed rate of every stage move, mm/min.
        stage_limits_mm: soft limits of the stage, mm (work coordinates).
        stage_home: home the stage ($H) when a rig is made.
        stage_mm_per_unit: stage mm per GRBL unit (negative: reversed).
        stage_kind: what the GRBL controller of ``v4l2_grbl`` / ``genicam_grbl`` drives:
            the linear stage or a turntable (then the calibration must be rotary).
        turntable_axis, turntable_units_per_deg, turntable_feed_deg_min,
            turntable_direction: the GRBL turntable's axis, GRBL units per degree, feed
            (deg/min) and way round (:class:`~stripescan.devices.grbl_rotary.GrblTurntable`).
        camera_device: V4L2 device path or index.
        camera_discard_frames: frames dropped after an exposure change (None: 2 + buffer).
        laser_channel: colour channel of a colour camera (red, green, gray).
        calibration_path: the sensor's calibration.json (needed by v4l2_grbl; for
            grbl_simulated, None uses the simulator's true calibration).
        grbl_timeouts: the GRBL driver's waiting times (None: its defaults).
        replay_dir: the recorded run the ``replay`` rig plays back.
        genicam_device: the GenICam camera's Aravis device id (None: the first found).
        genicam_pixel_format: Mono8 or a Bayer 8-bit format (read at ``laser_channel``).
        genicam_buffers: the GenICam stream's pool of buffers.
        genicam_frame_rate_hz: frame rate asked of the GenICam camera (None: its own).
        genicam_gain: gain asked of the GenICam camera (None: left as it is).
    """

    serial_port: str = "/dev/ttyUSB0"
    serial_baud: int = 115200
    stage_axis: str = "X"
    stage_feed_mm_min: float = 600.0
    stage_limits_mm: tuple[float, float] = (0.0, 200.0)
    stage_home: bool = False
    stage_mm_per_unit: float = 1.0
    stage_kind: str = "linear"
    turntable_axis: str = "A"
    turntable_units_per_deg: float = 1.0
    turntable_feed_deg_min: float = 1800.0
    turntable_direction: Direction = "shortest"
    camera_device: int | str = 0
    camera_discard_frames: int | None = None
    laser_channel: LaserChannel = "red"
    calibration_path: Path | None = None
    grbl_timeouts: GrblTimeouts | None = None
    replay_dir: Path | None = None
    genicam_device: str | None = None
    genicam_pixel_format: PixelFormat = "Mono8"
    genicam_buffers: int = 8
    genicam_frame_rate_hz: float | None = None
    genicam_gain: float | None = None


def device_config(settings: Settings) -> DeviceConfig:
    """The devices the settings name (they were validated when the settings were made)."""
    return DeviceConfig(**{f.name: getattr(settings, f.name) for f in fields(DeviceConfig)
                           if f.name != "grbl_timeouts"})


Overrides = Mapping[str, Any] | None
"""(field, value) overrides of one of the simulator's device models."""


def simulated_rig(part: Part, seed: int = 0, faults: Faults | None = None, *,
                  sensor: Overrides = None, optics: Overrides = None,
                  laser: Overrides = None) -> Rig:
    """The physical simulator of the sensor with the part on its stage; ``sensor``,
    ``optics``, ``laser``: overrides of its models' fields (a study's variants).

    A part with a ``[turntable]`` table (``part.turntable`` set) gets the turntable
    (:func:`simulated_turntable_rig`), any other the linear stage; a linear scan of a
    turntable part is made with ``dataclasses.replace(part, turntable=None)``.

    Raises:
        TypeError: an override names a field the model does not have.
    """
    if part.turntable is not None:
        return simulated_turntable_rig(part, seed, faults, sensor=sensor, optics=optics,
                                       laser=laser)
    return SimulatedRig(part, seed=seed, faults=faults,
                        sensor=replace(SensorModel(), **dict(sensor or {})),
                        optics=replace(Optics(), **dict(optics or {})),
                        laser=replace(LaserModel(), **dict(laser or {})))


def simulated_turntable_rig(part: Part, seed: int = 0, faults: Faults | None = None, *,
                            sensor: Overrides = None, optics: Overrides = None,
                            laser: Overrides = None) -> Rig:
    """The simulator with a turntable (:class:`~stripescan.sim.turntable_rig.
    SimulatedTurntableRig`: stage positions are plate angles, deg) and the mesh part
    on its plate; overrides as :func:`simulated_rig`'s (the laser's apex stays the
    turntable's).

    Raises:
        DeviceError: the part has no mesh (the turntable needs a mesh part).
        TypeError: an override names a field the model does not have.
    """
    if part.mesh_path is None:
        raise DeviceError(f"rig simulated_turntable: part {part.name!r} is {part.kind}; the "
                          f"turntable needs a mesh part")
    return SimulatedTurntableRig(
        part, seed=seed, faults=faults, sensor=replace(SensorModel(), **dict(sensor or {})),
        optics=replace(Optics(), **dict(optics or {})),
        laser=replace(turntable_laser(TurntableGeometry()), **dict(laser or {})))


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
                             calibration or simulator.calibration, kind=RigKind.GRBL_SIMULATED)
        except BaseException:
            stage.close()
            raise

    return make


def _grbl_turntable(cfg: DeviceConfig) -> TurntableStage:
    return TurntableStage(GrblTurntable(
        cfg.serial_port, baud=cfg.serial_baud, axis=cfg.turntable_axis,
        units_per_deg=cfg.turntable_units_per_deg, feed_deg_min=cfg.turntable_feed_deg_min,
        direction=cfg.turntable_direction, home=cfg.stage_home, timeouts=cfg.grbl_timeouts))


def _device_calibration(kind: RigKind, cfg: DeviceConfig) -> Calibration:
    """The calibration file a camera + GRBL kind needs, rotary for a turntable.

    Raises:
        ValueError: no file, not a calibration, or its motion not the stage's.
    """
    check_needs(kind, calibration_path=cfg.calibration_path, replay_dir=cfg.replay_dir)
    assert cfg.calibration_path is not None
    calibration = load_calibration(cfg.calibration_path)
    turntable = cfg.stage_kind == "turntable"
    if turntable != (calibration.motion == "rotary"):
        raise ValueError(f"calibration {cfg.calibration_path}: {calibration.motion}, but the "
                         f"GRBL controller drives a {'turntable' if turntable else 'linear stage'}"
                         f" (stage_kind {cfg.stage_kind}; a turntable's calibration has its "
                         f"axis: docs/calibration.md)")
    return calibration


def _camera_on_grbl(kind: RigKind, cfg: DeviceConfig, calibration: Calibration,
                    open_camera: Callable[[], Any], rig_class: type[DeviceRig]) -> RigFactory:
    """Rigs of a camera (``open_camera()``) and the GRBL stage or turntable the device
    settings name; whatever was opened is closed again when a later step fails."""

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        _refuse_faults(kind, faults)
        camera = open_camera()
        try:
            stage = _grbl_turntable(cfg) if cfg.stage_kind == "turntable" else _grbl_stage(cfg)
        except BaseException:
            camera.close()
            raise
        try:
            return rig_class(camera, stage, calibration, kind=kind)
        except BaseException:
            camera.close()
            stage.close()
            raise

    return make


def v4l2_grbl_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs of a V4L2 camera and a GRBL stage or turntable (the seed is ignored)."""
    calibration = _device_calibration(RigKind.V4L2_GRBL, cfg)
    return _camera_on_grbl(RigKind.V4L2_GRBL, cfg, calibration, lambda: V4l2Camera(
        cfg.camera_device, discard_frames=cfg.camera_discard_frames,
        laser_channel=cfg.laser_channel, resolution=(calibration.height, calibration.width)),
        DeviceRig)


def genicam_camera(cfg: DeviceConfig, resolution: tuple[int, int] | None) -> GenicamCamera:
    """The GenICam camera the device settings name, at ``resolution`` (rows, cols) or
    its own region (None)."""
    return GenicamCamera(cfg.genicam_device, resolution=resolution,
                         pixel_format=cfg.genicam_pixel_format, laser_channel=cfg.laser_channel,
                         discard_frames=cfg.camera_discard_frames, buffers=cfg.genicam_buffers,
                         frame_rate_hz=cfg.genicam_frame_rate_hz, gain=cfg.genicam_gain)


def genicam_grbl_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs of a GenICam camera and a GRBL stage or turntable (the seed is ignored)."""
    calibration = _device_calibration(RigKind.GENICAM_GRBL, cfg)
    return _camera_on_grbl(RigKind.GENICAM_GRBL, cfg, calibration, lambda: genicam_camera(
        cfg, (calibration.height, calibration.width)), GenicamRig)


def genicam_simulated_stage_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs of a GenICam camera on a simulated stage (``stage_limits_mm``, instant
    moves): the calibration file's, or without one the simulator's geometry at the
    camera's region (nominal points: for trying a camera out)."""
    calibration = load_calibration(cfg.calibration_path) if cfg.calibration_path else None

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        _refuse_faults(RigKind.GENICAM_SIMULATED_STAGE, faults)
        size = None if calibration is None else (calibration.height, calibration.width)
        camera = genicam_camera(cfg, size)
        try:
            rows, cols = camera.resolution
            used = calibration or make_calibration(SensorModel(width=cols, height=rows),
                                                   Optics(), RigGeometry())
            return GenicamRig(camera, SimulatedStage(cfg.stage_limits_mm), used,
                              kind=RigKind.GENICAM_SIMULATED_STAGE)
        except BaseException:
            camera.close()
            raise

    return make


def replay_factory(cfg: DeviceConfig) -> RigFactory:
    """Rigs that play back the recorded run ``cfg.replay_dir`` (its own calibration,
    or ``cfg.calibration_path``'s: a recording triangulated with another calibration)."""
    check_needs(RigKind.REPLAY, calibration_path=cfg.calibration_path,
                replay_dir=cfg.replay_dir)
    assert cfg.replay_dir is not None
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


@dataclass(frozen=True)
class RigKindSpec:
    """One entry of the registry of rig kinds.

    Attributes:
        name: the kind's name (``Settings.rig``, ``--rig``).
        build: the factory of its rigs for a set of devices (ValueError: settings the
            kind cannot use, e.g. a missing calibration file).
        simulated_camera: its camera is the simulator, which can render calibration
            targets (``POST /api/calibrations`` with ``simulated``).
    """

    name: str
    build: Callable[[DeviceConfig], RigFactory]
    simulated_camera: bool = False


_KINDS: dict[str, RigKindSpec] = {spec.name: spec for spec in (
    RigKindSpec(RigKind.SIMULATED, lambda _: simulated_rig, simulated_camera=True),
    RigKindSpec(RigKind.GRBL_SIMULATED, grbl_simulated_factory, simulated_camera=True),
    RigKindSpec(RigKind.V4L2_GRBL, v4l2_grbl_factory),
    RigKindSpec(RigKind.REPLAY, replay_factory),
    RigKindSpec(RigKind.GENICAM_GRBL, genicam_grbl_factory),
    RigKindSpec(RigKind.GENICAM_SIMULATED_STAGE, genicam_simulated_stage_factory),
    RigKindSpec(RigKind.SIMULATED_TURNTABLE, lambda _: simulated_turntable_rig),
)}
"""The registry: every :class:`RigKind` and the kinds registered since (tests)."""


def rig_kinds() -> tuple[str, ...]:
    """The names of the registered kinds, the built-in ones first."""
    return tuple(_KINDS)


def rig_kind(name: str) -> RigKindSpec:
    """The registry's entry of a kind (ValueError: unknown)."""
    try:
        return _KINDS[name]
    except KeyError:
        raise ValueError(f"unknown rig {name!r} (known: {', '.join(_KINDS)})") from None


def register_rig_kind(spec: RigKindSpec) -> None:
    """Add a kind to the registry (ValueError: the name is taken)."""
    if spec.name in _KINDS:
        raise ValueError(f"rig kind {spec.name!r} is already registered")
    _KINDS[spec.name] = spec


def unregister_rig_kind(name: str) -> None:
    """Take a registered kind out again (the built-in kinds stay: ValueError)."""
    if name in {k.value for k in RigKind}:
        raise ValueError(f"rig kind {name!r} is built in")
    _KINDS.pop(name, None)


def rig_factory(kind: str = RigKind.SIMULATED, devices: DeviceConfig | None = None) -> RigFactory:
    """The factory of a rig kind (one of :func:`rig_kinds`).

    Args:
        kind: the rig kind.
        devices: how the real devices are connected (None: :class:`DeviceConfig`'s defaults).

    Raises:
        ValueError: an unknown kind, a missing or unreadable calibration file.
    """
    return rig_kind(kind).build(devices or DeviceConfig())


class CalibratedRig(RigLifecycle):
    """A rig that triangulates with another calibration than its own: a measured
    one on the simulator (which renders with its truth), or a newer file for a
    real sensor. Everything else is the wrapped rig's (the Rig protocol); made by
    :func:`calibrated`, which keeps the wrapped rig's ground truth where it has one.

    Args:
        rig: the rig (closed with this one).
        calibration: what the pipeline triangulates with.
        name: how the run's report names it (``calibration_used``; None: "rig").
    """

    def __init__(self, rig: Rig, calibration: Calibration, *, name: Any = None) -> None:
        self.rig = rig
        self.calibration = calibration
        self.calibration_used = name
        self.kind = rig.describe().kind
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

    @property
    def replay_log(self) -> Mapping[str, Any] | None:
        return self.rig.replay_log

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        return self.rig.capture(exposure_ms, stage_mm)

    def abort(self) -> None:
        self.rig.abort()

    def close(self) -> None:
        self.rig.close()


class _CalibratedTruthRig(CalibratedRig):
    """A :class:`CalibratedRig` over a rig with ground truth (a TruthSource)."""

    def truth(self, frame: Frame) -> FrameTruth:
        """The wrapped simulator's ground truth of a frame."""
        assert isinstance(self.rig, TruthSource)
        return self.rig.truth(frame)


def calibrated(rig: Rig, calibration: Calibration, *, name: Any = None) -> CalibratedRig:
    """``rig`` triangulating with ``calibration`` (:class:`CalibratedRig`; a
    :class:`~stripescan.devices.protocols.TruthSource` when ``rig`` is one)."""
    cls = _CalibratedTruthRig if isinstance(rig, TruthSource) else CalibratedRig
    return cls(rig, calibration, name=name)


def with_calibration(factory: RigFactory, calibration: Calibration, *,
                     name: Any = None) -> RigFactory:
    """Rigs of ``factory`` that triangulate with ``calibration`` (:class:`CalibratedRig`);
    ``name`` is how their runs' reports name it (e.g. ``{"id", "rms_px", ...}``)."""

    def make(part: Part, seed: int, faults: Faults | None) -> Rig:
        rig = factory(part, seed, faults)
        try:
            return calibrated(rig, calibration, name=name)
        except BaseException:
            rig.close()
            raise

    return make
