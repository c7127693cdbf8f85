"""Ta and Tb (paper sec. 6.3): the exposures adaptive control settles to at two
intersection profiles of a part — by default its most and least reflective ones."""

from __future__ import annotations

import numpy as np

from stripescan.control import DEFAULT_BAND_PX, DEFAULT_TARGET_PX, ControlConfig, make_controller
from stripescan.hardware.devices import Rig
from stripescan.hardware.rig import SimulatedRig
from stripescan.parts import load_part
from stripescan.scan.engine import measure_frame


def settle_exposure(rig: Rig, stage_mm: float, *, start_ms: float = 2.0,
                    controller: str = "linear", max_frames: int = 12,
                    config: ControlConfig | None = None) -> float | None:
    """Iterate the controller on one profile until its ASW is in band.

    Returns:
        the settled exposure, ms; None when the band is not reached in ``max_frames``.
    """
    cc = config or ControlConfig(exposure_limits_ms=rig.camera.exposure_limits_ms)
    ctrl = make_controller(controller, cc)
    state = ctrl.initial_state(start_ms)
    exposure = start_ms
    for _ in range(max_frames):
        frame = rig.capture(exposure, stage_mm)
        m = measure_frame(frame.image, frame.exposure_ms, config=cc, interval=10,
                          wide=ctrl.uses_wide_asw)
        if m.asw_px is not None and cc.band_px[0] <= m.asw_px <= cc.band_px[1]:
            return frame.exposure_ms
        state, exposure = ctrl.step(state, m)
    return None


def find_ta_tb(part_name: str, *, controller: str = "linear", seed: int = 0,
               profiles: int = 9, target_px: float = DEFAULT_TARGET_PX,
               band_px: tuple[float, float] = DEFAULT_BAND_PX) -> tuple[float, float]:
    """Ta (most reflective profile: shortest settled exposure) and Tb (least
    reflective: longest), from ``profiles`` positions spread over the scan range,
    settled to ``band_px`` around ``target_px``."""
    part = load_part(part_name)
    rig = SimulatedRig(part, seed=seed)
    cc = ControlConfig(target_px=target_px, band_px=band_px,
                       exposure_limits_ms=rig.camera.exposure_limits_ms)
    lo, hi = part.scan_range_mm
    settled = [settle_exposure(rig, float(y), controller=controller, config=cc)
               for y in np.linspace(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), profiles)]
    found = [t for t in settled if t is not None]
    if not found:
        raise RuntimeError(f"{part_name}: adaptive control reached the band on no profile")
    return float(min(found)), float(max(found))
