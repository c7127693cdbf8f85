"""``stripescan bench --setpoint``: ``POST /api/setpoint`` timed against a real
workstation (a child process on a free loopback port, the simulated rig, as
:mod:`~stripescan.commands.loadbench` starts it), the paper method on four sample parts,
with the favourite width it gives (docs/benchmarks.md, "The set point")."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from stripescan.commands.loadbench import _start_server

SETPOINT_PARTS = ("plate_matt_ceramic", "aluminum_stamped", "pink_concave", "mickey_mouse")


def setpoint_benchmark(repeats: int = 3) -> dict[str, Any]:
    """Per part the median and worst wall time of ``repeats`` requests, s, and the
    favourite width and band of the first (the rig's seed 0: the same every time)."""
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="stripescan-setpoint-") as tmp:
        server = _start_server(Path(tmp) / "data")
        try:
            server.request("POST", "/api/setpoint", {"part": SETPOINT_PARTS[0]})  # warm-up
            for name in SETPOINT_PARTS:
                times, body = [], None
                for _ in range(repeats):
                    t = time.perf_counter()
                    answer = server.request("POST", "/api/setpoint", {"part": name})
                    times.append(time.perf_counter() - t)
                    body = body or answer
                assert body is not None
                out[name] = {"median_s": statistics.median(times), "worst_s": max(times),
                             "favourite_px": body["favourite_px"], "band_px": body["band_px"],
                             "exposures_swept": len(body.get("sweep") or [])}
        finally:
            server.stop()
    return out
