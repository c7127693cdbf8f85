"""A job anchored to an edge and a hole measures the same on a part moved by 2 mm and
turned by 1 deg on the stage as on the part in place (issue 26, acceptance 2)."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from tests.measure.test_accuracy import P, expected

from stripescan.measure import Cloud, parse_job, run_job

R = {"y_mm": [-7.0, 7.0]}
JOB = {"name": "anchored", "part": "inspection_block", "tools": [
    {"name": "wall", "type": "edge", "region": {"x_mm": [-37.0, -29.0], "y_mm": [28.0, 44.0]}},
    {"name": "hole", "type": "circle", "anchor": "wall", "level_mm": 4.4,
     "region": {"x_mm": [26.0, 40.0], "y_mm": [-9.0, 9.0]}},
    {"name": "groove", "type": "groove", "anchor": "hole",
     "section": {"y_mm": -5.0, "x_mm": [-40.0, -20.0]}},
    {"name": "groove_w", "type": "width", "anchor": "hole", "level_mm": 4.0,
     "section": {"y_mm": -5.0, "x_mm": [-40.0, -20.0]}},
    {"name": "gap", "type": "gap_flush", "anchor": "hole",
     "section": {"y_mm": -5.0, "x_mm": [-16.0, -6.0]}},
    {"name": "slope", "type": "angle", "axis": "x", "anchor": "hole",
     "region": {"x_mm": [16.0, 32.0], **R}},
    {"name": "pad_step", "type": "step", "anchor": "hole",
     "regions": [{"x_mm": [-24.0, -16.0], **R}, {"x_mm": [-8.5, -6.0], **R}]},
    {"name": "plate", "type": "height", "anchor": "hole", "region": {"x_mm": [-24.0, -16.0], **R}},
]}
BOUNDS = {"depth_mm": 0.020, "width_mm": 0.050, "left_angle_deg": 0.1, "right_angle_deg": 0.1,
          "gap_mm": 0.050, "flush_mm": 0.010, "angle_deg": 0.1, "step_mm": 0.010,
          "height_mm": 0.010, "diameter_mm": 0.050}


def nominal() -> dict[str, dict[str, float]]:
    """What each tool should give, from the part's geometry."""
    e = expected()
    return {"hole": {"diameter_mm": e["diameter"]},
            "groove": {"depth_mm": e["depth"], "width_mm": e["top_width"],
                       "left_angle_deg": e["angle"], "right_angle_deg": e["angle"]},
            "groove_w": {"width_mm": e["mid_width"]},
            "gap": {"gap_mm": e["gap"], "flush_mm": e["flush"]},
            "slope": {"angle_deg": e["slope"]}, "pad_step": {"step_mm": P["flush_mm"]},
            "plate": {"height_mm": P["base_mm"]}}


def values(cloud: Cloud) -> dict[str, dict[str, float]]:
    out = run_job(parse_job(JOB), cloud)
    assert [t["error"] for t in out["tools"]] == [None] * len(JOB["tools"])
    return {t["name"]: t["values"] for t in out["tools"]}


def test_the_anchors_find_the_moved_part(placed_scan: tuple[Cloud, Any]) -> None:
    got = values(placed_scan[0])
    assert got["wall"]["angle_deg"] == pytest.approx(1.0, abs=0.1)
    assert got["wall"]["x_mm"] == pytest.approx(-33.0 + 2.0, abs=0.2)


@pytest.mark.parametrize("which", ["inspection_scan", "placed_scan"])
def test_in_place_and_moved_measure_within_the_truth(which: str,
                                                     request: pytest.FixtureRequest) -> None:
    got = values(request.getfixturevalue(which)[0])
    compared = 0
    for tool, want in nominal().items():
        for key, value in want.items():
            assert abs(got[tool][key] - value) <= BOUNDS[key], (tool, key, got[tool][key])
            compared += 1
    assert compared == 11


def test_without_the_anchors_the_moved_part_measures_wrong(
        placed_scan: tuple[Cloud, Any]) -> None:
    """The same regions in the part frame miss the moved features (the test can fail)."""
    plain = {**JOB, "tools": [{k: v for k, v in t.items() if k != "anchor"}
                              for t in copy.deepcopy(JOB["tools"][2:])]}
    # regions given relative to the hole at (0, 35): put them back in the part frame
    for tool in plain["tools"]:
        for geo in [tool.get("section"), tool.get("region"), *tool.get("regions", [])]:
            if geo is None:
                continue
            val = geo["y_mm"]
            geo["y_mm"] = [v + 35.0 for v in val] if isinstance(val, list) else val + 35.0
    out = run_job(parse_job(plain), placed_scan[0])
    gap = next(t for t in out["tools"] if t["name"] == "gap")
    assert gap["error"] is not None or abs(gap["values"]["gap_mm"] - 2.0) > 0.05
