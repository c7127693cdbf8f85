"""Stage motion of a scan: where each frame is taken (step mode or continuous), along a
linear stage (mm) or round a turntable (degrees: a rotary run's positions are plate
angles, :data:`FULL_TURN_DEG` a turn, step mode only)."""

from __future__ import annotations

from dataclasses import dataclass

from stripescan.parts import Part
from stripescan.recording.records import ScanConfig

FULL_TURN_DEG = 360.0
DEFAULT_STEP_DEG = 1.8
"""A turntable run's angle step when neither the run nor the part names one: 200 frames
a turn, a stepper's full step on a 1:1 plate (FabScanPi's finest is 0.45 deg)."""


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
        keep_out_of_band: an ASW-controlled adaptive run keeps the centres of its
            out-of-band frames, flagged (ScanConfig.out_of_band "retake"): in step mode
            the stage holds (``adapt_speed``) at most ``max_holds`` retakes and the last
            take is kept; in continuous motion every frame is kept.
        rotary: a turntable run: positions, steps and the range are degrees.
    """

    start_mm: float
    stop_mm: float
    step_mm: float
    speed_mm_s: float | None = None
    frame_rate_hz: float = 50.0
    adapt_speed: bool = False
    max_holds: int = 5
    keep_out_of_band: bool = False
    rotary: bool = False

    @property
    def profiles_per_turn(self) -> int:
        """A rotary run's profiles in a full turn at its step."""
        return max(2, round(FULL_TURN_DEG / self.step_mm))

    @property
    def full_turn(self) -> bool:
        """A rotary run that goes all the way round (its last profile then joins its first)."""
        return self.rotary and self.stop_mm - self.start_mm + self.step_mm >= FULL_TURN_DEG - 1e-6

    def profile_of(self, position: float) -> int:
        """The profile number of a stage position (its step from the start)."""
        return round((position - self.start_mm) / self.step_mm)

    @property
    def spacing_mm(self) -> float:
        """Nominal spacing of consecutive profiles, mm."""
        if self.speed_mm_s:
            return self.speed_mm_s / self.frame_rate_hz
        return self.step_mm

    def keeps(self, holds: int) -> bool:
        """Whether this take's centres are kept even out of the band, ``holds`` retakes
        of its profile so far: the last take a held stage allows, or any frame of a
        stage that does not wait (:attr:`keep_out_of_band`)."""
        return self.keep_out_of_band and (not self.adapt_speed or holds >= self.max_holds)

    def progress(self, position_mm: float) -> float:
        """0..1 along the scan range."""
        return min(1.0, (position_mm - self.start_mm) / max(self.stop_mm - self.start_mm, 1e-9))


def profile_positions(part: Part, count: int, *, rotary: bool = False) -> tuple[float, ...]:
    """``count`` stage positions spread over the part: 5..95 % of its scan range (mm),
    or on a turntable plate angles a turn apart in equal steps, the first half a step
    from 0 (deg)."""
    if rotary:
        return tuple(FULL_TURN_DEG * (k + 0.5) / count for k in range(count))
    lo, hi = part.scan_range_mm
    span = hi - lo
    return tuple(lo + span * (0.05 + 0.9 * k / max(count - 1, 1)) for k in range(count))


def turn_range(config: ScanConfig, part: Part) -> tuple[float, float, float]:
    """A turntable run's (start, stop, step), deg: the config's, else from 0 a full turn
    at the part's step (:data:`DEFAULT_STEP_DEG` without one).

    Raises:
        ValueError: a step outside (0, 90] deg, or a range outside one turn from 0.
    """
    spec = part.turntable
    step = config.step_deg if config.step_deg is not None else (
        spec.step_deg if spec is not None else DEFAULT_STEP_DEG)
    if not 0 < step <= 90:
        raise ValueError(f"step_deg must be in (0, 90] deg, got {step}")
    start = 0.0 if config.start_deg is None else config.start_deg
    turn = spec.range_deg if spec is not None else FULL_TURN_DEG
    default_stop = start + (FULL_TURN_DEG - step if turn >= FULL_TURN_DEG - 1e-9 else turn)
    stop = default_stop if config.stop_deg is None else config.stop_deg
    if not 0 <= start < stop < start + FULL_TURN_DEG:
        raise ValueError(f"turntable range [{start}, {stop}] deg: need 0 <= start_deg < "
                         f"stop_deg < start_deg + 360")
    return start, stop, step


def motion_plan(config: ScanConfig, part: Part, *, frame_rate_hz: float,
                max_holds: int = 5, by_band: bool = False, rotary: bool = False) -> Motion:
    """The stage motion of a run of ``config`` on ``part``; ``by_band``: its controller
    selects frames by the ASW band (an ASW controller: ``out_of_band`` applies);
    ``rotary``: the rig turns the part (:func:`turn_range`; step mode only).

    Raises:
        ValueError: a scan range outside the part or a step that is not positive;
            continuous motion on a turntable.
    """
    if rotary:
        if config.speed_mm_s is not None:
            raise ValueError("a turntable scan runs in step mode (speed_mm_s must be null)")
        start, stop, step = turn_range(config, part)
    else:
        start = part.scan_range_mm[0] if config.start_mm is None else config.start_mm
        stop = part.scan_range_mm[1] if config.stop_mm is None else config.stop_mm
        step = part.step_mm if config.step_mm is None else config.step_mm
        if not 0 <= start < stop <= part.size_mm[1]:
            raise ValueError(f"scan range [{start}, {stop}] mm is outside the part "
                             f"(0..{part.size_mm[1]})")
        if step <= 0:
            raise ValueError(f"step_mm must be positive, got {step}")
    # "retake" holds a stepped stage for the exposure (at most config.retakes frames);
    # adapt_speed asks for it in either motion (at most max_holds frames)
    keep = by_band and config.mode == "adaptive" and config.out_of_band == "retake"
    retake = keep and config.speed_mm_s is None and not config.adapt_speed
    return Motion(start_mm=start, stop_mm=stop, step_mm=step, speed_mm_s=config.speed_mm_s,
                  frame_rate_hz=frame_rate_hz,
                  adapt_speed=config.adapt_speed or (retake and config.retakes > 0),
                  max_holds=config.retakes if retake else max_holds, keep_out_of_band=keep,
                  rotary=rotary)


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
