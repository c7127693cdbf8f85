"""Run phases and the abort that comes too late (issue 15): ``phase``,
``abort_requested_at`` and the 409 of an abort after acquisition."""

from __future__ import annotations

import threading
from datetime import UTC, datetime
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import LONG, SHORT, start, wait_for, wait_status

from stripescan.scan import engine
from stripescan.service.queue import TOO_LATE


@pytest.fixture
def held_surface(monkeypatch: pytest.MonkeyPatch) -> tuple[threading.Event, threading.Event]:
    """The surface step waits for ``release`` (``entered`` says it began): a run stays in
    building_surface as long as the test needs."""
    entered, release = threading.Event(), threading.Event()
    real = engine.final_surface

    def slow(*args: Any, **kwargs: Any) -> Any:
        entered.set()
        assert release.wait(30), "the test never released the surface"
        return real(*args, **kwargs)

    monkeypatch.setattr(engine, "final_surface", slow)
    return entered, release


def test_phases_of_a_run_queued_acquiring_building_surface_finished(
    client: TestClient, held_surface: tuple[threading.Event, threading.Event]
) -> None:
    entered, release = held_surface
    first = start(client, SHORT)
    second = start(client, SHORT)
    assert second["phase"] == "queued"
    assert entered.wait(30)
    scan = client.get(f"/api/scans/{first['id']}").json()
    # Every frame is in (9 of 10..14 mm at 0.5 mm), the status still running.
    assert (scan["status"], scan["phase"], scan["frames"]) == ("running", "building_surface", 9)
    assert scan["surface_progress"] == 0.0  # held before the triangulation's first chunk
    assert client.get(f"/api/scans/{second['id']}").json()["phase"] == "queued"
    release.set()
    done = wait_status(client, first["id"])
    assert (done["status"], done["phase"]) == ("finished", "finished")
    assert done["surface_progress"] is None
    assert done["abort_requested_at"] is None
    later = wait_status(client, second["id"])
    assert later["phase"] == "finished"


def test_an_abort_after_acquisition_is_refused_too_late(
    client: TestClient, held_surface: tuple[threading.Event, threading.Event]
) -> None:
    entered, release = held_surface
    scan = start(client, SHORT)
    assert entered.wait(30)
    r = client.post(f"/api/scans/{scan['id']}/abort")
    assert r.status_code == 409
    assert r.json() == {"detail": f"scan {scan['id']}: {TOO_LATE}"}
    assert TOO_LATE.startswith("too late: acquisition had finished")
    release.set()
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished" and "mesh.ply" in done["files"]
    assert done["abort_requested_at"] is None


def test_an_abort_while_acquiring_is_timed_and_stops_the_run(client: TestClient) -> None:
    scan = start(client, LONG)
    wait_for(lambda: client.get(f"/api/scans/{scan['id']}").json()["frames"] >= 3,
             what="three frames")
    before = datetime.now(UTC)
    r = client.post(f"/api/scans/{scan['id']}/abort")
    after = datetime.now(UTC)
    assert r.status_code == 202
    body = r.json()
    assert body["phase"] == "acquiring"
    asked = datetime.fromisoformat(body["abort_requested_at"])
    assert before <= asked <= after
    done = wait_status(client, scan["id"])
    assert (done["status"], done["phase"]) == ("aborted", "aborted")
    assert datetime.fromisoformat(done["abort_requested_at"]) == asked
    assert done["frames"] < 300
    # A second abort of the ended run is the state's 409, not "too late".
    assert client.post(f"/api/scans/{scan['id']}/abort").status_code == 409
