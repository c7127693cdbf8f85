"""Recording a long run costs the same per frame at its end as at its start.

cloud.ply grows in place: each second's points are appended and flushed, nothing
is rewritten, and the writes run on the recorder's own thread (the red team
measured 81 fps at the start of a big run and 20 fps at 3.7 M points when
cloud.ply was rewritten every second). The rig here replays one
pre-rendered frame of a flat plate at every position, so the loop's time is the
pipeline's and the recorder's alone.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from plyfile import PlyData

from stripescan.devices import Frame, RigLifecycle, simulated_rig
from stripescan.geometry import ply
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan

FRAMES = 2000


class StillRig(RigLifecycle):
    """One frame of a flat plate, served at every stage position (a Rig)."""

    kind = "still"

    def __init__(self) -> None:
        sim = simulated_rig(load_part("plate_matt_ceramic"))
        self._image = sim.capture(2.5, 30.0).image
        self.calibration, self.camera, self.stage = sim.calibration, sim.camera, sim.stage
        self._n = 0

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        self._n += 1
        return Frame(image=self._image, exposure_ms=2.5, stage_mm=float(stage_mm or 0.0),
                     timestamp_s=self._n / 54.0, index=self._n)


def test_a_2000_frame_run_keeps_its_frame_rate_and_never_rewrites_its_cloud(
        tmp_path: Path, monkeypatch: object) -> None:
    rewrites: list[int] = []
    write = ply.write_ply_points

    def counted(path: object, points: np.ndarray, **kwargs: object) -> object:
        rewrites.append(len(points))
        return write(path, points, **kwargs)  # type: ignore[arg-type]

    import stripescan.recording.outputs as outputs

    monkeypatch.setattr(outputs, "write_ply_points", counted)  # type: ignore[attr-defined]
    busy: list[float] = []  # the frame loop's own CPU time then
    cfg = ScanConfig(part="plate_matt_ceramic", mode="fixed", exposure_ms=2.5, start_mm=5.0,
                     stop_mm=5.0 + 0.03 * (FRAMES - 1), step_mm=0.03)
    result = run_scan(cfg, rig=StillRig(), out_dir=tmp_path,
                      on_frame=lambda _: busy.append(time.thread_time()))
    assert len(result.records) == FRAMES and result.points.shape[0] > 2_000_000
    assert rewrites == []  # cloud.ply was appended to, never written again in full
    window = 300

    def rates(t: list[float]) -> tuple[float, float]:
        return window / (t[window] - t[0]), window / (t[-1] - t[-1 - window])

    # The loop's own cost per frame (its thread's CPU time, which other processes on
    # the box do not inflate): the old recorder rewrote cloud.ply in this thread and
    # fell to 37 % of its starting rate (86 -> 32 fps); the writes now run on the
    # recorder's thread. Thread CPU time still grows under a loaded box (caches shared
    # with a study: 371 -> 286 fps, 77 %, once in CI), so the bound sits between that and
    # the old recorder's 37 %.
    start, end = rates(busy)
    assert end >= 0.6 * start, f"loop CPU: {start:.0f} fps at the start, {end:.0f} at the end"
    # The wall-clock rate is a speed figure, not a test (it fell from 31 to 14 fps
    # under a study on the same 2-core box): docs/benchmarks.md, "Long runs", has the
    # idle box's (98 / 94 % of the starting rate kept).
    cloud = PlyData.read(str(tmp_path / "cloud.ply"))["vertex"]
    assert cloud.count == result.points.shape[0]
    assert np.array_equal(np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1), result.points)
