"""Devices: the simulated camera, laser and stage, the real ones (GRBL stage, V4L2
camera), and their interfaces."""

from stripescan.hardware.devicerig import DeviceRig, FrameSource, Laser, SimulatorCamera
from stripescan.hardware.devices import Camera, DeviceError, Frame, FrameTruth, Rig, Stage
from stripescan.hardware.factory import (
    RIG_KINDS,
    CalibratedRig,
    DeviceConfig,
    RigFactory,
    rig_factory,
    simulated_rig,
    with_calibration,
)
from stripescan.hardware.laser import LaserModel
from stripescan.hardware.render import Optics
from stripescan.hardware.rig import Faults, RigGeometry, SimulatedRig, make_calibration
from stripescan.hardware.sensor import SensorModel

__all__ = [
    "RIG_KINDS",
    "RigFactory",
    "CalibratedRig",
    "Camera",
    "DeviceConfig",
    "DeviceError",
    "DeviceRig",
    "Faults",
    "Frame",
    "FrameSource",
    "FrameTruth",
    "Laser",
    "LaserModel",
    "Optics",
    "Rig",
    "RigGeometry",
    "SensorModel",
    "SimulatedRig",
    "SimulatorCamera",
    "Stage",
    "make_calibration",
    "rig_factory",
    "simulated_rig",
    "with_calibration",
]
