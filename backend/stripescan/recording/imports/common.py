"""What every import format shares: its error, its result, the recording's stand-in rig."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stripescan.devices.protocols import DeviceError, Frame, RigLifecycle
from stripescan.geometry.calibration import Calibration
from stripescan.recording.replay import ReplayCamera, ReplayStage


class ImportFormatError(ValueError):
    """A recording that cannot be imported; the message says why, in one line."""


@dataclass(frozen=True)
class ImportedRecording:
    """A recording written into a run folder by a format module.

    Attributes:
        run_dir: the folder (frames/, calibration.json).
        source: the format ("fabscan").
        frames: frames kept (one turn, a repeated last frame dropped).
        frames_found: frames found in the source folder.
        profiles_per_turn: frames in one full turn.
        angles_deg: (frames,) the stage angle of each kept frame, degrees.
        calibration: what the pipeline triangulates with (rotary).
        details: what the format read (for report.json's ``import``).
    """

    run_dir: Path
    source: str
    frames: int
    frames_found: int
    profiles_per_turn: int
    angles_deg: tuple[float, ...]
    calibration: Calibration
    details: dict[str, Any] = field(default_factory=dict)


class RecordingRig(RigLifecycle):
    """The recorded scanner as a :class:`~stripescan.devices.protocols.Rig` that has
    already taken its frames: what :class:`~stripescan.recording.replay.FrameWriter`
    describes in frames/rig.json. It captures nothing."""

    def __init__(self, calibration: Calibration, stage_limits: tuple[float, float]) -> None:
        self._calibration = calibration
        self._camera = ReplayCamera((calibration.height, calibration.width), (0.0, 0.0), 1.0)
        self._stage = ReplayStage(stage_limits, 360.0, 0.0)

    @property
    def calibration(self) -> Calibration:
        return self._calibration

    @property
    def camera(self) -> ReplayCamera:
        return self._camera

    @property
    def stage(self) -> ReplayStage:
        return self._stage

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        raise DeviceError("an imported recording takes no new frames")
