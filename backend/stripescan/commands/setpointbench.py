"""``stripescan bench --setpoint``: ``POST /api/setpoint`` timed through the workstation's
API (in process, the simulated rig), the paper method on four sample parts, with the
favourite width it gives (docs/benchmarks.md, "The set point")."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

SETPOINT_PARTS = ("plate_matt_ceramic", "aluminum_stamped", "pink_concave", "mickey_mouse")


def setpoint_benchmark(repeats: int = 3) -> dict[str, Any]:
    """Per part the median and worst wall time of ``repeats`` requests, s, and the
    favourite width and band of the first (the rig's seed 0: the same every time)."""
    from fastapi.testclient import TestClient

    from stripescan.api import create_app
    from stripescan.settings import Settings

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="stripescan-setpoint-") as tmp:
        settings = Settings(data_dir=Path(tmp) / "data", viewer=False)
        with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
            client.post("/api/setpoint", json={"part": SETPOINT_PARTS[0]})  # warm-up
            for name in SETPOINT_PARTS:
                times, body = [], None
                for _ in range(repeats):
                    t = time.perf_counter()
                    r = client.post("/api/setpoint", json={"part": name})
                    times.append(time.perf_counter() - t)
                    if r.status_code != 200:
                        raise RuntimeError(f"/api/setpoint {name}: {r.status_code} {r.text}")
                    body = body or r.json()
                assert body is not None
                out[name] = {"median_s": statistics.median(times), "worst_s": max(times),
                             "favourite_px": body["favourite_px"], "band_px": body["band_px"],
                             "exposures_swept": len(body.get("sweep") or [])}
    return out
