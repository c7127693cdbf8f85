"""The device rig and the rig factory's real kinds, without hardware: the GRBL emulator
as the stage, the simulator or a fake VideoCapture as the camera."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from tests.devices.grbl_emulator import GrblEmulator
from tests.devices.test_v4l2 import FakeCapture

from stripescan import cli
from stripescan.devices import (
    DeviceConfig,
    DeviceError,
    DeviceRig,
    Rig,
    device_config,
    rig_factory,
)
from stripescan.devices.grbl import GrblStage, GrblTimeouts
from stripescan.devices.v4l2 import V4l2Camera
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan
from stripescan.settings import Settings
from stripescan.sim import Faults, SimulatedRig

PART = "plate_matt_ceramic"
FAST = GrblTimeouts(banner_s=0.5, reset_after_s=0.0, command_s=0.5, move_margin_s=0.5,
                    poll_s=0.002)


@pytest.fixture
def emulator() -> Iterator[GrblEmulator]:
    with GrblEmulator() as emu:
        yield emu


def devices(emu: GrblEmulator, **kw: object) -> DeviceConfig:
    return replace(DeviceConfig(serial_port=emu.port, stage_feed_mm_min=60_000.0,
                                grbl_timeouts=FAST), **kw)  # type: ignore[arg-type]


def test_a_scan_through_the_factory_on_the_grbl_emulator_matches_the_simulator(
        emulator: GrblEmulator) -> None:
    cfg = ScanConfig(part=PART, exposure_ms=0.3, start_mm=20.0, stop_mm=23.0, step_mm=0.25,
                     seed=5)
    factory = rig_factory("grbl_simulated", devices(emulator))
    made: list[Rig] = []

    def keep(part, seed, faults):  # type: ignore[no-untyped-def]
        made.append(factory(part, seed, faults))
        return made[-1]

    on_grbl = run_scan(cfg, rig_factory=keep)
    alone = run_scan(cfg)
    assert on_grbl.status == alone.status == "finished"
    assert isinstance(made[0], DeviceRig) and isinstance(made[0].stage, GrblStage)
    # Every frame was taken where GRBL confirmed the stage, one jog per new position...
    jogs = [line for line in emulator.lines if line.startswith("$J=")]
    positions = sorted({r.stage_mm for r in on_grbl.records})
    assert [float(j.split("X")[1].split()[0]) for j in jogs] == pytest.approx(
        [r.stage_mm for i, r in enumerate(on_grbl.records)
         if i == 0 or r.stage_mm != on_grbl.records[i - 1].stage_mm])
    assert positions == pytest.approx(list(np.arange(20.0, 23.01, 0.25)))
    # ...and the run closed the port it opened (jog-cancel is not needed: it was Idle).
    assert not made[0].stage._port.is_open  # type: ignore[attr-defined]
    # Same positions, same exposures, same noise seed: the same frames, so the same cloud.
    assert [(r.stage_mm, r.exposure_ms) for r in on_grbl.records] == \
        [(r.stage_mm, r.exposure_ms) for r in alone.records]
    assert on_grbl.points.shape == alone.points.shape and on_grbl.points.shape[0] > 1000
    np.testing.assert_array_equal(on_grbl.points, alone.points)


def test_a_real_rig_refuses_faults_and_a_run_fails_cleanly(emulator: GrblEmulator) -> None:
    factory = rig_factory("grbl_simulated", devices(emulator))
    with pytest.raises(DeviceError, match="fault injection is for the simulated rig only"):
        factory(load_part(PART), 0, Faults(drop_frame_every=3))
    emulator.faults.no_banner = True
    result = run_scan(ScanConfig(part=PART, start_mm=20.0, stop_mm=21.0), rig_factory=factory)
    assert result.status == "failed" and "no GRBL banner" in (result.error or "")


def test_a_stage_limit_fails_the_scan_with_the_drivers_message(emulator: GrblEmulator) -> None:
    factory = rig_factory("grbl_simulated", devices(emulator, stage_limits_mm=(0.0, 21.0)))
    result = run_scan(ScanConfig(part=PART, start_mm=20.0, stop_mm=23.0, step_mm=0.5),
                      rig_factory=factory)
    assert result.status == "failed"
    assert "21.500 mm is outside the soft limits [0.0, 21.0] mm" in (result.error or "")
    assert result.records and max(r.stage_mm for r in result.records) <= 21.0


def test_v4l2_grbl_needs_a_calibration_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="rig v4l2_grbl needs a calibration file"):
        rig_factory("v4l2_grbl", DeviceConfig())
    with pytest.raises(ValueError, match=f"calibration {tmp_path}/none.json: no such file"):
        rig_factory("v4l2_grbl", DeviceConfig(calibration_path=tmp_path / "none.json"))
    bad = tmp_path / "bad.json"
    bad.write_text('{"camera": {}}')
    with pytest.raises(ValueError, match="not a calibration file"):
        rig_factory("v4l2_grbl", DeviceConfig(calibration_path=bad))


def test_the_cli_refuses_v4l2_grbl_without_a_calibration(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rc = cli.main(["scan", "--part", PART, "--rig", "v4l2_grbl", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "needs a calibration file" in err[0]


def test_settings_carry_the_devices(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("STRIPESCAN_SERIAL_PORT", "/dev/ttyACM1")
    monkeypatch.setenv("STRIPESCAN_CAMERA_DEVICE", "2")
    monkeypatch.setenv("STRIPESCAN_STAGE_LIMITS_MM", "[-5, 150]")
    monkeypatch.setenv("STRIPESCAN_STAGE_AXIS", "Y")
    cfg = device_config(Settings(rig="grbl_simulated"))
    assert (cfg.serial_port, cfg.camera_device, cfg.stage_limits_mm, cfg.stage_axis,
            cfg.serial_baud) == ("/dev/ttyACM1", 2, (-5.0, 150.0), "Y", 115200)
    with pytest.raises(ValueError, match="rig v4l2_grbl needs a calibration file"):
        Settings(rig="v4l2_grbl")
    with pytest.raises(ValueError, match="stage_limits_mm: need lo < hi"):
        Settings(stage_limits_mm=(10.0, 10.0))


class Relay:
    def __init__(self) -> None:
        self.states: list[bool] = []

    def set_on(self, on: bool) -> None:
        self.states.append(on)


def test_a_device_rig_on_a_v4l2_camera(emulator: GrblEmulator) -> None:
    fake = FakeCapture(lag=3)
    fake.props.update({3: 1280, 4: 960})  # CAP_PROP_FRAME_WIDTH, _HEIGHT
    calibration = SimulatedRig(load_part(PART)).calibration
    camera = V4l2Camera(0, open_capture=fake, exposure_limits_ms=(0.1, 20.0))
    stage = GrblStage(emulator.port, feed_mm_min=60_000.0, timeouts=FAST)
    relay = Relay()
    rig = DeviceRig(camera, stage, calibration, laser=relay)
    first = rig.capture(2.0, 10.0)
    assert first.exposure_ms == pytest.approx(2.0) and np.all(first.image == 20)
    assert first.stage_mm == pytest.approx(10.0) and first.image.shape == (960, 1280)
    frames = fake.frames
    second = rig.capture(30.0, 12.0)  # clamped to 20 ms; a move flushes the queued frame
    assert second.exposure_ms == pytest.approx(20.0) and np.all(second.image == 200)
    assert fake.frames == frames + 3 + 1 and second.timestamp_s > first.timestamp_s
    frames = fake.frames
    third = rig.capture(20.0, 12.0)  # nothing changed: one frame read, none dropped
    assert fake.frames == frames + 1 and third.index == 3
    rig.close()
    assert relay.states == [True, False] and fake.released and not stage._port.is_open
    fake.props[3] = 640
    with pytest.raises(DeviceError, match="frames of 960 x 640 px, the calibration is for "
                                          "960 x 1280 px"):
        DeviceRig(V4l2Camera(0, open_capture=fake), stage, calibration)
