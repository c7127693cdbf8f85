"""Issue 21, findings 6, 7 and 8, against a real server process: a flood of idle
sockets from one address, 40 height-map GETs of a 1.5 M-point run at once, and SIGTERM
during a slow upload and during a large calibration."""

from __future__ import annotations

import json
import resource
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from tests.api.conftest import wait_for
from tests.reliability.probes import (
    HealthProbe,
    MemoryProbe,
    ProcessHealthProbe,
    box_stl,
    rss_bytes,
)

from stripescan.geometry.ply import write_ply_points
from stripescan.parts import load_part
from stripescan.store import RunState, Store, utc_now

HEALTH_S = 0.2
"""/api/health's 95th percentile, s."""
WORST_S = 1.0
"""Its worst, s: the test machine's two cores are shared (a load of 10 seen), so one
check in twenty may wait for a core; the old code's waited seconds."""
FLOOD = 2000
MB = 1024 * 1024


def test_a_flood_of_idle_sockets_from_one_address_leaves_the_service_to_others(
        spawn: Any) -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < FLOOD + 256:  # the child inherits it
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(FLOOD + 256, hard), hard))
    flood = min(FLOOD, resource.getrlimit(resource.RLIMIT_NOFILE)[0] - 256)
    assert flood == FLOOD, f"the file limit allows {flood} sockets only"
    # Idle sockets stay until the header timeout (10 s by default): a long one here, so
    # the flood stays open while health is measured (the caps, not the timeout, hold)
    server = spawn(STRIPESCAN_HEADER_TIMEOUT_S="300")
    sockets = []
    try:
        for _ in range(flood):
            sockets.append(socket.create_connection(("127.0.0.1", server.port), timeout=5))
        opened = time.monotonic()
        probe = HealthProbe(server.base_url, local_address="127.0.0.2", fresh=True)
        with probe.client() as http:
            # the server takes the flood from its accept queue first (2,000 connects)
            wait_for(lambda: probe.one(http)[1] == 200, 30, "a first answer")
            first_s = time.monotonic() - opened
            probe.latencies_s.clear()
            probe.statuses.clear()
            for _ in range(40):
                probe.one(http)
            page = http.get("/")
            still = sum(_open(s) for s in sockets)
    finally:
        for s in sockets:
            s.close()
    print(f"{flood} idle sockets from 127.0.0.1 ({still} still open at the server); first "
          f"answer to 127.0.0.2 after {first_s:.1f} s; then", probe.summary())
    assert set(probe.statuses) == {200}, probe.summary()
    assert probe.p95_s() < HEALTH_S, probe.summary()
    assert 0 < still <= 256  # the flood's share: max_client_connections
    assert page.status_code == 200 and "<html" in page.text.lower()


def _open(sock: socket.socket) -> bool:
    """Whether the server still holds the connection (no FIN or reset arrived)."""
    sock.setblocking(False)
    try:
        return sock.recv(1, socket.MSG_PEEK) != b""
    except BlockingIOError:
        return True
    except OSError:
        return False


POINTS = 1_500_000


def _synthetic_run(data_dir: Path) -> str:
    """A finished run of the plate with a 1.5 M-point cloud.ply, as a scan leaves it."""
    part = load_part("plate_matt_ceramic")
    rng = np.random.default_rng(0)
    width, length = part.size_mm
    x = rng.uniform(-width / 2, width / 2, POINTS)
    y = rng.uniform(0.0, length, POINTS)
    points = np.column_stack([x, y, part.height(x, y) + rng.normal(0, 0.01, POINTS)])
    store = Store(data_dir)
    try:
        row = store.create(part=part.name, mode="fixed", controller="fixed", exposure_ms=2.0,
                           label="synthetic", config={"part": part.name, "step_mm": 0.05})
        store.transition(row.id, RunState.RUNNING, started_at=utc_now())
        write_ply_points(store.run_dir(row.id) / "cloud.ply", points,
                         properties={"asw_px": rng.uniform(8, 12, POINTS)})
        store.transition(row.id, RunState.FINISHED, ended_at=utc_now(), points=POINTS,
                         progress=1.0)
    finally:
        store.close()
    return row.id


def test_forty_height_map_gets_of_a_large_run_at_once_are_bounded(
        spawn: Any, tmp_path: Path) -> None:
    run_id = _synthetic_run(tmp_path / "data")
    server = spawn()
    with httpx.Client(base_url=server.base_url, timeout=120) as http:
        assert http.get("/api/parts").status_code == 200  # the parts are loaded: idle
    idle = rss_bytes(server.pid)
    answers: list[httpx.Response] = []
    # Clients made first: their set-up (an SSL context each) costs this process's CPU,
    # which would show in the health probe's latencies
    clients = [httpx.Client(base_url=server.base_url, timeout=300) for _ in range(40)]
    go = threading.Barrier(len(clients))

    def get(http: httpx.Client) -> None:
        go.wait()
        answers.append(http.get(f"/api/scans/{run_id}/heightmap"))

    threads = [threading.Thread(target=get, args=(c,)) for c in clients]
    # The probe polls from a process of its own: this one is busy with the 40 clients
    # (two clean-clone runs of the suite saw p95 316 ms over 7 checks from a thread
    # here, 33-55 ms alone; the clients' answers are read under this process's GIL).
    with MemoryProbe(server.pid) as memory, ProcessHealthProbe(server.base_url) as probe:
        wait_for(lambda: probe.latencies_s, 10, "a first health check")
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join(300)
        took = time.perf_counter() - t0
    for c in clients:
        c.close()
    above = (memory.peak - idle) / MB
    print(f"40 height maps of {POINTS} points: {took:.1f} s, peak {above:.0f} MB above "
          f"idle ({idle / MB:.0f} MB);", probe.summary())
    assert [r.status_code for r in answers] == [200] * 40
    assert len({r.content for r in answers}) == 1 and answers[0].json()["points"] == POINTS
    assert above < 500, f"{above:.0f} MB above idle"
    assert set(probe.statuses) == {200}, probe.summary()
    assert probe.p95_s() < HEALTH_S and probe.worst_s() < WORST_S, probe.summary()


def test_ten_cloud_exports_of_a_large_run_at_once_are_bounded(
        spawn: Any, tmp_path: Path) -> None:
    run_id = _synthetic_run(tmp_path / "data")
    server = spawn()
    with httpx.Client(base_url=server.base_url, timeout=120) as http:
        assert http.get("/api/parts").status_code == 200
    idle, idle_anon = rss_bytes(server.pid), rss_bytes(server.pid, "RssAnon")
    clients = [httpx.Client(base_url=server.base_url, timeout=300) for _ in range(10)]
    go = threading.Barrier(len(clients))
    answers: list[tuple[int, str, bytes]] = []

    def get(http: httpx.Client) -> None:
        go.wait()
        with http.stream("GET", f"/api/scans/{run_id}/export/cloud.csv") as r:
            body = r.read()
            answers.append((r.status_code, r.headers.get("retry-after", ""), body))

    threads = [threading.Thread(target=get, args=(c,)) for c in clients]
    with MemoryProbe(server.pid) as memory:
        for t in threads:
            t.start()
        for t in threads:
            t.join(300)
    for c in clients:
        c.close()
    above, anon = (memory.peak - idle) / MB, (memory.peak_anon - idle_anon) / MB
    served = [body for status, _, body in answers if status == 200]
    refused = [(status, retry) for status, retry, _ in answers if status != 200]
    print(f"10 cloud.csv exports of {POINTS} points at once: {len(served)} served, "
          f"{len(refused)} refused {sorted(set(refused))}; peak {above:.0f} MB above idle "
          f"({anon:.0f} MB of it allocated, the rest the mapped cloud.ply)")
    assert 1 <= len(served) <= 2 and all(r == (429, "2") for r in refused)
    for body in served:
        lines = body.split(b"\n")
        assert len(lines) == POINTS + 3 and lines[1].startswith(b"x_mm,y_mm,z_mm,asw_px")
        assert len(lines[2].split(b",")) == 4 and lines[-1] == b""
    # Two exports' chunks and their threads' malloc arenas, against 1.2 GB for ten before
    assert anon < 300 and above < 500, f"{above:.0f} MB above idle, {anon:.0f} MB allocated"


SLOW_STL = '''
import os, time
import stripescan.devices  # first: sim and devices import each other
import stripescan.service.ownparts as o
_real = o.stl_heights
def _slow(triangles, *, cell_mm):
    open(os.environ["HOOK_MARK"], "w").close()
    end = time.monotonic() + 120
    while time.monotonic() < end:
        sum(range(20000))  # CPU, as a large STL's rasterisation
    return _real(triangles, cell_mm=cell_mm)
o.stl_heights = _slow
'''
"""A test hook: the rasterisation of any STL takes two minutes of CPU."""
GRACE_S = 10.0


def _sigterm_during(server: Any, request: Any, started: Any) -> tuple[float, Any]:
    """SIGTERM once ``started()`` holds while ``request()`` runs; (seconds to exit, its
    response or the exception it raised)."""
    got: dict[str, Any] = {}

    def send() -> None:
        try:
            got["answer"] = request()
        except httpx.HTTPError as exc:
            got["answer"] = exc

    thread = threading.Thread(target=send)
    thread.start()
    wait_for(started, 120, "the slow request's work")
    t0 = time.monotonic()
    server.signal(signal.SIGTERM)
    server.wait(GRACE_S + 20)
    exited_s = time.monotonic() - t0
    thread.join(30)
    return exited_s, got["answer"]


def _left(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


def test_sigterm_during_a_slow_upload_answers_503_within_the_grace(
        spawn: Any, tmp_path: Path) -> None:
    mark = tmp_path / "rasterising"
    server = spawn(hook=SLOW_STL, HOOK_MARK=str(mark),
                   STRIPESCAN_SHUTDOWN_GRACE_S=str(GRACE_S))
    http = httpx.Client(base_url=server.base_url, timeout=60)
    before = _left(tmp_path / "data" / "parts")
    exited_s, answer = _sigterm_during(server, lambda: http.post(
        "/api/parts", data={"name": "slow", "material": "matt_ceramic"},
        files={"file": ("slow.stl", box_stl(), "application/octet-stream")}), mark.exists)
    http.close()
    print(f"SIGTERM during a rasterisation: exit after {exited_s:.1f} s, client got {answer}")
    assert exited_s < GRACE_S
    assert isinstance(answer, httpx.Response) and answer.status_code == 503, answer
    assert "shutting down" in answer.json()["detail"]
    assert _left(tmp_path / "data" / "parts") == before  # no part, no temporary file


REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
FRAMES = [f"frame{i}.jpg" for i in range(16)]
VIEWS = 200


def test_sigterm_during_a_large_calibration_answers_503_within_the_grace(
        spawn: Any, tmp_path: Path) -> None:
    server = spawn(STRIPESCAN_SHUTDOWN_GRACE_S=str(GRACE_S))
    manifest = {"pattern": {"columns": 11, "rows": 6, "square_mm": 13.0},
                "views": [{"board": FRAMES[i % len(FRAMES)]} for i in range(VIEWS)]}
    files = [("manifest", ("manifest.json", json.dumps(manifest).encode(), "application/json"))]
    files += [("images", (f, (REAL / f).read_bytes(), "image/jpeg")) for f in FRAMES]
    calibrations = tmp_path / "data" / "calibrations"
    http = httpx.Client(base_url=server.base_url, timeout=600)

    def calibrating() -> bool:  # its images are in, the calibration runs
        return any(p.name.startswith(".incoming-") and (p / FRAMES[-1]).exists()
                   for p in calibrations.iterdir())

    exited_s, answer = _sigterm_during(
        server, lambda: http.post("/api/calibrations", files=files), calibrating)
    http.close()
    print(f"SIGTERM during a {VIEWS}-view calibration: exit after {exited_s:.1f} s, client "
          f"got {answer}")
    assert exited_s < GRACE_S
    assert isinstance(answer, httpx.Response) and answer.status_code == 503, answer
    assert _left(calibrations) == []  # nothing half-made, nothing kept
