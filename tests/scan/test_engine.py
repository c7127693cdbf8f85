"""The scan loop end to end, on short scans."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData

from stripescan.control import ControlConfig
from stripescan.parts import PartError, load_part
from stripescan.scan import ScanConfig, run_scan
from stripescan.scan.engine import SURFACE_ABORTED, SURFACE_SKIPPED_SHUTDOWN
from stripescan.scan.metrics import r_eff, r_in
from stripescan.scan.settle import settle_exposure
from stripescan.sim import Faults, SimulatedRig


def test_short_adaptive_scan_writes_files_that_read_back(tmp_path: Path) -> None:
    cfg = ScanConfig(part="plate_matt_ceramic", mode="adaptive", exposure_ms=0.3,
                     start_mm=10.0, stop_mm=14.0, step_mm=0.25)
    events = []
    result = run_scan(cfg, out_dir=tmp_path, on_frame=events.append)
    assert result.status == "finished"
    assert len(events) == len(result.records) >= 17
    report = json.loads((tmp_path / "report.json").read_text())
    cloud = PlyData.read(str(tmp_path / "cloud.ply"))
    assert cloud["vertex"].count == report["points"] == result.points.shape[0] > 10_000
    for prop in ("asw_px", "exposure_ms", "intensity", "frame"):
        assert prop in cloud["vertex"].data.dtype.names
    mesh = PlyData.read(str(tmp_path / "mesh.ply"))
    assert mesh["face"].count == report["metrics"]["mesh_faces"] > 0
    with open(tmp_path / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == report["metrics"]["frames"]
    # It starts under-exposed, reaches the band, and then stays there on a flat plate.
    assert rows[0]["valid"] == "0"
    assert sum(r["valid"] == "1" for r in rows) >= len(rows) - 4
    # Against the ground truth: the plate's top is at 4 mm.
    assert report["truth_rmse_mm"] < 0.02
    assert np.abs(result.points[:, 2] - 4.0).max() < 0.1
    assert events[-1].total_points == report["points"]


def test_fixed_scan_uses_every_frame_and_ratios_are_fractions(tmp_path: Path) -> None:
    cfg = ScanConfig(part="plate_brown_resin", mode="fixed", exposure_ms=14.0,
                     start_mm=20.0, stop_mm=22.0, step_mm=0.5)
    result = run_scan(cfg)
    assert all(r.exposure_ms == 14.0 for r in result.records)
    assert all(r.used for r in result.records)  # every frame gives points ...
    m = result.metrics
    # ... but none is valid: over-exposed, the ASW lies above the band
    assert not any(r.valid or r.in_band for r in result.records)
    assert m["R_in"] == 1.0 and m["in_band_fraction"] == 0.0
    assert (m["valid_frames"], m["invalid_frames"]) == (0, len(result.records))
    assert 0.0 < m["R_eff"] <= 1.0


@pytest.mark.parametrize("controller", ["linear", "secant"])
def test_reaches_the_band_from_ten_times_off(controller: str) -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=4)
    best = settle_exposure(rig, 30.0, start_ms=2.0)
    assert best is not None
    frames = {}
    for start in (best / 10, best * 10):
        counts = []
        for _ in range(1):
            n = _frames_to_band(rig, start, controller)
            counts.append(n)
        frames[start] = max(counts)
    assert max(frames.values()) <= 4, frames


def _frames_to_band(rig: SimulatedRig, start: float, controller: str) -> int:
    from stripescan.control import make_controller
    from stripescan.scan import measure_frame

    ctrl = make_controller(controller, ControlConfig())
    state = ctrl.initial_state(start)
    t = start
    for n in range(1, 20):
        frame = rig.capture(t, 30.0)
        m = measure_frame(frame.image, frame.exposure_ms, config=ctrl.config,
                          wide=ctrl.uses_wide_asw)
        if m.asw_px is not None and 8 <= m.asw_px <= 12:
            return n - 1  # iterations after the first frame
        state, t = ctrl.step(state, m)
    return 99


def test_secant_beats_linear_from_ten_times_off_both_ways() -> None:
    """Acceptance (issue 4, item 2): from 10x too short or too long on the matt plate,
    our controller needs fewer iterations than the linear one. From too long the
    first frame reads ~31 px (the BPNN's ceiling); the wide-window GF width lets
    the secant land in band in one step, where eq. 13 needs a recovery step first."""
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=4)
    best = settle_exposure(rig, 30.0, start_ms=2.0)
    assert best is not None
    for start in (best / 10, best * 10):
        lin = _frames_to_band(rig, start, "linear")
        sec = _frames_to_band(rig, start, "secant")
        assert lin <= 4 and sec < lin, (start, lin, sec)


def test_secant_needs_fewer_frames_than_linear_on_average() -> None:
    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=9)
    best = settle_exposure(rig, 30.0, start_ms=2.0)
    assert best is not None
    starts = [best / 10, best / 5, best * 5, best * 10]
    lin = sum(_frames_to_band(rig, s, "linear") for s in starts)
    sec = sum(_frames_to_band(rig, s, "secant") for s in starts)
    assert sec < lin, (lin, sec)


def test_abort_keeps_the_partial_run(tmp_path: Path) -> None:
    seen = []
    result = run_scan(ScanConfig(part="plate_matt_ceramic", exposure_ms=2.0, start_mm=10,
                                 stop_mm=20, step_mm=0.2),
                      on_frame=seen.append, should_abort=lambda: len(seen) >= 5, out_dir=tmp_path)
    assert result.status == "aborted"
    assert len(result.records) == 5
    assert PlyData.read(str(tmp_path / "cloud.ply"))["vertex"].count == result.points.shape[0]


def test_an_abort_after_acquisition_stops_the_surface_and_the_run_ends_aborted(
        tmp_path: Path) -> None:
    """The operator aborts while the surface is built (every frame taken): the run ends
    aborted, says why, and has its complete cloud but no mesh."""
    cfg = ScanConfig(part="plate_matt_ceramic", mode="fixed", exposure_ms=2.5, start_mm=10,
                     stop_mm=12, step_mm=0.25)
    frames = round((12 - 10) / 0.25) + 1
    seen: list[object] = []
    result = run_scan(cfg, on_frame=seen.append, should_abort=lambda: len(seen) >= frames,
                      out_dir=tmp_path)
    assert len(result.records) == frames  # acquisition was complete
    assert result.status == "aborted" and result.surface is None
    assert result.error == SURFACE_ABORTED
    report = json.loads((tmp_path / "report.json").read_text())
    assert (report["status"], report["error"], report["surface"]) == (
        "aborted", SURFACE_ABORTED, SURFACE_ABORTED)
    assert not (tmp_path / "mesh.ply").exists()
    assert PlyData.read(str(tmp_path / "cloud.ply"))["vertex"].count == result.points.shape[0]


def test_a_shutdown_after_acquisition_skips_the_surface(tmp_path: Path) -> None:
    cfg = ScanConfig(part="plate_matt_ceramic", mode="fixed", exposure_ms=2.5, start_mm=10,
                     stop_mm=12, step_mm=0.25)
    seen: list[object] = []
    result = run_scan(cfg, on_frame=seen.append, should_abort=lambda: len(seen) >= 9,
                      abort_reason=lambda: "stopping", out_dir=tmp_path)
    assert (result.status, result.error) == ("aborted", "stopping")
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["surface"] == SURFACE_SKIPPED_SHUTDOWN and report["status"] == "aborted"
    assert not (tmp_path / "mesh.ply").exists()


def test_a_device_fault_fails_the_run_and_keeps_its_data(tmp_path: Path) -> None:
    part = load_part("plate_matt_ceramic")
    rig = SimulatedRig(part, faults=Faults(stage_stall_at_mm=12.0))
    result = run_scan(ScanConfig(part=part.name, exposure_ms=2.5, start_mm=10, stop_mm=14,
                                 step_mm=0.5), rig=rig, out_dir=tmp_path)
    assert result.status == "failed"
    assert result.error is not None and "stalled" in result.error
    # 10..12 mm: 5 stage positions (the last one stalls); an out-of-band profile is
    # taken again at its position (issue 23), each retake a record
    assert len({r.stage_mm for r in result.records}) == 5
    assert len(result.records) == 5 + result.metrics["out_of_band"]["retaken_frames"]
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["status"] == "failed" and report["points"] == result.points.shape[0] > 0


def test_unknown_part_raises_before_running() -> None:
    with pytest.raises(PartError):
        run_scan(ScanConfig(part="no_such_part"))


def test_mesh_has_no_triangle_across_the_hole_behind_the_step() -> None:
    # Behind the block (y 40..48 mm, x 0..20 mm) the camera cannot see the base.
    result = run_scan(ScanConfig(part="step_block", mode="fixed", exposure_ms=2.0,
                                 start_mm=14.0, stop_mm=54.0, step_mm=0.5))
    from stripescan.geometry import delaunay_surface

    surf = delaunay_surface(result.points, step_y_mm=0.5)
    centroids = surf.vertices[surf.faces].mean(axis=1)
    in_hole = ((centroids[:, 0] > 2) & (centroids[:, 0] < 18) & (centroids[:, 1] > 41.5)
               & (centroids[:, 1] < 46.5))
    assert surf.faces.shape[0] > 1000
    assert not in_hole.any()
    assert result.metrics["holes"] >= 1


def test_adapting_the_stage_keeps_profile_spacing() -> None:
    cfg = dict(part="aluminum_stamped", mode="adaptive", exposure_ms=0.5, start_mm=2.0,
               stop_mm=12.0, step_mm=0.5)
    plain = run_scan(ScanConfig(**cfg, out_of_band="drop"))  # the paper's rule
    adapted = run_scan(ScanConfig(**cfg, out_of_band="drop", adapt_speed=True))
    assert adapted.metrics["spacing_max_mm"] <= 0.5 * 1.01
    assert plain.metrics["spacing_max_mm"] > adapted.metrics["spacing_max_mm"]
    # An operator's default retakes out-of-band profiles: its spacing holds too.
    retaken = run_scan(ScanConfig(**cfg))
    assert retaken.metrics["spacing_max_mm"] <= 0.5 * 1.01


def test_ratio_definitions() -> None:
    assert r_eff(640 * 10, 1280, 10) == 0.5
    assert r_eff(0, 1280, 0) == 0.0
    assert r_in(3, 12) == 0.25
    assert r_in(0, 0) == 0.0
