"""Every rig kind has the lifecycle of the Rig protocol: opened by the factory, closed by
a ``with`` block, described by ``describe()``; ground truth only where there is some
(``TruthSource``); and the registry of kinds the settings, CLI and API share."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from tests.devices.grbl_emulator import GrblEmulator
from tests.devices.test_devicerig import FAST
from tests.devices.test_grbl import wait_for

from stripescan.devices import (
    DeviceConfig,
    Rig,
    RigKind,
    RigKindSpec,
    TruthSource,
    register_rig_kind,
    rig_factory,
    rig_kinds,
    unregister_rig_kind,
    with_calibration,
)
from stripescan.parts import load_part
from stripescan.scan import ScanConfig, run_scan
from stripescan.sim import SensorModel

PART = "plate_matt_ceramic"


def _check_description(rig: Rig, kind: str) -> None:
    d = rig.describe()
    rows, cols = rig.camera.resolution
    assert d.kind == kind and d.sensor_px == (cols, rows)
    assert d.sensor_px == (d.calibration.width, d.calibration.height)
    assert d.exposure_limits_ms == tuple(rig.camera.exposure_limits_ms)
    assert d.frame_rate_hz == rig.camera.frame_rate_hz > 0
    assert d.calibration is rig.calibration


def test_the_simulated_rig_describes_the_sensor_model_and_keeps_its_truth() -> None:
    with rig_factory("simulated")(load_part(PART), 0, None) as rig:
        _check_description(rig, "simulated")
        sensor = SensorModel()
        assert rig.describe().sensor_px == (sensor.width, sensor.height)
        assert rig.describe().exposure_limits_ms == sensor.exposure_limits_ms
        assert isinstance(rig, TruthSource)
        frame = rig.capture(2.0, 30.0)
        assert rig.truth(frame).row.shape == (sensor.width,)


def test_a_calibrated_rig_keeps_the_kind_and_the_truth_of_the_rig_it_wraps() -> None:
    part = load_part(PART)
    own = rig_factory("simulated")(part, 0, None).calibration
    moved = replace(own, cx=own.cx + 3.0)
    with with_calibration(rig_factory("simulated"), moved, name="x")(part, 0, None) as rig:
        _check_description(rig, "simulated")
        assert rig.describe().calibration.cx == own.cx + 3.0
        assert rig.calibration_used == "x" and isinstance(rig, TruthSource)


def test_grbl_simulated_is_closed_by_its_with_block_and_has_no_truth() -> None:
    with GrblEmulator() as emulator:
        factory = rig_factory("grbl_simulated", DeviceConfig(
            serial_port=emulator.port, stage_feed_mm_min=60_000.0, grbl_timeouts=FAST))
        with factory(load_part(PART), 0, None) as rig:
            _check_description(rig, "grbl_simulated")
            assert not isinstance(rig, TruthSource)
            port = rig.stage._port  # type: ignore[attr-defined]
            assert port.is_open
            rig.abort()  # nothing moves: only the jog-cancel byte goes out
        assert not port.is_open
        # the emulator reads the port on its own thread: wait for the byte to arrive
        assert wait_for(lambda: b"\x85" in emulator.realtime, timeout_s=10.0), \
            emulator.realtime


def test_a_replay_describes_the_recording(tmp_path: Path) -> None:
    run = tmp_path / "run"
    cfg = ScanConfig(part=PART, start_mm=20.0, stop_mm=21.0, step_mm=0.5, keep_frames=True)
    assert run_scan(cfg, out_dir=run).status == "finished"
    with rig_factory("replay", DeviceConfig(replay_dir=run))(load_part(PART), 0, None) as rig:
        _check_description(rig, "replay")
        assert not isinstance(rig, TruthSource)
        assert rig.replay_log is not None and rig.replay_log["requests"] == 0


def test_the_registry_holds_every_kind_and_refuses_unknown_ones() -> None:
    assert {k.value for k in RigKind} <= set(rig_kinds())
    with pytest.raises(ValueError, match=r"unknown rig 'nope' \(known: simulated, "):
        rig_factory("nope")
    spec = RigKindSpec("twice", lambda _: rig_factory("simulated"))
    register_rig_kind(spec)
    try:
        assert "twice" in rig_kinds()
        with pytest.raises(ValueError, match="already registered"):
            register_rig_kind(spec)
    finally:
        unregister_rig_kind("twice")
    assert "twice" not in rig_kinds()
    with pytest.raises(ValueError, match="built in"):
        unregister_rig_kind("simulated")
