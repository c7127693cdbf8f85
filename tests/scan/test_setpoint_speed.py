"""The paper method's sweep stops once nearly every column clips (issue 24, item 7): fewer
frames, the same favourite width as the whole sweep within 0.2 px."""

from __future__ import annotations

import pytest

from stripescan.devices.factory import simulated_rig
from stripescan.parts import load_part
from stripescan.scan import setpoint
from stripescan.scan.setpoint import EXPOSURES_MS, default_stages_mm, find_paper_set_point


@pytest.mark.parametrize("name", ["plate_matt_ceramic", "pink_concave", "sphere"])
def test_the_sweep_stops_at_saturation_with_the_whole_sweeps_favourite(
        name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    part = load_part(name)
    stages = default_stages_mm(part.scan_range_mm)
    stop = setpoint.SATURATED_STOP
    with simulated_rig(part, 0, None) as rig:
        short = find_paper_set_point(rig, stages)
    monkeypatch.setattr(setpoint, "SATURATED_STOP", 2.0)  # never stops: the whole sweep
    with simulated_rig(part, 0, None) as rig:
        whole = find_paper_set_point(rig, stages)
    assert len(whole.sweep) == len(EXPOSURES_MS) > len(short.sweep)
    assert short.sweep[-1].saturated_fraction >= stop
    assert all(r.saturated_fraction < stop for r in short.sweep[:-1])
    assert abs(short.favourite_px - whole.favourite_px) <= 0.2
