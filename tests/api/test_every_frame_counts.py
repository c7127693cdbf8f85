"""Every frame counts (issue 23): an operator's adaptive scan leaves no hole.

The issue's own part, scanned as a new user would: a frustum of pink resin, all
defaults, 0.5 mm steps over 61 profiles. Under the paper's rule (drop every frame whose
ASW is outside the band) some of its profiles fall just under the band and become
empty bands of the height map; retaking such a profile at the controller's next
exposure at the same stage position, and keeping its last take flagged, covers it.
The coverage is the share of the part's scanned area with points (the truth grid),
not a figure of the code under test; the frames are read back from frames.csv with
Python's csv module."""

from __future__ import annotations

import csv
import io
from typing import Any

from fastapi.testclient import TestClient
from tests.api.conftest import start, wait_status
from tests.api.test_own_parts import binary_stl, frustum, upload

PROFILES = 61
"""5..35 mm at 0.5 mm: the stage positions of the scan."""


def _scan(client: TestClient, **extra: Any) -> tuple[dict[str, Any], list[dict[str, str]]]:
    scan = start(client, {"part": "frustum", "mode": "adaptive", "step_mm": 0.5,
                          "start_mm": 5.0, "stop_mm": 35.0, **extra})
    done = wait_status(client, scan["id"], timeout_s=240.0)
    assert done["status"] == "finished", done
    r = client.get(f"/api/scans/{scan['id']}/files/frames.csv")
    assert r.status_code == 200, r.text
    return done["metrics"], list(csv.DictReader(io.StringIO(r.text)))


def test_an_own_part_scanned_adaptive_with_defaults_has_no_hole(client: TestClient) -> None:
    r = upload(client, "frustum", binary_stl(frustum()), material="pink_resin", pitch_mm=0.5)
    assert r.status_code == 201, r.text

    metrics, frames = _scan(client)
    assert metrics["coverage"] >= 0.98, metrics["coverage"]
    assert metrics["holes"] == 0
    oob = metrics["out_of_band"]
    assert oob["policy"] == "retake"
    # Every stage position once, plus one captured frame per retake.
    positions = {round(float(f["stage_mm"]), 6) for f in frames}
    assert len(positions) == PROFILES
    assert len(frames) == PROFILES + oob["retaken_frames"] == metrics["frames"]
    assert oob["retaken_frames"] >= 1
    # A kept frame is out of the band, used, and flagged; each position has a used take.
    kept = [f for f in frames if f["kept_out_of_band"] == "1"]
    assert len(kept) == oob["kept_frames"]
    assert all(f["in_band"] == "0" and f["used"] == "1" for f in kept)
    used_at = {round(float(f["stage_mm"]), 6) for f in frames if f["used"] == "1"}
    assert used_at == positions

    # The paper's rule on the same part: one frame per position, out-of-band ones
    # dropped, and the part is not covered.
    dropped, frames_d = _scan(client, out_of_band="drop")
    assert dropped["out_of_band"] == {"policy": "drop", "kept_frames": 0, "retaken_frames": 0}
    assert len(frames_d) == PROFILES
    assert not any(f["kept_out_of_band"] == "1" for f in frames_d)
    assert dropped["coverage"] < metrics["coverage"]


def test_out_of_band_takes_only_its_two_rules(client: TestClient) -> None:
    for body, field in [({"out_of_band": "keep"}, "out_of_band"), ({"retakes": 11}, "retakes"),
                        ({"retakes": -1}, "retakes")]:
        r = client.post("/api/scans", json={"part": "plate_matt_ceramic", **body})
        assert r.status_code == 422, r.text
        assert field in r.text


def test_continuous_motion_keeps_and_flags_its_out_of_band_frames(client: TestClient) -> None:
    assert upload(client, "frustum", binary_stl(frustum()), material="pink_resin",
                  pitch_mm=0.5).status_code == 201
    # A start far from the band: the first frames are out of it while the stage moves on.
    metrics, frames = _scan(client, step_mm=None, speed_mm_s=10.0, exposure_ms=0.5)
    assert metrics["out_of_band"]["policy"] == "keep"
    outside = [f for f in frames if f["asw_px"] != "" and f["in_band"] == "0"]
    assert outside, "the run never left the band: the test shows nothing"
    kept = [f for f in frames if f["kept_out_of_band"] == "1"]
    assert kept == outside
    assert all(f["used"] == "1" for f in kept)
    assert metrics["out_of_band"]["kept_frames"] == len(kept)
    assert metrics["out_of_band"]["retaken_frames"] == 0
