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
    # the band and set point a request leaves out are the active sensor profile's
    # (issue 23), resolved when the run is queued: none in the request
    assert body["band_px"] is None and body["target_px"] is None
    shared -= {"band_px", "target_px"}
    assert {k: body[k] for k in shared} == {k: config[k] for k in shared}
    assert set(body) - shared == {"faults", "band_px", "target_px"}


def test_a_comparison_request_shares_them_too() -> None:
    body = CompareCreate(part="plate_matt_ceramic").model_dump()
    config = dataclasses.asdict(ScanConfig(part="plate_matt_ceramic"))
    shared = set(body) & set(config)
    assert {"band_px", "target_px", "asw_method", "seed", "controller", "step_mm"} <= shared
    assert {k: body[k] for k in shared} == {k: config[k] for k in shared}
