"""The points-per-frame ceiling (experiments/ceiling.py) against a hand count: on a flat
plate every column between the projections of the plate's two edges sees the line,
and a fixed scan never takes more points per frame than the ceiling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stripescan.experiments.ceiling import points_ceiling, scan_positions, visible_columns
from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan import run_scan
from stripescan.sim import SimulatedRig

PLATE = "plate_matt_ceramic"
PLATE_TOP_MM = 4.0
"""The plate's thickness (its manifest): the line lies on z = 4 mm."""


EDGE_PX = 2
"""Columns the simulator may lose at each edge of the part: it finds a column's point
between its line samples (0.076 mm apart, 0.8 px here), which must both lie on the part."""


def _hand_count(rig: SimulatedRig, stage_mm: float) -> tuple[int, int]:
    """(first, last) column whose pixel centre lies between the projections of the
    plate's two edges on the laser line (x = -w/2 and +w/2, y = stage, z = its top)."""
    half = rig.part.size_mm[0] / 2
    edges = np.array([[-half, stage_mm, PLATE_TOP_MM], [half, stage_mm, PLATE_TOP_MM]])
    _, col, _ = rig.calibration.project_sensor(rig.calibration.part_to_sensor(edges, stage_mm))
    lo, hi = sorted(float(c) for c in col)
    lo, hi = max(lo, -0.5), min(hi, rig.sensor.width - 0.5)  # the image's own edges
    return math.ceil(lo), math.floor(hi)


def test_every_column_between_a_flat_plates_edges_is_counted() -> None:
    part = load_part(PLATE)
    rig = SimulatedRig(part)
    positions = [10.0, 35.0, 60.0]
    counts = visible_columns(rig, positions)
    for y, count in zip(positions, counts.tolist(), strict=True):
        first, last = _hand_count(rig, y)
        assert 100 < first and last < rig.sensor.width - 100  # the plate ends inside the image
        visible = np.flatnonzero(rig.truth(rig.capture(1.0, y)).visible)
        assert visible.size == count  # one run of columns, no gap
        assert visible[-1] - visible[0] + 1 == count
        assert first <= visible[0] <= first + EDGE_PX and last - EDGE_PX <= visible[-1] <= last
    ceiling = points_ceiling(part, rig, 2.0)
    assert ceiling.profiles == len(scan_positions(*part.scan_range_mm, 2.0)) == 31
    first, last = _hand_count(rig, 35.0)
    assert last - first + 1 - 2 * EDGE_PX <= ceiling.mean <= last - first + 1
    assert ceiling.std == 0.0  # a flat plate: every profile the same


def test_positions_step_as_the_engine_does() -> None:
    assert scan_positions(2.0, 3.0, 0.5) == [2.0, 2.5, 3.0]
    assert scan_positions(0.0, 0.25, 0.1) == pytest.approx([0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="step_mm must be positive"):
        scan_positions(0.0, 1.0, 0.0)


def test_a_fixed_scan_stays_under_the_ceiling() -> None:
    part = load_part(PLATE)
    ceiling = points_ceiling(part, SimulatedRig(part), 5.0)
    result = run_scan(ScanConfig(part=PLATE, mode="fixed", exposure_ms=2.0, step_mm=5.0),
                      part=part, rig=SimulatedRig(part))
    ppf = result.metrics["points_per_frame"]
    assert result.metrics["frames"] == ceiling.profiles
    assert 0.95 * ceiling.mean < ppf <= ceiling.mean
