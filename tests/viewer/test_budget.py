"""The 3D view's point and face budget: what the browsers are sent of a large run."""

from __future__ import annotations

import numpy as np

from stripescan.settings import Settings
from stripescan.viewer import CHUNK_POINTS, MM, SceneViewer


def _sent_points_mm(viewer: SceneViewer, run_id: str) -> np.ndarray:
    """Every point the scene holds for the run's cloud, in chunk order, mm."""
    run = viewer._runs[run_id]
    return np.concatenate([np.asarray(node.points, dtype=np.float64) / MM
                           for node in run.cloud_nodes])


def test_a_run_of_a_million_points_sends_every_kth_point_within_the_budget() -> None:
    budget = 150_000
    n = 1_000_003  # not a multiple of the chunk size nor of the stride
    v = SceneViewer(port=0, max_points_shown=budget, min_update_interval_s=0.0)
    v.start()
    try:
        v.begin_run("big", "big", "plate_matt_ceramic")
        rng = np.random.default_rng(3)
        pts = np.c_[rng.uniform(-40, 40, n), np.linspace(0, 60, n), rng.uniform(0, 4, n)]
        # In profiles, as a scan adds them: chunks fill and reopen.
        for lo in range(0, n, 1280 * 50):
            v.add_points("big", pts[lo:lo + 1280 * 50], np.full(len(pts[lo:lo + 1280 * 50]), 10.0))
        v.end_run("big")
        stats = v.stats()["runs"]["big"]
        stride = -(-n // budget)
        assert stats["points"] == n
        assert stats["chunks"] == -(-n // CHUNK_POINTS)
        assert stats["points_budget"] == budget
        # Exactly the points whose index in the run is a multiple of k: no more than the
        # budget, and what stats says is what the scene holds.
        assert stats["points_shown"] == -(-n // stride) <= budget
        sent = _sent_points_mm(v, "big")
        assert len(sent) == stats["points_shown"]
        np.testing.assert_allclose(sent, pts[::stride], atol=1e-4)
    finally:
        v.stop()


def test_the_panel_lowers_the_budget_but_never_raises_it() -> None:
    v = SceneViewer(port=0, max_points_shown=20_000, min_update_interval_s=0.0)
    v.start()
    try:
        v.begin_run("r", "r", "plate_matt_ceramic")
        v.add_points("r", np.c_[np.zeros(100_000), np.linspace(0, 60, 100_000), np.ones(100_000)],
                     np.full(100_000, 10.0))
        v.end_run("r")
        assert v.stats()["runs"]["r"]["points_shown"] == 20_000
        gui = v._server.gui  # type: ignore[union-attr]
        slider = next(h for h in gui._gui_input_handle_from_uuid.values()
                      if h.label == "Max points (k)")
        assert (slider.min, slider.max, slider.value) == (10, 20, 20)
        slider.value = 10  # the operator drags it down: 10 k
        assert v.stats()["runs"]["r"]["points_shown"] == 10_000
    finally:
        v.stop()


def test_the_budgets_are_settings_with_their_defaults() -> None:
    settings = Settings(viewer_max_points=50_000, viewer_max_faces=20_000)
    assert (settings.viewer_max_points, settings.viewer_max_faces) == (50_000, 20_000)
    default = Settings()
    assert (default.viewer_max_points, default.viewer_max_faces) == (200_000, 100_000)
