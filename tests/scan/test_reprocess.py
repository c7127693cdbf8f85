"""Record and replay end to end: a recorded simulated run reprocessed (issue 12, acceptance 5)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from plyfile import PlyData

from stripescan.control import ControlConfig
from stripescan.geometry import triangulate
from stripescan.recording.replay import ReplayRig, read_frame_image, read_index
from stripescan.scan import FrameEvent, ScanConfig, measure_frame, run_scan
from stripescan.scan.reprocess import reprocess_run
from stripescan.stripe import extract_centers

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ScanConfig(part="step_block", mode="adaptive", exposure_ms=1.0, start_mm=10.0,
                    stop_mm=12.5, step_mm=0.5, keep_frames=True, label="recorded")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[np.ndarray]]:
    """A kept-frames run of 6 profiles, and the images the run saw, in order."""
    out = tmp_path_factory.mktemp("rec") / "run"
    images: list[np.ndarray] = []

    def keep(event: FrameEvent) -> None:
        images.append(event.image.copy())

    result = run_scan(CONFIG, out_dir=out, on_frame=keep)
    assert result.status == "finished" and result.points.shape[0] > 1000
    return out, images


def _cloud(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """x, y, z and the properties of a cloud.ply, parsed with plyfile."""
    v = PlyData.read(str(path))["vertex"].data
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    return xyz, {n: np.asarray(v[n]) for n in v.dtype.names if n not in "xyz"}


def _report(run: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((run / "report.json").read_text())
    return data


def test_frames_are_kept_as_captured(recorded: tuple[Path, list[np.ndarray]]) -> None:
    run, images = recorded
    rows = read_index(run)
    assert [r.index for r in rows] == list(range(len(images)))
    for row, image in zip(rows, images, strict=True):
        assert np.array_equal(read_frame_image(run / "frames" / row.file), image)
    report = _report(run)
    assert report["frames_kept"] is True and report["frames_kept_count"] == len(images)
    frames_csv = (run / "frames.csv").read_text().splitlines()
    assert len(frames_csv) == len(images) + 1
    assert (run / "calibration.json").is_file()


def test_same_settings_reproduce_the_cloud_point_for_point(
        recorded: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    run, _ = recorded
    result = reprocess_run(run, out_dir=tmp_path / "same")
    a, pa = _cloud(run / "cloud.ply")
    b, pb = _cloud(tmp_path / "same" / "cloud.ply")
    assert a.shape == b.shape and np.array_equal(a, b)
    for name in pa:
        assert np.array_equal(pa[name], pb[name]), name
    assert (tmp_path / "same" / "frames.csv").read_text() == (run / "frames.csv").read_text()
    report = _report(tmp_path / "same")
    assert report["config"]["keep_frames"] is False
    rep = report["metrics"]["reprocess"]
    assert rep["source"] == str(run)
    assert rep["settings"] == {"asw_method": "bpnn", "centres": "gravity"}
    assert rep["differences"]["identical"] is True
    assert rep["differences"]["mean_abs_dz_mm"] == 0.0
    assert report["truth_rmse_mm"] == _report(run)["truth_rmse_mm"]
    assert result.metrics["replay"]["requests"] == 0


def test_gf_changes_the_widths_and_only_what_follows_from_them(
        recorded: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    """GF widths replace the BPNN's: every frame's ASW is the GF width of its PNG, a
    frame is effective iff that width is in the band, and frames effective in both
    runs give the very same points (centres do not depend on the ASW method)."""
    run, images = recorded
    result = reprocess_run(run, asw_method="gf", out_dir=tmp_path / "gf")
    report = _report(tmp_path / "gf")
    assert report["config"]["asw_method"] == "gf"
    assert report["metrics"]["reprocess"]["settings"]["asw_method"] == "gf"
    lo, hi = CONFIG.band_px
    old = {r.index: r for r in read_index(run)}
    changed = 0
    for rec, image in zip(result.records, images, strict=True):
        gf = measure_frame(image, rec.exposure_ms, config=ControlConfig(), method="gf").asw_px
        assert rec.asw_px == pytest.approx(gf, abs=1e-4)
        assert rec.valid == (lo <= gf <= hi)
        changed += int(rec.asw_px != old[rec.index].asw_px)
    assert changed == len(images)  # every width differs (the BPNN's are recorded)
    a, pa = _cloud(run / "cloud.ply")
    b, pb = _cloud(tmp_path / "gf" / "cloud.ply")
    both = [r.index for r in result.records if r.valid and old[r.index].valid]
    assert both
    for f in both:
        assert np.array_equal(a[pa["frame"] == f], b[pb["frame"] == f])
    assert not np.array_equal(pa["asw_px"], pb["asw_px"])  # the points carry the GF width
    diff = report["metrics"]["reprocess"]["differences"]
    assert diff["valid_changed"] == sum(r.valid != old[r.index].valid for r in result.records)
    assert diff["mean_abs_asw_diff_px"] > 0


def test_steger_moves_points_by_sub_pixel_amounts(
        recorded: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    run, images = recorded
    result = reprocess_run(run, centres="steger", out_dir=tmp_path / "steger")
    assert _report(tmp_path / "steger")["config"]["centres"] == "steger"
    # the same frames are effective (the ASW is the BPNN's in both)
    assert [r.valid for r in result.records] == [r.valid for r in read_index(run)]
    # reference: Steger's rows against gravity's on the same image, and mm per row px
    g, s = extract_centers(images[1]), extract_centers(images[1], method="steger")
    _, ig, is_ = np.intersect1d(g.columns, s.columns, return_indices=True)
    moved = np.abs(s.rows[is_] - g.rows[ig])
    # sub-pixel on 99 % of the columns; a column at the end of a stripe, cut by the
    # block's edge, may differ by a pixel or two (1.8 px on one of 1045 here)
    assert 0 < np.percentile(moved, 99) < 1.0 and np.max(moved) < 3.0
    calib = ReplayRig(run).calibration
    row = float(np.median(g.rows))
    p = triangulate(np.array([640, 640]), np.array([row, row + 1.0]), calib, 10.5)
    mm_per_px = float(np.linalg.norm(p[1] - p[0]))
    diff = result.metrics["reprocess"]["differences"]
    assert diff["identical"] is False
    assert diff["matched_points"] > 0.95 * diff["points_source"]
    assert 0 < diff["mean_abs_dz_mm"] < 0.25 * mm_per_px


def test_cli_reprocess_and_its_bad_input(recorded: tuple[Path, list[np.ndarray]],
                                         tmp_path: Path) -> None:
    run, _ = recorded

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "stripescan", "reprocess", *args],
                              capture_output=True, text=True, timeout=300,
                              env={"PYTHONPATH": str(ROOT / "backend"), "PATH": "/usr/bin"})

    ok = cli(str(run), "--asw-method", "gf", "--out", str(tmp_path / "cli"))
    assert ok.returncode == 0, ok.stderr
    assert "identical cloud" in ok.stdout or "cloud differs" in ok.stdout
    assert _report(tmp_path / "cli")["config"]["asw_method"] == "gf"
    (tmp_path / "empty").mkdir()
    no_frames = tmp_path / "cli"  # a run folder that kept no frames
    for args, message in (
        ([str(tmp_path / "missing")], "not a run folder (no such directory)"),
        ([str(tmp_path / "empty")], "not a run folder (no report.json)"),
        ([str(no_frames)], "the run kept no frames"),
        ([str(run), "--out", str(run)], "must not be the recorded run's own folder"),
    ):
        bad = cli(*args)
        assert bad.returncode == 2, (args, bad.stderr)
        lines = bad.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], bad.stderr
    assert cli(str(run), "--centres", "nope").returncode == 2


def test_a_killed_run_keeps_what_it_had(tmp_path: Path) -> None:
    """Without close (a kill), every indexed frame is a whole, readable PNG."""
    from stripescan.parts import load_part
    from stripescan.recording.outputs import Recorder
    from stripescan.recording.records import FrameRecord
    from stripescan.sim import SimulatedRig

    rig = SimulatedRig(load_part("plate_matt_ceramic"))
    recorder = Recorder(tmp_path, rig=rig, keep_frames=True)
    frames = [rig.capture(1.0, 10.0 + 0.5 * i) for i in range(3)]
    for i, frame in enumerate(frames):
        recorder.frame(FrameRecord(index=i, time_s=0.0, stage_mm=frame.stage_mm,
                                   exposure_ms=1.0, asw_px=None, valid=False,
                                   effective_columns=0, points=0, next_exposure_ms=1.0), frame)
    recorder.drain()  # the writes have landed; a kill now loses nothing
    rows = read_index(tmp_path)  # read while the recorder still holds the files open
    assert len(rows) == 3
    for row, frame in zip(rows, frames, strict=True):
        assert np.array_equal(read_frame_image(tmp_path / "frames" / row.file), frame.image)
    recorder.close()


def test_the_replay_rig_kind_scans_a_recording_again(
        recorded: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    """``--rig replay``: the same run on its own recording gives its own points; a run
    on another part is refused at its start; asking for other exposures is answered
    with the nearest recorded frame and said so."""
    from stripescan.devices import DeviceConfig, rig_factory

    run, _ = recorded
    factory = rig_factory("replay", DeviceConfig(replay_dir=run))
    again = run_scan(CONFIG, rig_factory=factory, out_dir=tmp_path / "again")
    original, _ = _cloud(run / "cloud.ply")
    assert np.array_equal(again.points, original)
    assert again.metrics["replay"]["answered_with_nearest"] == 0

    other = ScanConfig(part="plate_matt_ceramic", mode="fixed", exposure_ms=1.0,
                       start_mm=10.0, stop_mm=11.0, step_mm=0.5)
    refused = run_scan(other, rig_factory=factory)
    assert refused.status == "failed" and "recorded 'step_block'" in (refused.error or "")

    brighter = ScanConfig(part="step_block", mode="fixed", exposure_ms=4.0, start_mm=10.0,
                          stop_mm=12.5, step_mm=0.5)
    replayed = run_scan(brighter, rig_factory=factory)
    log = replayed.metrics["replay"]
    assert log["answered_with_nearest"] == len(replayed.records) > 0
    recorded_ms = np.array([row.exposure_ms for row in read_index(run)])
    for r in replayed.records:  # each frame carries a recorded exposure, not the one asked
        assert np.min(np.abs(recorded_ms - r.exposure_ms)) < 1e-6


def test_a_reprocessed_run_names_the_calibration_its_recording_used(tmp_path: Path) -> None:
    """A run recorded with a measured calibration (here: the truth with the camera 0.3 mm
    along x, named as the workstation names it) reprocesses with that calibration: the
    same cloud, and its report names it, not "rig"."""
    from dataclasses import replace

    from stripescan.devices import simulated_rig, with_calibration
    from stripescan.parts import load_part
    from stripescan.sim import SimulatedRig

    truth = SimulatedRig(load_part("step_block")).calibration
    t = truth.t_sensor_camera
    moved = replace(truth, t_sensor_camera=(t[0] + 0.3, t[1], t[2]))
    name = {"id": "f" * 32, "rms_px": 0.05, "plane_sigma_mm": 0.02}
    source = tmp_path / "measured"
    run = run_scan(CONFIG, out_dir=source,
                   rig_factory=with_calibration(simulated_rig, moved, name=name))
    assert _report(source)["calibration"] == name
    out = tmp_path / "again"
    reprocess_run(source, out_dir=out)
    assert _report(out)["calibration"] == name
    xyz, _ = _cloud(out / "cloud.ply")
    assert np.array_equal(xyz, run.points)
