"""frontend/runstore.js in node (Debian's nodejs): the page's one run store never takes a
run back, whatever order its three sources (the runs feed, the live view's websocket,
the page's own answers) bring a run's states in, and a deleted run stays deleted.

The messages are the runs feed's, made by the server's own models
(:mod:`stripescan.service.messages`), so a renamed field fails here too."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from stripescan.schemas.scans import ScanPublic
from stripescan.service.messages import RunDeletedMessage, RunMessage, RunsMessage

RUNSTORE_JS = Path(__file__).resolve().parents[1] / "frontend" / "runstore.js"


def scan(run_id: str, status: str, *, progress: float = 0.0, created: int = 0,
         disk: int = 0) -> ScanPublic:
    return ScanPublic.model_validate({
        "id": run_id, "part": "sphere", "mode": "fixed", "controller": "fixed",
        "exposure_ms": 1.0, "label": None, "status": status, "progress": progress,
        "frames": int(progress * 100), "points": 0,
        "created_at": f"2026-12-25T00:00:{created:02d}Z", "started_at": None,
        "ended_at": None, "error": None, "metrics": {}, "files": [], "comparison_id": None,
        "config": {}, "disk_bytes": disk})


def run_store(steps: list[Any]) -> Any:
    """Feed the steps to a RunStore: ["msg", message] (as the feed sends it), ["put",
    scan, event], ["progress", id, fraction], ["remove", id]; its list and events."""
    script = (
        f"import {{ RunStore }} from {json.dumps(RUNSTORE_JS.as_uri())};\n"
        "const store = new RunStore();\n"
        "const events = [];\n"
        "store.subscribe((c) => events.push([c.type, c.id ?? null, c.event ?? null]));\n"
        "for (const [kind, a, b] of JSON.parse(process.argv[1])) {\n"
        "  if (kind === 'msg') store._onMessage(a);\n"
        "  else if (kind === 'put') store.put(a, b);\n"
        "  else if (kind === 'progress') store.progress(a, { progress: b, frames: 0, points: 0 });\n"
        "  else if (kind === 'remove') store.remove(a);\n"
        "}\n"
        "console.log(JSON.stringify({ runs: store.list().map((s) => [s.id, s.status, s.progress,"
        " s.disk_bytes]), count: store.count, events, connected: store.connected }));\n"
    )
    out = subprocess.run(["node", "--input-type=module", "-e", script, json.dumps(steps)],
                         capture_output=True, text=True, timeout=30, check=True)
    return json.loads(out.stdout)


def msg(model: Any) -> list[Any]:
    return ["msg", model.model_dump(mode="json")]


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_a_run_never_goes_back_and_a_deleted_one_stays_deleted() -> None:
    a_done = scan("a", "finished", progress=1.0, created=1, disk=900)
    got = run_store([
        msg(RunsMessage(data=[scan("b", "running", progress=0.2, created=2), a_done],
                        count=5)),
        ["put", scan("c", "queued", created=3).model_dump(mode="json"), "queued"],  # started here
        msg(RunMessage(event="queued", scan=scan("c", "queued", created=3))),  # and the feed
        ["progress", "b", 0.6],  # the live view's frames: ahead of the feed
        msg(RunMessage(event="state", scan=scan("b", "running", progress=0.4, created=2))),
        msg(RunMessage(event="started", scan=scan("a", "running", created=1))),  # late: older
        msg(RunDeletedMessage(id="c")),
        ["put", scan("c", "running", created=3).model_dump(mode="json"), "live"],  # late
        msg(RunMessage(event="files_deleted", scan=scan("a", "finished", progress=1.0,
                                                          created=1, disk=100))),
    ])
    assert got["connected"] is True
    assert got["runs"] == [["b", "running", 0.6, 0], ["a", "finished", 1.0, 100]]
    assert got["count"] == 5  # +1 queued (once), -1 deleted
    assert got["events"] == [
        ["reset", None, None], ["feed", None, None], ["run", "c", "queued"],
        ["run", "c", "queued"], ["run", "b", "progress"], ["run", "b", "state"],
        ["deleted", "c", None], ["run", "a", "files_deleted"]]
