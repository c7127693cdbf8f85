"""Ta and Tb (paper sec. 6.3): the exposures adaptive control settles to at two
intersection profiles of a part — by default its most and least reflective ones."""

from __future__ import annotations

from stripescan.control import DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig, make_controller
from stripescan.devices.factory import RigFactory, simulated_rig
from stripescan.devices.protocols import Rig
from stripescan.parts import Part, load_part
from stripescan.scan.motion import profile_positions
from stripescan.scan.pipeline import (
    PipelineConfig,
    initial_state,
    process_frame,
    profile_thresholds,
)
from stripescan.stripe import BpnnModel


def settle_exposure(rig: Rig, stage_mm: float, *, start_ms: float = 2.0,
                    controller: str = "linear", max_frames: int = 12,
                    config: ControlConfig | None = None,
                    model: BpnnModel | None = None) -> float | None:
    """Iterate the controller on one profile until its ASW is in band.

    Returns:
        the settled exposure, ms; None when the band is not reached in ``max_frames``.
    """
    cc = config or ControlConfig(exposure_limits_ms=rig.camera.exposure_limits_ms)
    ctrl = make_controller(controller, cc)
    pipeline = PipelineConfig(mode="adaptive", control=cc, smooth_every=0, triangulate=False,
                              model=model, **profile_thresholds(rig.calibration.sensor_profile))
    state = initial_state(ctrl, start_ms)
    for _ in range(max_frames):
        frame = rig.capture(state.exposure_ms, stage_mm)
        outcome, state = process_frame(frame, state, controller=ctrl,
                                       calibration=rig.calibration, config=pipeline)
        if outcome.record.in_band:
            return frame.exposure_ms
    return None


def find_ta_tb(part_name: str | Part, *, controller: str = "linear", seed: int = 0,
               profiles: int = 9, target_px: float = DEFAULT_TARGET_PX,
               band_px: tuple[float, float] = DEFAULT_BAND_PX,
               rig_factory: RigFactory | None = None,
               model: BpnnModel | None = None) -> tuple[float, float]:
    """Ta (most reflective profile: shortest settled exposure) and Tb (least
    reflective: longest), from ``profiles`` positions spread over the scan range (a
    turntable's: plate angles spread over a turn),
    settled to ``band_px`` around ``target_px``, on a rig of ``rig_factory`` (opened
    for the measurement and closed after it; ``part_name``: a part's name or manifest path, or the loaded part).

    Raises:
        RuntimeError: the band was reached on no profile.
    """
    part = part_name if isinstance(part_name, Part) else load_part(part_name)
    with (rig_factory or simulated_rig)(part, seed, None) as rig:  # closed at the end
        cc = ControlConfig(target_px=target_px, band_px=band_px,
                           exposure_limits_ms=rig.camera.exposure_limits_ms)
        settled = [settle_exposure(rig, y, controller=controller, config=cc, model=model)
                   for y in profile_positions(part, profiles,
                                              rotary=rig.calibration.motion == "rotary")]
    found = [t for t in settled if t is not None]
    if not found:
        raise RuntimeError(f"{part.name}: adaptive control reached the band on no profile")
    return float(min(found)), float(max(found))
