"""One meaning of valid (issue 15): a frame is valid when its ASW lies in the band, in
every mode, and frames.csv, the websocket's frames, /trace and the run's metrics agree.

The expected values come from frames.csv's ASW column and the band the run was asked
for, not from the valid column: R_in = (frames with the ASW outside [lo, hi]) / frames
(paper eq. 15), R_eff = points / (1280 columns x frames whose centres were computed)
(eq. 14).
"""

from __future__ import annotations

import csv
import io
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, start, wait_status
from tests.api.test_ws import read_all

COLUMNS = 1280
"""Camera columns at full resolution: V_c of R_eff."""

FIXED = {"part": "brown_convex", "mode": "fixed", "exposure_ms": 2.0, "start_mm": 12.0,
         "stop_mm": 24.0, "step_mm": 1.0, "band_px": [8.0, 12.0], "target_px": 10.0}
"""13 frames over the convex top at 2 ms: the ASW runs from about 6 px to 12 px, so
some frames are in the band and some below it."""
ADAPTIVE = {**SHORT, "mode": "adaptive", "band_px": [8.0, 12.0], "target_px": 10.0, "exposure_ms": 0.5}
"""9 frames from 0.5 ms: the first under-exposed, then in the band."""


def _run_and_watch(client: TestClient, body: dict[str, Any]) -> tuple[dict[str, Any],
                                                                       list[dict[str, Any]]]:
    """Start a run with the socket open; the finished scan and its frame messages."""
    scan = start(client, body)
    with client.websocket_connect(f"/ws/scans/{scan['id']}") as ws:
        texts = [json.loads(m) for m in read_all(ws) if isinstance(m, str)]
    frames: list[dict[str, Any]] = []
    for t in texts:
        if t["type"] == "state":
            # the trace so far (on connect; a phase change sends one with none), read as
            # the page does: only the frames not seen yet
            last = frames[-1]["index"] if frames else -1
            frames.extend(f for f in t["trace"] if f["index"] > last)
        elif t["type"] == "frame":
            frames.append(t)
        elif t["type"] == "frames":
            frames.extend(t["frames"])
    return wait_status(client, scan["id"]), frames


@pytest.mark.parametrize("body", [FIXED, ADAPTIVE], ids=["fixed", "adaptive"])
def test_valid_means_in_band_in_frames_csv_the_wire_and_the_metrics(
        client: TestClient, body: dict[str, Any]) -> None:
    done, wire = _run_and_watch(client, body)
    assert done["status"] == "finished"
    text = client.get(f"/api/scans/{done['id']}/files/frames.csv").text
    rows = list(csv.DictReader(io.StringIO(text)))
    lo, hi = body["band_px"]
    in_band = [r["asw_px"] != "" and lo <= float(r["asw_px"]) <= hi for r in rows]
    n_out = in_band.count(False)
    if body["mode"] == "fixed":
        assert 0 < n_out < len(rows)  # the run has both kinds, as the test needs
    # frames.csv: valid is the band test, whatever the mode
    assert [r["valid"] == "1" for r in rows] == in_band
    # the wire: every frame the page got says the same
    assert [f["index"] for f in wire] == [int(r["index"]) for r in rows]
    assert [f["valid"] for f in wire] == in_band
    trace = client.get(f"/api/scans/{done['id']}/trace").json()["frames"]
    assert [f["valid"] for f in trace] == in_band
    # the metrics: R_in and the counts from the ASW column, by eq. 15
    m = done["metrics"]
    assert m["R_in"] == pytest.approx(n_out / len(rows))
    assert (m["valid_frames"], m["invalid_frames"]) == (len(rows) - n_out, n_out)
    # R_eff (eq. 14): N_val the frames whose centres were computed
    centred = [r["asw_px"] != "" for r in rows] if body["mode"] == "fixed" else in_band
    assert [r["used"] == "1" for r in rows] == centred
    points = sum(int(r["points"]) for r in rows)
    assert m["R_eff"] == pytest.approx(points / (COLUMNS * sum(centred)))
    assert m["used_frames"] == sum(centred)
