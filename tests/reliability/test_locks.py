"""Issue 21, findings 1, 9 and 10: no request waits behind another's slow work or lock,
and what a run or a scan depends on is not deleted under it.

- A slow own-part upload (its rasterisation held for seconds by a test hook) and a
  part DELETE side by side: /api/health answers within 200 ms throughout, the DELETE
  at once (it used to hold the run queue's lock while it waited for the parts lock,
  which the rasterisation held).
- Retention and DELETE keep the source of a queued reprocess and a comparison group.
- A scan POST and a DELETE of its part race 200 times: never both succeed, never 500.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.api.conftest import LONG, SHORT, make_settings, wait_for
from tests.reliability.conftest import serving
from tests.reliability.probes import HealthProbe, box_stl, npy_part

from stripescan.api import create_app
from stripescan.service import ownparts
from stripescan.store import RunState

HEALTH_S = 0.2
"""/api/health's 95th percentile, s."""
WORST_S = 1.0
"""Its worst, s: the test machine's two cores are shared (a load of 10 seen), so one
check in twenty may wait for a core; the old code's waited seconds."""
SLOW_S = 3.0
"""How long the hooked rasterisation takes, s."""


def _ended(http: httpx.Client, scan_id: str, timeout_s: float = 120) -> dict[str, Any]:
    def check() -> Any:
        scan = http.get(f"/api/scans/{scan_id}").json()
        return scan if scan["status"] not in ("queued", "running") else None

    result: dict[str, Any] = wait_for(check, timeout_s, f"the end of {scan_id}")
    return result


def test_health_answers_while_a_slow_upload_and_a_part_delete_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    inside = threading.Event()
    real = ownparts.stl_heights

    def slow(triangles: Any, *, cell_mm: float) -> Any:  # a large STL's rasterisation
        inside.set()
        end = time.monotonic() + SLOW_S
        while time.monotonic() < end:
            time.sleep(0.05)
        return real(triangles, cell_mm=cell_mm)

    monkeypatch.setattr(ownparts, "stl_heights", slow)
    with serving(create_app(make_settings(tmp_path / "data"))) as url, \
            httpx.Client(base_url=url, timeout=60) as http:
        assert npy_part(http, "victim").status_code == 201
        answers: dict[str, Any] = {}

        def upload() -> None:
            answers["upload"] = http.post(
                "/api/parts", data={"name": "big", "material": "matt_ceramic"},
                files={"file": ("big.stl", box_stl(), "application/octet-stream")})

        def delete() -> None:
            t0 = time.perf_counter()
            answers["delete"] = http.delete("/api/parts/victim")
            answers["delete_s"] = time.perf_counter() - t0

        with HealthProbe(url) as probe:
            uploader = threading.Thread(target=upload)
            uploader.start()
            assert inside.wait(30), "the upload never reached its rasterisation"
            deleter = threading.Thread(target=delete)
            deleter.start()
            # the rest of the API meanwhile: the run list and a scan POST (aborted at once:
            # a scan's CPU is not what this test measures)
            listed = http.get("/api/scans")
            started = http.post("/api/scans", json=SHORT)
            http.post(f"/api/scans/{started.json()['id']}/abort")
            deleter.join(30)
            uploader.join(60)
        print(probe.summary(), f"; DELETE {answers['delete_s'] * 1000:.0f} ms")
    assert answers["upload"].status_code == 201, answers["upload"].text
    assert answers["delete"].status_code == 204, answers["delete"].text
    assert listed.status_code == 200 and started.status_code == 202
    assert answers["delete_s"] < SLOW_S / 2, "the DELETE waited for the upload"
    assert len(probe.latencies_s) >= 20 and set(probe.statuses) == {200}
    assert probe.p95_s() < HEALTH_S and probe.worst_s() < WORST_S, probe.summary()


@pytest.fixture
def workstation(tmp_path: Path) -> Any:
    """(a client, the app) of a workstation under uvicorn in a thread."""
    app = create_app(make_settings(tmp_path / "data"))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        yield http, app


def test_retention_and_delete_keep_the_source_of_a_queued_reprocess(workstation: Any) -> None:
    http, _ = workstation
    source = http.post("/api/scans", json={**SHORT, "keep_frames": True}).json()
    assert _ended(http, source["id"])["status"] == "finished"
    newer = http.post("/api/scans", json=SHORT).json()
    assert _ended(http, newer["id"])["status"] == "finished"
    busy = http.post("/api/scans", json=LONG).json()  # keeps the reprocess queued
    replay = http.post(f"/api/scans/{source['id']}/reprocess", json={"asw_method": "gf"})
    assert replay.status_code == 202, replay.text
    assert http.get(f"/api/scans/{replay.json()['id']}").json()["status"] == "queued"

    r = http.put("/api/storage/retention", json={"keep_runs": 1, "keep_gb": None})
    assert r.status_code == 200 and source["id"] not in r.json()["deleted"], r.json()
    r = http.delete(f"/api/scans/{source['id']}")
    assert r.status_code == 409, r.text
    assert f"replayed by scan {replay.json()['id']}" in r.json()["detail"]
    # deleting only its files would take the frames the reprocess replays: refused too
    r = http.delete(f"/api/scans/{source['id']}/files")
    assert r.status_code == 409, r.text
    assert f"replayed by scan {replay.json()['id']}" in r.json()["detail"]
    assert http.get(f"/api/scans/{source['id']}").json().get("files_deleted_at") is None

    http.post(f"/api/scans/{busy['id']}/abort")
    done = _ended(http, replay.json()["id"])
    assert done["status"] == "finished" and done["points"] > 0, done
    # once the reprocess has ended, the source is no longer needed: the retention
    # applied after that run took it
    assert http.get(f"/api/scans/{source['id']}").status_code == 404


def test_retention_keeps_a_comparison_group_whole(workstation: Any) -> None:
    http, app = workstation
    store = app.state.manager.store
    group = "c" * 32
    ids = []
    for label in ("ta", "tb", "adaptive"):
        row = store.create(part="plate_matt_ceramic", mode="fixed", controller="fixed",
                           exposure_ms=10.0, label=label, config={"part": "plate_matt_ceramic"},
                           comparison_id=group)
        store.transition(row.id, RunState.RUNNING)
        store.transition(row.id, RunState.FINISHED)
        ids.append(row.id)
    r = http.put("/api/storage/retention", json={"keep_runs": 2, "keep_gb": None})
    assert r.status_code == 200 and r.json()["deleted"] == [], r.json()
    r = http.get("/api/compare", params={"ids": ",".join(ids)})
    assert r.status_code == 200, r.text
    assert [run["id"] for run in r.json()["runs"]] == ids
    # a newer run outside the group: the group is no longer among the two kept, and
    # goes whole
    newer = http.post("/api/scans", json=SHORT).json()
    _ended(http, newer["id"])
    other = http.post("/api/scans", json=SHORT).json()
    _ended(http, other["id"])
    # retention runs after the end is published (the end listeners): wait for it
    kept = {newer["id"], other["id"]}
    wait_for(lambda: {s["id"] for s in http.get("/api/scans").json()["data"]} == kept, 30,
             "retention after the last end")


TRIES = 200


def _race(http: httpx.Client, name: str) -> tuple[httpx.Response, httpx.Response]:
    """A scan POST of part ``name`` and a DELETE of it, released at once."""
    barrier = threading.Barrier(2)
    got: dict[str, httpx.Response] = {}

    def post() -> None:
        barrier.wait()
        got["post"] = http.post("/api/scans", json={"part": name, "step_mm": 1.0})

    def delete() -> None:
        barrier.wait()
        got["delete"] = http.delete(f"/api/parts/{name}")

    threads = [threading.Thread(target=post), threading.Thread(target=delete)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return got["post"], got["delete"]


def test_a_scan_post_and_a_delete_of_its_part_never_both_succeed(workstation: Any) -> None:
    http, _ = workstation
    outcomes: dict[tuple[int, int], int] = {}
    for i in range(TRIES):
        name = f"race_{i}"
        assert npy_part(http, name).status_code == 201
        post, delete = _race(http, name)
        key = (post.status_code, delete.status_code)
        outcomes[key] = outcomes.get(key, 0) + 1
        if post.status_code == 202:  # the scan won: end it, then the part can go
            http.post(f"/api/scans/{post.json()['id']}/abort")
            _ended(http, post.json()["id"])
            if delete.status_code != 204:
                assert http.delete(f"/api/parts/{name}").status_code == 204
    print("outcomes (POST, DELETE): count", outcomes)
    assert (202, 204) not in outcomes and not any(p >= 500 or d >= 500 for p, d in outcomes)
    assert set(outcomes) <= {(202, 409), (404, 204)}, outcomes


def test_an_abort_while_the_worker_takes_the_queued_run_stops_that_run(
        workstation: Any) -> None:
    """The worker marks a queued run running, then (after the queue's lock) tells the
    live view; an abort that came between the two read the live view's row, still
    queued, and marked the run aborted in the history while the worker scanned it: its
    end ("finished") was then refused, the worker logged an unexpected failure and the run
    read "running" for ever (seen in a clean-clone CI, test above). The abort is made
    here in that moment, by a hook on the live view's start."""
    http, app = workstation
    manager = app.state.manager
    publisher = manager.queue.publisher
    real = publisher.run_started
    answers: list[Any] = []

    def run_started(row: Any, state: Any) -> Any:
        if not answers:  # the first run only: an abort in the moment it is taken
            answers.append(manager.abort(row.id))
        return real(row, state)

    publisher.run_started = run_started  # an instance attribute: the queue's publisher
    scan = http.post("/api/scans", json=LONG).json()
    ended = _ended(http, scan["id"], timeout_s=60)
    assert answers and answers[0].status == "running", answers
    assert ended["status"] == "aborted" and ended["abort_requested_at"] is not None, ended
    assert ended["frames"] < 300, ended  # it stopped after a frame, not at the scan's end
    # The worker goes on: the next run scans and ends as it should.
    assert _ended(http, http.post("/api/scans", json=SHORT).json()["id"])["status"] == "finished"
