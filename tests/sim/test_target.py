"""Simulated calibration targets, checked with OpenCV and closed-form geometry and
radiometry, independently of the renderer."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from stripescan.cli import main
from stripescan.parts import load_part
from stripescan.sim import LaserModel, Optics, SensorModel, SimulatedRig, target
from stripescan.sim import board as bd

SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)


@pytest.fixture(scope="module")
def calib_set(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("calib_set")
    t0, cpu0 = time.perf_counter(), time.process_time()
    manifest_path = target.render_calibration_set(out)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    manifest = json.loads(manifest_path.read_text())
    truth = json.loads((out / "truth.json").read_text())
    print(f"\ncalibration set: {len(manifest['views'])} views in {seconds:.1f} s "
          f"({seconds / len(manifest['views']):.2f} s per view, CPU {cpu:.1f} s)")
    corners = {v["board"]: _corners(_read(out, v["board"]), manifest["pattern"])
               for v in manifest["views"]}
    return {"dir": out, "manifest": manifest, "truth": truth, "corners": corners,
            "poses": {v["board"]: v for v in truth["views"]}}


def _K(truth: dict[str, Any]) -> np.ndarray:
    return np.array([[truth["fx"], 0.0, truth["cx"]], [0.0, truth["fy"], truth["cy"]],
                     [0.0, 0.0, 1.0]])


def _object_points(pattern: dict[str, Any]) -> np.ndarray:
    j, i = np.mgrid[0:pattern["rows"], 0:pattern["columns"]]
    return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], -1) * pattern["square_mm"]


def _project(pose: dict[str, Any], points: np.ndarray, K: np.ndarray) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(np.asarray(pose["R_cb"]))
    px, _ = cv2.projectPoints(points, rvec, np.asarray(pose["t_cb_mm"]), K, np.zeros(5))
    return px.reshape(-1, 2)


def _corners(image: np.ndarray, pattern: dict[str, Any]) -> np.ndarray | None:
    found, corners = cv2.findChessboardCorners(image, (pattern["columns"], pattern["rows"]))
    if not found:
        return None
    return cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), SUBPIX).reshape(-1, 2)


def _read(directory: Path, name: str) -> np.ndarray:
    image = cv2.imread(str(directory / name), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.dtype == np.uint8 and image.shape == (960, 1280), name
    return image


def test_manifest_lists_the_views_and_truth_matches_the_rig(calib_set: dict[str, Any]) -> None:
    manifest, truth, out = calib_set["manifest"], calib_set["truth"], calib_set["dir"]
    assert manifest["laser_channel"] == "gray"
    assert manifest["pattern"] == {"columns": 9, "rows": 6, "square_mm": 6.0,
                                   "board_thickness_mm": 3.0}
    views = manifest["views"]
    assert sum("laser" not in v for v in views) == 12
    laser = [v for v in views if "laser" in v]
    assert len(laser) == 6 and sum(v["reference"] for v in laser) == 1
    for v in views:
        for key in ("board", "laser", "laser_off"):
            if key in v:
                assert not Path(v[key]).is_absolute() and (out / v[key]).is_file()
    rig = SimulatedRig(load_part("plate_matt_ceramic"))
    cal = rig.calibration
    R, t = np.asarray(truth["R_sensor_camera"]), np.asarray(truth["t_sensor_camera_mm"])
    np.testing.assert_allclose(R, cal.R)
    np.testing.assert_allclose(t, cal.t)
    assert (truth["fx"], truth["fy"], truth["cx"], truth["cy"]) == (cal.fx, cal.fy, cal.cx, cal.cy)
    # The laser plane y_s = 0 in the camera frame: n_c . X_c = d for the camera-frame
    # image of two points of the plane, and d is the camera centre's distance to it.
    n_c, d = np.asarray(truth["laser_plane_camera"]["normal"]), truth["laser_plane_camera"]["d_mm"]
    for X_s in ([0.0, 0.0, 0.0], [30.0, 0.0, 12.0]):
        assert n_c @ (R.T @ (np.asarray(X_s) - t)) == pytest.approx(d)
    assert d == pytest.approx(abs(t[1])) and d > 0
    np.testing.assert_allclose(R @ np.asarray(truth["scan_dir_camera"]), [0.0, 1.0, 0.0], atol=1e-12)


def test_placements_move_only_with_the_stage(calib_set: dict[str, Any]) -> None:
    truth, poses = calib_set["truth"], calib_set["poses"]
    R_sc = np.asarray(truth["R_sensor_camera"])
    scan_c = np.asarray(truth["scan_dir_camera"])
    laser = [v for v in calib_set["manifest"]["views"] if "laser" in v]
    by_placement: dict[str, list[dict[str, Any]]] = {}
    for v in laser:
        by_placement.setdefault(v["placement"], []).append(v)
    assert len(by_placement) == 3
    normals = []
    for views in by_placement.values():
        a, b = (poses[v["board"]] for v in views)
        np.testing.assert_allclose(a["R_cb"], b["R_cb"], atol=1e-12)
        # X_s = X_p - stage_mm * scan_dir_s: the board moves along -scan_dir as stage_mm grows.
        shift = np.subtract(b["t_cb_mm"], a["t_cb_mm"])
        np.testing.assert_allclose(shift, -(b["stage_mm"] - a["stage_mm"]) * scan_c, atol=1e-9)
        normals.append(R_sc @ np.asarray(a["R_cb"])[:, 2])
    ref = next(v for v in laser if v["reference"])
    pose = poses[ref["board"]]
    # Flat on the stage: the face looks up (z_b = -z_s) at the board's thickness.
    np.testing.assert_allclose(R_sc @ np.asarray(pose["R_cb"])[:, 2], [0.0, 0.0, -1.0], atol=1e-12)
    origin_s = R_sc @ np.asarray(pose["t_cb_mm"]) + np.asarray(truth["t_sensor_camera_mm"])
    assert origin_s[2] == pytest.approx(calib_set["manifest"]["pattern"]["board_thickness_mm"])
    tilts = sorted(np.degrees(np.arccos(abs(n[2]))) for n in normals)
    assert tilts[0] < 1e-6 and all(15.0 <= a <= 25.0 for a in tilts[1:])
    assert np.degrees(np.arccos(abs(normals[1] @ normals[2]))) > 10.0  # different axes


def test_opencv_finds_every_board_where_the_truth_projects(calib_set: dict[str, Any]) -> None:
    manifest = calib_set["manifest"]
    K, obj = _K(calib_set["truth"]), _object_points(manifest["pattern"])
    rms_all = []
    for v in manifest["views"]:
        corners = calib_set["corners"][v["board"]]
        assert corners is not None, f"{v['board']}: no chessboard found"
        expected = _project(calib_set["poses"][v["board"]], obj, K)
        # OpenCV may start from either end of the board: compare with the nearer order.
        rms = min(np.sqrt(np.mean(np.sum((c - expected) ** 2, axis=1)))
                  for c in (corners, corners[::-1]))
        rms_all.append(rms)
        margin = min(expected.min(), 1279 - expected[:, 0].max(), 959 - expected[:, 1].max())
        assert margin >= target.CORNER_MARGIN_PX
    print(f"\ncorner RMS vs truth: median {np.median(rms_all):.3f} px, max {max(rms_all):.3f} px")
    assert max(rms_all) < 0.3


def test_calibrate_camera_recovers_the_true_intrinsics(calib_set: dict[str, Any]) -> None:
    manifest, truth = calib_set["manifest"], calib_set["truth"]
    obj = _object_points(manifest["pattern"]).astype(np.float32)
    image_points = []
    for v in manifest["views"]:
        if "laser" not in v:
            corners = calib_set["corners"][v["board"]]
            assert corners is not None
            image_points.append(corners.astype(np.float32))
    assert len(image_points) == 12
    rms, K, dist, _, _ = cv2.calibrateCamera([obj] * len(image_points), image_points,
                                             (1280, 960), None, None)
    fx_err, fy_err = K[0, 0] / truth["fx"] - 1.0, K[1, 1] / truth["fy"] - 1.0
    print(f"\ncalibrateCamera: rms {rms:.3f} px, fx {100 * fx_err:+.3f} %, fy {100 * fy_err:+.3f} %, "
          f"cx {K[0, 2] - truth['cx']:+.2f} px, cy {K[1, 2] - truth['cy']:+.2f} px")
    assert rms < 0.3
    assert abs(fx_err) < 0.005 and abs(fy_err) < 0.005
    assert abs(K[0, 2] - truth["cx"]) < 2.0 and abs(K[1, 2] - truth["cy"]) < 2.0


def _true_stripe_rows(truth: dict[str, Any], pose: dict[str, Any], cols: np.ndarray) -> np.ndarray:
    """Rows where the line (laser plane ∩ board plane) projects, at these columns."""
    n = np.asarray(truth["laser_plane_camera"]["normal"])
    d = truth["laser_plane_camera"]["d_mm"]
    nb = np.asarray(pose["R_cb"])[:, 2]
    db = nb @ np.asarray(pose["t_cb_mm"])
    direction = np.cross(n, nb)
    p0 = np.linalg.solve(np.array([n, nb, direction]), [d, db, 0.0])
    P = p0 + np.linspace(-300.0, 300.0, 60001)[:, None] * direction
    u = truth["fx"] * P[:, 0] / P[:, 2] + truth["cx"]
    v = truth["fy"] * P[:, 1] / P[:, 2] + truth["cy"]
    order = np.argsort(u)
    return np.interp(cols, u[order], v[order])


def test_stripe_lies_where_the_laser_plane_meets_the_board(calib_set: dict[str, Any]) -> None:
    out, truth = calib_set["dir"], calib_set["truth"]
    for v in (v for v in calib_set["manifest"]["views"] if "laser" in v):
        off = _read(out, v["laser_off"])
        diff = _read(out, v["laser"]).astype(np.int32) - off
        # The lamp lights the board in the pair too (its white squares), under the stripe.
        assert (off > SensorModel().black_level_dn + 10).sum() > 20000
        cols = np.nonzero(diff.max(axis=0) > 60)[0]
        assert cols.size > 300, f"{v['laser']}: stripe in {cols.size} columns"
        offset = diff[:, cols].argmax(axis=0) - _true_stripe_rows(truth, calib_set["poses"][v["board"]], cols)
        print(f"\n{v['laser']}: {cols.size} columns, argmax - truth: median {np.median(offset):+.2f}, "
              f"|.| 95 % {np.percentile(np.abs(offset), 95):.2f} px")
        assert abs(np.median(offset)) < 0.5
        assert np.percentile(np.abs(offset), 95) <= 1.0
        # Sub-pixel: a parabola through the peak and its neighbours, unbiased on average.
        # (Where a square's edge runs inside the stripe the peak leans to the white side,
        # by up to ~1.5 px, as on a real board: the tail, not the bulk.)
        peak = diff[:, cols].argmax(axis=0)
        y0, y1, y2 = (diff[peak + k, cols].astype(np.float64) for k in (-1, 0, 1))
        sub = peak + 0.5 * (y0 - y2) / np.minimum(y0 - 2 * y1 + y2, -1.0)
        err = sub - _true_stripe_rows(truth, calib_set["poses"][v["board"]], cols)
        p50, p90 = np.percentile(np.abs(err), [50, 90])
        print(f"  sub-pixel peak - truth: mean {err.mean():+.3f}, rms {np.sqrt(np.mean(err**2)):.3f}, "
              f"|.| median {p50:.3f}, 90 % {p90:.3f} px")
        assert abs(err.mean()) < 0.1 and p50 < 0.15 and p90 < 0.35
        # Away from the stripe the lamp's light cancels: laser-on minus laser-off is noise.
        assert np.abs(diff[:, cols][np.abs(np.arange(960)[:, None] - diff[:, cols].argmax(0)) > 30]).max() < 30


def _square_centres(pattern: dict[str, Any], black: bool) -> np.ndarray:
    """Board points at the centres of the black (or white) squares, mm."""
    s = pattern["square_mm"]
    a, b = np.mgrid[0:pattern["columns"] + 1, 0:pattern["rows"] + 1]
    pick = ((a + b) % 2 == 0) == black
    return np.stack([(a[pick] - 0.5) * s, (b[pick] - 0.5) * s, np.zeros(pick.sum())], -1)


def _expected_electrons(truth: dict[str, Any], px: np.ndarray, albedo: float) -> np.ndarray:
    """The camera equation for Lambertian paper under the lamp, e-, at pixel positions."""
    sensor, optics, laser = SensorModel(), Optics(), LaserModel()
    radiance = truth["lamp_irradiance_w_m2"] * albedo / np.pi
    tan2 = ((px[:, 0] - truth["cx"]) / truth["fx"]) ** 2 + ((px[:, 1] - truth["cy"]) / truth["fy"]) ** 2
    e_pix = radiance * np.pi / (4 * optics.f_number**2) / (1 + tan2) ** 2
    photons = e_pix * (sensor.pixel_um * 1e-6) ** 2 * truth["exposure_board_ms"] * 1e-3 * (
        laser.wavelength_nm * 1e-9 / (6.62607015e-34 * 299792458.0))
    return photons * sensor.quantum_efficiency + sensor.dark_current_e_s * truth["exposure_board_ms"] * 1e-3


def test_squares_follow_the_camera_equation(calib_set: dict[str, Any]) -> None:
    out, truth, manifest = calib_set["dir"], calib_set["truth"], calib_set["manifest"]
    K, sensor = _K(truth), SensorModel()
    for name in ("board_03.png", "laser_00_board.png"):
        image, pose = _read(out, name).astype(np.float64), calib_set["poses"][name]
        white_px = _project(pose, _square_centres(manifest["pattern"], False), K)
        black_px = _project(pose, _square_centres(manifest["pattern"], True), K)
        patch = np.mgrid[-3:4, -3:4].reshape(2, -1).T  # 7 x 7 pixels around each centre
        for px, is_white in ((white_px, True), (black_px, False)):
            idx = np.rint(px).astype(int)
            values = image[idx[:, 1, None] + patch[None, :, 0], idx[:, 0, None] + patch[None, :, 1]]
            electrons = _expected_electrons(truth, px, truth["albedo"]["white" if is_white else "black"])
            expected_dn = electrons * sensor.gain_dn_per_e - sensor.black_clamp_dn + sensor.black_level_dn
            if is_white:
                # Shot noise ~3 DN per pixel: a 49-pixel mean within 1.5 DN.
                np.testing.assert_allclose(values.mean(axis=1), expected_dn, atol=1.5)
                assert 170 < expected_dn.mean() < 190
            else:
                # Black toner: its signal stays below the black clamp, so it reads the black level.
                assert expected_dn.max() < sensor.black_level_dn - 20
                assert np.all(values == sensor.black_level_dn)


def test_albedo_ratio_reaches_the_image_without_the_clamp() -> None:
    rig = target.TargetRig.default()
    board = bd.Chessboard()
    R_sb, t_sb = target.board_view_pose(rig.calibration, board, 2)
    scene = rig.scene(None)
    albedo = bd.albedo_image(rig.calibration, board, R_sb, t_sb)
    ambient = bd.ambient_electrons(scene, albedo, irradiance_w_m2=4.0, exposure_ms=18.0)
    sensor = SensorModel(black_clamp_dn=0.0, black_level_dn=0.0)
    image = bd.expose(sensor, ambient, None, exposure_ms=18.0,
                      rng=np.random.default_rng(1)).astype(np.float64)
    K = rig.calibration.K
    R_cb = rig.calibration.R.T @ R_sb
    t_cb = rig.calibration.R.T @ (t_sb - rig.calibration.t)
    pose = {"R_cb": R_cb, "t_cb_mm": t_cb}
    pattern = {"columns": board.columns, "rows": board.rows, "square_mm": board.square_mm}
    means = []
    for black in (False, True):
        idx = np.rint(_project(pose, _square_centres(pattern, black), K)).astype(int)
        means.append(np.mean([image[r - 3:r + 4, c - 3:c + 4].mean() for c, r in idx]))
    # DN ~ (albedo * S + dark) * K - 0.5..0.5 rounding: the ratio of the albedos, 16.
    assert means[0] / means[1] == pytest.approx(0.80 / 0.05, rel=0.03)


def test_homography_matches_the_calibrations_rays() -> None:
    rig = target.TargetRig.default()
    cal, board = rig.calibration, bd.Chessboard()
    R_sb, t_sb = target.board_view_pose(cal, board, 5)
    rows, cols = np.array([0.0, 480.3, 959.0, 100.7]), np.array([0.0, 640.2, 1279.0, 1000.1])
    H = bd.board_homography(cal, R_sb, t_sb)
    uvw = H @ np.stack([cols, rows, np.ones_like(rows)])
    via_h = (uvw[:2] / uvw[2]).T
    rays = cal.rays_sensor(rows, cols)
    n = R_sb[:, 2]
    s = ((t_sb - cal.t) @ n) / (rays @ n)
    X_b = (cal.t + s[:, None] * rays - t_sb) @ R_sb
    np.testing.assert_allclose(via_h, X_b[:, :2], atol=1e-9)
    assert np.abs(X_b[:, 2]).max() < 1e-9


def test_same_seed_same_files(tmp_path: Path, calib_set: dict[str, Any]) -> None:
    for name in ("a", "b"):
        t0 = time.perf_counter()
        target.render_calibration_set(tmp_path / name, seed=0, board_views=1, laser_views=2)
        print(f"\nset of 1 board + 2 laser views: {time.perf_counter() - t0:.2f} s")
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "b").iterdir())
    assert len(files) == 1 + 2 * 3 + 2
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    # The first board view's pose and seed are those of the full set: the same image.
    assert (tmp_path / "a" / "board_00.png").read_bytes() == (
        calib_set["dir"] / "board_00.png").read_bytes()
    # Another seed, other noise.
    target.render_calibration_set(tmp_path / "c", seed=1, board_views=1, laser_views=0)
    assert (tmp_path / "c" / "board_00.png").read_bytes() != (
        tmp_path / "a" / "board_00.png").read_bytes()


def test_generated_board_poses_are_seen_and_varied() -> None:
    rig, board = target.TargetRig.default(), bd.Chessboard()
    cal = rig.calibration
    normals = []
    for k in range(target.MAX_BOARD_VIEWS):
        R_sb, t_sb = target.board_view_pose(cal, board, k)
        target.check_board_view(cal, board, R_sb, t_sb, f"view {k}")
        normals.append(cal.R.T @ R_sb[:, 2])  # board normal, camera frame
    tilt = np.degrees(np.arccos([n[2] for n in normals]))
    assert 19.0 <= tilt.min() and tilt.max() <= 35.0
    # The first 12 views are tilted about axes all around: no gap of 60 deg in azimuth.
    azimuth = np.sort(np.degrees(np.arctan2([n[1] for n in normals[:12]], [n[0] for n in normals[:12]])))
    assert np.diff(np.append(azimuth, azimuth[0] + 360.0)).max() < 60.0
    # All four placements (8 laser views) are seen and crossed by the laser.
    assert len(target.laser_poses(rig, board, 2 * len(target.PLACEMENTS))) == 8


def test_bad_requests_and_poses_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="laser_views must be even"):
        target.render_calibration_set(tmp_path / "x", laser_views=3)
    with pytest.raises(ValueError, match=r"board_views must be within \[0, 16\], got 17"):
        target.render_calibration_set(tmp_path / "x", board_views=17)
    assert not (tmp_path / "x").exists()
    rig, board = target.TargetRig.default(), bd.Chessboard()
    cal = rig.calibration
    R_sb, t_sb = target.board_view_pose(cal, board, 0)
    with pytest.raises(ValueError, match="board_x: an inner corner falls within 40 px"):
        target.check_board_view(cal, board, R_sb, t_sb + np.array([45.0, 0.0, 0.0]), "board_x")
    with pytest.raises(ValueError, match="below the stage top"):
        target.check_board_view(cal, board, R_sb, t_sb - np.array([0.0, 0.0, 40.0]), "board_y")
    R_flat, t_flat = target.placement_pose(board, target.PLACEMENTS[0])
    # Moved 40 mm along the stage the laser line misses the corners' field.
    assert target.laser_crossing_mm(board, R_flat, t_flat - 90.0 * cal.scan_dir) == 0.0
    assert target.laser_crossing_mm(board, R_flat, t_flat - 50.0 * cal.scan_dir) > 40.0


def test_cli_renders_a_set_and_refuses_mixed_options(tmp_path: Path, capsys) -> None:
    out = tmp_path / "set"
    assert main(["render", "--calibration-set", str(out), "--board-views", "1",
                 "--laser-views", "0", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == {"manifest": str(out / "manifest.json"), "views": 1}
    assert (out / "truth.json").is_file()
    assert main(["render", "--calibration-set", str(out), "--part", "sphere"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["stripescan render: error: --calibration-set renders its own views: drop --part"]
    assert main(["render", "--calibration-set", str(out), "--laser-views", "5"]) == 2
    assert "laser_views must be even" in capsys.readouterr().err
    assert main(["render", "--part", "sphere"]) == 2
    assert "required: --exposure-ms, --out" in capsys.readouterr().err

