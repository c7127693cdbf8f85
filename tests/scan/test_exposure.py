"""find_exposure_ms: the bisection lands on the exposure that gives the wanted width."""

from __future__ import annotations

import pytest

from stripescan.parts import load_part
from stripescan.scan.exposure import find_exposure_ms
from stripescan.sim import SimulatedRig
from stripescan.stripe import measure_asw


@pytest.mark.parametrize("target_px", [7.0, 10.0])
def test_the_found_exposure_gives_the_target_gf_width(target_px: float) -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=0)
    start, stop = rig.part.scan_range_mm
    stage_mm = 0.5 * (start + stop)
    exposure_ms = find_exposure_ms(rig, stage_mm, target_px)
    lo, hi = rig.camera.exposure_limits_ms
    assert lo < exposure_ms < hi
    asw = measure_asw(rig.capture(exposure_ms=exposure_ms, stage_mm=stage_mm).image,
                      method="gf", interval=10).asw
    assert asw is not None and abs(asw - target_px) / target_px < 0.05


def test_a_wider_target_needs_a_longer_exposure() -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=0)
    stage_mm = sum(rig.part.scan_range_mm) / 2
    assert find_exposure_ms(rig, stage_mm, 7.0) < find_exposure_ms(rig, stage_mm, 11.0)
