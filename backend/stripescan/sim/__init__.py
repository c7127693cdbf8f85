"""The physics simulator: the sensor (EMVA 1288), the laser line, image formation
(render, radiometry, speckle, occlusion), :class:`SimulatedRig` with its fault
injection, the simulator as a camera for a real stage (``devicecamera.py``), and the
calibration targets (``board.py``, ``target.py``)."""

from stripescan.sim.devicecamera import SimulatorCamera
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics
from stripescan.sim.rig import Faults, RigGeometry, SimulatedRig, make_calibration
from stripescan.sim.sensor import SensorModel

__all__ = [
    "Faults",
    "LaserModel",
    "Optics",
    "RigGeometry",
    "SensorModel",
    "SimulatedRig",
    "SimulatorCamera",
    "make_calibration",
]
