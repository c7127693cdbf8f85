"""The simulator as a frame source for :class:`stripescan.devices.DeviceRig`: it renders
at the position a real (or emulated) stage reports, so a GRBL stage can be driven with
a simulated camera (rig kind ``grbl_simulated``)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import Stage
from stripescan.sim.rig import SimulatedRig


class SimulatorCamera:
    """The simulator as a frame source: it renders at the position a real stage reports.

    Args:
        simulator: the simulated rig (its own stage follows ``stage``).
        stage: the stage whose confirmed position every frame is rendered at.
    """

    def __init__(self, simulator: SimulatedRig, stage: Stage) -> None:
        self.simulator = simulator
        self.stage = stage
        self._exposure_ms = simulator.camera.exposure_limits_ms[0]

    @property
    def resolution(self) -> tuple[int, int]:
        return self.simulator.camera.resolution

    @property
    def exposure_limits_ms(self) -> tuple[float, float]:
        return self.simulator.camera.exposure_limits_ms

    @property
    def frame_rate_hz(self) -> float:
        return self.simulator.camera.frame_rate_hz

    def set_exposure_ms(self, exposure_ms: float) -> float:
        lo, hi = self.exposure_limits_ms
        self._exposure_ms = float(min(max(exposure_ms, lo), hi))
        return self._exposure_ms

    def flush(self) -> None:
        """Nothing is queued: a frame is rendered when it is read."""

    def read(self) -> npt.NDArray[np.uint8]:
        """A frame rendered at the stage's confirmed position (the simulator's own noise)."""
        self.simulator.stage.move_to(self.stage.position_mm)
        return self.simulator.capture(self._exposure_ms).image
