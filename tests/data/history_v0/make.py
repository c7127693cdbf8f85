"""Make tests/data/history_v0/stripescan.db with the store as it was at fac32bf."""
import shutil
import sqlite3
import sys
import tempfile
from datetime import UTC, datetime, timedelta
from pathlib import Path

from stripescan.store import RunState, Store

out = Path(sys.argv[1])
with tempfile.TemporaryDirectory() as tmp:
    store = Store(Path(tmp))
    ids = []
    base = datetime(2026, 12, 1, 9, 0, tzinfo=UTC)
    for i in range(12):
        row = store.create(part=["sphere", "step_block", "groove"][i % 3], mode=["adaptive", "fixed"][i % 2],
                           controller="linear" if i % 2 == 0 else "secant", exposure_ms=1.5 + i * 0.25,
                           label=None if i % 4 == 0 else f"run {i} · é", comparison_id=("c" * 32) if i in (3, 4, 5) else None,
                           config={"part": "sphere", "step_mm": 0.2 + i / 100, "band_px": [18, 32], "nested": {"k": [1, 2, i]}})
        ids.append(row.id)
        status = [RunState.FINISHED, RunState.ABORTED, RunState.FAILED, RunState.INTERRUPTED, RunState.QUEUED][i % 5]
        if status is RunState.QUEUED:
            continue
        store.transition(row.id, RunState.RUNNING, started_at=base + timedelta(minutes=i), progress=0.1)
        fields = dict(ended_at=base + timedelta(minutes=i, seconds=40), progress=1.0 if i % 5 == 0 else 0.5,
                      frames=100 + i, points=4000 + 37 * i,
                      metrics={"R_eff": 0.9 - i / 100, "rmse_mm": float("nan") if i == 2 else 0.012 * i, "n": i})
        if status is not RunState.FINISHED:
            fields["error"] = f"ended {status.value} ({i})"
        store.transition(row.id, status, **fields)
    running = store.create(part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0, label="live", config={"part": "sphere"})
    store.transition(running.id, RunState.RUNNING, started_at=base)
    store.update(running.id, frames=7, points=300, progress=0.3)
    for j, (part, name) in enumerate([("sphere", "fast"), ("sphere", "fine"), ("groove", "fast")]):
        store.recipes.save(f"{j + 1:032x}", part, name, {"part": part, "step_mm": 0.1 * (j + 1), "mode": "adaptive"}, base + timedelta(hours=j))
    store.recipes.save("f" * 32, "sphere", "fast", {"part": "sphere", "step_mm": 0.05}, base + timedelta(days=1))  # replaced
    store.jobs.save("a" * 32, {"name": "check step", "part": "step_block", "scan": {"step_mm": 0.2}, "tools": [{"kind": "step"}]}, base)
    store.jobs.save("b" * 32, {"name": "groove width", "part": "groove", "scan": {}, "tools": []}, base + timedelta(hours=1))
    store.jobs.add_run(ids[1], "a" * 32, base)
    store.jobs.add_run(ids[4], "a" * 32, base + timedelta(minutes=5))
    store.jobs.add_run(ids[2], "b" * 32, base + timedelta(minutes=9))
    store.jobs.set_result(ids[1], {"ok": True, "values": [1.25]}, True, base + timedelta(minutes=2))
    store.jobs.set_result(ids[4], {"ok": False, "values": [0.5]}, False, base + timedelta(minutes=7))
    store.close()
    db = sqlite3.connect(Path(tmp) / "stripescan.db")
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.execute("PRAGMA journal_mode=DELETE")  # one file in the repository
    db.execute("VACUUM")
    db.close()
    shutil.copy(Path(tmp) / "stripescan.db", out)
