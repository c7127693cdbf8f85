"""Recipes (issue 15, point 8): a run setup saved under a name per part, listed, loaded
and deleted through the API, kept in the workstation's database across restarts."""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient
from tests.api.conftest import start, wait_status

from stripescan.api import create_app
from stripescan.settings import Settings

SETUP: dict[str, Any] = {
    "part": "sphere", "mode": "fixed", "exposure_ms": 3.5, "controller": "secant",
    "step_mm": 0.4, "band_px": [7.5, 12.5], "target_px": 9.5, "asw_method": "gf",
    "start_mm": 20.0, "stop_mm": 22.0, "keep_frames": True, "label": "fine fixed",
}


def test_a_recipe_round_trips(client: TestClient, settings: Settings) -> None:
    r = client.post("/api/recipes", json={"name": "  fine fixed  ", "setup": SETUP})
    assert r.status_code == 201, r.text
    saved = r.json()
    assert saved["name"] == "fine fixed"
    assert saved["part"] == "sphere"
    for key, value in SETUP.items():  # what was given is what is kept
        assert saved["setup"][key] == value, key
    assert saved["setup"]["interval"] == 10  # and what was not, the scan's default
    assert client.get(f"/api/recipes/{saved['id']}").json() == saved
    other = client.post("/api/recipes", json={"name": "quick", "setup": {
        "part": "plate_aluminum", "exposure_ms": 1.0}}).json()
    listed = client.get("/api/recipes", params={"part": "sphere"}).json()
    assert listed == {"data": [saved], "count": 1}
    assert [x["id"] for x in client.get("/api/recipes").json()["data"]] == [other["id"],
                                                                           saved["id"]]
    # Saved again under its name: replaced, same id.
    again = client.post("/api/recipes", json={"name": "fine fixed",
                                              "setup": {**SETUP, "exposure_ms": 4.0}}).json()
    assert again["id"] == saved["id"] and again["setup"]["exposure_ms"] == 4.0
    assert client.get("/api/recipes", params={"part": "sphere"}).json()["count"] == 1
    # A loaded recipe starts the scan it describes.
    scan = start(client, {**again["setup"], "stop_mm": 20.8})
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished"
    assert done["config"]["exposure_ms"] == 4.0 and done["config"]["asw_method"] == "gf"


def test_recipes_survive_a_restart_and_are_deleted(settings: Settings) -> None:
    with TestClient(create_app(settings)) as client:
        saved = client.post("/api/recipes", json={"name": "keep", "setup": SETUP}).json()
    with TestClient(create_app(settings)) as client:
        assert client.get(f"/api/recipes/{saved['id']}").json() == saved
        assert client.delete(f"/api/recipes/{saved['id']}").status_code == 204
        assert client.get(f"/api/recipes/{saved['id']}").status_code == 404
        assert client.delete(f"/api/recipes/{saved['id']}").status_code == 404
        assert client.get("/api/recipes").json() == {"data": [], "count": 0}
        assert client.get("/api/recipes/not-an-id").status_code == 404


def test_bad_recipes_are_refused(client: TestClient) -> None:
    cases = [
        ({"name": "", "setup": SETUP}, "name: String should have at least 1 character"),
        ({"name": "   ", "setup": SETUP}, "name: must be printable text, not blank"),
        ({"name": "x" * 65, "setup": SETUP}, "name: String should have at most 64 characters"),
        ({"name": "a\tb", "setup": SETUP}, "name: must be printable text, not blank"),
        ({"setup": SETUP}, "name: Field required"),
        ({"name": "x", "setup": {**SETUP, "exposure_ms": -1}},
         "setup.exposure_ms: Input should be greater than or equal to "),
        ({"name": "x", "setup": {**SETUP, "part": "no_such_part"}},
         "setup.part: unknown part 'no_such_part'"),
        ({"name": "x", "setup": {**SETUP, "stop_mm": 500.0}},
         "setup.stop_mm: must lie on the part (sphere: stage mm 0..70), got 500"),
        ({"name": "x", "setup": SETUP, "colour": "red"}, "colour: Extra inputs are not permitted"),
    ]
    for body, detail in cases:
        r = client.post("/api/recipes", json=body)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["detail"].startswith(detail), r.json()["detail"]
        assert detail.endswith(" ") or r.json()["detail"] == detail
    assert client.get("/api/recipes", params={"part": "Bad Name"}).status_code == 422
    assert client.get("/api/recipes").json()["count"] == 0


def test_deleting_an_own_part_deletes_its_recipes(client: TestClient) -> None:
    from tests.api.test_own_parts import binary_stl, frustum, upload

    assert upload(client, "frustum", binary_stl(frustum())).status_code == 201
    mine = client.post("/api/recipes", json={"name": "a", "setup": {"part": "frustum"}}).json()
    theirs = client.post("/api/recipes", json={"name": "a", "setup": SETUP}).json()
    assert client.delete("/api/parts/frustum").status_code == 204
    assert client.get(f"/api/recipes/{mine['id']}").status_code == 404
    assert client.get(f"/api/recipes/{theirs['id']}").status_code == 200
