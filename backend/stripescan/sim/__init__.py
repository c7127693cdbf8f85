"""The physics simulator: the sensor (EMVA 1288), the laser line, image formation
(render, radiometry, speckle, occlusion), :class:`SimulatedRig` with its fault
injection, the simulated turntable (``turntable*.py``: a mesh part on a rotating
plate, :class:`SimulatedTurntableRig`), the simulator as a camera for a real stage (``devicecamera.py``), and the
calibration targets (``board.py``, ``target.py``)."""

from stripescan.sim.devicecamera import SimulatorCamera
from stripescan.sim.laser import LaserModel
from stripescan.sim.render import Optics
from stripescan.sim.rig import Faults, RigGeometry, SimulatedRig, make_calibration
from stripescan.sim.sensor import SensorModel
from stripescan.sim.turntable import TurntableGeometry, make_turntable_calibration
from stripescan.sim.turntable_rig import SimulatedTurntable, SimulatedTurntableRig

__all__ = [
    "Faults",
    "LaserModel",
    "Optics",
    "RigGeometry",
    "SensorModel",
    "SimulatedRig",
    "SimulatedTurntable",
    "SimulatedTurntableRig",
    "SimulatorCamera",
    "TurntableGeometry",
    "make_calibration",
    "make_turntable_calibration",
]
