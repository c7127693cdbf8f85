"""Request bodies are bounded before they are read: a JSON body over ``max_json_bytes``
is 413 by its Content-Length (or as soon as a chunked one passes it), a mutating
request without the token is 401 before its body is read, a 422 lists at most 20
errors, and none of it disturbs a running scan."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, make_settings
from tests.reliability.conftest import wait_ended
from tests.reliability.test_image_bombs import _encode

from stripescan.api import create_app

TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
REFUSE_S = 0.1
"""Refusing from the headers takes well under this (parsing 20 MB of JSON takes seconds)."""
BIG = json.dumps({**SHORT, "label": "x" * 20_000_000}).encode()
"""A 20 MB scan request."""
MANY_KEYS = json.dumps({f"k{i}": 0 for i in range(200_000)}).encode()
"""An object of 200 000 keys (2.6 MB)."""
PACE_S = 0.25
TOO_LARGE = "request body larger than the 32768 bytes accepted"


@pytest.fixture
def guarded(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data", token=TOKEN))) as client:
        yield client


def _timed(client: TestClient, **kwargs: Any) -> tuple[httpx.Response, float]:
    start = time.perf_counter()
    r = client.post("/api/scans", **kwargs)
    return r, time.perf_counter() - start


@pytest.mark.parametrize("body", [BIG, MANY_KEYS], ids=["20MB", "200k-keys"])
def test_a_large_json_body_is_refused_before_it_is_read(guarded: TestClient,
                                                        body: bytes) -> None:
    headers = {"Content-Type": "application/json"}
    r, elapsed_s = _timed(guarded, content=body, headers=headers)
    assert (r.status_code, r.json()["detail"][:25], elapsed_s < REFUSE_S) == (
        401, "a valid token is required", True), (r.status_code, r.text[:200], elapsed_s)
    r, elapsed_s = _timed(guarded, content=body, headers={**headers, **AUTH})
    assert (r.status_code, r.json(), elapsed_s < REFUSE_S) == (
        413, {"detail": TOO_LARGE}, True), (r.status_code, r.text[:200], elapsed_s)
    assert guarded.get("/api/scans").json()["count"] == 0


def test_a_chunked_json_body_is_refused_once_it_passes_the_limit(guarded: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        for start in range(0, len(BIG), 65536):
            yield BIG[start : start + 65536]

    r, elapsed_s = _timed(guarded, content=chunks(),
                          headers={"Content-Type": "application/json", **AUTH})
    assert "content-length" not in r.request.headers
    assert (r.status_code, r.json()) == (413, {"detail": TOO_LARGE})
    assert elapsed_s < 1.0


def test_uploads_keep_their_own_larger_limit(guarded: TestClient) -> None:
    """An image of 100 kB, over max_json_bytes, is measured (max_upload_bytes is 20 MiB)."""
    noise = np.random.default_rng(0).integers(0, 256, (300, 400), dtype=np.uint8)
    png = _encode(".png", noise)
    assert len(png) > 100_000
    r = guarded.post("/api/asw", files={"file": ("n.png", png, "image/png")}, headers=AUTH)
    assert r.status_code == 200, r.text
    assert (r.json()["height"], r.json()["width"]) == (300, 400)


def test_a_422_lists_at_most_20_errors(guarded: TestClient) -> None:
    body = {**SHORT, **{f"k{i}": 0 for i in range(1000)}}
    r = guarded.post("/api/scans", json=body, headers=AUTH)
    assert r.status_code == 422
    errors = r.json()["errors"]
    assert [e["loc"] for e in errors] == [["body", f"k{i}"] for i in range(20)]
    assert r.json()["detail"].endswith("; and 980 more errors")
    assert len(r.content) < 5_000


def _fps(http: httpx.Client, body: dict[str, Any]) -> float:
    """Frames per second of one scan, from its start and end times."""
    r = http.post("/api/scans", json=body, headers=AUTH)
    assert r.status_code == 202, r.text
    scan = wait_ended(http, r.json()["id"], timeout_s=120)
    assert scan["status"] == "finished", scan
    wall_s = (_time(scan["ended_at"]) - _time(scan["started_at"]))
    return float(scan["frames"]) / wall_s


def _time(text: str) -> float:
    return datetime.fromisoformat(text).timestamp()


def test_large_bodies_do_not_disturb_a_running_scan(spawn: Any) -> None:
    """The fast (CPU bound) scan keeps at least 70 % of its frame rate while 20 MB
    bodies, with and without the token, arrive four a second (paced, so that the test's
    own sending does not take the CPU the scan needs on a 2-core machine)."""
    server = spawn(fast=True, STRIPESCAN_TOKEN=TOKEN)
    scan = {"part": "plate_matt_ceramic", "start_mm": 10.0, "stop_mm": 40.0, "step_mm": 0.5}
    stop = threading.Event()
    answers: list[int] = []

    def pester() -> None:
        with httpx.Client(base_url=server.base_url, timeout=30) as bad:
            while not stop.is_set():
                for headers in ({}, AUTH):
                    try:
                        r = bad.post("/api/scans", content=BIG,
                                     headers={"Content-Type": "application/json", **headers})
                        answers.append(r.status_code)
                    except httpx.TransportError:
                        answers.append(0)  # the server closed the unread body's connection
                    stop.wait(PACE_S)

    # The first request waits for the part catalogue (20 s on a loaded 2-core machine).
    with httpx.Client(base_url=server.base_url, timeout=120) as http:
        _fps(http, scan)  # warm up: parts, model
        before = _fps(http, scan)
        thread = threading.Thread(target=pester)
        thread.start()
        try:
            busy = _fps(http, scan)
        finally:
            stop.set()
            thread.join(60)
        quiet = (before + _fps(http, scan)) / 2  # other load of the machine, on average
    assert busy >= 0.7 * quiet, (busy, quiet, len(answers))
    assert set(answers) <= {401, 413, 0} and {401, 413} <= set(answers), answers
