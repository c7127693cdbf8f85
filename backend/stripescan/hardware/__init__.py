"""Devices: the simulated camera, laser and stage, and their interfaces."""

from stripescan.hardware.devices import Camera, DeviceError, Frame, FrameTruth, Rig, Stage
from stripescan.hardware.factory import RIG_KINDS, RigFactory, rig_factory, simulated_rig
from stripescan.hardware.laser import LaserModel
from stripescan.hardware.render import Optics
from stripescan.hardware.rig import Faults, RigGeometry, SimulatedRig, make_calibration
from stripescan.hardware.sensor import SensorModel

__all__ = [
    "RIG_KINDS",
    "RigFactory",
    "Camera",
    "DeviceError",
    "Faults",
    "Frame",
    "FrameTruth",
    "LaserModel",
    "Optics",
    "Rig",
    "RigGeometry",
    "SensorModel",
    "SimulatedRig",
    "Stage",
    "make_calibration",
    "rig_factory",
    "simulated_rig",
]
