"""Stage motion of a scan: where each frame is taken (step mode or continuous)."""

from __future__ import annotations

from dataclasses import dataclass

from stripescan.parts import Part
from stripescan.recording.records import ScanConfig


@dataclass(frozen=True)
class Motion:
    """How the stage moves during a run.

    Attributes:
        start_mm, stop_mm: the scan range, mm.
        step_mm: profile spacing in step mode, mm.
        speed_mm_s: continuous motion at this speed (frames at the camera's rate);
            None for step mode.
        frame_rate_hz: the camera's frame rate, Hz.
        adapt_speed: hold (step mode) or crawl at a tenth of the speed (continuous)
            on frames that gave no points, at most ``max_holds`` frames in a row.
        max_holds: the most frames in a row the stage waits for a used one.
    """

    start_mm: float
    stop_mm: float
    step_mm: float
    speed_mm_s: float | None = None
    frame_rate_hz: float = 50.0
    adapt_speed: bool = False
    max_holds: int = 5

    @property
    def spacing_mm(self) -> float:
        """Nominal spacing of consecutive profiles, mm."""
        if self.speed_mm_s:
            return self.speed_mm_s / self.frame_rate_hz
        return self.step_mm

    def progress(self, position_mm: float) -> float:
        """0..1 along the scan range."""
        return min(1.0, (position_mm - self.start_mm) / max(self.stop_mm - self.start_mm, 1e-9))


def motion_plan(config: ScanConfig, part: Part, *, frame_rate_hz: float,
                max_holds: int = 5) -> Motion:
    """The stage motion of a run of ``config`` on ``part``.

    Raises:
        ValueError: a scan range outside the part or a step that is not positive.
    """
    start = part.scan_range_mm[0] if config.start_mm is None else config.start_mm
    stop = part.scan_range_mm[1] if config.stop_mm is None else config.stop_mm
    step = part.step_mm if config.step_mm is None else config.step_mm
    if not 0 <= start < stop <= part.size_mm[1]:
        raise ValueError(f"scan range [{start}, {stop}] mm is outside the part (0..{part.size_mm[1]})")
    if step <= 0:
        raise ValueError(f"step_mm must be positive, got {step}")
    return Motion(start_mm=start, stop_mm=stop, step_mm=step, speed_mm_s=config.speed_mm_s,
                  frame_rate_hz=frame_rate_hz, adapt_speed=config.adapt_speed,
                  max_holds=max_holds)


def next_position(position_mm: float, holds: int, *, used: bool,
                  motion: Motion) -> tuple[float, int]:
    """The stage position of the next frame and the count of frames held so far.

    Args:
        position_mm: where this frame was taken, mm.
        holds: frames in a row the stage has waited so far.
        used: this frame's centres became points (FrameRecord.used).
        motion: the run's motion.
    """
    wait = motion.adapt_speed and not used and holds < motion.max_holds
    holds = holds + 1 if wait else 0
    if motion.speed_mm_s is not None:
        speed = motion.speed_mm_s * (0.1 if wait else 1.0)  # crawl while the exposure settles
        return position_mm + speed / motion.frame_rate_hz, holds
    return (position_mm if wait else position_mm + motion.step_mm), holds
