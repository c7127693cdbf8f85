"""The GRBL stage driver against the GRBL 1.1 emulator, through the real serial stack."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import pytest
from tests.devices.grbl_emulator import Faults, GrblEmulator

from stripescan.devices import DeviceError, Stage
from stripescan.devices.grbl import GrblStage, GrblTimeouts

FAST = GrblTimeouts(banner_s=0.5, reset_after_s=0.0, command_s=0.5, homing_s=1.0,
                    move_margin_s=0.3, poll_s=0.005)
FEED_MM_MIN = 6000.0  # 100 mm/s: a 10 mm move takes 0.1 s


@pytest.fixture
def emulator() -> Iterator[GrblEmulator]:
    with GrblEmulator() as emu:
        yield emu


def wait_for(condition: Callable[[], bool], timeout_s: float = 1.0) -> bool:
    """Wait for the emulator's thread to catch up with what the driver sent."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def connect(emu: GrblEmulator, **kw: object) -> GrblStage:
    options: dict[str, object] = {"feed_mm_min": FEED_MM_MIN, "limits_mm": (0.0, 150.0),
                                  "timeouts": FAST}
    options.update(kw)
    return GrblStage(emu.port, **options)  # type: ignore[arg-type]


def test_a_move_is_confirmed_idle_at_the_target(emulator: GrblEmulator) -> None:
    with connect(emulator) as stage:
        assert isinstance(stage, Stage)
        assert stage.version == "1.1h" and stage.position_mm == 0.0
        t0 = time.monotonic()
        assert stage.move_to(12.5) == pytest.approx(12.5)
        took = time.monotonic() - t0
        assert stage.position_mm == pytest.approx(12.5, abs=1e-3)
        assert stage.move_to(2.5) == pytest.approx(10.0)
    # The move ran at the feed rate (12.5 mm at 100 mm/s), confirmed only once Idle.
    assert took >= 12.5 / (FEED_MM_MIN / 60) - 0.01
    jogs = [line for line in emulator.lines if line.startswith("$J=")]
    assert jogs == ["$J=G90 G21 X12.5000 F6000.000", "$J=G90 G21 X2.5000 F6000.000"]
    assert emulator.mpos == pytest.approx([2.5, 0.0, 0.0], abs=1e-9)


def test_axis_scale_and_work_offset(emulator: GrblEmulator) -> None:
    emulator.wco = (0.0, 7.0, 0.0)  # machine Y = work Y + 7
    with connect(emulator, axis="Y", mm_per_unit=0.5, limits_mm=(-10.0, 40.0)) as stage:
        assert stage.position_mm == pytest.approx(-3.5)  # work Y -7 units at machine 0
        assert stage.move_to(10.0) == pytest.approx(13.5)
        assert stage.position_mm == pytest.approx(10.0, abs=1e-3)
        assert stage.max_speed_mm_s == pytest.approx(FEED_MM_MIN / 60)
    # 10 mm of stage are 20 GRBL units along Y, in work coordinates; the feed in units/min.
    assert emulator.lines[-1] == "$J=G90 G21 Y20.0000 F12000.000"
    assert emulator.mpos == pytest.approx([0.0, 27.0, 0.0], abs=1e-9)


def test_soft_limits_refuse_a_move_before_it_is_sent(emulator: GrblEmulator) -> None:
    with connect(emulator, limits_mm=(5.0, 50.0)) as stage:
        sent = len(emulator.lines)
        with pytest.raises(DeviceError, match=r"60.000 mm is outside the soft limits \[5.0, 50.0\]"):
            stage.move_to(60.0)
        assert len(emulator.lines) == sent


def test_grbls_own_limits_error_15_and_alarm_2(emulator: GrblEmulator) -> None:
    emulator.travel = (0.0, 100.0)
    with connect(emulator) as stage:  # the driver's limits (150) are wider than GRBL's
        with pytest.raises(DeviceError, match=r"error:15 \(jog target exceeds machine travel"):
            stage.move_to(120.0)
        with pytest.raises(DeviceError, match=r"ALARM:2 \(soft limit"):
            stage.send("G90 G1 X130 F100")
        with pytest.raises(DeviceError, match=r"in ALARM:2 \(soft limit"):
            stage.move_to(10.0)


def test_no_banner(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(no_banner=True)
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match=f"no GRBL banner on {emulator.port} within 0.5 s"):
        connect(emulator)
    assert 0.45 < time.monotonic() - t0 < 1.5
    assert emulator.realtime == [b"\x18"]  # it asked for the banner with a soft reset


def test_a_missing_port() -> None:
    with pytest.raises(DeviceError, match="cannot open serial port /dev/ttyNOPE0"):
        GrblStage("/dev/ttyNOPE0", timeouts=FAST)


def test_error_9_names_its_meaning(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(refuse_moves=True)
    with connect(emulator) as stage, pytest.raises(
            DeviceError, match=r"GRBL refused '\$J=G90 G21 X10.0000 F6000.000': error:9 "
                               r"\(G-code locked out during alarm or jog state\)"):
        stage.move_to(10.0)


def test_alarm_1_during_a_move(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(alarm_during_move=3.0)
    with connect(emulator) as stage:
        with pytest.raises(DeviceError, match=r"ALARM:1 \(hard limit triggered"):
            stage.move_to(20.0)
        assert emulator.state == "Alarm"
        # The alarm state itself is an error on the next move (the status says Alarm).
        sent = len(emulator.lines)
        with pytest.raises(DeviceError, match=r"in ALARM:1 \(hard limit.*; no move to 10.000 mm"):
            stage.move_to(10.0)
        assert len(emulator.lines) == sent


def test_a_stalled_move_never_reports_idle(emulator: GrblEmulator) -> None:
    emulator.faults = Faults(stall_at=4.0)
    with connect(emulator) as stage:
        t0 = time.monotonic()
        with pytest.raises(DeviceError, match=r"stalled at 4.000 mm on the way to 10.000 mm "
                                              r"\(state Jog, not Idle after 0.45 s\)"):
            stage.move_to(10.0)
        # travel time x 1.5 (0.15 s) + the margin (0.3 s), then it gave up and cancelled.
        assert 0.4 < time.monotonic() - t0 < 1.5
        assert wait_for(lambda: b"\x85" in emulator.realtime)
        assert stage.move_to(6.0) == pytest.approx(2.0)  # the jog was cancelled at 4 mm


def test_homing_on_connect_and_an_alarm_without_it() -> None:
    with GrblEmulator(homing=True) as emu:
        emu.mpos = [33.0, 0.0, 0.0]
        with pytest.raises(DeviceError, match=r"in alarm state .*home it \(stage_home\)"):
            connect(emu)
        with connect(emu, home=True) as stage:
            assert stage.position_mm == 0.0
            assert stage.move_to(5.0) == pytest.approx(5.0)
        assert "$H" in emu.lines


def test_homing_needs_homing_enabled(emulator: GrblEmulator) -> None:
    with pytest.raises(DeviceError, match=r"'\$H': error:5 \(homing is not enabled"):
        connect(emulator, home=True)


def test_abort_cancels_the_jog_from_another_thread(emulator: GrblEmulator) -> None:
    with connect(emulator, feed_mm_min=600.0) as stage:  # 10 mm/s: 100 mm take 10 s
        timer = threading.Timer(0.15, stage.abort)
        timer.start()
        t0 = time.monotonic()
        with pytest.raises(DeviceError, match=r"move to 100.000 mm aborted at (\d+\.\d+) mm"):
            stage.move_to(100.0)
        assert time.monotonic() - t0 < 1.0
        timer.join()
        assert wait_for(lambda: b"\x85" in emulator.realtime) and emulator.state == "Idle"
        here = stage.position_mm
        assert 0.5 < here < 5.0  # about 0.15 s at 10 mm/s, kept (no reset, no alarm)


def test_close_during_a_move_cancels_and_holds(emulator: GrblEmulator) -> None:
    stage = connect(emulator, feed_mm_min=600.0)
    errors: list[Exception] = []

    def move() -> None:
        try:
            stage.move_to(100.0)
        except DeviceError as exc:
            errors.append(exc)

    mover = threading.Thread(target=move)
    mover.start()
    time.sleep(0.1)
    stage.close()
    mover.join(timeout=2)
    assert not mover.is_alive()
    assert len(errors) == 1 and "aborted" in str(errors[0])
    assert wait_for(lambda: b"!" in emulator.realtime)
    cancel = emulator.realtime.index(b"\x85")
    assert b"!" in emulator.realtime[cancel:]
    assert emulator.move is None


def test_abort_after_close_is_a_no_op(emulator: GrblEmulator) -> None:
    stage = connect(emulator)
    stage.close()
    stage.abort()  # a run's abort racing the end of its scan: nothing to cancel, no error
    assert b"\x85" not in emulator.realtime
