"""SceneViewer: port handling, runs, throttled updates, layouts, clean stop."""

from __future__ import annotations

import socket
import time
import urllib.request
from collections.abc import Iterator

import numpy as np
import pytest

from stripescan.parts import PartError, load_part
from stripescan.viewer import CHUNK_POINTS, SIDE_BY_SIDE_GAP_MM, SceneViewer, width_colors


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def _profile(y_mm: float, n: int = 1280) -> np.ndarray:
    return np.c_[np.linspace(-45.0, 45.0, n), np.full(n, y_mm), np.full(n, 4.0)]


@pytest.fixture()
def viewer() -> Iterator[SceneViewer]:
    v = SceneViewer(port=_free_port(), min_update_interval_s=0.2)
    v.start()
    yield v
    v.stop()


def _wait_for(predicate, timeout_s: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError("condition not met in time")


def test_start_binds_the_requested_port_and_serves_the_client() -> None:
    port = _free_port()
    v = SceneViewer(port=port)
    v.start()
    try:
        assert v.port == port
        assert v.running
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as resp:
            assert resp.status == 200
            assert b"<html" in resp.read(4096).lower()
    finally:
        v.stop()
    assert not v.running
    assert _port_is_free(port)


def test_stop_is_idempotent_and_a_viewer_can_start_again() -> None:
    port = _free_port()
    v = SceneViewer(port=port)
    v.start()
    v.stop()
    v.stop()
    v.start()
    assert v.port == port
    v.stop()
    assert _port_is_free(port)


def test_a_taken_port_is_refused_with_a_clear_message() -> None:
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        port = int(blocker.getsockname()[1])
        v = SceneViewer(port=port)
        with pytest.raises(RuntimeError, match=rf"port {port} on 127.0.0.1 is in use"):
            v.start()
        assert not v.running
        assert v.port == port


def test_port_zero_picks_a_free_port() -> None:
    v = SceneViewer(port=0)
    v.start()
    try:
        assert v.port > 0
    finally:
        port = v.port
        v.stop()
    assert _port_is_free(port)


def test_double_start_and_calls_before_start_are_refused() -> None:
    v = SceneViewer(port=0)
    with pytest.raises(RuntimeError, match="not running"):
        v.begin_run("a", "a", "plate_matt_ceramic")
    v.start()
    try:
        with pytest.raises(RuntimeError, match="already running"):
            v.start()
    finally:
        v.stop()


def test_points_accumulate_and_updates_are_throttled(viewer: SceneViewer) -> None:
    viewer.begin_run("r1", "adaptive", "plate_matt_ceramic")
    t0 = time.monotonic()
    n = 0
    for i in range(60):  # ~0.6 s of frames at 100 fps
        pts = _profile(5.0 + 0.2 * i)
        viewer.add_points("r1", pts, np.full(len(pts), 10.0))
        n += len(pts)
        time.sleep(0.01)
    elapsed = time.monotonic() - t0
    assert viewer.point_count("r1") == n
    _wait_for(lambda: viewer.stats()["runs"]["r1"]["updates"] >= 1)
    updates = viewer.stats()["runs"]["r1"]["updates"]
    # At most one update per 0.2 s (plus the one at the start of the window).
    assert 1 <= updates <= int(elapsed / 0.2) + 2
    viewer.end_run("r1")
    run = viewer.stats()["runs"]["r1"]
    assert run["ended"]
    assert run["chunks"] == -(-n // CHUNK_POINTS)


def test_queued_points_are_sent_without_further_calls(viewer: SceneViewer) -> None:
    viewer.begin_run("r1", "late", "plate_matt_ceramic")
    viewer.add_points("r1", _profile(10.0), np.full(1280, 9.0))
    _wait_for(lambda: viewer.stats()["runs"]["r1"]["chunks"] == 1, timeout_s=2.0)


def test_large_clouds_are_split_into_chunks(viewer: SceneViewer) -> None:
    viewer.begin_run("big", "big", "sphere")
    rng = np.random.default_rng(0)
    n = 2 * CHUNK_POINTS + 123
    pts = rng.uniform(0.0, 50.0, (n, 3))
    viewer.add_points("big", pts[: n // 2], rng.uniform(5, 15, n // 2))
    viewer.add_points("big", pts[n // 2 :], np.full(n - n // 2, np.nan))
    viewer.end_run("big")
    run = viewer.stats()["runs"]["big"]
    assert run["points"] == n
    assert run["chunks"] == 3


def test_non_finite_points_are_dropped(viewer: SceneViewer) -> None:
    viewer.begin_run("r", "r", "plate_matt_ceramic")
    pts = _profile(10.0, n=10)
    pts[3] = np.nan
    viewer.add_points("r", pts, np.full(10, 10.0))
    assert viewer.point_count("r") == 9


def test_bad_input_is_refused(viewer: SceneViewer) -> None:
    with pytest.raises(KeyError, match="'nope' is not in the 3D view"):
        viewer.add_points("nope", np.zeros((1, 3)), np.zeros(1))
    with pytest.raises(PartError):
        viewer.begin_run("x", "x", "no_such_part")
    viewer.begin_run("r", "r", "plate_matt_ceramic")
    with pytest.raises(ValueError, match=r"points: must have shape \(N, 3\)"):
        viewer.add_points("r", np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match=r"asw_px: must have shape \(4,\)"):
        viewer.add_points("r", np.zeros((4, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="faces: indices must be within 0..2"):
        viewer.set_surface("r", np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="layout: must be overlay or side_by_side"):
        viewer.show_runs(["r"], "stacked")  # type: ignore[arg-type]


def test_surface_and_end(viewer: SceneViewer) -> None:
    viewer.begin_run("r", "r", "plate_matt_ceramic")
    viewer.add_points("r", _profile(10.0), np.full(1280, 10.0))
    vertices = np.array([[0.0, 0.0, 4.0], [10.0, 0.0, 4.0], [0.0, 10.0, 4.0]])
    viewer.set_surface("r", vertices, np.array([[0, 1, 2]]))
    viewer.end_run("r")
    run = viewer.stats()["runs"]["r"]
    assert run["surface"] and run["ended"] and run["chunks"] == 1


def test_side_by_side_offsets_by_part_width_plus_gap(viewer: SceneViewer) -> None:
    ids = ["ta", "tb", "ad"]
    for run_id in ids:
        viewer.begin_run(run_id, run_id, "plate_matt_ceramic")
        viewer.end_run(run_id)
    assert viewer.stats()["shown"] == ["ad"]  # a new run is shown alone

    missing = viewer.show_runs([*ids, "gone"], "side_by_side")
    assert missing == ["gone"]
    stats = viewer.stats()
    assert stats["shown"] == ids and stats["layout"] == "side_by_side"
    width = load_part("plate_matt_ceramic").size_mm[0]
    offsets = [stats["runs"][r]["offset_mm"] for r in ids]
    assert offsets[0] == pytest.approx(0.0)
    assert np.diff(offsets) == pytest.approx([width + SIDE_BY_SIDE_GAP_MM] * 2, abs=1e-3)

    viewer.show_runs(ids, "overlay")
    stats = viewer.stats()
    assert [stats["runs"][r]["offset_mm"] for r in ids] == pytest.approx([0.0] * 3, abs=1e-6)


def test_remove_and_eviction_of_old_runs() -> None:
    v = SceneViewer(port=0, max_runs=2)
    v.start()
    try:
        for run_id in ["a", "b", "c"]:
            v.begin_run(run_id, run_id, "plate_matt_ceramic")
            v.end_run(run_id)
        assert not v.has_run("a") and v.has_run("b") and v.has_run("c")
        v.remove_run("c")
        v.remove_run("never")
        assert not v.has_run("c")
        assert v.show_runs(["a", "b"]) == ["a"]
    finally:
        v.stop()


def test_rerunning_an_id_replaces_the_run(viewer: SceneViewer) -> None:
    viewer.begin_run("r", "first", "plate_matt_ceramic")
    viewer.add_points("r", _profile(10.0), np.full(1280, 10.0))
    viewer.begin_run("r", "second", "sphere")
    assert viewer.point_count("r") == 0


def test_the_viewer_panel_checkboxes_follow_and_drive_the_shown_runs(
    viewer: SceneViewer,
) -> None:
    for run_id in ["a", "b"]:
        viewer.begin_run(run_id, run_id, "plate_matt_ceramic")
    runs = viewer._runs  # the panel's widgets are the viewer's own
    assert [runs[r].checkbox.value for r in "ab"] == [False, True]
    viewer.show_runs(["a", "b"], "side_by_side")
    assert [runs[r].checkbox.value for r in "ab"] == [True, True]
    assert viewer._layout_dropdown.value == "Side by side"
    runs["b"].checkbox.value = False  # as when the operator unticks it in the panel
    assert viewer.stats()["shown"] == ["a"]
    viewer._layout_dropdown.value = "Overlay"
    assert viewer.stats()["layout"] == "overlay"


def test_big_clouds_and_surfaces_are_thinned_for_display_only() -> None:
    v = SceneViewer(port=0, max_points_shown=1000, max_surface_faces=500)
    v.start()
    try:
        v.begin_run("r", "r", "plate_matt_ceramic")
        rng = np.random.default_rng(1)
        v.add_points("r", rng.uniform(0, 40, (5000, 3)), np.full(5000, 10.0))
        v.end_run("r")
        run = v.stats()["runs"]["r"]
        assert run["points"] == 5000
        assert 500 <= run["points_shown"] <= 1000
        xs, ys = np.meshgrid(np.linspace(-40, 40, 81), np.linspace(0, 60, 61))
        vertices = np.c_[xs.ravel(), ys.ravel(), np.full(xs.size, 4.0)]
        faces = np.array([[i, i + 1, i + 82] for i in range(80 * 60) if (i + 1) % 81])
        v.set_surface("r", vertices, faces)
        run = v.stats()["runs"]["r"]
        assert run["surface_faces_in"] == len(faces)
        assert 0 < run["surface_faces"] <= 500
    finally:
        v.stop()


def _triangle_areas_and_centroids(vertices: np.ndarray, faces: np.ndarray):  # type: ignore[no-untyped-def]
    a, b, c = (vertices[faces[:, i], :2] for i in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    return 0.5 * np.abs(cross), (a + b + c) / 3.0


def test_the_surface_grows_in_strips_around_holes_and_the_final_one_replaces_them() -> None:
    """Profiles arrive one by one (one add_points call each) over a plate with a hole
    (profiles 20-27 have no points at |x| < 5 mm): the view triangulates a strip once
    20 new profiles have come, the strips join without a gap, no triangle crosses the
    hole, the end of the run triangulates the rest, and the final surface replaces them."""
    v = SceneViewer(port=0, min_update_interval_s=0.05)
    v.start()
    try:
        v.begin_run("r", "r", "plate_matt_ceramic")
        ys = 10.0 + 0.2 * np.arange(45)

        def add(indices: range) -> None:
            for i in indices:
                pts = _profile(float(ys[i]), n=901)  # 0.1 mm along the line
                if 20 <= i <= 27:
                    pts = pts[np.abs(pts[:, 0]) >= 5.0]
                v.add_points("r", pts, np.full(len(pts), 10.0))

        def strips() -> int:
            return int(v.stats()["runs"]["r"]["surface_live_patches"])

        add(range(0, 19))
        time.sleep(0.7)
        assert strips() == 0  # 19 profiles: no strip yet
        add(range(19, 20))
        _wait_for(lambda: strips() == 1)
        add(range(20, 40))
        _wait_for(lambda: strips() == 2)
        add(range(40, 45))  # 5 new profiles wait for more, or for the run's end
        time.sleep(0.7)
        assert strips() == 2
        vertices, faces = v.surface_shown("r")
        assert vertices[:, 1].min() == pytest.approx(ys[0])
        assert vertices[:, 1].max() == pytest.approx(ys[39])
        area, centroid = _triangle_areas_and_centroids(vertices, faces)
        hole = (np.abs(centroid[:, 0]) < 4.0) & (centroid[:, 1] > ys[20]) & (centroid[:, 1] < ys[27])
        assert not hole.any(), "a triangle crosses the hole"
        # Everything else between the first and the 40th profile is covered, once.
        hole_area = 10.0 * (ys[28] - ys[19])
        expected = 90.0 * (ys[39] - ys[0]) - hole_area
        assert area.sum() == pytest.approx(expected, rel=0.02)
        assert not v.stats()["runs"]["r"]["surface"]

        v.end_run("r")
        _wait_for(lambda: strips() == 3)
        vertices, _ = v.surface_shown("r")
        assert vertices[:, 1].max() == pytest.approx(ys[-1])

        final = np.array([[0.0, 10.0, 4.0], [10.0, 10.0, 4.0], [0.0, 20.0, 4.0]])
        v.set_surface("r", final, np.array([[0, 1, 2]]))
        run = v.stats()["runs"]["r"]
        assert run["surface"] and run["surface_live_patches"] == 0
        vertices, faces = v.surface_shown("r")
        assert faces.tolist() == [[0, 1, 2]] and np.allclose(vertices, final, atol=1e-4)
        v.add_points("r", _profile(30.0), np.full(1280, 10.0))  # late points add no strip
        time.sleep(0.7)
        assert v.stats()["runs"]["r"]["surface_live_patches"] == 0
    finally:
        v.stop()


def test_the_growing_surface_keeps_to_the_face_budget() -> None:
    """However fine the scan, the strips of a whole part hold at most max_surface_faces
    faces (they are thinned to an even grid; the final surface replaces them)."""
    v = SceneViewer(port=0, min_update_interval_s=0.05, max_surface_faces=4000)
    v.start()
    try:
        v.begin_run("r", "r", "plate_matt_ceramic")  # 90 x 70 mm: a 1.8 mm grid
        ys = 10.0 + 0.1 * np.arange(201)  # 20 mm of the part at 0.1 mm steps
        for start in range(0, 200, 20):
            for y in ys[start:start + 20]:
                v.add_points("r", _profile(float(y), n=1801), np.full(1801, 10.0))
            _wait_for(lambda n=start // 20 + 1: v.stats()["runs"]["r"]["surface_live_patches"] == n)
        vertices, faces = v.surface_shown("r")
        covered = vertices[:, 1].max() - vertices[:, 1].min()
        assert covered == pytest.approx(ys[199] - ys[0], abs=0.2)
        budget = 4000 * covered / 70.0
        assert 0.5 * budget < len(faces) <= 1.1 * budget, (len(faces), budget)
        area, _ = _triangle_areas_and_centroids(vertices, faces)
        assert area.sum() == pytest.approx(90.0 * covered, rel=0.03)  # thinned, not torn
    finally:
        v.stop()


def test_missing_profiles_leave_a_gap_in_the_growing_surface(viewer: SceneViewer) -> None:
    """Frames that gave no points (invalid, or nothing lit) leave no profile: the strip
    does not bridge the gap, as mesh.ply does not (1.6 mm here, against 3 grid steps of
    about 0.4 mm)."""
    viewer.begin_run("r", "r", "plate_matt_ceramic")
    ys = [10.0 + 0.2 * i for i in range(30) if not 10 <= i <= 16]
    for y in ys:
        viewer.add_points("r", _profile(y, n=901), np.full(901, 10.0))
    _wait_for(lambda: viewer.stats()["runs"]["r"]["surface_live_patches"] == 1)
    vertices, faces = viewer.surface_shown("r")
    _, centroid = _triangle_areas_and_centroids(vertices, faces)
    assert not ((centroid[:, 1] > 11.85) & (centroid[:, 1] < 13.35)).any()
    assert (centroid[:, 1] < 11.8).any() and (centroid[:, 1] > 13.4).any()


def test_a_run_is_coloured_and_labelled_by_its_own_band(viewer: SceneViewer) -> None:
    """Band (5.6, 8.4), the set point `stripescan setpoint` finds for this sensor: 8.0 px
    lies inside it and 9.0 px above it (a point the default 8-12 band calls in band)."""
    band = (5.6, 8.4)
    viewer.begin_run("r", "r", "plate_matt_ceramic", band_px=band)
    assert viewer.stats()["runs"]["r"]["band_px"] == band
    inside, above = 8.0, 9.0
    assert band[0] <= inside <= band[1] and above > band[1]  # the classification, from the band
    viewer.add_points("r", np.c_[[0.0, 1.0], [10.0, 10.0], [4.0, 4.0]], [inside, above])
    viewer.end_run("r")
    viewer._color_dropdown.value = "Stripe width (ASW)"  # the panel's own widget
    sent = np.asarray(viewer._runs["r"].cloud_nodes[0].colors)
    assert np.array_equal(sent, width_colors([inside, above], band_px=band))
    # In band the colour map is green-dominant, above the band it is not (and the
    # default band would have called both in band).
    in_rgb, out_rgb = sent
    assert in_rgb[1] > max(in_rgb[0], in_rgb[2]) and out_rgb[1] <= out_rgb[0]
    assert not np.array_equal(sent, width_colors([inside, above]))
    legend = viewer._legend.content
    assert "in band 5.6-8.4 px" in legend and "narrow &lt; 5.6 px" in legend
    assert "wide &gt; 8.4 px" in legend and "8-12" not in legend


def test_the_legend_gives_each_shown_band(viewer: SceneViewer) -> None:
    viewer.begin_run("a", "paper band", "plate_matt_ceramic")
    viewer.begin_run("b", "own band", "plate_matt_ceramic", band_px=(5.6, 8.4))
    viewer._color_dropdown.value = "Stripe width (ASW)"
    viewer.show_runs(["a", "b"], "side_by_side")
    legend = viewer._legend.content
    assert "paper band:<br>" in legend and "in band 8-12 px" in legend
    assert "own band:<br>" in legend and "in band 5.6-8.4 px" in legend
    with pytest.raises(ValueError, match=r"band_px: must be \(lo, hi\) with lo < hi"):
        viewer.begin_run("c", "c", "plate_matt_ceramic", band_px=(9.0, 8.0))
