"""The whole calibration on rendered images of a known camera, laser plane and stage."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stripescan.calibrate import CalibrationResult, run_calibration, write_calibration
from stripescan.geometry.calibration import Calibration
from stripescan.geometry.chessboard import board_points_mm


@pytest.fixture(scope="module")
def result(synthetic: Any) -> CalibrationResult:
    return run_calibration(synthetic.manifest)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b),
                                              -1, 1))))


def test_intrinsics_laser_plane_and_scan_direction_match_the_truth(
        synthetic: Any, result: CalibrationResult) -> None:
    K_TRUE, LASER_N, LASER_D = synthetic.K, synthetic.laser_n, synthetic.laser_d_mm
    assert result.views_used == 12 and result.rms_px < 0.3
    np.testing.assert_allclose(np.diag(result.K)[:2], np.diag(K_TRUE)[:2], rtol=0.01)
    np.testing.assert_allclose(result.K[:2, 2], K_TRUE[:2, 2], atol=4.0)
    assert result.laser_plane_camera is not None
    n, d = result.laser_plane_camera
    assert d > 0 and _angle_deg(n, LASER_N) < 0.1
    assert d == pytest.approx(abs(LASER_D), abs=0.6)
    assert result.plane_sigma_mm is not None and result.plane_sigma_mm < 0.1
    assert result.scan_dir_camera is not None
    truth = -synthetic.velocity  # a stage point moves by -stage * scan_dir
    assert result.scan_dir_camera @ truth > 0 and _angle_deg(result.scan_dir_camera, truth) < 0.5
    assert result.stage_top == "reference view"
    lasers = [v for v in result.views if v.laser_points is not None]
    assert len(lasers) == 4 and all(v.laser_points > 100 and v.stripe == "vertical"
                                    for v in lasers)


def test_the_sensor_frame_holds_its_definition(synthetic: Any,
                                               result: CalibrationResult) -> None:
    cal = result.calibration
    assert cal is not None
    K_TRUE, LASER_N, LASER_D = synthetic.K, synthetic.laser_n, synthetic.laser_d_mm
    COLUMNS, ROWS, SQUARE_MM = synthetic.pattern
    R_b, t_b = synthetic.poses["A0.png"]  # the reference board lies on the stage top
    corners_c = board_points_mm(COLUMNS, ROWS, SQUARE_MM) @ R_b.T + t_b
    corners_s = corners_c @ cal.R.T + cal.t
    # the stage top is z_s = 0, to the calibration's scale error (fx within 0.3 %: 0.6 mm
    # at the board's 210 mm)
    assert np.abs(corners_s[:, 2]).max() < 0.6
    assert abs(cal.t_sensor_camera[0]) < 1e-9  # the camera centre at x_s = 0
    assert cal.t_sensor_camera[2] > 0  # above the stage
    # true laser points on the reference board (the line where the two planes meet,
    # 25 mm either side of the board's middle) triangulate where they are
    n_b = R_b[:, 2]
    A = np.stack([n_b, LASER_N])
    foot = np.linalg.lstsq(A, np.array([n_b @ t_b, LASER_D]), rcond=None)[0]
    along = np.cross(n_b, LASER_N) / np.linalg.norm(np.cross(n_b, LASER_N))
    middle = corners_c.mean(axis=0)
    foot = foot + ((middle - foot) @ along) * along
    X_c = foot + np.linspace(-25.0, 25.0, 11)[:, None] * along
    px = X_c @ K_TRUE.T
    cols, rows = px[:, 0] / px[:, 2], px[:, 1] / px[:, 2]
    X_s = cal.pixel_to_laser_plane(rows, cols)
    np.testing.assert_allclose(X_s, X_c @ cal.R.T + cal.t, atol=0.6)
    assert np.abs(X_s[:, 1:]).max() < 0.6  # the laser line on the stage is x_s (y_s = z_s = 0)


def test_the_file_round_trips_and_loads_as_a_calibration(result: CalibrationResult,
                                                         tmp_path: Path) -> None:
    out = tmp_path / "calibration.json"
    write_calibration(result, out)
    data = json.loads(out.read_text())
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left
    assert Calibration.from_dict(data) == result.calibration
    assert Calibration.load(out) == result.calibration
    assert data["camera"]["dist"] == data["camera"]["dist_coeffs"]
    assert data["laser_plane_camera"]["d_mm"] == pytest.approx(result.laser_plane_camera[1])
    assert [v["image"] for v in data["per_view"]][:2] == ["b0.png", "b1.png"]
    assert set(data["uncertainties"]) == {"fx_std_px", "fy_std_px", "cx_std_px", "cy_std_px"}
    assert data["views_used"] == 12 and data["created"].startswith("20")


def test_a_camera_only_manifest_has_no_laser_plane(
        tmp_path: Path, render_synthetic: Callable[..., Any]) -> None:
    only = render_synthetic(tmp_path, laser_views=False)
    res = run_calibration(only.manifest)
    assert res.calibration is None and res.laser_plane_camera is None
    data = res.to_dict()
    assert data["laser_plane_camera"] is None and data["plane_sigma_mm"] is None
    with pytest.raises(ValueError, match="camera-only"):
        Calibration.from_dict(data)


def _variant(synthetic: Any, tmp_path: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    """A copy of the synthetic manifest (images by absolute path), edited."""
    data = json.loads(synthetic.manifest.read_text())
    folder = synthetic.manifest.parent
    for view in data["views"]:
        for key in ("board", "laser", "laser_off"):
            if key in view:
                view[key] = str(folder / view[key])
    edit(data)
    path = tmp_path / "variant.json"
    path.write_text(json.dumps(data))
    return path


def test_board_thickness_lowers_the_stage_top_and_no_reference_takes_the_first(
        synthetic: Any, result: CalibrationResult, tmp_path: Path) -> None:
    def edit(data: dict[str, Any]) -> None:
        data["pattern"]["board_thickness_mm"] = 2.0
        for view in data["views"]:
            view.pop("reference", None)

    thick = run_calibration(_variant(synthetic, tmp_path, edit))
    assert thick.stage_top == "first laser view"  # A0, the reference view above
    assert thick.calibration is not None and result.calibration is not None
    # the camera is 2 mm higher above the stage top; the laser plane is the same
    rise = thick.calibration.t_sensor_camera[2] - result.calibration.t_sensor_camera[2]
    assert rise == pytest.approx(2.0, abs=1e-6)
    np.testing.assert_allclose(thick.laser_plane_camera[0], result.laser_plane_camera[0])


def test_a_placement_whose_board_turned_is_refused(synthetic: Any, tmp_path: Path) -> None:
    def edit(data: dict[str, Any]) -> None:
        data["views"][-1]["placement"] = "A"  # B's second view claimed for placement A

    from stripescan.calibrate import CalibrationError

    with pytest.raises(CalibrationError, match=r"placement 'A': the board turned \d+\.\d+ deg"):
        run_calibration(_variant(synthetic, tmp_path, edit))
