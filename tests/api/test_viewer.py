"""The 3D viewer the workstation starts: on exactly its port, fed by the scans."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import LONG, SHORT, make_settings, start, wait_for, wait_status

from stripescan.api import create_app


def test_scans_reach_the_viewer(data_dir: Path) -> None:
    settings = make_settings(data_dir, viewer=True)
    app = create_app(settings)
    with TestClient(app) as client:
        health = client.get("/api/health").json()
        assert health["viewer"] is True and health["viser_port"] == settings.viser_port
        viewer = app.state.viewer
        assert viewer.port == settings.viser_port
        scan = start(client, SHORT)
        done = wait_status(client, scan["id"])
        assert done["status"] == "finished"
        assert viewer.has_run(scan["id"])
        wait_for(lambda: viewer.point_count(scan["id"]) == done["points"], 10, "the points")
        assert client.delete(f"/api/scans/{scan['id']}").status_code == 204
        assert not viewer.has_run(scan["id"])
    with socket.socket() as probe:  # stopped with the app: its port is free again
        probe.bind(("127.0.0.1", settings.viser_port))


def test_the_surface_grows_during_the_scan(data_dir: Path) -> None:
    """Strips of the Delaunay surface reach the 3D view while the scan runs; when it
    ends (here: aborted), its final surface from mesh.ply replaces them."""
    app = create_app(make_settings(data_dir, viewer=True))
    with TestClient(app) as client:
        viewer = app.state.viewer
        scan = start(client, LONG)
        sid = scan["id"]

        def strips() -> int:
            run = viewer.stats()["runs"].get(sid, {})
            return int(run.get("surface_live_patches", 0))

        wait_for(lambda: strips() >= 1, 60, "a strip of the growing surface")
        assert client.get(f"/api/scans/{sid}").json()["status"] == "running"
        vertices, faces = viewer.surface_shown(sid)
        assert len(faces) > 1000 and not viewer.stats()["runs"][sid]["surface"]
        client.post(f"/api/scans/{sid}/abort")
        assert wait_status(client, sid)["status"] == "aborted"
        wait_for(lambda: viewer.stats()["runs"][sid]["surface"], 10, "the final surface")
        assert strips() == 0
        grown_y = vertices[:, 1].max()
        final_vertices, _ = viewer.surface_shown(sid)
        assert final_vertices[:, 1].max() >= grown_y - 1.0  # it covers what had grown (thinned)


def test_a_taken_viser_port_stops_the_start_with_a_clear_error(data_dir: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        app = create_app(make_settings(data_dir, viewer=True, viser_port=port))
        with pytest.raises(RuntimeError, match=f"port {port} on 127.0.0.1 is in use"):
            with TestClient(app):
                pass


def test_show_runs_in_the_viewer_reloads_dropped_runs(data_dir: Path) -> None:
    settings = make_settings(data_dir, viewer=True)
    app = create_app(settings)
    with TestClient(app) as client:
        a = start(client, SHORT)
        wait_status(client, a["id"])
        b = start(client, SHORT)
        done = wait_status(client, b["id"])
        viewer = app.state.viewer
        viewer.remove_run(a["id"])  # as if the view had dropped it to bound its memory
        assert not viewer.has_run(a["id"])
        r = client.post("/api/viewer/show", json={"ids": [a["id"], b["id"]],
                                                  "layout": "side_by_side"})
        assert r.status_code == 200, r.text
        assert r.json() == {"shown": [a["id"], b["id"]], "missing": []}
        assert viewer.has_run(a["id"])
        wait_for(lambda: viewer.point_count(a["id"]) == done["points"] or
                 viewer.point_count(a["id"]) > 0, 10, "the reloaded points")
        assert client.post("/api/viewer/show", json={"ids": ["0" * 32]}).status_code == 404
        assert client.post("/api/viewer/show", json={"ids": []}).status_code == 422
        bad = client.post("/api/viewer/show", json={"ids": [a["id"]], "layout": "grid"})
        assert bad.status_code == 422 and bad.json()["detail"].startswith("layout")


def test_the_3d_view_names_and_colours_a_run_as_history_does(data_dir: Path) -> None:
    """The 3D view's run list gives a run History's name and its colour fixed by its id,
    live and when the run is put back from its files."""
    from tests.api.conftest import SHORT

    from stripescan.runnames import run_color, run_name

    app = create_app(make_settings(data_dir, viewer=True))
    with TestClient(app) as client:
        viewer = app.state.viewer
        done = wait_status(client, start(client, {**SHORT, "label": "mine"})["id"])
        sid = done["id"]
        want = f"mine · {done['part']} · adaptive linear · {done['exposure_ms']:.2f} ms · 0.50 mm"
        assert run_name(done) == want
        live = viewer.stats()["runs"][sid]
        assert (live["name"], live["checkbox"], live["color"]) == (want, want, run_color(sid))
        viewer.remove_run(sid)
        r = client.post("/api/viewer/show", json={"ids": [sid], "layout": "overlay"})
        assert r.status_code == 200 and r.json()["shown"] == [sid]
        again = viewer.stats()["runs"][sid]
        assert (again["name"], again["color"]) == (want, run_color(sid))
