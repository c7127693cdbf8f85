"""Laser views whose line misses the board are dropped with their reason, not fatal
(issue 22): the simulator's board with its line on the white margin, and a set made
from the real Ciclop images with the board masked away from the line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from tests.calibrate import realset

from stripescan.calibrate import CalibrationError, CalibrationResult, run_calibration
from stripescan.calibrate.simulated import calibration_errors
from stripescan.cli import main
from stripescan.geometry.calibration import Calibration
from stripescan.sim.board import Chessboard
from stripescan.sim.target import render_calibration_set


@pytest.fixture(scope="module")
def margin_set(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """12 board views, 6 laser views across the squares, one laser view on the margin."""
    manifest = render_calibration_set(tmp_path_factory.mktemp("margin"), seed=0,
                                      margin_view=True)
    return manifest, json.loads((manifest.parent / "truth.json").read_text())


def _check_accuracy(result: CalibrationResult, truth: dict[str, Any]) -> None:
    """The bounds of test_simulated_accuracy against the simulator's truth."""
    e = calibration_errors(result, Calibration.from_dict(truth["calibration"]))
    assert abs(e.fx_pct) < 1.0 and abs(e.fy_pct) < 1.0
    assert abs(e.cx_px) < 3.0 and abs(e.cy_px) < 3.0
    assert e.normal_deg < 0.2
    assert abs(e.offset_centre_mm) < 0.1 and e.offset_points_mm < 0.1
    assert e.scan_dir_deg < 0.2
    assert e.rotation_deg < 0.2 and e.centre_mm < 0.3
    assert e.field_rms_mm < 0.05


def _board_uv(cols: np.ndarray, rows: np.ndarray, truth: dict[str, Any], view: dict[str, Any]
              ) -> np.ndarray:
    """Board (u, v) mm where the true camera's rays of the pixels meet the true board."""
    K = np.array([[truth["fx"], 0, truth["cx"]], [0, truth["fy"], truth["cy"]], [0, 0, 1]])
    R, t = np.array(view["R_cb"]), np.array(view["t_cb_mm"])
    rays = np.linalg.solve(K, np.stack([cols, rows, np.ones_like(cols)]))
    X = rays * ((R[:, 2] @ t) / (R[:, 2] @ rays))
    return np.asarray(((X.T - t) @ R)[:, :2])


def test_a_line_on_the_margin_is_dropped_and_the_others_calibrate(
        margin_set: tuple[Path, dict[str, Any]]) -> None:
    manifest, truth = margin_set
    assert truth["views"][-1]["on_margin"] and truth["views"][-1]["lit_columns"] > 500
    result = run_calibration(manifest)  # the old code refused the whole set here
    margin = result.views[-1]
    assert margin.used  # its board still serves the intrinsics
    assert margin.laser_used is False and margin.laser_points == 0
    assert "stripe centres on the board" in margin.laser_reason
    assert "misses the board" in margin.laser_reason
    assert [v.laser_used for v in result.views[12:-1]] == [True] * 6
    row = result.to_dict()["per_view"][-1]
    assert row["laser_used"] is False and row["laser_reason"] == margin.laser_reason
    assert len(result.views) - 1 not in result.stripes_px
    _check_accuracy(result, truth)


def test_with_the_margin_given_its_line_is_used_and_lies_on_the_margin(
        margin_set: tuple[Path, dict[str, Any]]) -> None:
    manifest, truth = margin_set
    data = json.loads(manifest.read_text())
    board = Chessboard()
    data["pattern"]["board_margin_mm"] = board.margin_mm
    given = manifest.parent / "with_margin.json"
    given.write_text(json.dumps(data))
    result = run_calibration(given)
    margin = result.views[-1]
    assert margin.laser_used is True and margin.laser_points is not None
    assert margin.laser_points > 500
    # its centres lie on the white paper beyond the last row of squares (the truth's
    # camera and board pose), none on the squares
    centres = result.stripes_px[len(result.views) - 1]
    uv = _board_uv(centres[:, 0], centres[:, 1], truth, truth["views"][-1])
    last_row = board.rows * board.square_mm
    assert (uv[:, 1] > last_row).all() and (uv[:, 1] < last_row + board.margin_mm).all()
    _check_accuracy(result, truth)


@pytest.fixture(scope="module")
def real_set(tmp_path_factory: pytest.TempPathFactory) -> tuple[realset.RealSet,
                                                                CalibrationResult]:
    folder = tmp_path_factory.mktemp("realset")
    camera = run_calibration(realset.camera_manifest(folder))
    made = realset.make_real_set(folder, camera.K, camera.dist)
    return made, run_calibration(made.manifest)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), -1.0, 1.0))))


def test_real_views_with_the_board_masked_away_from_the_line(
        real_set: tuple[realset.RealSet, CalibrationResult]) -> None:
    made, result = real_set
    *painted, real, masked = result.views[-len(realset.PAINTED) - 2:]
    assert masked.laser_used is False and masked.laser_points == 0
    assert "misses the board" in masked.laser_reason
    assert real.laser_used and real.laser_points is not None and real.laser_points > 200
    assert all(v.laser_used and v.laser_points is not None and v.laser_points > 100
               for v in painted)
    assert result.views_used == len(result.views)  # every board serves the intrinsics
    assert result.laser_plane_camera is not None and result.plane_sigma_mm is not None
    n, d = result.laser_plane_camera
    assert _angle_deg(n, made.plane[0]) < 0.1
    assert abs(d - made.plane[1]) < 0.3
    assert result.plane_sigma_mm < 0.2


def test_the_cli_names_the_dropped_view(real_set: tuple[realset.RealSet, CalibrationResult],
                                        tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    made, _ = real_set
    out = tmp_path / "calibration.json"
    assert main(["calibrate", str(made.manifest), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "laser line of " in printed and "pattern.png dropped: " in printed
    rows = json.loads(out.read_text())["per_view"]
    assert [r.get("laser_used") for r in rows[-2:]] == [True, False]


def test_too_few_laser_views_left_is_one_clear_error(
        real_set: tuple[realset.RealSet, CalibrationResult],
        capsys: pytest.CaptureFixture[str]) -> None:
    """One painted view, the real one and the masked one: two lines on the board."""
    made, _ = real_set
    views = [v for v in made.views if "laser" not in v] + made.views[-3:]
    manifest = made.manifest.parent / "three.json"
    data = json.loads(made.manifest.read_text())
    manifest.write_text(json.dumps({**data, "views": views}))
    out = made.manifest.parent / "three_calibration.json"
    assert main(["calibrate", str(manifest), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists()
    assert ("2 of 3 laser views have their line on the board; the laser plane needs at "
            "least 3. Dropped: pattern.png + masked_laser.png: 0 stripe centres") in err[0]
    with pytest.raises(CalibrationError, match="Dropped: pattern.png"):
        run_calibration(manifest)


def test_a_margin_wider_than_ten_squares_is_refused(tmp_path: Path) -> None:
    manifest = tmp_path / "m.json"
    manifest.write_text(json.dumps({"pattern": {"columns": 9, "rows": 6, "square_mm": 6.0,
                                                "board_margin_mm": 61},
                                    "views": [{"board": "a.png"}]}))
    with pytest.raises(CalibrationError, match="board_margin_mm must be at most 10 squares"):
        run_calibration(manifest)


def test_the_real_set_paints_lines_where_the_plane_meets_each_board() -> None:
    """The painted images themselves: each painted line is upright-ish and long."""
    K = np.array([[1429.7, 0, 478.0], [0, 1430.4, 642.6], [0, 0, 1]])
    dist = np.array([0.027, -0.231, -0.0009, -0.0001, 0.509])
    plane = realset.painted_plane(K, dist)
    frame = cv2.imread(str(realset.REAL / f"frame{realset.PAINTED[0]}.jpg"))
    on, off = realset.paint(frame, K, dist, plane)
    diff = on[..., 2].astype(int) - off[..., 2]
    assert (diff.max(axis=1) > 100).sum() > 300  # lit rows
