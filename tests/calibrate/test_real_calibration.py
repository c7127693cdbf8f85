"""Real images of a Ciclop scanner (tests/data/real_calibration, CC BY-SA 4.0, bq).

Measured here (docs/calibration.md): 16 of 16 views used, RMS 0.241 px,
fx 1429.7 px, fy 1430.4 px (std 0.6 px each), cx 478.0, cy 642.6 px.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from plyfile import PlyData

from stripescan.calibrate import CalibrationResult, board_stripe, run_calibration
from stripescan.geometry.chessboard import find_corners
from stripescan.geometry.planefit import fit_plane_ransac, plane_distances
from stripescan.imageio import read_stripe_image

REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
FRAMES = [str(REAL / f"frame{i}.jpg") for i in range(16)]


@pytest.fixture(scope="module")
def ciclop(tmp_path_factory: pytest.TempPathFactory) -> CalibrationResult:
    path = tmp_path_factory.mktemp("ciclop") / "manifest.json"
    path.write_text('{"pattern": {"columns": 11, "rows": 6, "square_mm": 13.0}, '
                    '"laser_channel": "red", "views": ['
                    + ", ".join(f'{{"board": "{f}"}}' for f in FRAMES) + "]}")
    return run_calibration(path)


def test_sixteen_views_give_a_sub_0_4_px_rms_and_fx_fy_near_1430(ciclop: CalibrationResult
                                                                   ) -> None:
    assert ciclop.views_used == 16
    assert ciclop.rms_px < 0.4
    assert all(v.rms_px is not None and v.rms_px < 0.5 for v in ciclop.views)
    fx, fy = ciclop.K[0, 0], ciclop.K[1, 1]
    assert 1420.0 < fx < 1440.0 and 1420.0 < fy < 1440.0
    assert abs(fx - fy) < 5.0  # square pixels
    # a portrait 960 x 1280 image: the principal point near its middle
    assert ciclop.size_wh == (960, 1280)
    assert abs(ciclop.K[0, 2] - 479.5) < 20 and abs(ciclop.K[1, 2] - 639.5) < 20
    assert (ciclop.std_intrinsics < 2.0).all()
    d = ciclop.to_dict()
    assert d["laser_plane_camera"] is None and d["camera"]["fx"] == fx
    assert d["uncertainties"]["fx_std_px"] == pytest.approx(ciclop.std_intrinsics[0])


def test_horus_laser_points_lie_on_a_plane_within_0_1_mm() -> None:
    vertex = PlyData.read(str(REAL / "laser_on_pattern_points.ply"))["vertex"]
    pts = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    assert pts.shape == (5975, 3)
    fit = fit_plane_ransac(pts, threshold_mm=0.5)
    assert fit.sigma_mm < 0.1
    assert fit.inlier_count > 0.99 * pts.shape[0]
    centre = pts.mean(axis=0)  # an independent fit: SVD of all the centred points
    _, _, vt = np.linalg.svd(pts - centre)
    n = vt[2] if vt[2] @ centre > 0 else -vt[2]
    assert np.degrees(np.arccos(min(1.0, float(n @ fit.normal)))) < 0.05
    assert abs(float(n @ centre) - fit.d_mm) < 0.1
    assert np.std(plane_distances(pts, n, float(n @ centre))) < 0.1


def test_the_laser_line_is_found_on_the_board(ciclop: CalibrationResult) -> None:
    board = read_stripe_image(REAL / "pattern.png", channel="gray")
    corners = find_corners(board, 11, 6)
    assert corners is not None
    laser = read_stripe_image(REAL / "pattern_laser-0-255-255-8.png", channel="red",
                              background=REAL / "pattern_laser-background-0-255-255-8.png")
    stripe = board_stripe(laser, corners, ciclop.K, ciclop.dist)
    assert stripe.orientation == "vertical"  # the portrait camera sees the line upright
    assert stripe.count > 200
    hull = cv2.convexHull(corners.astype(np.float32))
    assert all(cv2.pointPolygonTest(hull, (float(c), float(r)), False) >= 0
               for c, r in zip(stripe.cols, stripe.rows, strict=True))
    # the centres span most of the board's height, on one straight line
    top, bottom = corners[:, 1].min(), corners[:, 1].max()
    assert np.ptp(stripe.rows) > 0.8 * (bottom - top)
    slope, offset = np.polyfit(stripe.rows, stripe.cols, 1)
    assert np.std(stripe.cols - (slope * stripe.rows + offset)) < 0.5
    # Both lasers shine in this frame: two upright lines of laser - background cross the
    # board (the columns of the two largest summed differences, found independently).
    # The centres kept are those of one of them, none of the other.
    left, right = int(corners[:, 0].min()), int(corners[:, 0].max())
    profile = laser[int(top):int(bottom), left:right].astype(np.int64).sum(axis=0)
    first = int(np.argmax(profile))
    masked = profile.copy()
    masked[max(0, first - 40):first + 40] = 0
    lines = sorted([left + first, left + int(np.argmax(masked))])
    assert lines[1] - lines[0] > 200
    near = [np.abs(stripe.cols - c) < 10 for c in lines]
    assert near[0].all() != near[1].all() and not (near[0] & near[1]).any()


def test_the_cli_calibrates_the_real_camera(tmp_path: Path, write_manifest: Callable[..., Path],
                                            capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from stripescan.cli import main

    manifest = write_manifest([{"board": f} for f in FRAMES[:8]])
    out = tmp_path / "calibration.json"
    assert main(["calibrate", str(manifest), "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    assert printed["views_used"] == 8 and printed["rms_px"] < 0.4
    assert len(printed["per_view"]) == 8 and printed["manifest"] == "manifest.json"
    assert 1400 < printed["camera"]["fx"] < 1460


def test_a_warped_view_is_dropped_with_its_reason(tmp_path: Path,
                                                  write_manifest: Callable[..., Path]) -> None:
    """A real frame bent by a 2-px ripple no lens makes: its corners still found, the view
    dropped, and the others calibrate as before."""
    image = cv2.imread(FRAMES[5])
    rows, cols = np.indices(image.shape[:2], dtype=np.float32)
    map_x = cols + 2.0 * np.sin(rows / 40.0)
    map_y = rows + 2.0 * np.cos(cols / 55.0)
    cv2.imwrite(str(tmp_path / "warped.png"), cv2.remap(image, map_x, map_y, cv2.INTER_CUBIC))
    views = [{"board": f} for f in FRAMES[:5] + FRAMES[6:10]] + [{"board": "warped.png"}]
    res = run_calibration(write_manifest(views))
    warped = res.views[-1]
    assert warped.rms_px is not None and not warped.used
    assert warped.reason.startswith("outlier: rms ") and "x median" in warped.reason
    assert res.views_used == 9 and all(v.used and v.reason == "" for v in res.views[:-1])
    assert res.rms_px < 0.4 and 1420.0 < res.K[0, 0] < 1440.0


def test_the_cli_summary_names_the_numbers(tmp_path: Path, write_manifest: Callable[..., Path],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from stripescan.cli import main

    manifest = write_manifest([{"board": f} for f in FRAMES[:4]])
    out = tmp_path / "calibration.json"
    assert main(["calibrate", str(manifest), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("reprojection rms 0.") and lines[0].endswith("over 4 of 4 views")
    assert lines[1].startswith("fx 14") and " fy 14" in lines[1] and " +- " in lines[1]
    assert lines[2] == "camera only (no laser views): no laser plane"
    assert lines[-1] == f"wrote {out}"
