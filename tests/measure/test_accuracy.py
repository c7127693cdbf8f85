"""Each tool on simulated scans of parts of known geometry lies within the part's truth
(issue 26's bounds); the nominals come from the parts' manifests, never from a scan."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests.measure.conftest import inspection_params, scan_to

from stripescan.measure import Cloud, Region, Section
from stripescan.measure.angle import measure_angle
from stripescan.measure.circle import measure_circle
from stripescan.measure.edge import measure_edge
from stripescan.measure.flatness import measure_flatness
from stripescan.measure.gap_flush import measure_gap_flush
from stripescan.measure.groove import measure_groove
from stripescan.measure.height import measure_height
from stripescan.measure.step import measure_step
from stripescan.measure.volume import measure_volume
from stripescan.measure.width import measure_width
from stripescan.parts import load_part

P = inspection_params()
TOP = P["base_mm"] + P["flush_mm"]
Y0 = P["hole_v_mm"] - 5.0  # a section line clear of the hole
BAND = Region(x_mm=(-24.0, -16.0), y_mm=(28.0, 42.0))  # the plate between groove and gap
PAD = Region(x_mm=(-8.5, -6.0), y_mm=(28.0, 42.0))     # the pad beside the hole


def expected() -> dict[str, float]:
    """The inspection part's values from its geometry."""
    tg = np.tan(np.radians(P["groove_wall_deg"]))
    th = np.tan(np.radians(P["hole_wall_deg"]))
    d = P["groove_depth_mm"]
    return {
        "depth": d, "top_width": P["groove_width_mm"], "angle": P["groove_wall_deg"],
        "mid_width": P["groove_width_mm"] - d / tg,  # at half the depth
        "gap": P["gap_mm"], "flush": P["flush_mm"], "slope": P["slope_deg"],
        "diameter": P["hole_diameter_mm"] - P["hole_depth_mm"] / th,  # at half the depth
        "volume": -(P["groove_width_mm"] - d / tg) * d * 10.0,  # a 10 mm length
        "edge_x": P["groove_u_mm"] - P["groove_width_mm"] / 2 + d / 2 / tg,
    }


def measure_all(cloud: Cloud) -> dict[str, float]:
    """Every tool on the inspection part, in the frame the cloud is given in."""
    groove = Section(at_mm=Y0, span_mm=(-40.0, -20.0))
    g = measure_groove(cloud, groove).values
    gf = measure_gap_flush(cloud, Section(at_mm=Y0, span_mm=(-16.0, -6.0))).values
    hole = Region(x_mm=(-7.0, 7.0), y_mm=(28.0, 42.0))
    c = measure_circle(cloud, hole, level_mm=TOP - P["hole_depth_mm"] / 2).values
    groove_box = Region(x_mm=(-36.0, -24.0), y_mm=(30.0, 40.0))
    plate = Region(x_mm=(-45.0, -37.0), y_mm=(28.0, 42.0))
    return {
        "depth": g["depth_mm"], "top_width": g["width_mm"],
        "left_angle": g["left_angle_deg"], "right_angle": g["right_angle_deg"],
        "mid_width": measure_width(cloud, groove, level_mm=P["base_mm"] - P["groove_depth_mm"] / 2
                                   ).values["width_mm"],
        "gap": gf["gap_mm"], "flush": gf["flush_mm"],
        "slope_plane": measure_angle(cloud, axis="x", region=Region((16.0, 32.0), (28.0, 42.0))
                                     ).values["angle_deg"],
        "slope_line": measure_angle(cloud, axis="x", section=Section(Y0, (16.0, 32.0))
                                    ).values["angle_deg"],
        "diameter": c["diameter_mm"], "cx": c["x_mm"], "cy": c["y_mm"],
        "step": measure_step(cloud, BAND, PAD).values["step_mm"],
        "height": measure_height(cloud, BAND).values["height_mm"],
        "volume": measure_volume(cloud, groove_box, reference=plate).values["volume_mm3"],
        "edge_x": measure_edge(cloud, Region((-37.0, -29.0), (28.0, 44.0))).values["x_mm"],
    }


def check_bounds(got: dict[str, float], *, height: float = 0.010, depth: float = 0.020,
                 width: float = 0.050, angle: float = 0.1, diameter: float = 0.050,
                 volume: float = 1.5) -> None:
    want = expected()
    assert abs(got["depth"] - want["depth"]) <= depth
    for key in ("top_width", "mid_width", "gap"):
        assert abs(got[key] - want[key]) <= width, key
    assert abs(got["edge_x"] - want["edge_x"]) <= width
    for key in ("left_angle", "right_angle"):
        assert abs(got[key] - want["angle"]) <= angle, key
    for key in ("slope_plane", "slope_line"):
        assert abs(got[key] - want["slope"]) <= angle, key
    assert abs(got["flush"] - want["flush"]) <= height
    assert abs(got["step"] - P["flush_mm"]) <= height
    assert abs(got["height"] - P["base_mm"]) <= height
    assert abs(got["diameter"] - want["diameter"]) <= diameter
    assert abs(got["volume"] - want["volume"]) <= volume


def test_the_tools_are_exact_on_the_true_surface(inspection_scan: tuple[Cloud, Any]) -> None:
    """The method's own error: the scan's points with the true heights put back."""
    cloud, _ = inspection_scan
    part = load_part("inspection_block")
    z = part.height(cloud.points[:, 0], cloud.points[:, 1])
    ok = np.isfinite(z)
    truth = Cloud(points=np.column_stack([cloud.points[ok, :2], z[ok]]), line=cloud.line[ok])
    got = measure_all(truth)
    check_bounds(got, height=0.001, depth=0.002, width=0.01, angle=0.02, diameter=0.01,
                 volume=0.3)
    assert abs(got["cx"] - P["hole_u_mm"]) <= 0.01 and abs(got["cy"] - P["hole_v_mm"]) <= 0.01


def test_every_tool_within_the_truth_on_a_scan(inspection_scan: tuple[Cloud, Any]) -> None:
    cloud, _ = inspection_scan
    got = measure_all(cloud)
    check_bounds(got)
    assert abs(got["cx"] - P["hole_u_mm"]) <= 0.05 and abs(got["cy"] - P["hole_v_mm"]) <= 0.05


def test_step_and_height_of_the_step_block(tmp_path: Path) -> None:
    part = load_part("step_block")
    cloud, _ = scan_to(tmp_path, "step_block", 26.0, 34.0, 0.5)
    base, top = Region((-30.0, -5.0), (26.0, 34.0)), Region((3.0, 17.0), (26.0, 34.0))
    step = measure_step(cloud, base, top).values["step_mm"]
    want_top = float(part.height(10.0, 30.0))
    want_step = want_top - float(part.height(-20.0, 30.0))
    assert abs(step - want_step) <= 0.010
    assert abs(measure_height(cloud, top).values["height_mm"] - want_top) <= 0.010
    at = measure_step(cloud, base, top, at_mm=(10.0, 30.0)).values["step_mm"]
    assert abs(at - want_step) <= 0.010


@pytest.mark.parametrize("plate", ["plate_matt_ceramic", "plate_aluminum"])
def test_flatness_of_a_flat_plate(tmp_path: Path, plate: str) -> None:
    cloud, run_dir = scan_to(tmp_path, plate, 30.0, 36.0, 0.5)
    flat = measure_flatness(cloud, Region((-40.0, 40.0), (30.0, 36.0))).values
    rmse = json.loads((run_dir / "report.json").read_text())["metrics"]["truth_rmse_mm"]
    assert flat["rms_mm"] <= 3 * rmse
    assert flat["pv_mm"] >= flat["rms_mm"] > 0
