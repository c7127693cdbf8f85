"""`stripescan import fabscan` on a real FabScanPi turn (tests/data/real_turntable: every
5th frame), held against FabScanPi's own reconstruction of the same frames, and its bad
input refused with nothing written."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from plyfile import PlyData
from scipy.spatial import cKDTree

from stripescan.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "real_turntable"
FRAMES = DATA / "frames_every5"
CONFIG = DATA / "fabscan.config.json"


def _xyz(path: Path) -> np.ndarray:
    v = PlyData.read(str(path))["vertex"]
    return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)


def _object(points: np.ndarray) -> np.ndarray:
    """The figurine: z > 3 mm and within 45 mm of the axis (the plate left out)."""
    return points[(points[:, 2] > 3.0) & (np.hypot(points[:, 0], points[:, 1]) < 45.0)]


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("import") / "run"
    assert main(["import", "fabscan", str(FRAMES), "--config", str(CONFIG), "--out",
                 str(out)]) == 0
    return out


def test_the_cloud_lies_on_fabscanpis_reconstruction(imported: Path) -> None:
    ours = _object(_xyz(imported / "cloud.ply"))
    theirs = _object(_xyz(DATA / "fabscan_reconstruction_every5.ply"))
    d_ours, _ = cKDTree(theirs).query(ours)
    d_theirs, _ = cKDTree(ours).query(theirs)
    # measured on this subset with the measured sensor profile's thresholds: 0.149 /
    # 0.328 mm one way, 0.151 / 0.336 mm the other, 99.6 % of its object points (with
    # recording_theta_w's 31 px: 0.148 / 0.326, 0.151 / 0.340, 98.0 %; docs/real_scanners.md)
    for d in (d_ours, d_theirs):
        assert np.median(d) < 0.25
        assert np.percentile(d, 90) < 0.6
    assert len(ours) >= 0.9 * len(theirs)


def test_the_run_folder_is_ours_and_closed(imported: Path) -> None:
    report = json.loads((imported / "report.json").read_text())
    assert report["motion"] == "rotary" and report["status"] == "finished"
    assert report["import"]["frames_found"] == 21 and report["metrics"]["frames"] == 20
    assert report["metrics"]["centre_share"] > 0.9 and report["metrics"]["closed"] is True
    with open(imported / "frames" / "index.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["stage_mm"]) for r in rows] == pytest.approx([18.0 * i for i in range(20)])
    with open(imported / "frames.csv", newline="") as f:
        measured = list(csv.DictReader(f))
    assert [r["effective_columns"] for r in rows] == [m["effective_columns"] for m in measured]
    assert sum(int(r["effective_columns"]) for r in rows) > 0
    kept = cv2.imread(str(imported / "frames" / rows[3]["file"]), cv2.IMREAD_UNCHANGED)
    raw = cv2.imread(str(FRAMES / "20210213-230202_003.jpg"))[:, :, 2]
    assert kept.shape == raw.shape  # rotate + hflip, turned back: the JPEG's orientation
    assert np.array_equal(kept[:616], raw[:616]) and not kept[616:].any()  # laser half
    cal = json.loads((imported / "calibration.json").read_text())
    assert cal["motion"] == "rotary" and cal["turntable"]["profiles_per_turn"] == 20
    mesh = PlyData.read(str(imported / "mesh.ply"))
    faces = np.vstack(mesh["face"].data["vertex_indices"])
    assert len(faces) >= len(_object(_xyz(imported / "cloud.ply")))
    # closed: triangles join the last profile (frame 19) to the first (frame 0)
    vertices = np.stack([mesh["vertex"][k] for k in ("x", "y", "z")], axis=1)
    cloud = PlyData.read(str(imported / "cloud.ply"))["vertex"]
    frame_of = dict(zip(map(tuple, _xyz(imported / "cloud.ply")), cloud["frame"], strict=True))
    f = np.array([frame_of[tuple(v)] for v in vertices])[faces]
    assert np.any((f.min(axis=1) == 0) & (f.max(axis=1) == 19))
    assert set(np.unique(f.max(axis=1) - f.min(axis=1))) <= {0, 1, 19}


def test_reprocess_with_steger(imported: Path, tmp_path: Path) -> None:
    out = tmp_path / "steger"
    assert main(["reprocess", str(imported), "--centres", "steger", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["motion"] == "rotary" and report["config"]["centres"] == "steger"
    ours = _object(_xyz(out / "cloud.ply"))
    d, _ = cKDTree(_object(_xyz(DATA / "fabscan_reconstruction_every5.ply"))).query(ours)
    assert np.median(d) < 0.25


def _small_copy(tmp_path: Path, n: int = 4) -> tuple[Path, Path]:
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(n):
        name = f"20210213-230202_{i:03d}.jpg"
        shutil.copy(FRAMES / name, frames / name)
    config = tmp_path / "fabscan.config.json"
    shutil.copy(CONFIG, config)
    return frames, config


def _refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, frames: Path, config: Path,
             ) -> str:
    out = tmp_path / "out" / "run"  # its parent does not exist either
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["import", "fabscan", str(frames), "--config", str(config), "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("stripescan import: error: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    return err


def test_a_folder_without_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no frames here")
    assert "no FabScanPi frames" in _refused(capsys, tmp_path, empty, config)


def test_a_configuration_without_calibration(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    data = json.loads(config.read_text())
    data["calibration"]["laser_planes"] = []
    config.write_text(json.dumps(data))
    assert "no calibration" in _refused(capsys, tmp_path, frames, config)
    del data["calibration"]
    config.write_text(json.dumps(data))
    assert "no calibration" in _refused(capsys, tmp_path, frames, config)


def test_frames_the_camera_matrix_does_not_fit(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    for p in frames.iterdir():
        cv2.imwrite(str(p), cv2.resize(cv2.imread(str(p)), (820, 616)))
    assert "does not fit" in _refused(capsys, tmp_path, frames, config)
    data = json.loads(config.read_text())
    del data["camera"]["resolution"]  # then the principal point tells
    config.write_text(json.dumps(data))
    assert "principal point" in _refused(capsys, tmp_path, frames, config)


def test_frames_of_mixed_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    p = frames / "20210213-230202_002.jpg"
    cv2.imwrite(str(p), cv2.imread(str(p))[:1200])
    assert "one size" in _refused(capsys, tmp_path, frames, config)


def test_a_corrupt_jpeg(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    p = frames / "20210213-230202_002.jpg"
    p.write_bytes(p.read_bytes()[:20000])
    assert "20210213-230202_002.jpg" in _refused(capsys, tmp_path, frames, config)


def test_an_existing_run_folder_is_not_touched(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path)
    out = tmp_path / "run"
    out.mkdir()
    (out / "cloud.ply").write_text("an earlier run")
    assert main(["import", "fabscan", str(frames), "--config", str(config), "--out",
                 str(out)]) == 2
    assert "not an empty folder" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["cloud.ply"]
    assert (out / "cloud.ply").read_text() == "an earlier run"


def test_json_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames, config = _small_copy(tmp_path, n=5)
    out = tmp_path / "run"
    assert main(["import", "fabscan", str(frames), "--config", str(config), "--out", str(out),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report == json.loads((out / "report.json").read_text())
    assert report["motion"] == "rotary" and report["metrics"]["frames"] == 4
    assert report["metrics"]["points"] > 3000  # (five frames read as a 4-position turn)


def _cells_with_points(points: np.ndarray, frames: np.ndarray, per_turn: int) -> float:
    """An independent count: numpy's 2-D histogram over (frame, 1-mm height bins)."""
    z = points[:, 2]
    rows = max(1, int(np.ceil(z.max() - z.min())))
    edges = z.min() + np.arange(rows + 1, dtype=np.float64)
    edges[-1] = max(edges[-1], z.max())
    counts, _, _ = np.histogram2d(frames, z, bins=[np.arange(per_turn + 1) - 0.5, edges])
    return float(np.count_nonzero(counts) / counts.size)


def test_the_coverage_over_angle_and_height(imported: Path) -> None:
    report = json.loads((imported / "report.json").read_text())
    v = PlyData.read(str(imported / "cloud.ply"))["vertex"]
    points = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    frames = np.asarray(v["frame"], dtype=np.int64)
    per_turn = report["metrics"]["profiles_per_turn"]
    assert report["metrics"]["coverage"] == pytest.approx(
        _cells_with_points(points, frames, per_turn), abs=1e-9)
    # the figurine's sides (3..60 mm up, within 45 mm of the axis): every frame sees them
    # (measured: 0.998 of the 20 x 57 cells)
    sides = (points[:, 2] > 3.0) & (points[:, 2] < 60.0) & (np.hypot(points[:, 0], points[:, 1]) < 45.0)
    assert _cells_with_points(points[sides], frames[sides], per_turn) > 0.98
    from stripescan.geometry.turntable import turn_coverage
    assert turn_coverage(points[sides], frames[sides], per_turn) == pytest.approx(
        _cells_with_points(points[sides], frames[sides], per_turn), abs=1e-9)


def test_the_import_measures_its_sensor_profile(imported: Path) -> None:
    from stripescan.geometry.calibration import Calibration

    cal = Calibration.load(imported / "calibration.json")
    assert cal.sensor_profile is not None
    profile = cal.sensor_profile
    # the kept frames' size (the image turned: the laser line across the columns)
    first = cv2.imread(str(imported / "frames" / "000000.png"), cv2.IMREAD_GRAYSCALE)
    assert (profile.height_px, profile.width_px) == first.shape
    # a FabScanPi stripe is wider than the simulated sensor's 25 px
    assert profile.theta_w_px > 30.0 and profile.widths_px[1] > 25.0
    report = json.loads((imported / "report.json").read_text())
    assert report["import"]["sensor_profile"] == "measured"
    assert report["turntable"]["theta_w_px"] == pytest.approx(profile.theta_w_px)
    assert report["metrics"]["theta_w_px"] == pytest.approx(profile.theta_w_px)


def test_frames_that_give_no_profile_are_still_imported(tmp_path: Path) -> None:
    """Dark frames (nothing lit): no sensor profile can be measured; the turn is still
    imported, with recording_theta_w (the paper's 25 px for nothing lit), and says why."""
    frames, config = _small_copy(tmp_path)
    for p in frames.iterdir():
        cv2.imwrite(str(p), np.zeros_like(cv2.imread(str(p))))
    out = tmp_path / "run"
    assert main(["import", "fabscan", str(frames), "--config", str(config), "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["import"]["sensor_profile"].startswith("not measured: ")
    assert "sensor_profile" not in json.loads((out / "calibration.json").read_text())
    assert report["turntable"]["theta_w_px"] == 25.0 and report["metrics"]["points"] == 0
