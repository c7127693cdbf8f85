"""Helpers of the concurrency tests: a health probe that records every latency, a
memory probe of a process, and small uploads."""

from __future__ import annotations

import io
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np


@dataclass
class HealthProbe:
    """Polls ``GET /api/health`` every ``every_s`` from its own thread (from
    ``local_address`` when given; a new connection each time when ``fresh``), until
    stopped; the latency is the request's, not the client's set-up."""

    base_url: str
    every_s: float = 0.02
    local_address: str | None = None
    fresh: bool = False
    latencies_s: list[float] = field(default_factory=list)
    statuses: list[int | str] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def client(self) -> httpx.Client:
        transport = httpx.HTTPTransport(local_address=self.local_address)
        return httpx.Client(base_url=self.base_url, transport=transport, timeout=5,
                            headers={"Connection": "close"} if self.fresh else None)

    def one(self, http: httpx.Client) -> tuple[float, int | str]:
        t0 = time.perf_counter()
        try:
            status: int | str = http.get("/api/health").status_code
        except httpx.HTTPError as exc:
            status = type(exc).__name__
        latency = time.perf_counter() - t0
        self.latencies_s.append(latency)
        self.statuses.append(status)
        return latency, status

    def _run(self) -> None:
        with self.client() as http:
            while not self._stop.is_set():
                self.one(http)
                self._stop.wait(self.every_s)

    def __enter__(self) -> HealthProbe:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        assert self._thread is not None
        self._thread.join(30)

    def worst_s(self) -> float:
        return max(self.latencies_s)

    def p95_s(self) -> float:
        return float(np.percentile(self.latencies_s, 95))

    def summary(self) -> str:
        lat = np.asarray(self.latencies_s) * 1000
        return (f"{len(lat)} health checks: median {np.median(lat):.0f} ms, p95 "
                f"{np.percentile(lat, 95):.0f} ms, worst {lat.max():.0f} ms; statuses "
                f"{sorted(set(map(str, self.statuses)))}")


CHILD_PROBE = """
import sys, time, httpx
url, every_s = sys.argv[1], float(sys.argv[2])
with httpx.Client(base_url=url, timeout=5) as http:
    while True:
        t0 = time.perf_counter()
        try:
            status = str(http.get("/api/health").status_code)
        except httpx.HTTPError as exc:
            status = type(exc).__name__
        print(f"{time.perf_counter() - t0:.6f} {status}", flush=True)
        time.sleep(every_s)
"""


@dataclass
class ProcessHealthProbe(HealthProbe):
    """A :class:`HealthProbe` that polls from a process of its own: where the test's own
    process is busy beside it (40 client threads reading large answers under one GIL), a
    probe thread there waits for that process, not for the server, and its latencies are
    the test's. Its lines are read into ``latencies_s`` as they come."""

    _child: subprocess.Popen[str] | None = None

    def _run(self) -> None:
        assert self._child is not None and self._child.stdout is not None
        for line in self._child.stdout:
            latency, _, status = line.strip().partition(" ")
            self.latencies_s.append(float(latency))
            self.statuses.append(int(status) if status.isdigit() else status)

    def __enter__(self) -> ProcessHealthProbe:
        self._child = subprocess.Popen(
            [sys.executable, "-c", CHILD_PROBE, self.base_url, str(self.every_s)],
            stdout=subprocess.PIPE, text=True)
        super().__enter__()
        return self

    def __exit__(self, *_: object) -> None:
        assert self._child is not None
        self._child.terminate()
        self._child.wait(30)
        super().__exit__()


def rss_bytes(pid: int, field: str = "VmRSS") -> int:
    """The process's resident memory now (``VmRSS``; ``RssAnon``: its own allocations,
    without the pages of mapped files), bytes."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(f"{field}:"):
                return int(line.split()[1]) * 1024
    raise AssertionError(f"no {field} for {pid}")


@dataclass
class MemoryProbe:
    """Samples a process's VmRSS every ``every_s`` in a thread; ``peak`` the most seen."""

    pid: int
    every_s: float = 0.01
    peak: int = 0
    peak_anon: int = 0
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, rss_bytes(self.pid))
            self.peak_anon = max(self.peak_anon, rss_bytes(self.pid, "RssAnon"))
            self._stop.wait(self.every_s)

    def __enter__(self) -> MemoryProbe:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        assert self._thread is not None
        self._thread.join(10)


def npy_part(http: httpx.Client, name: str) -> Any:
    """Add a small own part from a .npy height map (a 2 mm bump on a 40 x 40 mm plate)."""
    y, x = np.mgrid[0:81, 0:81] * 0.5
    heights = 2.0 * np.exp(-((x - 20) ** 2 + (y - 20) ** 2) / 50.0)
    buf = io.BytesIO()
    np.save(buf, heights)
    return http.post("/api/parts", data={"name": name, "material": "matt_ceramic",
                                         "pitch_mm": "0.5"},
                     files={"file": (f"{name}.npy", buf.getvalue(), "application/octet-stream")})


def binary_stl(triangles: np.ndarray) -> bytes:
    """(n, 3, 3) mm as a binary STL."""
    tri = np.asarray(triangles, dtype=np.float32)
    record = np.zeros(len(tri), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    record["v"] = tri
    return b"\0" * 80 + np.uint32(len(tri)).tobytes() + record.tobytes()


def box_stl(sx: float = 30.0, sy: float = 30.0, sz: float = 5.0) -> bytes:
    """A closed box, ``sx`` x ``sy`` x ``sz`` mm, as a binary STL (12 triangles)."""
    corners = np.array([[x, y, z] for x in (0, sx) for y in (0, sy) for z in (0, sz)], float)
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return binary_stl(corners[np.array(faces)])
