"""The rig seam: a scan, Ta/Tb and a set-point sweep run through a rig that is not
the simulator, injected through the rig factory.

The test double plays back frames rendered beforehand (as a recorded run would):
each capture answers with the pre-rendered frame of the nearest stage position
and the nearest exposure (in log terms), and reports that frame's own exposure
and position. Once the frames are rendered the simulator is switched off, so
anything that still builds or captures from a ``SimulatedRig`` fails the test.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from stripescan.devices import Frame, Rig, RigLifecycle
from stripescan.geometry import Calibration
from stripescan.parts import Part, load_part
from stripescan.scan import ScanConfig, find_ta_tb, run_scan
from stripescan.scan.setpoint import find_set_point
from stripescan.sim import Faults, SimulatedRig
from stripescan.sim import rig as rig_module

PART = "plate_matt_ceramic"
SCAN_STAGES_MM = tuple(float(y) for y in np.arange(20.0, 24.01, 0.5))
EXPOSURES_MS = tuple(float(t) for t in np.geomspace(0.1, 40.0, 22))


@dataclass
class _Camera:
    resolution: tuple[int, int]
    exposure_limits_ms: tuple[float, float]
    frame_rate_hz: float


@dataclass
class _Stage:
    limits_mm: tuple[float, float]
    position_mm: float = 0.0
    max_speed_mm_s: float = 50.0

    def move_to(self, position_mm: float) -> float:
        self.position_mm = position_mm
        return position_mm


class PlaybackRig(RigLifecycle):
    """A :class:`stripescan.devices.Rig` over frames rendered beforehand."""

    kind = "playback"

    def __init__(self, frames: dict[tuple[float, float], np.ndarray], calibration: Calibration,
                 camera: _Camera, stage: _Stage) -> None:
        self._frames = frames
        self._stages = np.array(sorted({s for s, _ in frames}))
        self._exposures = np.array(sorted({t for _, t in frames}))
        self.calibration = calibration
        self.camera = camera
        self.stage = stage
        self.captures: list[tuple[float, float]] = []
        self._index = 0

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        wanted = self.stage.position_mm if stage_mm is None else stage_mm
        stage = float(self._stages[np.argmin(np.abs(self._stages - wanted))])
        exposure = float(self._exposures[np.argmin(np.abs(np.log(self._exposures)
                                                          - math.log(exposure_ms)))])
        self.stage.move_to(stage)
        self._index += 1
        self.captures.append((stage, exposure))
        return Frame(image=self._frames[(stage, exposure)], exposure_ms=exposure,
                     stage_mm=stage, timestamp_s=self._index / self.camera.frame_rate_hz,
                     index=self._index)


@pytest.fixture(scope="module")
def recording() -> tuple[Part, dict[tuple[float, float], np.ndarray], SimulatedRig]:
    part = load_part(PART)
    sim = SimulatedRig(part, seed=3)
    lo, hi = part.scan_range_mm
    profiles = tuple(float(y) for y in np.linspace(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), 9))
    frames = {(s, t): sim.capture(t, s).image for s in SCAN_STAGES_MM + profiles
              for t in EXPOSURES_MS}
    return part, frames, sim


@dataclass
class Playback:
    """The rig factory under test and the rigs it made."""

    factory: Callable[[Part, int, Faults | None], Rig]
    made: list[PlaybackRig]


@pytest.fixture
def playback(recording: tuple[Part, dict[tuple[float, float], np.ndarray], SimulatedRig],
             monkeypatch: pytest.MonkeyPatch) -> Playback:
    """A factory of playback rigs; the simulator is off from here on."""
    part, frames, sim = recording
    made: list[PlaybackRig] = []

    def no_simulator(*_: object, **__: object) -> None:
        raise AssertionError("the simulator was used behind the rig factory's back")

    monkeypatch.setattr(rig_module.SimulatedRig, "__init__", no_simulator)
    monkeypatch.setattr(rig_module.SimulatedRig, "capture", no_simulator)

    def factory(p: Part, seed: int, faults: Faults | None) -> PlaybackRig:
        assert p.name == part.name and faults is None
        cam = sim.camera
        made.append(PlaybackRig(frames, sim.calibration,
                                _Camera(cam.resolution, cam.exposure_limits_ms,
                                        cam.frame_rate_hz),
                                _Stage((0.0, part.size_mm[1]))))
        return made[-1]

    return Playback(factory=factory, made=made)


def test_a_scan_runs_through_a_rig_that_is_not_the_simulator(
        playback: Playback) -> None:
    cfg = ScanConfig(part=PART, exposure_ms=0.3, start_mm=SCAN_STAGES_MM[0],
                     stop_mm=SCAN_STAGES_MM[-1], step_mm=0.5, adapt_speed=True)
    result = run_scan(cfg, rig_factory=playback.factory)
    assert result.status == "finished"
    (rig,) = playback.made
    assert len(rig.captures) == len(result.records)
    # Every frame is one the playback rig served, at the exposure it reported.
    assert [r.exposure_ms for r in result.records] == pytest.approx(
        [t for _, t in rig.captures], abs=1e-6)
    assert {s for s, _ in rig.captures} == set(SCAN_STAGES_MM)
    # The pipeline controlled the exposure: it started at 0.3 ms, under-exposed, and
    # (the stage waiting for it) found a valid exposure on every profile.
    valid = [r for r in result.records if r.valid]
    assert len({r.stage_mm for r in valid}) == len(SCAN_STAGES_MM)
    assert result.records[0].exposure_ms < valid[0].exposure_ms
    # The points are the plate's: its flat top, at the true calibration.
    part = load_part(PART)
    heights = part.height(result.points[:, 0], result.points[:, 1])
    err = np.abs(result.points[:, 2] - heights)
    # within 50 um on 99 % of the points (30 um measured): the static, correlated
    # speckle pulls some centres off (68 um at most here), a wrong calibration by mm
    assert np.nanpercentile(err, 99) < 0.05 and np.nanmax(err) < 0.1


def test_ta_tb_and_the_set_point_come_from_the_injected_rig(
        playback: Playback) -> None:
    ta, tb = find_ta_tb(PART, rig_factory=playback.factory)
    assert len(playback.made) == 1 and playback.made[0].captures
    assert ta in EXPOSURES_MS and tb in EXPOSURES_MS and ta <= tb
    rig = playback.factory(load_part(PART), 0, None)
    study = find_set_point(rig, [SCAN_STAGES_MM[2]], frames=2,
                           widths_px=(6.0, 8.0, 10.0, 12.0))
    assert rig.captures and all(t in EXPOSURES_MS for _, t in rig.captures)
    assert len(study.rows) >= 3
    # The sweep's widths grow with the exposures it settled to, as on any sensor.
    rows = sorted(study.rows, key=lambda r: r.exposure_ms)
    assert [r.asw_px for r in rows] == sorted(r.asw_px for r in rows)


def test_the_workstation_scans_compares_and_sweeps_on_the_injected_rig(
        playback: Playback, tmp_path: Path) -> None:
    from fastapi.testclient import TestClient
    from tests.api.conftest import make_settings, start, wait_status

    from stripescan.api import create_app

    window = {"start_mm": SCAN_STAGES_MM[0], "stop_mm": SCAN_STAGES_MM[-1], "step_mm": 0.5}
    with TestClient(create_app(make_settings(tmp_path / "data"),
                               rigs=playback.factory)) as client:
        done = wait_status(client, start(client, {"part": PART, "exposure_ms": 0.3,
                                                  "adapt_speed": True, **window})["id"])
        assert done["status"] == "finished" and done["points"] > 0
        r = client.post("/api/compare", json={"part": PART, **window})
        assert r.status_code == 202, r.text
        comparison = r.json()
        assert comparison["ta_ms"] in EXPOSURES_MS and comparison["tb_ms"] in EXPOSURES_MS
        runs = [wait_status(client, s["id"]) for s in comparison["scans"]]
        assert [s["status"] for s in runs] == ["finished"] * 3
        r = client.post("/api/setpoint", json={"part": PART, "stages_mm": [SCAN_STAGES_MM[2]],
                                               "frames": 2})
        assert r.status_code == 200, r.text
    served = [t for rig in playback.made for _, t in rig.captures]
    # One rig a run, one for Ta/Tb, one for the sweep; every frame served by a playback rig.
    assert len(playback.made) == 1 + 1 + 3 + 1
    assert served and set(served) <= set(EXPOSURES_MS)



def test_a_rig_triangulates_with_the_calibration_it_is_given() -> None:
    """with_calibration: the simulator's own calibration changes nothing; one with the
    camera moved 0.5 mm along the sensor's x moves every point 0.5 mm along x (a ray
    from a translated centre meets the laser plane y = 0 translated by the same x)."""
    from dataclasses import replace

    from stripescan.devices import simulated_rig, with_calibration
    from stripescan.parts import load_part

    cfg = ScanConfig(part="step_block", mode="fixed", exposure_ms=1.0, start_mm=10.0,
                     stop_mm=11.0, step_mm=0.5)
    truth = simulated_rig(load_part("step_block")).calibration
    plain = run_scan(cfg)
    same = run_scan(cfg, rig_factory=with_calibration(simulated_rig, truth))
    assert np.array_equal(same.points, plain.points)
    t = truth.t_sensor_camera
    moved = replace(truth, t_sensor_camera=(t[0] + 0.5, t[1], t[2]))
    shifted = run_scan(cfg, rig_factory=with_calibration(simulated_rig, moved))
    assert shifted.points.shape == plain.points.shape
    np.testing.assert_allclose(shifted.points - plain.points,
                               np.broadcast_to([0.5, 0.0, 0.0], plain.points.shape), atol=1e-9)
