"""The compare view's verdict reads each run's cloud once per version of the cloud."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stripescan.parts import load_part
from stripescan.recording.records import ScanConfig
from stripescan.scan import run_scan
from stripescan.service import verdicts
from stripescan.service.verdicts import MatchedRuns, VerdictRun, view_verdict
from stripescan.store import read_csv_rows


def _run(tmp_path: Path, name: str, exposure_ms: float) -> VerdictRun:
    part = load_part("verify_smooth")
    out = tmp_path / name
    config = ScanConfig(part=part.name, mode="fixed", exposure_ms=exposure_ms, step_mm=2.0,
                        start_mm=10.0, stop_mm=20.0, label=name)
    result = run_scan(config, part=part, out_dir=out)
    return VerdictRun(run_id=name, name=name, part=part, cloud=out / "cloud.ply",
                      records=read_csv_rows((out / "frames.csv").read_bytes()),
                      truth_rmse_mm=result.metrics["truth_rmse_mm"])


def test_a_second_fetch_reads_no_cloud_and_a_rewritten_cloud_is_read_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runs = [_run(tmp_path, "dim", 0.6), _run(tmp_path, "bright", 3.0)]
    reads: list[Path] = []
    real = verdicts.read_ply_points

    def counting(path: Path):  # the real reader, counted
        reads.append(Path(path))
        return real(path)

    monkeypatch.setattr(verdicts, "read_ply_points", counting)
    fresh = view_verdict(runs)
    assert len(reads) == 2
    cache = MatchedRuns()
    first = view_verdict(runs, matched_of=cache.get)
    second = view_verdict(runs, matched_of=cache.get)
    assert len(reads) == 4  # the cache read each cloud once, the second fetch none
    assert first == second == fresh
    assert fresh["pick"] in ("dim", "bright")
    st = runs[0].cloud.stat()
    os.utime(runs[0].cloud, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    view_verdict(runs, matched_of=cache.get)
    assert reads[4:] == [runs[0].cloud]
