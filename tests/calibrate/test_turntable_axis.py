"""The turntable's axis calibrated on the simulated turntable (issue 25, acceptance 2's
first half): 12 board poses standing on the plate over 180 deg, against the truth;
the manifest's turntable errors; calibration.json read back as a rotary calibration."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from stripescan.calibrate import CalibrationError, read_manifest, run_calibration
from stripescan.calibrate.result import write_calibration
from stripescan.calibrate.simulated import (
    SimulatedTurntableCalibration,
    simulated_turntable_calibration,
    turntable_errors,
)
from stripescan.calibrate.turntableset import render_turntable_set
from stripescan.geometry.calibration import Calibration
from stripescan.geometry.turntable import object_to_turntable

SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def sims() -> list[SimulatedTurntableCalibration]:
    return [simulated_turntable_calibration(seed) for seed in SEEDS]


def test_the_axis_is_within_a_tenth_of_a_degree_and_a_tenth_of_a_mm(
        sims: list[SimulatedTurntableCalibration]) -> None:
    for sim in sims:
        e = sim.errors
        assert e.views == 12
        assert e.axis_deg < 0.1, e  # a flipped axis (up down) would read 180
        assert e.axis_mm < 0.1, e
        assert e.origin_mm < 0.2, e  # the height along the axis too
        assert e.normal_deg < 0.1 and e.offset_points_mm < 0.1, e
        assert e.field_rms_mm < 0.1, e  # pixels triangulate within 0.1 mm on the plate
        assert sim.result.calibration is not None
        assert sim.result.calibration.motion == "rotary"


def test_the_joint_fit_is_at_least_as_good_as_the_circle_fit_on_average(
        sims: list[SimulatedTurntableCalibration]) -> None:
    joint_deg = np.mean([s.errors.axis_deg for s in sims])
    circle_deg = np.mean([s.errors.circle_axis_deg for s in sims])
    joint_mm = np.mean([s.errors.axis_mm for s in sims])
    circle_mm = np.mean([s.errors.circle_axis_mm for s in sims])
    assert joint_deg <= circle_deg and joint_mm <= circle_mm, (joint_deg, circle_deg, joint_mm,
                                                              circle_mm)


def test_a_point_on_the_plate_turns_as_the_truth_says(
        sims: list[SimulatedTurntableCalibration]) -> None:
    """The measured and true calibrations put an object point at the same camera point at
    every plate angle: the sense of rotation and the frame's x axis match the truth."""
    sim = sims[0]
    X_o = np.array([[20.0, 10.0, 30.0], [-15.0, 25.0, 5.0]])
    for angle in (0.0, 40.0, 135.0, 290.0):
        got, want = (object_to_turntable(X_o, angle) for _ in range(2))
        c_meas = (got - sim.calibration.t) @ sim.calibration.R
        c_true = (want - sim.truth.t) @ sim.truth.R
        assert np.abs(c_meas - c_true).max() < 0.3, (angle, c_meas - c_true)


def test_reversed_angles_flip_the_axis(tmp_path: Path) -> None:
    """The fit follows the manifest's sense of rotation: the angles negated turn the
    axis upside down (the check above could fail)."""
    manifest = render_turntable_set(tmp_path, seed=3, poses=6, span_deg=80.0, board_views=8)
    data = json.loads(manifest.read_text())
    for view in data["views"]:
        if "turntable_deg" in view:
            view["turntable_deg"] = -view["turntable_deg"]
    manifest.write_text(json.dumps(data))
    truth = Calibration.from_dict(json.loads((tmp_path / "truth.json").read_text())["calibration"])
    e = turntable_errors(run_calibration(manifest), truth)
    assert e.axis_deg > 179.0


def test_calibration_json_reads_back_as_the_rotary_calibration(
        sims: list[SimulatedTurntableCalibration], tmp_path: Path) -> None:
    result = sims[0].result
    path = tmp_path / "calibration.json"
    write_calibration(result, path)
    data = json.loads(path.read_text())
    assert data["motion"] == "rotary" and data["stage_top"] == "turntable"
    block = data["turntable"]
    assert {"R_camera_turntable", "t_camera_turntable_mm", "axis_camera", "rms_px", "rms_mm",
            "circle_fit", "board_on_plate", "per_view", "board_origin_height_mm"} <= set(block)
    assert len(block["per_view"]) == 12 and block["board_origin_height_mm"] == 44.0
    loaded = Calibration.load(path)
    assert loaded == result.calibration and loaded.motion == "rotary"
    axis_s = loaded.R @ np.asarray(block["axis_camera"])
    assert np.allclose(axis_s, [0.0, 0.0, 1.0], atol=1e-9)  # the sensor frame's z: the axis
    views = [v for v in data["per_view"] if "turntable_deg" in v]
    assert len(views) == 12 and all(v["axis_rms_px"] < 0.3 for v in views)


def test_an_old_linear_calibration_file_reads_as_before(tmp_path: Path) -> None:
    """A calibration.json as ``stripescan calibrate`` wrote it before the turntable (no
    ``motion``, no ``turntable``) reads as the linear calibration it was."""
    from stripescan.sim.render import Optics
    from stripescan.sim.rig import RigGeometry, make_calibration
    from stripescan.sim.sensor import SensorModel

    cal = make_calibration(SensorModel(), Optics(), RigGeometry())
    old = {**cal.to_dict(), "laser_plane_camera": {"normal": [0.0, 0.6, 0.8], "d_mm": 200.0},
           "scan_dir_camera": [0.0, 1.0, 0.0], "stage_top": "reference view", "rms_px": 0.1,
           "per_view": [{"image": "a.png", "rms_px": 0.1, "used": True, "reason": ""}]}
    assert "motion" not in old
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(old))
    loaded = Calibration.load(path)
    assert loaded == cal and loaded.motion == "linear"


def _images(tmp_path: Path, count: int) -> list[str]:
    names = []
    for i in range(count):
        name = f"b{i}.png"
        assert cv2.imwrite(str(tmp_path / name), np.full((48, 64), 128, np.uint8))
        names.append(name)
    return names


@pytest.mark.parametrize(("views", "turntable", "message"), [
    ([{"turntable_deg": "ten"}], None, "views[0].turntable_deg must be a number, got 'ten'"),
    ([{"turntable_deg": 0}, {"turntable_deg": 40}], None,
     "2 views with turntable_deg; the turntable's axis needs at least 3"),
    ([{"turntable_deg": 0}, {"turntable_deg": 10}, {"turntable_deg": 20}], None,
     "the turntable views span 20 deg; the axis needs at least 30 deg"),
    ([{"turntable_deg": 0, "stage_mm": 1.0}], None,
     "views[0]: stage_mm and turntable_deg together"),
    ([{"turntable_deg": 0}, {"turntable_deg": 40}, {"turntable_deg": 80}],
     {"height_mm": 3}, "turntable: unknown field 'height_mm'"),
    ([{"turntable_deg": 0}, {"turntable_deg": 40}, {"turntable_deg": 80}],
     {"board_origin_height_mm": "44"},
     "turntable.board_origin_height_mm must be a number, got '44'"),
    ([{}, {}, {}], {"board_origin_height_mm": 44}, "0 views with turntable_deg"),
])
def test_manifest_turntable_errors(tmp_path: Path, views: list[dict[str, object]],
                                   turntable: dict[str, object] | None, message: str) -> None:
    names = _images(tmp_path, len(views))
    data: dict[str, object] = {"pattern": {"columns": 9, "rows": 6, "square_mm": 6.0},
                               "views": [{"board": n, **v} for n, v in zip(names, views,
                                                                          strict=True)]}
    if turntable is not None:
        data["turntable"] = turntable
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=re.escape(f"manifest.json: {message}")):
        read_manifest(path)


def test_a_turntable_manifest_reads(tmp_path: Path) -> None:
    names = _images(tmp_path, 3)
    data = {"pattern": {"columns": 9, "rows": 6, "square_mm": 6.0},
            "views": [{"board": n, "turntable_deg": a, "placement": "A"}
                      for n, a in zip(names, (0, 45.5, 90), strict=True)]}
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(data))
    m = read_manifest(path)
    assert m.turntable is not None and m.turntable.board_origin_height_mm == 0.0
    assert [v.turntable_deg for v in m.views] == [0.0, 45.5, 90.0]
    assert m.turntable_views == [0, 1, 2]
