"""``POST /api/calibrations`` with a laser view whose line misses the board: the
calibration is made from the others, and the view's row says why its line was dropped."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan.api import create_app
from stripescan.sim.target import render_calibration_set


def test_an_upload_with_a_line_on_the_margin_reports_the_dropped_view(tmp_path: Path) -> None:
    manifest = render_calibration_set(tmp_path / "set", seed=2, board_views=6, margin_view=True)
    views = json.loads(manifest.read_text())["views"]
    names = sorted({v[k] for v in views for k in ("board", "laser", "laser_off") if k in v})
    parts = [("manifest", ("manifest.json", manifest.read_bytes(), "application/json"))]
    parts += [("images", (n, (manifest.parent / n).read_bytes(), "image/png")) for n in names]
    with TestClient(create_app(make_settings(tmp_path / "data"))) as client:
        r = client.post("/api/calibrations", files=parts)
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["laser_plane"] and body["views"] == len(views) == 13
        *lines, margin = body["per_view"][6:]
        assert margin["used"] and margin["laser_used"] is False
        assert "misses the board" in margin["laser_reason"] and margin["stripe_points"] == 0
        assert all(v["laser_used"] and v["laser_reason"] == "" and v["stripe_points"] > 100
                   for v in lines)
        assert all(v["width_limit_px"] == 25.0 for v in body["per_view"][6:])
        assert body["per_view"][0]["laser_used"] is None  # a board view
        assert body["result"]["per_view"][-1]["laser_reason"] == margin["laser_reason"]
        stored = client.get(f"/api/calibrations/{body['id']}").json()
        assert stored["per_view"][-1]["laser_reason"] == margin["laser_reason"]
