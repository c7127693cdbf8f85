"""Request bodies take their defaults from the scan configuration (declared once)."""

from __future__ import annotations

import dataclasses

from stripescan.recording.records import ScanConfig
from stripescan.schemas.compare import CompareCreate
from stripescan.schemas.scans import ScanCreate


def test_a_scan_request_left_empty_is_the_default_scan_configuration() -> None:
    body = ScanCreate(part="plate_matt_ceramic").model_dump()
    config = dataclasses.asdict(ScanConfig(part="plate_matt_ceramic"))
    shared = set(body) & set(config)
    assert len(shared) >= 18  # every field an operator sets
    assert {k: body[k] for k in shared} == {k: config[k] for k in shared}
    assert set(body) - shared == {"faults"}  # the one field a run's config does not carry


def test_a_comparison_request_shares_them_too() -> None:
    body = CompareCreate(part="plate_matt_ceramic").model_dump()
    config = dataclasses.asdict(ScanConfig(part="plate_matt_ceramic"))
    shared = set(body) & set(config)
    assert {"band_px", "target_px", "asw_method", "seed", "controller", "step_mm"} <= shared
    assert {k: body[k] for k in shared} == {k: config[k] for k in shared}
