"""A run's files are replaced atomically (a temporary file beside them, fsync, rename):
a crash at any moment leaves each one whole, the old version or the new.

The kill -9 of a scanning server is tests/api/test_restart.py
(``test_a_killed_server_leaves_an_interrupted_run_with_partial_files``: frames.csv
rows well formed, cloud.ply a prefix of them, SQLite intact, in WAL mode).
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from plyfile import PlyData

from stripescan.recording.outputs import write_outputs
from stripescan.scan import ScanConfig, read_frames_csv, run_scan
from stripescan.store import RUN_FILES, Store

CONFIG = ScanConfig(part="plate_matt_ceramic", start_mm=10.0, stop_mm=12.0, step_mm=0.5)


def test_a_crash_at_the_rename_leaves_the_previous_files_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = Store(tmp_path / "data")
    try:
        run_id = store.create(part=CONFIG.part, mode="adaptive", controller="linear",
                              exposure_ms=2.0, label=None, config={}).id
        run_dir = store.run_dir(run_id)
        first = run_scan(CONFIG, out_dir=run_dir)
        before = {name: (run_dir / name).read_bytes() for name in RUN_FILES}
        longer = run_scan(replace(CONFIG, stop_mm=14.0))
        assert len(longer.records) > len(first.records)

        def killed(*args: Any, **kwargs: Any) -> None:
            raise OSError("killed at the rename")

        monkeypatch.setattr(os, "replace", killed)
        with pytest.raises(OSError, match="killed at the rename"):
            write_outputs(longer, run_dir)
        monkeypatch.undo()

        assert {name: (run_dir / name).read_bytes() for name in RUN_FILES} == before
        assert PlyData.read(str(run_dir / "cloud.ply"))["vertex"].count == len(first.points)
        assert len(read_frames_csv(before["frames.csv"])) == len(first.records)
        assert json.loads(before["report.json"])["status"] == "finished"
        # What the crash left beside them is hidden, never listed or served.
        assert store.files(run_id) == list(RUN_FILES)
        kept = {*RUN_FILES, "calibration.json"}  # the rig's, written when the run began
        assert all(p.name in kept or p.name.startswith(".") for p in run_dir.iterdir())

        write_outputs(longer, run_dir)  # the next write replaces them whole
        assert len(read_frames_csv((run_dir / "frames.csv").read_bytes())) == len(
            longer.records)
    finally:
        store.close()
